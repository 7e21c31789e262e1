"""Metrics of one run, and their aggregation across seeds with 95% confidence intervals.

**By the plant** (the default names). The plant's *dominant* model at a cycle is the candidate
with the largest true blend weight (``truth.health``; a tie goes to the earlier model, so a blend
has crossed once the new model weighs more); where a record has no weights, a pure true-state
label stands for itself. A *change* to S starts at the first cycle S is dominant; its *time to
identification* is the number of cycles from that onset to the first cycle from which S is
*held*: identified for ``HOLD_CYCLES`` consecutive operating cycles, or to the end of its span if
that comes sooner (0: already held at the onset; NaN: never held). ``held_from_cycle`` is stricter:
the cycle from which the final dominant model is identified to the end of the operation.
A *premature shutdown* is one while the shutdown model's true weight is below 0.5. A JSDR cycle
*explores* when the input it applies next differs from ECM's at the same belief and state by more
than ``EXPLORATION_TOLERANCE`` of an input's range (``policy.departure``); the information a
measurement realised is the drop of the belief's entropy in its update (``information.gain``).

**By the schedule's labels** (names starting ``label_``, kept for the paper's figures and older
tables). The true-state label is a model name, or ``"A->B"`` while the plant blends from A to B.
A labelled change to S starts at the first cycle whose label is S or a blend towards S; its
``label_delay_S`` is the number of cycles to the first identification of S; a
``label_false_identification`` names neither the label nor an end of the current blend; a
``label_false_shutdown`` is a shutdown at a cycle not labelled with the shutdown model.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from idopt.engine.record import CycleRecord, RunResult

#: a constraint counts as violated beyond this fraction of its bound
VIOLATION_TOLERANCE = 0.01
#: a JSDR input departs from ECM's beyond this fraction of an input's range (the default
#: ``jsdr.exploration_tolerance``)
EXPLORATION_TOLERANCE = 0.01
#: consecutive identifications that count as holding a model (the subsea shutdown rule's count)
HOLD_CYCLES = 10
#: metrics that measure wall-clock time; everything else is a function of scenario and seed
TIMING_METRICS = frozenset({"seconds_per_cycle"})


def _allowed(label: str) -> set[str]:
    return set(label.split("->"))


def _target(label: str) -> str:
    return label.split("->")[-1]


def state_changes(cycles: list[CycleRecord]) -> list[tuple[str, int]]:
    """(state S, onset cycle) for each change of the true-state label after the first cycle."""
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


def dominant_model(c: CycleRecord, models: list[str]) -> str | None:
    """The candidate with the largest true weight in the plant at this cycle (see the module
    docstring), or None where the record does not say."""
    health = c.truth.health if c.truth is not None else {}
    if health:
        weights = [health.get(m, 0.0) for m in models]
        return models[int(np.argmax(weights))]
    return c.true_state if c.true_state in models else None


def spans(cycles: list[CycleRecord], models: list[str]) -> list[tuple[str, list[CycleRecord]]]:
    """Maximal runs of operating cycles with one dominant model, in order."""
    out: list[tuple[str, list[CycleRecord]]] = []
    for c in cycles:
        if not c.running:
            continue
        d = dominant_model(c, models)
        if d is None:
            continue
        if out and out[-1][0] == d:
            out[-1][1].append(c)
        else:
            out.append((d, [c]))
    return out


def _held_from(span: list[CycleRecord], model: str) -> int | None:
    """First cycle of the span from which ``model`` is identified to the span's end."""
    held = None
    for c in reversed(span):
        if c.identified != model:
            break
        held = c.cycle
    return held


def _holds_from(span: list[CycleRecord], model: str) -> int | None:
    """First cycle of the span from which ``model`` is identified HOLD_CYCLES times in a row (or
    to the span's end)."""
    start = None
    streak = 0
    for i, c in enumerate(span):
        if c.identified == model:
            start = c.cycle if streak == 0 else start
            streak += 1
            if streak >= HOLD_CYCLES or i == len(span) - 1:
                return start
        else:
            streak = 0
    return None


