"""The paper's claims as executable checks (``idopt claims``), written to ``docs/claims.md``.

Every claim is one small function of the :class:`Evidence`: the study rows (metrics and compact
trajectories, :func:`idopt.study.runner.compact_trajectory`) of each case study under three
sources:

* ``as_coded_recorded``: the original code's recorded noise realisation (one run per algorithm;
  subsea JSDR: the recorded fixed α = 0.95 run with its own noise file);
* ``as_coded_seeded``: the as-coded method on seeded noise, seeds 1..N (subsea JSDR with the
  recorded run's fixed α = 0.95);
* ``paper``: the paper method, seeds 1..N (common random numbers across the algorithms).

A per-run claim holds under a seeded source when it holds in at least :data:`HOLD_FRACTION` of
the seeds. A comparison holds when the paired difference over the seeds has the claimed sign
and the two-sided Wilcoxon signed-rank p is below :data:`ALPHA_LEVEL`; a claim of *no*
difference ("nearly identical", "does not deviate significantly") holds when the mean difference
is within a stated tolerance, whatever p (shown) says. The recorded
realisation is a single run: its result is shown and enters the verdict only when neither
seeded source supports the claim.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

ALGORITHMS = ("baseline", "ecm", "jsdr")
SOURCES = ("as_coded_recorded", "as_coded_seeded", "paper")
#: a per-run claim holds for a seeded source when it holds in this fraction of the seeds
HOLD_FRACTION = 0.8
#: significance level of the paired comparisons
ALPHA_LEVEL = 0.05
#: the as-coded method on seeded noise: the recorded noise file left out
SEEDED = (("noise.recorded", None),)
#: the subsea JSDR as the recorded JSDR run had it: a fixed alpha = 0.95 (the as-coded rule's ten
#: random strata cost four times the NLPs per cycle)
SUBSEA_JSDR = (("jsdr.alpha", 0.95),)
#: scenario overrides of each as-coded source, per case study and algorithm
AS_CODED: dict[str, dict[str, dict[str, tuple[tuple[str, object], ...]]]] = {
    "as_coded_recorded": {
        "cstr": {alg: () for alg in ALGORITHMS},
        "subsea": {
            "baseline": (),
            "ecm": (),
            "jsdr": (*SUBSEA_JSDR, ("noise.recorded", "reference:noise/subsea_jsdr_recorded.json")),
        },
    },
    "as_coded_seeded": {
        "cstr": {alg: SEEDED for alg in ALGORITHMS},
        "subsea": {"baseline": SEEDED, "ecm": SEEDED, "jsdr": (*SEEDED, *SUBSEA_JSDR)},
    },
}

Rows = dict[str, list[dict]]  # algorithm -> rows sorted by seed


@dataclass
class Evidence:
    """Study rows per case study and source: ``rows[case][source][algorithm]``."""

    rows: dict[str, dict[str, Rows]] = field(default_factory=dict)

    def runs(self, case: str, source: str, algorithm: str) -> list[dict]:
        return self.rows.get(case, {}).get(source, {}).get(algorithm, [])


@dataclass
class Outcome:
    """What one source gives for a claim: a short text and whether the claim holds there."""

    text: str
    holds: bool | None  # None: no runs
    p: float | None = None


@dataclass
class Finding:
    claim: Claim
    outcomes: dict[str, Outcome]
    verdict: str


@dataclass(frozen=True)
class Claim:
    key: str
    case: str
    section: str
    quote: str
    check: Callable[[Evidence], dict[str, Outcome]]

    @property
    def how(self) -> str:
        return " ".join((self.check.__doc__ or "").split())


# --- verdict and statistics -----------------------------------------------------------------------


def verdict(outcomes: dict[str, Outcome]) -> str:
    """holds / holds only under X / does not hold, from the sources' outcomes."""
    paper = outcomes.get("paper")
    coded = outcomes.get("as_coded_seeded")
    recorded = outcomes.get("as_coded_recorded")
    p_ok, c_ok = bool(paper and paper.holds), bool(coded and coded.holds)
    if p_ok and c_ok:
        return "holds"
    if p_ok:
        return "holds only under the paper method"
    if c_ok:
        return "holds only under as_coded (the original code)"
    if recorded is not None and recorded.holds:
        return "holds only on the recorded realisation (as_coded)"
    if all(o.holds is None for o in outcomes.values()):
        return "not checked (no runs)"
    return "does not hold"


