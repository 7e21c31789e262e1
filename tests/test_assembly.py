"""Construction of a run's parts from a scenario (engine/assembly.py)."""

import numpy as np
import pytest

from idopt import Run, RunError, parse_scenario
from idopt.cases.cstr import model_table
from idopt.engine.assembly import transition_matrix
from idopt.scenario.schema import CovarianceSettings, TransitionKind, TransitionSettings

CSTR = {
    "name": "t_cstr",
    "case": "cstr",
    "method": "paper",
    "cycles": 2,
    "covariance": {"estimate": {"observations": 40}},
}


@pytest.mark.parametrize("n", [1, 2, 3, 9])
@pytest.mark.parametrize("kind", ["sticky", "left_to_right"])
def test_transition_matrices_are_stochastic_for_any_number_of_models(kind, n):
    t = transition_matrix(TransitionSettings(kind=TransitionKind(kind), probability=0.1), n)
    assert t is not None
    assert t.shape == (n, n)
    assert np.all(t >= 0)
    np.testing.assert_allclose(t.sum(axis=1), 1.0)
    if kind == "sticky" and n > 1:
        np.testing.assert_allclose(np.diag(t), 0.9)


def test_a_sticky_belief_over_one_model_runs():
    # p / (M - 1) divided by zero here before (a CSTR scenario may name a single candidate model)
    m13 = model_table("code")["M13"].model_dump(mode="json")
    sc = parse_scenario(
        {
            **CSTR,
            "algorithm": "ecm",
            "plant": {"models": {"M13": m13}, "true_model": "M13"},
            "belief": {"transition": {"kind": "sticky", "probability": 0.1}},
        }
    )
    run = Run(sc)
    record = run.step()
    assert record.identified == "M13"
    assert run.belief.as_dict() == {"M13": 1.0}


def test_sections_that_skipped_validation_are_run_errors_not_crashes():
    sc = parse_scenario(CSTR)
    sc.covariance = CovarianceSettings.model_construct(file=None, estimate=None, exact=False)
    with pytest.raises(RunError, match="covariance"):
        Run(sc)
    sc = parse_scenario(CSTR)
    sc.belief.transition = TransitionSettings.model_construct(kind=TransitionKind.sticky, probability=None)
    with pytest.raises(RunError, match=r"belief\.transition"):
        Run(sc)
