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
    shutdown = result.shutdown_cycle
    m["shutdown_cycle"] = shutdown if shutdown is not None else math.nan
    if result.shutdown_model is not None:
        # A false shutdown: the plant was not really in the shutdown state (a blend towards it counts).
        label = next((c.true_state for c in cycles if c.cycle == shutdown), None)
        m["false_shutdown"] = float(shutdown is not None and label != result.shutdown_model)
    gaps = [c.economic_gap for c in running if c.economic_gap is not None]
    m["mean_economic_gap"] = float(np.mean(gaps)) if gaps else math.nan
    # The whole horizon: a shut-down cycle's gap is the optimum's whole value (a stopped plant's cost is 0).
    horizon = [c.economic_gap for c in cycles if c.economic_gap is not None]
    m["horizon_mean_economic_gap"] = float(np.mean(horizon)) if horizon else math.nan
    lost = [c.optimum.production for c in cycles if not c.running and c.optimum is not None
            and c.optimum.production is not None]
    if result.shutdown_cycle is not None or lost:
        m["lost_production"] = float(np.sum(lost))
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


def with_common_window(rows: list[dict]) -> list[dict]:
    """The rows with ``common_window_economic_gap`` and ``common_window_cycles`` added: the mean
    economic gap over the cycles where every run of the same seed (every compared algorithm and
    sweep value) was operating, so runs that shut down at different cycles are compared over the
    same window. Needs each row's compact ``trajectory`` (``running``, ``economic_gap``)."""
    by_seed: dict[int, list[dict]] = {}
    for row in rows:
        by_seed.setdefault(row["seed"], []).append(row)
    out = []
    for row in rows:
        window = set.intersection(*(_operating_cycles(r["trajectory"]) for r in by_seed[row["seed"]]))
        traj = row["trajectory"]
        gaps = [g for k, g in zip(traj["cycle"], traj["economic_gap"], strict=True) if k in window and g is not None]
        metrics = {**row["metrics"], "common_window_cycles": len(window),
                   "common_window_economic_gap": float(np.mean(gaps)) if gaps else math.nan}
        out.append({**row, "metrics": metrics})
    return out


def _operating_cycles(trajectory: dict) -> set[int]:
    # rows stored before ``running`` was recorded: a shut-down cycle then had no economic gap
    running = trajectory.get("running") or [g is not None for g in trajectory["economic_gap"]]
    return {k for k, r in zip(trajectory["cycle"], running, strict=True) if r}


def mean_ci(values: list[float]) -> dict:
    """Mean, 95% t-interval half-width and count of the finite values (NaN = event absent)."""
    v = np.array([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    n = len(v)
    if n == 0:
        return {"mean": math.nan, "ci95": math.nan, "n": 0, "of": len(values)}
    half = float(stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": float(v.mean()), "ci95": half, "n": n, "of": len(values)}


def aggregate(rows: list[dict]) -> dict[str, dict[str, dict]]:
    """Per group (``group`` key of each row) and metric: :func:`mean_ci` over the rows."""
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(row["group"], []).append(row["metrics"])
    out = {}
    for group, metrics in groups.items():
        names = sorted({k for m in metrics for k in m})
        out[group] = {k: mean_ci([m.get(k, math.nan) for m in metrics]) for k in names}
    return out
