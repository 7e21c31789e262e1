"""The as_coded method replays the original code's recorded runs (reference/runs) with the
recorded noise, to the tolerances of the issue and the specs."""

import numpy as np
import pytest

from idopt import Run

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
    assert all(c.plant_state == "shutdown" and c.u_applied == {"v_ch": 0.0, "N": 0.0}
               and c.production == 0.0 and c.identified is None for c in cycles[160:])
    shutdown = [a for c in cycles for a in c.alarms if a.kind == "shutdown" and a.event == "raised"]
    assert len(shutdown) == 1 and shutdown[0].cycle == 160 and shutdown[0].priority == "critical"


def test_subsea_baseline_without_shutdown_reproduces_all_250_cycles(scenario, reference_run):
    ref = reference_run("subsea_baseline")
    sc = scenario("subsea_as_coded").model_copy(update={"shutdown": None})
    cycles = Run(sc).run().cycles
    assert [c.identified for c in cycles] == ref["identified"]
    worst = max(abs(c.u_applied[k] - u[k]) for c, u in zip(cycles, ref["u_applied"], strict=True) for k in u)
    assert worst < 1e-4
