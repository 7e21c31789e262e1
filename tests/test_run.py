"""The cycle loop (engine/run.py): determinism, failure handling, replay, shutdown and repair."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from idopt import Run, RunError, load_scenario, parse_scenario
from idopt.controller.nlp import NlpResult
from idopt.engine.output import dumps
from idopt.plant import RecordedCycle

from .conftest import SCENARIOS

CSTR = {
    "name": "t_cstr",
    "case": "cstr",
    "method": "paper",
    "cycles": 8,
    "covariance": {"estimate": {"observations": 40}},
}


def as_json(records) -> str:
    return dumps({"cycles": [r.to_json() for r in records]}, drop_timings=True)


def cstr(**changes):
    return parse_scenario({**CSTR, **changes})


def subsea(**changes):
    return parse_scenario(
        {
            "name": "t_subsea",
            "case": "subsea",
            "method": "paper",
            "covariance": {"estimate": {"observations": 60}},
            **changes,
        }
    )


@pytest.mark.parametrize("algorithm", ["baseline", "ecm", "jsdr"])
def test_same_scenario_and_seed_give_the_same_trajectory(algorithm):
    a = dumps(Run(cstr(), algorithm=algorithm, seed=5).run(), drop_timings=True)
    b = dumps(Run(cstr(), algorithm=algorithm, seed=5).run(), drop_timings=True)
    c = dumps(Run(cstr(), algorithm=algorithm, seed=6).run(), drop_timings=True)
    assert a == b
    assert a != c


def test_algorithms_share_the_noise_of_a_seed():
    """Common random numbers: the first cycle (same input) measures the same y for every algorithm."""
    first = [Run(cstr(), algorithm=alg, seed=9).step().y_measured for alg in ("baseline", "ecm", "jsdr")]
    assert first[0] == first[1] == first[2]


def _failing(solve, fail_calls):
    calls = {"n": 0}

    def wrapped(w0, p):
        calls["n"] += 1
        if calls["n"] in fail_calls:
            return NlpResult(np.asarray(w0), float("nan"), False, "Maximum_Iterations_Exceeded", 0.01, 3000)
        return solve(w0, p)

    return wrapped


def test_an_nlp_failure_holds_the_input_and_raises_an_alarm():
    run = Run(cstr(), algorithm="jsdr", seed=2)
    nlp = run.policy.problem.nlp
    nlp.solve = _failing(nlp.solve, fail_calls={5, 6})  # cycle 3 solves alpha 0.05 (call 5) and 0.95 (6)
    records = run.run().cycles
    bad = records[2]
    assert bad.solver.status == "Maximum_Iterations_Exceeded"
    assert bad.u_next == bad.u_applied
    raised = [a for a in bad.alarms if a.event == "raised"]
    assert [a.kind for a in raised] == ["solver_failure"]
    # It returns to normal after its off-delay (2 cycles without a failure), at cycle 5.
    assert not [a for a in records[3].alarms if a.event == "cleared"]
    cleared = [a for a in records[4].alarms if a.event == "cleared"]
    assert [a.id for a in cleared] == [raised[0].id]
    assert records[3].solver.status == "ok" and len(records) == 8


def test_one_failed_alpha_uses_the_other():
    run = Run(cstr(), algorithm="jsdr", seed=2)
    nlp = run.policy.problem.nlp
    nlp.solve = _failing(nlp.solve, fail_calls={1})
    rec = run.step()
    assert rec.solver.status == "ok" and rec.alpha == 0.95


def test_a_plant_failure_is_recorded_and_the_run_goes_on():
    run = Run(cstr(), algorithm="baseline", seed=2)
    real = run.plant.steady_state

    def flaky(u, plant_cycle, d, guess):
        ss = real(u, plant_cycle, d, guess)
        return dataclasses.replace(ss, success=False, status="forced") if run.cycle == 2 else ss

    run.plant.steady_state = flaky
    records = run.run().cycles
    assert records[1].solver.status == "plant_solve_failed"
    assert records[1].u_next == records[1].u_applied
    assert any(a.kind == "solver_failure" for a in records[1].alarms)
    assert records[2].solver.status == "ok"


def _covariance_file(tmp_path, run) -> str:
    path = tmp_path / "cov.json"
    from idopt.estimator.likelihood import observation_order

    path.write_text(
        json.dumps(
            {"order": observation_order(run.outputs, run.inputs), "matrix": run.observation_model.covariance.tolist()}
        )
    )
    return str(path)


def test_replay_of_a_recorded_run_recommends_what_was_applied(tmp_path):
    cov = _covariance_file(tmp_path, Run(cstr(), seed=4))
    sc = cstr(covariance={"file": cov})
    live = Run(sc, algorithm="ecm", seed=4)
    records = live.run().cycles
    recorded = [RecordedCycle(obs, label) for obs, label in live.observations_log]
    replay = Run(sc, algorithm="ecm", observations=recorded).run().cycles
    assert len(replay) == len(records)
    for a, b in zip(replay, records, strict=True):
        assert a.u_next == pytest.approx(b.u_next, abs=1e-9)
        assert a.identified == b.identified
        assert a.true_state == "M13" and a.truth is None  # the truth is not known in a replay


def test_replay_needs_a_covariance_file():
    with pytest.raises(RunError, match=r"covariance\.file"):
        Run(cstr(), observations=[])


def test_shutdown_rule_and_scheduled_maintenance():
    # A plant that is D2 from the start: the 10th consecutive D2 shuts it down.
    sc = subsea(cycles=40, plant={"degradation": [{"cycles": [1, None], "model": "D2"}]}, maintenance={"cycle": 30})
    run = Run(sc, algorithm="baseline", seed=1)
    result = run.run()
    cycles = result.cycles
    ids = [c.identified for c in cycles]
    k = result.shutdown_cycle
    assert ids[k - 10 : k] == ["D2"] * 10 and ids[k - 11] != "D2"
    assert all(c.plant_state == "shutdown" and c.production == 0.0 for c in cycles[k:])
    assert len(cycles) == 30  # the scheduled maintenance ends the run
    assert result.summary.operating_cycles == k


def test_replace_and_continue_repeats_degrade_identify_repair():
    sc = subsea(
        cycles=90,
        shutdown={"model": "D2", "consecutive": 5},
        plant={"degradation": [{"cycles": [1, 10], "model": "H"}, {"cycles": [11, None], "model": "D2"}]},
        maintenance={"replace_and_continue": True, "after_shutdown": 5},
    )
    result = Run(sc, algorithm="baseline", seed=3).run()
    assert len(result.shutdown_cycles) >= 2
    first = result.shutdown_cycles[0]
    restart = result.cycles[first + 5]  # the cycle after the repair
    assert restart.plant_cycle == 1 and restart.true_state == "H" and restart.plant_state == "running"
    assert restart.u_applied == {"v_ch": 0.8, "N": 0.9}


def test_outside_model_set_alarm_in_the_blend():
    # Halfway between H and D1 no model explains the observations at low noise.
    sc = subsea(
        cycles=6,
        noise={"sigma": 0.0005, "relative": True},
        plant={
            "degradation": [
                {"cycles": [1, 3], "model": "H"},
                {"cycles": [4, 6], "blend": ["H", "D2"], "weight": [0.5, 0.5]},
            ]
        },
    )
    cycles = Run(sc, algorithm="baseline", seed=1).run().cycles
    kinds = [[a.kind for a in c.alarms if a.event == "raised"] for c in cycles]
    assert all("outside_model_set" not in k for k in kinds[:3])
    assert any("outside_model_set" in k for k in kinds[3:])


def test_degraded_state_alarm_priorities():
    sc = subsea(cycles=4, plant={"degradation": [{"cycles": [1, None], "model": "D1"}]})
    raised = [
        a
        for c in Run(sc, algorithm="ecm", seed=1).run().cycles
        for a in c.alarms
        if a.event == "raised" and a.kind == "degraded_state"
    ]
    assert raised and {a.source: a.priority for a in raised}.get("D1") == "medium"


def test_known_pressure_step_is_fed_forward_with_the_whole_move():
    plant = {
        "degradation": [{"cycles": [1, None], "model": "H"}],
        "reservoir_pressure": {"segments": [{"cycles": [1, 6], "value": 12.0}, {"cycles": [7, 12], "value": 11.0}]},
    }
    records = {}
    for ff in (True, False):
        run = Run(subsea(cycles=7, plant=plant, feedforward_disturbance=ff), algorithm="baseline", seed=1)
        records[ff] = run.run().cycles
    before = records[True][5]  # cycle 6 computes the input applied at cycle 7 (11 MPa)
    assert before.u_next == pytest.approx(before.u_target)  # the whole move, no input filter
    assert records[False][5].u_next["v_ch"] < before.u_next["v_ch"] - 0.1
    margin = {ff: records[ff][6].truth.constraint_margins["P_co_min"] for ff in (True, False)}
    assert margin[True] > -0.2 > margin[False]  # MPa below the 10 MPa flow-assurance minimum


@pytest.mark.parametrize(("case", "algorithm"), [("cstr", "jsdr"), ("subsea", "ecm")])
def test_restoring_the_state_continues_the_same_trajectory(case, algorithm):
    sc = (
        cstr(cycles=10)
        if case == "cstr"
        else subsea(
            cycles=12,
            shutdown={"model": "D2", "consecutive": 2},
            plant={"degradation": [{"cycles": [1, 4], "model": "H"}, {"cycles": [5, None], "model": "D2"}]},
        )
    )
    whole = Run(sc, algorithm=algorithm, seed=3).run().cycles
    first = Run(sc, algorithm=algorithm, seed=3)
    for _ in range(5):
        first.step()
    saved = json.loads(json.dumps(first.state()))  # through JSON, as the service stores it
    second = Run(sc, algorithm=algorithm, seed=3)
    second.restore(saved, first.records)
    rest = second.run().cycles
    assert as_json(rest) == as_json(whole)


def test_jsdr_constraints_hold_for_the_models_that_matter():
    """Found by a 50-seed study: at cycle 1 of seed 32 the impurity models (belief ~1e-11) have a
    modified output below its bound at every input; requiring it for them at the common input
    made the joint NLP infeasible. Their constraints are relaxed below jsdr.constraint_belief."""
    paper = Run(load_scenario(SCENARIOS / "cstr_paper.yaml"), algorithm="jsdr", seed=32).step()
    assert paper.solver.status == "ok"
    sc = load_scenario(SCENARIOS / "cstr_paper.yaml")
    every_model = sc.model_copy(update={"jsdr": sc.jsdr.model_copy(update={"constraint_belief": 0.0})})
    assert Run(every_model, algorithm="jsdr", seed=32).step().solver.status == "Infeasible_Problem_Detected"


def test_jsdr_input_copies_solve_the_same_problem():
    """One input per model tied by u_1 = u_m (as coded) has the shared input's optima; each
    solve's IPOPT outcome is in the record."""
    records = [
        Run(cstr(jsdr={"inputs": inputs}), algorithm="jsdr", seed=3).step() for inputs in ("shared", "per_model")
    ]
    for a, b in zip(records[0].policy.alphas, records[1].policy.alphas, strict=True):
        assert a.alpha == b.alpha and a.u == pytest.approx(b.u, abs=1e-6)
        assert a.value == pytest.approx(b.value, rel=1e-9)
        assert a.status == b.status == "Solve_Succeeded" and a.iterations > 0 and b.iterations > 0