def wilcoxon_p(a: list[float], b: list[float]) -> float:
    """Two-sided paired Wilcoxon signed-rank p of a - b over the pairs where both are finite
    (1.0 when every difference is zero, NaN with no pair)."""
    d = np.array([x - y for x, y in zip(a, b, strict=True) if _finite(x) and _finite(y)])
    if len(d) == 0:
        return math.nan
    if np.all(d == 0):
        return 1.0
    with warnings.catch_warnings():  # few seeds: scipy notes the exact distribution's limits
        warnings.simplefilter("ignore")
        return float(stats.wilcoxon(d).pvalue)


def _finite(x) -> bool:
    return x is not None and not (isinstance(x, float) and math.isnan(x))


def per_run(
    ev: Evidence, case: str, algorithm: str, stat: Callable[[dict], float], ok: Callable[[float], bool], unit: str = ""
) -> dict[str, Outcome]:
    """A claim about each run: ``stat`` of a row, ``ok`` of the statistic."""
    out = {}
    for source in SOURCES:
        rows = ev.runs(case, source, algorithm)
        if not rows:
            continue
        values = [stat(r) for r in rows]
        good = [_finite(v) and ok(v) for v in values]
        shown = ", ".join(_num(v) for v in values[:3]) + (", ..." if len(values) > 3 else "")
        if source == "as_coded_recorded":
            out[source] = Outcome(f"{_num(values[0])}{unit}", good[0])
        else:
            finite = [v for v in values if _finite(v)]
            mean = _num(float(np.mean(finite))) if finite else "-"
            out[source] = Outcome(
                f"{sum(good)}/{len(good)} seeds (mean {mean}{unit}; {shown})", sum(good) >= HOLD_FRACTION * len(good)
            )
    return out


def paired(
    ev: Evidence,
    case: str,
    a: str,
    b: str,
    stat: Callable[[dict], float],
    sign: int,
    tolerance: float | None = None,
    unit: str = "",
) -> dict[str, Outcome]:
    """A comparison of algorithm ``a`` with ``b`` on ``stat``: ``sign`` -1 claims a < b, +1 a > b
    (each with p < ALPHA_LEVEL), 0 a practical equivalence: |mean difference| <= ``tolerance``
    (p is shown; a consistent but negligible difference can be significant)."""
    out = {}
    for source in SOURCES:
        ra, rb = ev.runs(case, source, a), ev.runs(case, source, b)
        if not ra or not rb:
            continue
        sa, sb = [stat(r) for r in ra], [stat(r) for r in rb]
        diffs = [x - y for x, y in zip(sa, sb, strict=True) if _finite(x) and _finite(y)]
        if not diffs:
            out[source] = Outcome("no pair with both values", False)
            continue
        mean = float(np.mean(diffs))
        if sign == 0 and tolerance is None:
            raise ValueError("an equivalence claim (sign 0) needs a tolerance")
        tol = tolerance or 0.0
        if source == "as_coded_recorded":
            holds = abs(mean) <= tol if sign == 0 else mean * sign > 0
            out[source] = Outcome(f"{a} - {b} = {_num(mean)}{unit}", holds)
            continue
        p = wilcoxon_p(sa, sb)
        holds = abs(mean) <= tol if sign == 0 else (mean * sign > 0 and p < ALPHA_LEVEL)
        out[source] = Outcome(f"{a} - {b}: mean {_num(mean)}{unit} over {len(diffs)} seeds, p = {_num(p, 2)}", holds, p)
    return out


def combine(*parts: dict[str, Outcome]) -> dict[str, Outcome]:
    """All parts must hold (texts joined with ';')."""
    out = {}
    for source in SOURCES:
        got = [p[source] for p in parts if source in p]
        if got:
            holds = None if any(g.holds is None for g in got) else all(g.holds for g in got)
            ps = [g.p for g in got if g.p is not None]
            out[source] = Outcome("; ".join(g.text for g in got), holds, max(ps) if ps else None)
    return out