def plant_metrics(result: RunResult, settle: int) -> dict:
    """Identification and shutdown scored against the plant's dominant model."""
    models = result.models
    running = [c for c in result.cycles if c.running]
    scored = [(c, dominant_model(c, models)) for c in running]
    scored = [(c, d) for c, d in scored if d is not None]
    m: dict = {}
    if not scored:
        return m
    m["fraction_correct"] = float(np.mean([c.identified == d for c, d in scored]))
    late = [c.identified == d for c, d in scored if c.cycle > settle]
    m["fraction_correct_after_settle"] = float(np.mean(late)) if late else math.nan
    parts = spans(result.cycles, models)
    final_model, final_span = parts[-1]
    held = _held_from(final_span, final_model)
    m["held_from_cycle"] = held if held is not None else math.nan
    for model, span in parts:
        holds = _holds_from(span, model)
        m[f"time_to_identify_{model}"] = (holds - span[0].cycle) if holds is not None else math.nan
    if result.shutdown_model is not None:
        shutdown = result.shutdown_cycle
        crossing = next((c.cycle for c, d in scored if d == result.shutdown_model), None)
        m["shutdown_after_crossing"] = (
            shutdown - crossing if shutdown is not None and crossing is not None else math.nan
        )
    return m


def information_metrics(result: RunResult) -> dict:
    """Exploration against ECM (JSDR) and the information measurements expected and realised."""
    running = [c for c in result.cycles if c.running]
    m: dict = {}
    info = [c.information for c in running if c.information is not None]
    if info:
        m["information_gain"] = float(np.mean([i.gain for i in info]))
        m["expected_information"] = float(np.mean([i.js for i in info]))
        sat = [i.saturation for i in info if i.saturation is not None and i.entropy_prior > 1e-3]
        m["saturation"] = float(np.mean(sat)) if sat else math.nan
        kls = [neighbour_kl(c, result.models) for c in running if c.information is not None]
        near = [v for v in kls if v is not None]
        m["neighbour_kl"] = float(np.median(near)) if near else math.nan
    if result.algorithm == "ecm":
        m["exploration_cycles"] = 0
    departures = {c.cycle: getattr(c.policy, "departure", None) for c in running}
    if any(v is not None for v in departures.values()):
        exploring = [k for k, v in departures.items() if v is not None and v > EXPLORATION_TOLERANCE]
        m["exploration_cycles"] = len(exploring)
        gains = {c.cycle: c.information.gain for c in running if c.information is not None}
        after = [gains[k + 1] for k in exploring if k + 1 in gains]
        m["information_after_exploring"] = float(np.mean(after)) if after else math.nan
    alphas = [c.alpha for c in running if c.alpha is not None]
    if alphas:
        m["alpha_exploring_cycles"] = sum(a < 0.5 for a in alphas)  # a label of the rule, not a move
    return m


def neighbour_kl(c: CycleRecord, models: list[str]) -> float | None:
    """KL between the plant's dominant model and its nearest rival at the applied input (nats)."""
    d = dominant_model(c, models)
    if d is None or c.information is None or not c.information.pairwise_kl:
        return None
    values = [v for pair, v in c.information.pairwise_kl.items() if d in pair.split("|")]
    return min(values) if values else None


def label_metrics(result: RunResult) -> dict:
    """The metrics of the schedule's labels (``label_*``)."""
    cycles = result.cycles
    running = [c for c in cycles if c.running]
    pure = [c for c in running if c.true_state in result.models]
    m: dict = {
        "label_fraction_correct": float(np.mean([c.identified == c.true_state for c in pure])) if pure else math.nan,
        "label_false_identifications": sum(
            1
            for c in running
            if c.identified is not None and c.true_state is not None and c.identified not in _allowed(c.true_state)
        ),
    }
    for state, onset in state_changes(cycles):
        first = next((c.cycle for c in running if c.cycle >= onset and c.identified == state), None)
        m[f"label_delay_{state}"] = (first - onset) if first is not None else math.nan
    if result.shutdown_model is not None:
        shutdown = result.shutdown_cycle
        label = next((c.true_state for c in cycles if c.cycle == shutdown), None)
        m["label_false_shutdown"] = float(shutdown is not None and label != result.shutdown_model)
    return m


