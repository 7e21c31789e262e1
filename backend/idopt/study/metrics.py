"""Metrics of one run, and their aggregation across seeds with 95% confidence intervals.

Identification is scored against the plant's true state (``true_state`` of each cycle: a model
name, or ``"A->B"`` while the plant blends from A to B). A *state change* to S starts at the
first cycle whose true state is S or a blend towards S; its *identification delay* is the
number of cycles from that onset to the first cycle S is identified. An identification is
*false* when the identified model is neither the true state nor an end of the current blend.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from idopt.engine.record import CycleRecord, RunResult

#: a constraint counts as violated beyond this fraction of its bound
VIOLATION_TOLERANCE = 0.01
#: metrics that measure wall-clock time; everything else is a function of scenario and seed
TIMING_METRICS = frozenset({"seconds_per_cycle"})


def _allowed(label: str) -> set[str]:
    return set(label.split("->"))


def _target(label: str) -> str:
    return label.split("->")[-1]


def state_changes(cycles: list[CycleRecord]) -> list[tuple[str, int]]:
    """(state S, onset cycle) for each change of the true state after the first cycle."""
    out: list[tuple[str, int]] = []
    current = None
    for c in cycles:
        label = c.true_state
        if not c.running or label is None:
            continue
        target = _target(label)
        if current is None:
            current = target
        elif target != current:
            out.append((target, c.cycle))
            current = target
    return out


def run_metrics(result: RunResult, settle: int = 20) -> dict:
    """Deterministic metrics of one run (plus ``seconds_per_cycle``).

    Args:
        result: a run (``Run.result()``, or a run file read with ``read_result``).
        settle: cycles excluded from ``fraction_correct_after_settle``.
    """
    cycles = result.cycles
    running = [c for c in cycles if c.running]
    pure = [c for c in running if c.true_state in result.models]
    correct = [c.identified == c.true_state for c in pure]
    late = [c.identified == c.true_state for c in pure if c.cycle > settle]
    m: dict = {
        "fraction_correct": float(np.mean(correct)) if correct else math.nan,
        "fraction_correct_after_settle": float(np.mean(late)) if late else math.nan,
        "false_identifications": sum(
            1 for c in running if c.identified is not None and c.true_state is not None
            and c.identified not in _allowed(c.true_state)),
    }
    # The cycle from which the final true state is identified to the end of the operating cycles.
    if running and running[-1].true_state in result.models:
        target, held = running[-1].true_state, None
        for c in reversed(running):
            if c.identified != target:
                break
            held = c.cycle
        m["held_from_cycle"] = held if held is not None else math.nan
    for state, onset in state_changes(cycles):
        first = next((c.cycle for c in running if c.cycle >= onset and c.identified == state), None)
        m[f"delay_{state}"] = (first - onset) if first is not None else math.nan
    m.update(followup_metrics(result))
    shutdown = result.shutdown_cycle
    m["shutdown_cycle"] = shutdown if shutdown is not None else math.nan
    if result.shutdown_model is not None:
        # A false shutdown: the plant was not really in the shutdown state (a blend towards it counts).
        label = next((c.true_state for c in cycles if c.cycle == shutdown), None)
        m["false_shutdown"] = float(shutdown is not None and label != result.shutdown_model)
    gaps = [c.economic_gap for c in running if c.economic_gap is not None]
    m["mean_economic_gap"] = float(np.mean(gaps)) if gaps else math.nan
    production = [c.truth.production for c in cycles if c.truth is not None and c.truth.production is not None]
    if production:
        m["total_production"] = float(np.sum(production))
    margins = [c.truth.constraint_margins for c in running if c.truth is not None and c.truth.constraint_margins]
    if margins:
        # Material violations only: beyond 1 % of the bound (noise keeps an active constraint at +-0).
        tol = {c.name: VIOLATION_TOLERANCE * min(abs(b) for b in (c.lower, c.upper)
                                                 if b is not None and math.isfinite(b))
               for c in result.constraints}
        m["constraint_violation_cycles"] = sum(any(v < -tol.get(k, 0.0) for k, v in mg.items()) for mg in margins)
        m["worst_constraint_violation"] = max(0.0, max(-min(mg.values()) for mg in margins))
    alphas = [c.alpha for c in running if c.alpha is not None]
    if alphas:
        m["exploration_cycles"] = sum(a < 0.5 for a in alphas)  # JSDR applied an alpha favouring the divergence
    m["solver_failures"] = sum(1 for c in running if c.solver.status != "ok")
    seconds = [c.seconds for c in cycles if c.seconds is not None]
    m["seconds_per_cycle"] = float(np.mean(seconds)) if seconds else math.nan
    return m


def followup_metrics(result: RunResult) -> dict:
    """Censoring times and the plant-judged shutdown (definitions issue 12 may refine).

    * ``last_operating_cycle``: the follow-up of a run; ``held_from_cycle`` is censored there.
    * ``followup_<S>``: cycles from the onset of the change to S to the last operating cycle,
      the censoring time of ``delay_<S>`` when S is never identified.
    * ``shutdown_plant_weight``: the plant's blend weight of the shutdown model at the shutdown
      cycle (``truth.health``; above 1 where a schedule extrapolates beyond the model).
    * ``premature_shutdown_plant``: 1 if the plant was shut down while that weight was below 0.5,
      else 0 (also 0 without a shutdown); absent when the records carry no plant health.
    """
    cycles = result.cycles
    running = [c for c in cycles if c.running]
    m: dict = {}
    if not running:
        return m
    last = running[-1].cycle
    m["last_operating_cycle"] = last
    for state, onset in state_changes(cycles):
        m[f"followup_{state}"] = last - onset
    model = result.shutdown_model
    if model is not None and all(c.truth is not None and c.truth.health for c in running):
        at = next((c for c in cycles if c.cycle == result.shutdown_cycle), None)
        weight = at.truth.health.get(model, 0.0) if at is not None and at.truth is not None else math.nan
        m["shutdown_plant_weight"] = weight
        m["premature_shutdown_plant"] = float(result.shutdown_cycle is not None and weight < 0.5)
    return m


def mean_ci(values: list[float]) -> dict:
    """Mean, 95% t-interval half-width and count of the finite values (NaN = event absent)."""
    v = np.array([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    n = len(v)
    if n == 0:
        return {"mean": math.nan, "ci95": math.nan, "n": 0, "of": len(values)}
    half = float(stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": float(v.mean()), "ci95": half, "n": n, "of": len(values)}


def aggregate(rows: list[dict]) -> dict[str, dict[str, dict]]:
    """Per group (``group`` key of each row) and metric: :func:`mean_ci` over the rows (descriptive).

    A time to an event (``delay_*``, ``held_from_cycle``, ``shutdown_cycle``) also gets its
    Kaplan-Meier median with a 95 % interval and the count of runs with the event (``km_*``,
    ``events``, ``at_risk``): the mean over the runs that reach the event is not an estimate of
    anything when some runs never do.
    """
    from idopt.study.statistics import censoring_metric, survival_of

    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(row["group"], []).append(row)
    out = {}
    for group, grows in groups.items():
        metrics = [r["metrics"] for r in grows]
        names = sorted({k for m in metrics for k in m})
        out[group] = {k: mean_ci([m.get(k, math.nan) for m in metrics]) for k in names}
        for k in names:
            if censoring_metric(k) is not None:
                km = survival_of(grows, k)
                out[group][k].update(km_median=km.median, km_low=km.median_low, km_high=km.median_high,
                                     events=km.events, at_risk=km.n)
    return out