def _num(v, digits: int = 3) -> str:
    if not _finite(v):
        return "-"
    if isinstance(v, bool):
        return str(v).lower()
    return f"{v:.{digits}g}"


# --- trajectory helpers ---------------------------------------------------------------------------


def _t(row: dict) -> dict:
    return row["trajectory"]


def _at(row: dict, key: str | tuple[str, str], first: int = 1, last: int | None = None, running: bool = True) -> list:
    """Values of a trajectory series over cycles first..last (1-based, inclusive), operating only."""
    t = _t(row)
    series = t[key] if not isinstance(key, tuple) else t[key[0]][key[1]]
    keep = t.get("running") or [True] * len(t["cycle"])
    return [
        v
        for k, v, r in zip(t["cycle"], series, keep, strict=True)
        if k >= first and (last is None or k <= last) and (r or not running)
    ]


def switches(ids: list) -> int:
    """Changes of the identified model between consecutive cycles."""
    ids = [i for i in ids if i is not None]
    return sum(a != b for a, b in itertools.pairwise(ids))


def _mean(values: list) -> float:
    v = [x for x in values if _finite(x)]
    return float(np.mean(v)) if v else math.nan


def premature_shutdown(row: dict, model: str = "D2") -> float:
    """1.0 if the run shut down while the plant's weight of ``model`` was below 0.5, 0.0 if it shut
    down later or never, by the plant's truth (``health``) at the shutdown cycle."""
    shutdown = row["metrics"].get("shutdown_cycle")
    if not _finite(shutdown):
        return 0.0
    t = _t(row)
    weight = t["health"][model][t["cycle"].index(int(shutdown))]
    return float(weight is not None and weight < 0.5)


# --- CSTR claims ----------------------------------------------------------------------------------

FAMILY1 = ("M11", "M12", "M13")
PLANT_MODEL = "M13"


def cstr_baseline_discards_families_2_3(ev: Evidence) -> dict[str, Outcome]:
    """Baseline: the last cycle whose identified model is of family 2 or 3 (0: never); holds for
    a run when it is at most 5."""

    def last_wrong(r):
        return float(
            max(
                (
                    k
                    for k, i in zip(_t(r)["cycle"], _t(r)["identified"], strict=True)
                    if i is not None and i not in FAMILY1
                ),
                default=0,
            )
        )

    return per_run(ev, "cstr", "baseline", last_wrong, lambda v: v <= 5)


def cstr_baseline_chatters_in_family_1(ev: Evidence) -> dict[str, Outcome]:
    """Baseline: changes of the identified model after cycle 10; holds (chattering) for a run with
    at least 5 changes."""
    return per_run(ev, "cstr", "baseline", lambda r: float(switches(_at(r, "identified", 11))), lambda v: v >= 5)


def cstr_baseline_converges_to_optimum(ev: Evidence) -> dict[str, Outcome]:
    """Baseline: median |F1 - F1*| over the last 20 cycles (L/min, F1* the true plant optimum)
    below 0.5 L/min (about 10 % of F1* = 4.72), while a model other than M13 is identified in
    some of those cycles (80 % of the seeds each)."""

    def dist(r):
        u, opt = _at(r, ("u_applied", "F1"), 31), _at(r, ("optimum_u", "F1"), 31)
        return float(np.median([abs(a - b) for a, b in zip(u, opt, strict=True) if b is not None]))

    def wrong(r):
        return _mean([i != PLANT_MODEL for i in _at(r, "identified", 31)])

    return combine(
        per_run(ev, "cstr", "baseline", dist, lambda v: v < 0.5, " L/min"),
        per_run(ev, "cstr", "baseline", wrong, lambda v: v > 0, " of cycles on a wrong model"),
    )


def cstr_ecm_identifies_best_model(ev: Evidence) -> dict[str, Outcome]:
    """ECM: the cycle from which the plant's model M13 is identified to the end (held_from_cycle);
    holds for a run that holds it from cycle 40 of 50 or earlier."""
    return per_run(ev, "cstr", "ecm", lambda r: r["metrics"].get("held_from_cycle", math.nan), lambda v: v <= 40)


def cstr_ecm_alternates_early(ev: Evidence) -> dict[str, Outcome]:
    """ECM: distinct family-1 models identified in cycles 1-15; holds for a run with at least 2."""
    return per_run(
        ev,
        "cstr",
        "ecm",
        lambda r: float(len({i for i in _at(r, "identified", 1, 15) if i in FAMILY1})),
        lambda v: v >= 2,
    )