def test_the_plant_state_start_needs_a_simulated_plant():
    sc = cstr(nlp_start="plant_state", covariance={"file": str(SCENARIOS / "cstr_paper.yaml")})
    with pytest.raises(RunError, match="nlp_start"):
        Run(sc, observations=[])


def test_the_plant_state_start_solves_from_the_plant_truth():
    run = Run(cstr(nlp_start="plant_state"), algorithm="ecm", seed=1)
    starts = []
    solve = run.policy.steps.problems[0].solve

    def spy(u_k, theta, eps, lam, x_start, u_start=None):
        starts.append(x_start)
        return solve(u_k, theta, eps, lam, x_start, u_start)

    run.policy.steps.problems[0].solve = spy
    run.step()
    assert starts[0] == pytest.approx(run.plant.x, abs=0)  # the plant state of cycle 1


def test_given_alpha_draws_replace_the_seeded_strata(tmp_path):
    draws = tmp_path / "draws.json"
    draws.write_text('{"draws": [[0.5, 0.25, 0.0], [1.0, 0.1, 0.9]]}')
    sc = cstr(cycles=2, jsdr={"alpha": {"rule": "min_value", "values": [], "strata": 3, "draws": str(draws)}})
    records = Run(sc, algorithm="jsdr", seed=1).run().cycles
    assert [a.alpha for a in records[0].policy.alphas] == pytest.approx([0.5 / 3, 1.25 / 3, 2 / 3])
    assert [a.alpha for a in records[1].policy.alphas] == pytest.approx([1 / 3, 1.1 / 3, 2.9 / 3])
    with pytest.raises(RunError, match="alpha draws"):
        Run(sc, algorithm="jsdr", seed=1, cycles=3)


