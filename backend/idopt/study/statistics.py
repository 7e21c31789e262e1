"""Statistics of studies: paired comparisons over common seeds, and survival with censoring.

Every algorithm (and every value of a swept setting) sees the same measurement noise at a seed
(common random numbers), so two groups are compared **per seed**: the differences d_s = b_s - a_s,
their mean with a 95 % interval (Student t and a BCa bootstrap) and the Wilcoxon signed-rank test
of "the median difference is 0". Unpaired means and intervals of each group stay descriptive.

Times to an event (identification, holding the true model) are right-censored: a run that never
reaches the event within its horizon tells us only that the time exceeds its follow-up. They are
summarised by the Kaplan-Meier estimator (``scipy.stats.ecdf`` on ``CensoredData``), with a
pointwise log-log 95 % band and the median read off the curve and off the band's edges
(Brookmeyer-Crowley style).
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import TypeGuard

import numpy as np
from scipy import stats

#: confidence level of every interval
CONFIDENCE = 0.95
#: bootstrap resamples (BCa); fixed seed, so a summary is a function of its data
BOOTSTRAP_RESAMPLES = 4999
BOOTSTRAP_SEED = 20240613


def _finite(v: float | None) -> TypeGuard[float]:
    return v is not None and not (isinstance(v, float) and math.isnan(v))


@dataclass(frozen=True)
class PairedComparison:
    """b - a over the seeds where both are defined.

    ``p_wilcoxon`` is the two-sided exact (n <= 50, no ties) or normal-approximation p-value of the
    signed-rank test; zero differences are dropped (Wilcoxon's convention) and it is 1.0 when every
    difference is zero. ``better``/``worse``/``ties`` count seeds with b < a, b > a, b = a.
    """

    n: int
    of: int
    mean_a: float
    mean_b: float
    mean_diff: float
    median_diff: float
    t_low: float
    t_high: float
    boot_low: float
    boot_high: float
    p_wilcoxon: float
    b_lower: int
    b_higher: int
    ties: int

    def as_dict(self) -> dict:
        return asdict(self)


def paired_difference(a: Sequence[float | None], b: Sequence[float | None]) -> PairedComparison:
    """Per-seed differences b - a (the same index is the same seed) with 95 % intervals and Wilcoxon p.

    Pairs where either value is missing (None or NaN) are left out; ``of`` counts all pairs.
    """
    if len(a) != len(b):
        raise ValueError(f"paired samples must have equal length, got {len(a)} and {len(b)}")
    pairs = [(float(x), float(y)) for x, y in zip(a, b, strict=True) if _finite(x) and _finite(y)]
    n = len(pairs)
    nan = math.nan
    if n == 0:
        return PairedComparison(0, len(a), nan, nan, nan, nan, nan, nan, nan, nan, nan, 0, 0, 0)
    xa = np.array([p[0] for p in pairs])
    xb = np.array([p[1] for p in pairs])
    d = xb - xa
    mean = float(d.mean())
    t_low = t_high = boot_low = boot_high = nan
    if n > 1:
        sd = float(d.std(ddof=1))
        half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1) * sd / math.sqrt(n))
        t_low, t_high = mean - half, mean + half
        if sd == 0.0:
            boot_low = boot_high = mean  # every difference equal: a degenerate, exact interval
        else:
            res = stats.bootstrap(
                (d,),
                np.mean,
                confidence_level=CONFIDENCE,
                n_resamples=BOOTSTRAP_RESAMPLES,
                method="BCa",
                random_state=np.random.default_rng(BOOTSTRAP_SEED),
            )
            boot_low, boot_high = float(res.confidence_interval.low), float(res.confidence_interval.high)
            if not (math.isfinite(boot_low) and math.isfinite(boot_high)):  # BCa degenerate (few values)
                boot_low, boot_high = (
                    float(q)
                    for q in np.percentile(res.bootstrap_distribution, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)])
                )
    nonzero = d[d != 0]
    if nonzero.size == 0:
        p = 1.0
    else:
        p = float(stats.wilcoxon(nonzero, zero_method="wilcox", alternative="two-sided").pvalue)
    return PairedComparison(
        n=n,
        of=len(a),
        mean_a=float(xa.mean()),
        mean_b=float(xb.mean()),
        mean_diff=mean,
        median_diff=float(np.median(d)),
        t_low=t_low,
        t_high=t_high,
        boot_low=boot_low,
        boot_high=boot_high,
        p_wilcoxon=p,
        b_lower=int((d < 0).sum()),
        b_higher=int((d > 0).sum()),
        ties=int((d == 0).sum()),
    )


def paired_ranks(
    a: Sequence[float | None], b: Sequence[float | None], censored_a: Sequence[bool], censored_b: Sequence[bool]
) -> PairedComparison:
    """A paired comparison of censored times with a common censoring time (the same horizon).

    A censored time is only known to exceed every observed one, so it is ranked above them (set to
    the largest finite value + 1 before the signed-rank test); two censored times tie. The mean
    difference and its intervals are over the pairs where both times are observed; ``n`` and the
    counts and p-value use every pair.
    """
    vals = [float(v) for v, c in zip([*a, *b], [*censored_a, *censored_b], strict=True) if not c and _finite(v)]
    top = (max(vals) if vals else 0.0) + 1.0
    fa = [top if c else v for v, c in zip(a, censored_a, strict=True)]
    fb = [top if c else v for v, c in zip(b, censored_b, strict=True)]
    ranked = paired_difference(fa, fb)
    both = [(x, y) for x, y, ca, cb in zip(a, b, censored_a, censored_b, strict=True) if not ca and not cb]
    observed = paired_difference([x for x, _ in both], [y for _, y in both]) if both else None
    if observed is None or observed.n == 0:
        nan = math.nan
        return PairedComparison(
            **{
                **ranked.as_dict(),
                "mean_a": nan,
                "mean_b": nan,
                "mean_diff": nan,
                "t_low": nan,
                "t_high": nan,
                "boot_low": nan,
                "boot_high": nan,
            }
        )
    return PairedComparison(
        **{
            **ranked.as_dict(),
            **{
                k: getattr(observed, k)
                for k in ("mean_a", "mean_b", "mean_diff", "t_low", "t_high", "boot_low", "boot_high")
            },
        }
    )


@dataclass(frozen=True)
class Survival:
    """Kaplan-Meier estimate of S(t) = P(T > t) from right-censored times.

    ``times``/``survival``/``low``/``high``: the step function at the distinct event times (shape
    (k,)); ``median`` is the first time S(t) <= 0.5 (NaN when the curve never gets there, i.e.
    more than half the runs are censored), ``median_low``/``median_high`` the same read off the
    lower and upper edges of the pointwise 95 % band (NaN = not reached: the interval is open).
    """

    events: int
    n: int
    times: list[float]
    survival: list[float]
    low: list[float]
    high: list[float]
    median: float
    median_low: float
    median_high: float

    def as_dict(self) -> dict:
        return asdict(self)


def _first_at_or_below(times: np.ndarray, values: np.ndarray, level: float) -> float:
    idx = np.nonzero(values <= level + 1e-12)[0]
    return float(times[idx[0]]) if idx.size else math.nan


def kaplan_meier(times: Sequence[float], observed: Sequence[bool]) -> Survival:
    """Kaplan-Meier curve of times (``observed[i]`` False: run i is censored at ``times[i]``)."""
    t = np.asarray(times, dtype=float)
    e = np.asarray(observed, dtype=bool)
    if t.shape != e.shape:
        raise ValueError("times and observed must have the same length")
    n, events = int(t.size), int(e.sum())
    nan = math.nan
    if events == 0:
        return Survival(0, n, [], [], [], [], nan, nan, nan)
    data = stats.CensoredData(uncensored=t[e], right=t[~e])
    sf = stats.ecdf(data).sf
    q = sf.quantiles
    p = sf.probabilities
    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        # log-log is undefined where S = 0 or 1; there the band is the whole [0, 1] edge
        warnings.simplefilter("ignore", RuntimeWarning)
        ci = sf.confidence_interval(CONFIDENCE, method="log-log")
    low = np.where(np.isnan(ci.low.evaluate(q)), np.where(p <= 0, 0.0, p), ci.low.evaluate(q))
    high = np.where(np.isnan(ci.high.evaluate(q)), np.where(p <= 0, 0.0, 1.0), ci.high.evaluate(q))
    # The median's interval: where the band's edges cross 0.5 (upper edge later, lower edge sooner).
    return Survival(
        events,
        n,
        q.tolist(),
        p.tolist(),
        low.tolist(),
        high.tolist(),
        _first_at_or_below(q, p, 0.5),
        _first_at_or_below(q, low, 0.5),
        _first_at_or_below(q, high, 0.5),
    )


def fmt_p(p: float) -> str:
    if not _finite(p):
        return "-"
    return "<0.001" if p < 1e-3 else f"{p:.3f}"


def fmt_interval(low: float, high: float, digits: int = 3) -> str:
    if not (_finite(low) and _finite(high)):
        return "-"
    return f"[{low:.{digits}g}, {high:.{digits}g}]"


def fmt_median(s: Survival) -> str:
    """``18 [12, 25]``; ``>50`` style when not reached; an open interval edge as ``-``/``inf``."""
    if s.n == 0:
        return "-"
    if not _finite(s.median):
        return f"not reached ({s.events}/{s.n} events)"
    lo = "-" if not _finite(s.median_low) else f"{s.median_low:.4g}"
    hi = "not reached" if not _finite(s.median_high) else f"{s.median_high:.4g}"
    return f"{s.median:.4g} [{lo}, {hi}] ({s.events}/{s.n} events)"


# -- study rows ------------------------------------------------------------------------------
# A row is a study's stored run: {"group", "algorithm", "seed", "sweep_value", "metrics", ...}.


#: metrics that are times to an event, and the metric holding each one's censoring time
def censoring_metric(metric: str) -> str | None:
    """The follow-up metric of a time-to-event metric (None: not a time to an event)."""
    if metric.startswith("label_delay_"):
        return "followup_" + metric[len("label_delay_") :]
    if metric in ("held_from_cycle", "shutdown_cycle"):
        return "last_operating_cycle"
    return None


#: bookkeeping metrics, never compared
NOT_COMPARED = frozenset({"last_operating_cycle", "seconds_per_cycle"})


def event_times(rows: list[dict], metric: str) -> tuple[list[float], list[bool], list[int]]:
    """(time, observed, seed) of each run where the event is defined: observed where the metric is
    finite, censored at its follow-up where it is missing (a run whose follow-up is missing too,
    or whose metric is absent, is not at risk and is left out)."""
    follow = censoring_metric(metric)
    times, observed, seeds = [], [], []
    for r in rows:
        m = r["metrics"]
        value = m.get(metric)
        if metric == "shutdown_cycle":
            if "label_false_shutdown" not in m and "premature_shutdown" not in m:
                continue  # the case has no shutdown rule
        elif metric not in m:
            continue
        if _finite(value):
            times.append(float(value))
            observed.append(True)
        elif follow is not None and _finite(m.get(follow)):
            times.append(float(m[follow]))
            observed.append(False)
        else:
            continue
        seeds.append(r["seed"])
    return times, observed, seeds


def survival_of(rows: list[dict], metric: str) -> Survival:
    times, observed, _ = event_times(rows, metric)
    return kaplan_meier(times, observed)


def compare(rows_a: list[dict], rows_b: list[dict], metric: str) -> PairedComparison:
    """b - a of one metric over the seeds both groups ran (censored times ranked, see :func:`paired_ranks`)."""
    if censoring_metric(metric) is not None:
        ta, oa, sa = event_times(rows_a, metric)
        tb, ob, sb = event_times(rows_b, metric)
        ia, ib = (
            dict(zip(sa, zip(ta, oa, strict=True), strict=True)),
            dict(zip(sb, zip(tb, ob, strict=True), strict=True)),
        )
        common = [s for s in ia if s in ib]
        if not common:
            return paired_difference([], [])
        return paired_ranks(
            [ia[s][0] for s in common],
            [ib[s][0] for s in common],
            [not ia[s][1] for s in common],
            [not ib[s][1] for s in common],
        )
    va = {r["seed"]: r["metrics"].get(metric) for r in rows_a}
    vb = {r["seed"]: r["metrics"].get(metric) for r in rows_b}
    common = [s for s in va if s in vb]
    return paired_difference([va[s] for s in common], [vb[s] for s in common])


def comparison_pairs(rows: list[dict]) -> list[tuple[str, str]]:
    """Which groups to compare: with a sweep, each value against the first one within an algorithm,
    then at each value every algorithm against the first (e.g. JSDR − ECM at one noise level);
    otherwise every pair of groups (in their order)."""
    groups = list(dict.fromkeys(r["group"] for r in rows))
    swept = any(r.get("sweep_value") is not None for r in rows)
    if not swept:
        return [(a, b) for i, a in enumerate(groups) for b in groups[i + 1 :]]
    by_algorithm = _groups_by(rows, lambda r: r["algorithm"])
    by_value = _groups_by(rows, lambda r: json.dumps(r["sweep_value"], sort_keys=True))
    return [(gs[0], b) for gs in (*by_algorithm, *by_value) for b in gs[1:]]


def _groups_by(rows: list[dict], key: Callable[[dict], str]) -> list[list[str]]:
    """The groups of ``rows`` that share ``key``, each list in the rows' order."""
    table: dict[str, list[str]] = {}
    for r in rows:
        groups = table.setdefault(key(r), [])
        if r["group"] not in groups:
            groups.append(r["group"])
    return list(table.values())


def compared_metrics(rows: list[dict]) -> list[str]:
    names = sorted({k for r in rows for k in r["metrics"]})
    return [k for k in names if k not in NOT_COMPARED and not k.startswith("followup_")]


def paired_table(rows: list[dict], metrics: list[str] | None = None) -> list[dict]:
    """One entry per (pair of groups, metric): ``{"a", "b", "metric", **PairedComparison}``."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["group"], []).append(r)
    metrics = metrics or compared_metrics(rows)
    out = []
    for a, b in comparison_pairs(rows):
        for metric in metrics:
            c = compare(groups[a], groups[b], metric)
            if c.n and not (c.ties == c.n and c.mean_a == 0 == c.mean_b):  # nothing happened in either
                out.append({"a": a, "b": b, "metric": metric, **c.as_dict()})
    return out


def event_metrics(rows: list[dict]) -> list[str]:
    names = sorted({k for r in rows for k in r["metrics"]})
    return [k for k in names if censoring_metric(k) is not None and event_times(rows, k)[0]]