def cstr_ecm_f1_like_baseline(ev: Evidence) -> dict[str, Outcome]:
    """Mean F1 of ECM against the baseline's per seed (cycles 11-50): the mean difference within
    0.25 L/min."""
    return paired(ev, "cstr", "ecm", "baseline", lambda r: _mean(_at(r, ("u_applied", "F1"), 11)), 0, 0.25, " L/min")


def cstr_jsdr_first_input_explores(ev: Evidence) -> dict[str, Outcome]:
    """JSDR: the applied α of cycle 1; holds for a run when it is below 0.5 (exploring)."""
    return per_run(ev, "cstr", "jsdr", lambda r: _t(r)["alpha"][0], lambda v: v < 0.5)


def cstr_jsdr_discards_wrong_structures(ev: Evidence) -> dict[str, Outcome]:
    """JSDR: belief of families 2 and 3 together after cycle 2; holds for a run below 0.01."""

    def wrong(r):
        return float(sum(v[1] or 0.0 for m, v in _t(r)["belief"].items() if m not in FAMILY1))

    return per_run(ev, "cstr", "jsdr", wrong, lambda v: v < 0.01)


def cstr_jsdr_then_production_steps(ev: Evidence) -> dict[str, Outcome]:
    """JSDR: fraction of cycles 3-50 whose applied α is at least 0.5; holds for a run at 0.8 or more."""
    return per_run(
        ev, "cstr", "jsdr", lambda r: _mean([a >= 0.5 for a in _at(r, "alpha", 3) if a is not None]), lambda v: v >= 0.8
    )


def cstr_m12_m13_most_likely(ev: Evidence) -> dict[str, Outcome]:
    """JSDR: belief of M12 and M13 together at the last cycle; holds for a run at 0.9 or more."""
    return per_run(
        ev,
        "cstr",
        "jsdr",
        lambda r: (_t(r)["belief"]["M12"][-1] or 0) + (_t(r)["belief"]["M13"][-1] or 0),
        lambda v: v >= 0.9,
    )


def cstr_aggressive_moves_improve_tracking(ev: Evidence) -> dict[str, Outcome]:
    """JSDR against the baseline: mean economic gap phi - phi* over cycles 1-10; holds when JSDR's
    is significantly smaller."""
    return paired(ev, "cstr", "jsdr", "baseline", lambda r: _mean(_at(r, "economic_gap", 1, 10)), -1)


def cstr_ecm_jsdr_improve_selection(ev: Evidence) -> dict[str, Outcome]:
    """ECM and JSDR each against the baseline: fraction of cycles with M13 identified after cycle
    20 significantly higher; mean economic gap within 20 % of the paper baseline's mean gap (one
    tolerance for every source); at most 2 identification changes after cycle 20 in 80 % of the
    seeds."""
    parts = []
    for alg in ("ecm", "jsdr"):
        base_gap = [r["metrics"]["mean_economic_gap"] for r in ev.runs("cstr", "paper", "baseline")]
        tol = 0.2 * abs(_mean(base_gap)) if base_gap else 0.0
        parts += [
            paired(ev, "cstr", alg, "baseline", lambda r: r["metrics"]["fraction_correct_after_settle"], 1),
            paired(ev, "cstr", alg, "baseline", lambda r: r["metrics"]["mean_economic_gap"], 0, tol),
            per_run(
                ev,
                "cstr",
                alg,
                lambda r: float(switches(_at(r, "identified", 21))),
                lambda v: v <= 2,
                f" changes ({alg})",
            ),
        ]
    return combine(*parts)


def cstr_jsdr_beyond_ecm(ev: Evidence) -> dict[str, Outcome]:
    """JSDR against ECM: fraction of cycles with M13 identified (all 50); holds when JSDR's is
    significantly higher."""
    return paired(ev, "cstr", "jsdr", "ecm", lambda r: r["metrics"]["fraction_correct"], 1)


# --- subsea claims --------------------------------------------------------------------------------