THREADED_RUNS = """
import sys, threading
from idopt import Run, load_scenario
from idopt.engine.output import dumps
scenario = load_scenario("subsea_paper")
algorithms = ("baseline", "ecm", "jsdr", "jsdr")
for _ in range(15):  # without the symbolic lock, most tries crashed within 15 rounds
    runs = [None] * len(algorithms)
    def build(i):
        runs[i] = Run(scenario, algorithm=algorithms[i], seed=i, cycles=2)
    threads = [threading.Thread(target=build, args=(i,)) for i in range(len(algorithms))]
    [t.start() for t in threads]
    [t.join() for t in threads]
threads = [threading.Thread(target=r.run) for r in runs]
[t.start() for t in threads]
[t.join() for t in threads]
sys.stdout.write("".join(dumps(r.result(), drop_timings=True) for r in runs))
"""


@pytest.mark.slow
@pytest.mark.timeout(900)  # the subprocess has 600 s
def test_runs_built_and_stepped_in_parallel_threads_match_serial_runs():
    """The service builds a comparison group's runs in their worker threads at once. A crash
    here (CasADi's symbolic layer is not thread-safe) would kill the process, so it runs apart."""
    done = subprocess.run([sys.executable, "-c", THREADED_RUNS], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    scenario = load_scenario("subsea_paper")
    serial = [
        dumps(Run(scenario, algorithm=a, seed=i, cycles=2).run(), drop_timings=True)
        for i, a in enumerate(("baseline", "ecm", "jsdr", "jsdr"))
    ]
    assert done.stdout == "".join(serial)


@pytest.mark.parametrize(("on_failure", "moved"), [("apply_returned", True), ("hold", False)])
def test_as_coded_applies_the_point_ipopt_returned(on_failure, moved):
    """CSTR as coded, seeded noise 6: at cycle 1 the baseline's MA problem of M11 is infeasible.
    The original code used whatever IPOPT returned (cstr.md 7); the paper method holds the input."""
    sc = parse_scenario(
        {
            "name": "t",
            "case": "cstr",
            "method": "as_coded",
            "seed": 6,
            "cycles": 2,
            "noise": {"sigma": 0.02},
            "covariance": {"estimate": {"observations": 40}},
            "on_solver_failure": on_failure,
        }
    )
    rec = Run(sc, algorithm="baseline").step()
    assert rec.solver.status == "Infeasible_Problem_Detected"
    assert (rec.u_next != rec.u_applied) is moved
    if moved:
        assert rec.u_next["F1"] == pytest.approx(rec.u_applied["F1"] + 0.25 * (rec.u_target["F1"] - 10.0))
    [alarm] = [a for a in rec.alarms if a.kind == "solver_failure"]
    assert ("returned was applied" in alarm.message) is moved and ("input held" in alarm.message) is not moved


def test_on_solver_failure_stop_ends_the_run_with_the_solvers_error():
    from idopt.errors import SolverFailure

    sc = parse_scenario(
        {
            "name": "t",
            "case": "cstr",
            "method": "as_coded",
            "seed": 6,
            "cycles": 2,
            "noise": {"sigma": 0.02},
            "covariance": {"estimate": {"observations": 40}},
            "on_solver_failure": "stop",
        }
    )
    with pytest.raises(SolverFailure, match=r"cycle 1: the baseline solve failed \(Infeasible_Problem_Detected\)"):
        Run(sc, algorithm="baseline").step()
