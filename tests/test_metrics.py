"""Metrics defined by the plant (study/metrics.py): dominant model, time to identification,
premature shutdown, exploration against ECM, realised information."""

from __future__ import annotations

import math

import pytest

from idopt.controller.policies.jsdr import JsdrDetails
from idopt.engine.record import CycleRecord, InformationRecord, RunResult, RunSummary, TruthRecord
from idopt.study.metrics import EXPLORATION_TOLERANCE, dominant_model, run_metrics

MODELS = ["H", "D1", "D2"]


def cycle(
    k: int,
    health: dict,
    identified: str,
    label: str,
    departure: float | None = None,
    gain: float = 0.0,
    running: bool = True,
) -> CycleRecord:
    truth = TruthRecord(state=label, health=health, y={}, phi=0.0)
    policy = None if departure is None else JsdrDetails(alphas=[], alpha=0.95, departure=departure)
    info = InformationRecord(
        entropy_prior=0.5,
        entropy=0.5 - gain,
        gain=gain,
        js=0.1,
        saturation=0.2,
        pairwise_kl={"H|D1": 2.0, "H|D2": 9.0, "D1|D2": 3.0},
    )
    return CycleRecord(
        cycle=k,
        plant_cycle=k,
        plant_state="running" if running else "shutdown",
        true_state=label,
        identified=identified if running else None,
        u_applied={},
        u_next={},
        solver={"status": "ok"},
        truth=truth if running else None,
        information=info if running else None,
        policy=policy,
    )


def result(cycles: list[CycleRecord], shutdown: int | None = None, algorithm: str = "jsdr") -> RunResult:
    summary = RunSummary(
        phases=[],
        cycles=len(cycles),
        operating_cycles=len(cycles),
        mean_economic_gap=None,
        total_economic_gap=None,
        objective_unit="-",
        total_production=None,
        production_unit=None,
        solver_failures=0,
        alarms_raised={},
    )
    return RunResult(
        scenario="t",
        case="subsea",
        algorithm=algorithm,
        method="paper",
        seed=1,
        models=MODELS,
        inputs=[],
        outputs=[],
        cycles=cycles,
        shutdown_cycle=shutdown,
        shutdown_model="D2",
        summary=summary,
    )


def blend(a: str, b: str, w: float) -> dict:
    return {m: (1 - w if m == a else w if m == b else 0.0) for m in MODELS}


def test_the_dominant_model_is_the_heaviest_and_a_tie_stays_with_the_earlier():
    c = cycle(1, blend("H", "D1", 0.5), "H", "H->D1")
    assert dominant_model(c, MODELS) == "H"
    assert dominant_model(cycle(1, blend("H", "D1", 0.52), "H", "H->D1"), MODELS) == "D1"
    no_weights = CycleRecord(
        cycle=1, plant_cycle=1, plant_state="running", true_state="D1", u_applied={}, u_next={}, solver={"status": "ok"}
    )
    assert dominant_model(no_weights, MODELS) == "D1"  # a pure label stands for itself


def degrading_run(shutdown_at: int, weights: list[float], identified: list[str]) -> RunResult:
    """D1 -> D2 with the given D2 weights per cycle, shut down after ``shutdown_at``."""
    cycles = [
        cycle(k, blend("D1", "D2", w), i, "D1->D2" if 0 < w < 1 else ("D1" if w == 0 else "D2"))
        for k, (w, i) in enumerate(zip(weights, identified, strict=True), start=1)
        if k <= shutdown_at
    ]
    cycles += [cycle(k, {}, "", "", running=False) for k in range(shutdown_at + 1, len(weights) + 1)]
    return result(cycles, shutdown=shutdown_at)


def test_a_shutdown_is_premature_while_the_plant_weighs_less_than_half_d2():
    weights = [0.0, 0.2, 0.4, 0.45, 0.6, 0.8, 1.0, 1.0]
    early = run_metrics(degrading_run(4, weights, ["D1", "D1", "D2", "D2", "D2", "D2", "D2", "D2"]))
    assert early["premature_shutdown"] == 1.0 and early["label_false_shutdown"] == 1.0
    assert early["shutdown_after_crossing"] is math.nan or math.isnan(early["shutdown_after_crossing"])
    late = run_metrics(degrading_run(6, weights, ["D1", "D1", "D1", "D1", "D2", "D2", "D2", "D2"]))
    # The labels call it false (the plant still blends), the plant does not: D2 weighs 0.8.
    assert late["premature_shutdown"] == 0.0 and late["label_false_shutdown"] == 1.0
    assert late["shutdown_after_crossing"] == 1  # D2 dominant from cycle 5, shut down at 6


def test_time_to_identification_counts_from_the_crossing_to_holding_the_model():
    weights = [0.0, 0.0, 0.3, 0.6, 0.7, 0.9, 1.0, 1.0]
    ids = ["D1", "D1", "D1", "D1", "D2", "D1", "D2", "D2"]  # D2 from cycle 5, held only from cycle 7
    m = run_metrics(
        result(
            [cycle(k, blend("D1", "D2", w), i, "x") for k, (w, i) in enumerate(zip(weights, ids, strict=True), start=1)]
        )
    )
    assert m["time_to_identify_D2"] == 7 - 4  # dominant from cycle 4
    assert m["time_to_identify_D1"] == 0  # held over its span (cycles 1-3) from the start
    assert m["fraction_correct"] == pytest.approx(6 / 8)  # misses at cycles 4 and 6
    ids[1] = "D2"  # a miss inside D1's span: held only from cycle 3, to the end of its span
    m = run_metrics(
        result(
            [cycle(k, blend("D1", "D2", w), i, "x") for k, (w, i) in enumerate(zip(weights, ids, strict=True), start=1)]
        )
    )
    assert m["time_to_identify_D1"] == 2


def test_time_to_identification_is_censored_when_never_held():
    m = run_metrics(result([cycle(k, blend("D1", "D2", 1.0), "D1", "D2") for k in range(1, 5)]))
    assert math.isnan(m["time_to_identify_D2"]) and math.isnan(m["held_from_cycle"])


def test_exploration_is_a_departure_from_ecms_input_beyond_the_tolerance():
    deps = [0.0, EXPLORATION_TOLERANCE / 2, 0.3, 0.0, 0.2]
    gains = [0.1, 0.1, 0.1, 0.7, 0.1]
    cycles = [
        cycle(k, {"H": 1.0, "D1": 0.0, "D2": 0.0}, "H", "H", departure=d, gain=g)
        for k, (d, g) in enumerate(zip(deps, gains, strict=True), start=1)
    ]
    m = run_metrics(result(cycles))
    assert m["exploration_cycles"] == 2  # cycles 3 and 5 (the last has no next cycle to realise its gain)
    assert m["information_after_exploring"] == pytest.approx(0.7)
    assert m["alpha_exploring_cycles"] == 0  # every alpha 0.95: the label says it never explored
    assert m["information_gain"] == pytest.approx(0.22)
    assert m["neighbour_kl"] == 2.0  # H against its nearest rival, D1