def _d1_phase(r: dict, key: str) -> list:
    t = _t(r)
    return [v for v, s, run in zip(t[key], t["true_state"], t["running"], strict=True) if s == "D1" and run]


def subsea_ecm_beats_baseline_on_d1(ev: Evidence) -> dict[str, Outcome]:
    """In the cycles the plant is purely D1: fraction identified D1 significantly higher for ECM
    than the baseline; ECM changes its identification at most twice there and its belief of D1
    reaches 0.99 (in 80 % of the seeds)."""
    frac = paired(ev, "subsea", "ecm", "baseline", lambda r: _mean([i == "D1" for i in _d1_phase(r, "identified")]), 1)
    steady = per_run(
        ev, "subsea", "ecm", lambda r: float(switches(_d1_phase(r, "identified"))), lambda v: v <= 2, " changes"
    )
    sure = per_run(
        ev,
        "subsea",
        "ecm",
        lambda r: max((b for b in _d1_phase_belief(r) if b is not None), default=0.0),
        lambda v: v >= 0.99,
        " max belief D1",
    )
    return combine(frac, steady, sure)


def _d1_phase_belief(r: dict) -> list:
    t = _t(r)
    return [b for b, s, run in zip(t["belief"]["D1"], t["true_state"], t["running"], strict=True) if s == "D1" and run]


def subsea_premature_shutdowns(ev: Evidence) -> dict[str, Outcome]:
    """A premature shutdown is one while the plant's D2 weight is below 0.5 (its truth). Holds
    when the baseline and ECM shut down prematurely and JSDR does not (each in 80 % of the seeds)."""
    return combine(
        per_run(ev, "subsea", "baseline", premature_shutdown, lambda v: v == 1.0, " (baseline)"),
        per_run(ev, "subsea", "ecm", premature_shutdown, lambda v: v == 1.0, " (ecm)"),
        per_run(ev, "subsea", "jsdr", premature_shutdown, lambda v: v == 0.0, " (jsdr)"),
    )


def subsea_vch_similar_except_near_140(ev: Evidence) -> dict[str, Outcome]:
    """JSDR against the baseline: mean |v_ch difference| over cycles 130-150 divided by that over
    cycles 1-129 (both operating); holds for a run when the ratio exceeds 2."""
    out = {}
    for source in SOURCES:
        jr, br = ev.runs("subsea", source, "jsdr"), ev.runs("subsea", source, "baseline")
        if not jr or not br:
            continue
        values = []
        for j, b in zip(jr, br, strict=True):
            d = [
                abs(x - y) if x is not None and y is not None else None
                for x, y in zip(_t(j)["u_applied"]["v_ch"], _t(b)["u_applied"]["v_ch"], strict=False)
            ]
            run = [x and y for x, y in zip(_t(j)["running"], _t(b)["running"], strict=False)]
            near = _mean([v for k, v in enumerate(d, 1) if 130 <= k <= 150 and run[k - 1]])
            before = _mean([v for k, v in enumerate(d, 1) if k < 130 and run[k - 1]])
            values.append(near / before if before > 0 else math.nan)
        good = [_finite(v) and v > 2 for v in values]
        text = ", ".join(_num(v) for v in values[:3]) + (", ..." if len(values) > 3 else "")
        holds = good[0] if source == "as_coded_recorded" else sum(good) >= HOLD_FRACTION * len(good)
        out[source] = Outcome(f"ratio {text} ({sum(good)}/{len(good)} above 2)", holds)
    return out


def subsea_pco_always_active(ev: Evidence) -> dict[str, Outcome]:
    """Every algorithm: fraction of operating cycles whose true P_co margin is within 1 % of the
    10 MPa bound (|margin| <= 0.1 MPa); holds for a run at 0.9 or more."""
    parts = [
        per_run(
            ev,
            "subsea",
            alg,
            lambda r: _mean([abs(m) <= 0.1 for m in _at(r, ("true_margins", "P_co_min")) if m is not None]),
            lambda v: v >= 0.9,
            f" ({alg})",
        )
        for alg in ALGORITHMS
    ]
    return combine(*parts)


