"""The as_coded method replays the original code's recorded runs (reference/runs) with the
recorded noise, to the tolerances of the issue and the specs."""

import json

import numpy as np
import pytest

from idopt import Run
from idopt.cli import main

from .conftest import SCENARIOS

pytestmark = pytest.mark.reference


@pytest.fixture(scope="module")
def cstr(scenario):
    return scenario("cstr_as_coded")


def test_cstr_baseline_reproduces_every_identification(cstr, reference_run):
    ref = reference_run("cstr_baseline")
    result = Run(cstr, algorithm="baseline").run()
    cycles = result.cycles
    assert len(cycles) == 50
    assert [c.identified for c in cycles] == ref["identified"]
    applied = np.array([c.u_applied["F1"] for c in cycles])
    np.testing.assert_allclose(applied, [u["F1"] for u in ref["u_applied"]], atol=1e-3)
    assert cycles[-1].u_next["F1"] == pytest.approx(ref["u_next_after_cycle_50"]["F1"], abs=1e-3)
    # the squared total modifier of the raw residuals (spec 9), cycle 1 values of spec 15
    psi = [cycles[0].policy.total_modifier[m] for m in ref["models"]]
    np.testing.assert_allclose(psi, ref["total_modifier"][0], rtol=1e-3)


def test_cstr_ecm_reproduces_beliefs_and_inputs(cstr, reference_run):
    ref = reference_run("cstr_ecm")
    cycles = Run(cstr, algorithm="ecm").run().cycles
    applied = np.array([c.u_applied["F1"] for c in cycles])
    np.testing.assert_allclose(applied, [u["F1"] for u in ref["u_applied"]], atol=5e-3)
    beliefs = np.array([[c.belief[m] for m in ref["models"]] for c in cycles])
    np.testing.assert_allclose(beliefs, ref["belief"], atol=1e-2)
    same = sum(c.identified == r for c, r in zip(cycles, ref["identified"], strict=True))
    assert same >= 48


def test_cstr_jsdr_first_cycle_band(cstr):
    """Spec 15: u(alpha = 0) = 0.1, filtered 7.525; u(alpha = 1) filtered 8.45083; the applied
    alpha is the argmax of the optimal value over the random strata (the draws are MATLAB's)."""
    rec = Run(cstr, algorithm="jsdr").step()
    assert rec.u_band.lower["F1"] == pytest.approx(7.525, abs=1e-5)
    assert rec.u_band.upper["F1"] == pytest.approx(8.45083, abs=1e-5)
    candidates = [a for a in rec.policy.alphas if a.candidate]
    assert len(candidates) == 10 and all((i <= 10 * a.alpha < i + 1) for i, a in enumerate(candidates))
    assert rec.alpha == max(candidates, key=lambda a: a.value).alpha


def test_subsea_baseline_reproduces_to_the_shutdown(scenario, reference_run):
    ref = reference_run("subsea_baseline")
    result = Run(scenario("subsea_as_coded")).run()
    assert result.shutdown_cycle == ref["shutdown"]["tenth_consecutive_D2_at_cycle"] == 160
    cycles = result.cycles
    running = cycles[:160]
    assert [c.identified for c in running] == ref["identified"][:160]
    for c, u in zip(running, ref["u_applied"], strict=False):
        assert c.u_applied == pytest.approx(u, abs=1e-4)
    # the plant is off from the next cycle on: zero inputs, no production, no identification
    assert all(
        c.plant_state == "shutdown"
        and c.u_applied == {"v_ch": 0.0, "N": 0.0}
        and c.production == 0.0
        and c.identified is None
        for c in cycles[160:]
    )
    shutdown = [a for c in cycles for a in c.alarms if a.kind == "shutdown" and a.event == "raised"]
    assert len(shutdown) == 1 and shutdown[0].cycle == 160 and shutdown[0].priority == "critical"


def test_subsea_baseline_without_shutdown_reproduces_all_250_cycles(scenario, reference_run):
    ref = reference_run("subsea_baseline")
    sc = scenario("subsea_as_coded").model_copy(update={"shutdown": None})
    cycles = Run(sc).run().cycles
    assert [c.identified for c in cycles] == ref["identified"]
    worst = max(abs(c.u_applied[k] - u[k]) for c, u in zip(cycles, ref["u_applied"], strict=True) for k in u)
    assert worst < 1e-4