def run_metrics(result: RunResult, settle: int = 20) -> dict:
    """Deterministic metrics of one run (plus ``seconds_per_cycle``).

    Args:
        result: a run (``Run.result()``, or a run file read with ``read_result``).
        settle: cycles excluded from ``fraction_correct_after_settle``.
    """
    cycles = result.cycles
    running = [c for c in cycles if c.running]
    m = {**plant_metrics(result, settle), **label_metrics(result), **followup_metrics(result)}
    shutdown = result.shutdown_cycle
    m["shutdown_cycle"] = shutdown if shutdown is not None else math.nan
    gaps = [c.economic_gap for c in running if c.economic_gap is not None]
    m["mean_economic_gap"] = float(np.mean(gaps)) if gaps else math.nan
    # The whole horizon: a shut-down cycle's gap is the optimum's whole value (a stopped plant's cost is 0).
    horizon = [c.economic_gap for c in cycles if c.economic_gap is not None]
    m["horizon_mean_economic_gap"] = float(np.mean(horizon)) if horizon else math.nan
    lost = [
        c.optimum.production
        for c in cycles
        if not c.running and c.optimum is not None and c.optimum.production is not None
    ]
    if result.shutdown_cycle is not None or lost:
        m["lost_production"] = float(np.sum(lost))
    production = [c.truth.production for c in cycles if c.truth is not None and c.truth.production is not None]
    if production:
        m["total_production"] = float(np.sum(production))
    margins = [c.truth.constraint_margins for c in running if c.truth is not None and c.truth.constraint_margins]
    if margins:
        # Material violations only: beyond 1 % of the bound (noise keeps an active constraint at +-0).
        tol = {
            c.name: VIOLATION_TOLERANCE * min(abs(b) for b in (c.lower, c.upper) if b is not None and math.isfinite(b))
            for c in result.constraints
        }
        m["constraint_violation_cycles"] = sum(any(v < -tol.get(k, 0.0) for k, v in mg.items()) for mg in margins)
        m["worst_constraint_violation"] = max(0.0, max(-min(mg.values()) for mg in margins))
    m.update(information_metrics(result))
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
    * ``premature_shutdown``: 1 if the plant was shut down while that weight was below 0.5,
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
        m["premature_shutdown"] = float(result.shutdown_cycle is not None and weight < 0.5)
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
        metrics = {
            **row["metrics"],
            "common_window_cycles": len(window),
            "common_window_economic_gap": float(np.mean(gaps)) if gaps else math.nan,
        }
        out.append({**row, "metrics": metrics})
    return out


def _operating_cycles(trajectory: dict) -> set[int]:
    # rows stored before ``running`` was recorded: a shut-down cycle then had no economic gap
    running = trajectory.get("running") or [g is not None for g in trajectory["economic_gap"]]
    return {k for k, r in zip(trajectory["cycle"], running, strict=True) if r}


def mean_ci(values: list[float | None]) -> dict:
    """Mean, 95% t-interval half-width and count of the finite values (NaN = event absent)."""
    v = np.array([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    n = len(v)
    if n == 0:
        return {"mean": math.nan, "ci95": math.nan, "n": 0, "of": len(values)}
    half = float(stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": float(v.mean()), "ci95": half, "n": n, "of": len(values)}


def aggregate(rows: list[dict]) -> dict[str, dict[str, dict]]:
    """Per group (``group`` key of each row) and metric: :func:`mean_ci` over the rows (descriptive).

    A time to an event (``label_delay_*``, ``held_from_cycle``, ``shutdown_cycle``) also gets its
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
                out[group][k].update(
                    km_median=km.median,
                    km_low=km.median_low,
                    km_high=km.median_high,
                    events=km.events,
                    at_risk=km.n,
                )
    return out