def subsea_band_widens_after_160(ev: Evidence) -> dict[str, Outcome]:
    """JSDR: mean width of the α band in v_ch over cycles 161-200 divided by that over cycles
    1-160 (operating); holds for a run above 2 (NaN when the run shut down before 161)."""

    def ratio(r):
        w = [
            None if lo is None else hi - lo
            for lo, hi in zip(_t(r)["u_band_lower"]["v_ch"], _t(r)["u_band_upper"]["v_ch"], strict=True)
        ]
        cycles = list(zip(_t(r)["cycle"], w, _t(r)["running"], strict=True))
        after = _mean([v for k, v, on in cycles if 161 <= k <= 200 and on])
        before = _mean([v for k, v, on in cycles if k <= 160 and on])
        return after / before if before > 0 else math.nan

    return per_run(ev, "subsea", "jsdr", ratio, lambda v: v > 2)


def subsea_jsdr_mostly_production_steps(ev: Evidence) -> dict[str, Outcome]:
    """JSDR: fraction of operating cycles with applied α at least 0.5; holds for a run above 0.5."""
    return per_run(
        ev, "subsea", "jsdr", lambda r: _mean([a >= 0.5 for a in _at(r, "alpha") if a is not None]), lambda v: v > 0.5
    )


def subsea_shutdown_loses_production(ev: Evidence) -> dict[str, Outcome]:
    """Total true production over the horizon (0 while shut down), the baseline against JSDR:
    holds when the baseline's is significantly smaller."""
    return paired(ev, "subsea", "baseline", "jsdr", lambda r: r["metrics"].get("total_production", math.nan), -1)


def subsea_ecm_underperforms_early(ev: Evidence) -> dict[str, Outcome]:
    """ECM against the baseline: mean true phi over cycles 1-20; holds when ECM's is
    significantly higher (worse: phi is a cost)."""
    return paired(ev, "subsea", "ecm", "baseline", lambda r: _mean(_at(r, "true_phi", 1, 20)), 1)


def subsea_ecm_economics_close(ev: Evidence) -> dict[str, Outcome]:
    """ECM against the baseline: the economic gap over the common window (cycles both operated);
    the mean difference within 20 % of the paper baseline's mean (one tolerance for every source)."""
    base = [r["metrics"].get("common_window_economic_gap") for r in ev.runs("subsea", "paper", "baseline")]
    tol = 0.2 * abs(_mean(base)) if base else 0.0
    return paired(ev, "subsea", "ecm", "baseline", lambda r: r["metrics"].get("common_window_economic_gap"), 0, tol)


def subsea_jsdr_identification_costs(ev: Evidence) -> dict[str, Outcome]:
    """JSDR against the baseline: the economic gap over the common window; holds when JSDR's is
    significantly larger."""
    return paired(ev, "subsea", "jsdr", "baseline", lambda r: r["metrics"].get("common_window_economic_gap"), 1)