def subsea_jsdr(tmp_path, reference, *settings: str) -> dict:
    """The issue's command: the as-coded subsea scenario, JSDR, the JSDR runs' recorded noise."""
    out = tmp_path / "run.json"
    sets = [arg for setting in settings for arg in ("--set", setting)]
    assert (
        main(
            [
                "run",
                str(SCENARIOS / "subsea_as_coded.yaml"),
                "--algorithm",
                "jsdr",
                *sets,
                "--noise",
                str(reference / "noise" / "subsea_jsdr_recorded.json"),
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    return json.loads(out.read_text())


def test_subsea_jsdr_alpha095_reproduces_to_the_shutdown(tmp_path, reference, reference_run):
    ref = reference_run("subsea_jsdr_alpha095")
    result = subsea_jsdr(tmp_path, reference, "jsdr.alpha=0.95")
    k = result["shutdown_cycle"]
    assert k == ref["shutdown"]["tenth_consecutive_D2_at_cycle"] == 211
    running = result["cycles"][:k]
    worst = max(abs(c["u_applied"][i] - u[i]) for c, u in zip(running, ref["u_applied"], strict=False) for i in u)
    assert worst < 1e-3
    same = sum(c["identified"] == r for c, r in zip(running, ref["identified"], strict=False))
    assert same >= 0.99 * k
    beliefs = np.array([[c["belief"][m] for m in ref["models"]] for c in running])
    np.testing.assert_allclose(beliefs, ref["belief"][:k], atol=1e-2)
    # alpha 0.95 chosen, 0 and 1 solved for the band only; every solve's outcome is recorded
    for c in running:
        alphas = c["policy"]["alphas"]
        assert [(a["alpha"], a["candidate"]) for a in alphas] == [(0.95, True), (0.0, False), (1.0, False)]
        assert all(a["status"] == "Solve_Succeeded" and a["iterations"] > 0 for a in alphas)
    assert result["resolved_scenario"]["jsdr"]["alpha"]["values"] == [0.95]


def test_one_shared_jsdr_input_ends_in_another_local_optimum(scenario, reference, reference_run, monkeypatch):
    """The cause of the divergence on main: at cycle 18 the joint NLP has a local optimum at
    v_ch = 0.678 (P_co active, as recorded) and one at v_ch = 1.0. With the original's input
    copies u_1 = u_m IPOPT ends at the first, with one shared input at the second. (From IPOPT's
    default start, as on main: the fast numerics profile's small barrier parameter starts the
    shared input elsewhere; the copies keep the default start in every profile.)"""
    monkeypatch.setenv("IDOPT_NUMERICS", "reference")
    ref = reference_run("subsea_jsdr_alpha095")
    u17, u18 = (np.array(list(ref["u_applied"][k].values())) for k in (17, 18))
    recorded_target = u17 + (u18 - u17) / 0.25  # the input filter undone
    sc = scenario("subsea_as_coded")
    targets = {}
    for inputs in ("per_model", "shared"):
        jsdr = sc.jsdr.model_copy(
            update={
                "inputs": inputs,
                "alpha": sc.jsdr.alpha.model_copy(update={"values": [0.95], "strata": 0, "band_only": []}),
            }
        )
        run = Run(
            sc.model_copy(update={"jsdr": jsdr}),
            algorithm="jsdr",
            noise_file=str(reference / "noise" / "subsea_jsdr_recorded.json"),
            cycles=18,
        )
        targets[inputs] = np.array(list(run.run().cycles[17].u_target.values()))
    assert targets["per_model"] == pytest.approx(recorded_target, abs=1e-5)
    assert targets["per_model"][0] == pytest.approx(0.678, abs=1e-3)
    assert targets["shared"][0] == pytest.approx(1.0, abs=1e-3)


@pytest.mark.slow
def test_subsea_jsdr_alpha005_has_the_recorded_runs_facts(tmp_path, reference):
    """No file of this run is shared; spec subsea.md gives its facts: the shutdown rule returns
    211 for dual_005 (k_s + 1, section 13), so the 10th consecutive D2 is at cycle 210; no JSDR
    solve failed (the original stopped on a failure); the skip rule passes over 45 of the updates
    of cycles 1-150 and all 50 of 151-200 (section 12)."""
    result = subsea_jsdr(tmp_path, reference, "jsdr.alpha=0.05")
    k = result["shutdown_cycle"]
    assert k == 210
    running = result["cycles"][:k]
    assert all(
        c["policy"]["alpha"] == 0.05 and all(a["status"] == "Solve_Succeeded" for a in c["policy"]["alphas"])
        for c in running
    )
    skipped = [c["belief_skipped"] for c in running]
    assert sum(skipped[:150]) == 45 and all(skipped[150:200])
    ids = [c["identified"] for c in running]
    assert ids[200:] == ["D2"] * 10 and ids[199] == "D1"
