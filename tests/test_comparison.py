"""Economic comparisons of runs: the common window, the whole horizon with the lost production of a
shutdown, and the baseline's belief labelled as a monitor (study/metrics.py, engine/recorder.py)."""

import math

import pytest

from idopt.controller.policies import POLICIES
from idopt.engine.record import CycleRecord, OptimumRecord, RunResult, RunSummary
from idopt.study.metrics import run_metrics, with_common_window


def row(seed, algorithm, gaps, running):
    return {
        "seed": seed,
        "algorithm": algorithm,
        "group": algorithm,
        "metrics": {"mean_economic_gap": 0.0},
        "trajectory": {"cycle": list(range(1, len(gaps) + 1)), "running": running, "economic_gap": gaps},
    }


def test_common_window_is_the_cycles_every_run_of_the_seed_operated():
    a = row(1, "baseline", [1.0, 1.0, 5.0, 5.0], [True, True, False, False])  # shut down after cycle 2
    b = row(1, "ecm", [2.0, 2.0, 4.0, 9.0], [True, True, True, False])
    c = row(2, "baseline", [7.0, 7.0, 7.0, 7.0], [True] * 4)  # another seed: its own window
    out = with_common_window([a, b, c])
    assert [r["metrics"]["common_window_cycles"] for r in out] == [2, 2, 4]
    assert [r["metrics"]["common_window_economic_gap"] for r in out] == [1.0, 2.0, 7.0]
    assert out[0]["metrics"]["mean_economic_gap"] == 0.0  # the run's own metrics are kept
    assert "common_window_cycles" not in a["metrics"]  # the input rows are not changed


def test_rows_stored_before_running_was_recorded_use_the_economic_gap():
    old = row(1, "ecm", [1.0, None, None], None)
    del old["trajectory"]["running"]
    new = row(1, "jsdr", [3.0, 3.0, 3.0], [True] * 3)
    assert [r["metrics"]["common_window_economic_gap"] for r in with_common_window([old, new])] == [1.0, 3.0]


def test_no_common_cycle_gives_nan():
    out = with_common_window([row(1, "a", [1.0], [False]), row(1, "b", [2.0], [True])])
    assert out[1]["metrics"]["common_window_cycles"] == 0
    assert math.isnan(out[1]["metrics"]["common_window_economic_gap"])


def _result(cycles, shutdown_cycle):
    summary = RunSummary(
        phases=[],
        cycles=len(cycles),
        operating_cycles=0,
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
        algorithm="baseline",
        method="paper",
        seed=1,
        models=["H", "D2"],
        inputs=[],
        outputs=[],
        cycles=cycles,
        shutdown_model="D2",
        shutdown_cycle=shutdown_cycle,
        summary=summary,
    )


def test_whole_horizon_counts_a_shutdown_as_the_optimum_lost():
    opt = OptimumRecord(u={}, phi=-2.0, production=30.0)
    running = [
        CycleRecord(
            cycle=k,
            plant_cycle=k,
            plant_state="running",
            true_state="D2",
            identified="D2",
            u_applied={},
            u_next={},
            solver={"status": "ok"},
            economic_gap=0.5,
            optimum=opt,
        )
        for k in (1, 2)
    ]
    stopped = [
        CycleRecord(
            cycle=k,
            plant_cycle=k,
            plant_state="shutdown",
            u_applied={},
            u_next={},
            solver={"status": "plant_shut_down"},
            economic_gap=2.0,
            optimum=opt,
        )
        for k in (3, 4)
    ]
    m = run_metrics(_result(running + stopped, shutdown_cycle=2))
    assert m["mean_economic_gap"] == 0.5  # the operating cycles only
    assert m["horizon_mean_economic_gap"] == pytest.approx((0.5 + 0.5 + 2.0 + 2.0) / 4)
    assert m["lost_production"] == 60.0
    no_shutdown = run_metrics(_result(running, shutdown_cycle=None))
    assert no_shutdown["horizon_mean_economic_gap"] == 0.5 and "lost_production" not in no_shutdown


def test_the_registry_says_which_policies_identify_by_belief():
    assert {name: spec.identifies_by_belief for name, spec in POLICIES.items()} == {
        "baseline": False,
        "ecm": True,
        "jsdr": True,
    }


@pytest.mark.reference
@pytest.mark.slow
def test_shut_down_cycles_record_the_forgone_optimum_and_the_baseline_belief_is_a_monitor(scenario):
    from idopt import Run

    result = Run(scenario("subsea_as_coded"), algorithm="baseline", cycles=163).run()
    assert result.shutdown_cycle == 160  # the recorded baseline's shutdown
    stopped = [c for c in result.cycles if not c.running]
    assert [c.cycle for c in stopped] == [161, 162, 163]
    for c in stopped:
        assert c.optimum is not None and c.optimum.phi < 0 and c.optimum.production > 0
        assert c.economic_gap == pytest.approx(-c.optimum.phi)
    assert all(c.belief_monitor_only for c in result.cycles)
    m = run_metrics(result)
    assert m["lost_production"] == pytest.approx(sum(c.optimum.production for c in stopped))
    assert m["horizon_mean_economic_gap"] > m["mean_economic_gap"]