def subsea_degradation_identified_rapidly(ev: Evidence) -> dict[str, Outcome]:
    """ECM and JSDR: cycles from the onset of the change to D1 to its first identification
    (label_delay_D1: the schedule's onset); holds for a run within 25 cycles (half the 50-cycle blend)."""
    return combine(
        *[
            per_run(
                ev,
                "subsea",
                alg,
                lambda r: r["metrics"].get("label_delay_D1", math.nan),
                lambda v: v <= 25,
                f" cycles ({alg})",
            )
            for alg in ("ecm", "jsdr")
        ]
    )


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "cstr-1",
        "cstr",
        "6.1.2",
        "Alg. 1 easily discards the model structures M2 and M3",
        cstr_baseline_discards_families_2_3,
    ),
    Claim(
        "cstr-2",
        "cstr",
        "6.1.2",
        "the remaining models M11, M12 and M13 are indistinguishable with this approach (chattering, 6.1.3)",
        cstr_baseline_chatters_in_family_1,
    ),
    Claim(
        "cstr-3",
        "cstr",
        "6.1.2",
        "[F1] converges to the plant optimum even when the algorithm chooses an incorrect model",
        cstr_baseline_converges_to_optimum,
    ),
    Claim(
        "cstr-4",
        "cstr",
        "6.1.2",
        "we can properly identify the best model structure after a certain number of iterations",
        cstr_ecm_identifies_best_model,
    ),
    Claim(
        "cstr-5",
        "cstr",
        "6.1.2",
        "ECM alternates between structures M11, M12, and M13 in the beginning",
        cstr_ecm_alternates_early,
    ),
    Claim(
        "cstr-6",
        "cstr",
        "6.1.2",
        "the computed F1 does not deviate significantly from the baseline case",
        cstr_ecm_f1_like_baseline,
    ),
    Claim(
        "cstr-7",
        "cstr",
        "6.1.2",
        "the first input is chosen in a region where the model predictions differ the most (α → 0)",
        cstr_jsdr_first_input_explores,
    ),
    Claim(
        "cstr-8",
        "cstr",
        "6.1.2",
        "after iteration 2, we discard all models with the wrong structure",
        cstr_jsdr_discards_wrong_structures,
    ),
    Claim(
        "cstr-9",
        "cstr",
        "6.1.2",
        "Next, JSDR favors the production optimization steps (α → 1)",
        cstr_jsdr_then_production_steps,
    ),
    Claim("cstr-10", "cstr", "6.1.2", "the most likely models, M12 and M13", cstr_m12_m13_most_likely),
    Claim(
        "cstr-11",
        "cstr",
        "6.1.2",
        "the first input moves are very aggressive ... which incidentally improves the optimal value tracking",
        cstr_aggressive_moves_improve_tracking,
    ),
    Claim(
        "cstr-12",
        "cstr",
        "6.1.3",
        "By using the ECM and the JSDR, we can significantly improve the model "
        "selection without affecting the production optimization performance ... significant chattering did not "
        "appear",
        cstr_ecm_jsdr_improve_selection,
    ),
    Claim(
        "cstr-13",
        "cstr",
        "6.1.3",
        "the importance of exploring the feasible input space in order to improve the selection (JSDR beyond ECM)",
        cstr_jsdr_beyond_ecm,
    ),
    Claim(
        "subsea-1",
        "subsea",
        "6.2.2",
        "ECM is superior to the baseline case regarding the medium degradation (D1) "
        "... able to differentiate H and D1 with probability → 1",
        subsea_ecm_beats_baseline_on_d1,
    ),
    Claim(
        "subsea-2",
        "subsea",
        "6.2.2",
        "both the baseline and ECM are very conservative for the identification of "
        "... D2 ... the other approaches ... indicate the need of a shut down",
        subsea_premature_shutdowns,
    ),
    Claim(
        "subsea-3",
        "subsea",
        "6.2.2",
        "the profiles of the three approaches are similar, except near the 140th SS period",
        subsea_vch_similar_except_near_140,
    ),
    Claim(
        "subsea-4",
        "subsea",
        "6.2.2",
        "the compressor outlet pressure constraint is always active",
        subsea_pco_always_active,
    ),
    Claim("subsea-5", "subsea", "6.2.2", "After iteration 160, this region widens", subsea_band_widens_after_160),
    Claim(
        "subsea-6",
        "subsea",
        "6.2.2",
        "the JSDR approach still favors production optimization steps ... (α → 1)",
        subsea_jsdr_mostly_production_steps,
    ),
    Claim(
        "subsea-7",
        "subsea",
        "6.2.2",
        "the premature shut down of the plant ... leads to a loss of an opportunity to extract oil",
        subsea_shutdown_loses_production,
    ),
    Claim(
        "subsea-8",
        "subsea",
        "6.2.2",
        "the ECM underperforms in the beginning, due to initial exploration",
        subsea_ecm_underperforms_early,
    ),
    Claim(
        "subsea-9",
        "subsea",
        "6.2.2",
        "the economic performance of the ECM is nearly identical to the baseline case",
        subsea_ecm_economics_close,
    ),
    Claim(
        "subsea-10",
        "subsea",
        "6.2.2",
        "Such improvement on the model structure identification comes with an "
        "associated penalization to the economic performance",
        subsea_jsdr_identification_costs,
    ),
    Claim(
        "subsea-11",
        "subsea",
        "Abstract",
        "yielding rapid identification of system degradation",
        subsea_degradation_identified_rapidly,
    ),
)


def evaluate(ev: Evidence, claims: tuple[Claim, ...] = CLAIMS) -> list[Finding]:
    findings = []
    for claim in claims:
        outcomes = claim.check(ev)
        findings.append(Finding(claim, outcomes, verdict(outcomes)))
    return findings
