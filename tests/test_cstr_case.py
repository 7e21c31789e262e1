"""The CSTR plant and its 9 models against the check values of spec cstr.md sections 2-3."""

import numpy as np
import pytest

from idopt.cases.cstr import CstrCase, CstrParameters, Impurity, ImpurityEstimator
from idopt.controller.economic import PlantOptimum
from idopt.plant import Observation, PlantTruth

CASE = CstrCase()
GUESS = CASE.initial_state_guess(None)
CD_IN = np.array([0.0195546572135357])  # the plant C_D at F1 = 10


def test_plant_steady_state_at_f1_10():
    ss = CASE.plant_model().solve(np.array([10.0]), np.zeros(1), GUESS)
    assert ss.success
    np.testing.assert_allclose(
        ss.x, [0.892218722807789, 0.0197760750473837, 0.441114610525545, 0.0195546572135357], atol=1e-12
    )
    np.testing.assert_allclose(ss.dxdu[:, 0], [0.068752, -0.001295, -0.024308, -0.003865], atol=1e-6)


def test_plant_optimum():
    opt = PlantOptimum(CASE).solve(np.zeros(1))
    assert opt.result.success
    assert opt.u[0] == pytest.approx(4.71806, abs=1e-5)
    assert -opt.phi == pytest.approx(0.554134, abs=1e-5)


@pytest.mark.parametrize(
    ("name", "x", "dxdu", "u_opt"),
    [
        ("M11", (0.886123, 0.020187, 0.447211, 0.016301), (0.069745, -0.001385, -0.025301, -0.003324), 4.66689),
        ("M12", (0.895283, 0.020387, 0.438050, 0.020781), (0.068355, -0.001310, -0.023910, -0.004057), 4.73236),
        ("M21", (1.210364, 0.346405, 0.230625, 0.015313), (0.056696, -0.013823, -0.020875, -0.003629), 3.62849),
        ("M22", (1.227229, 0.360122, 0.195321, 0.016887), (0.055274, -0.014484, -0.017649, -0.004010), 3.73949),
        ("M23", (1.205799, 0.336633, 0.237152, 0.017916), (0.056699, -0.012867, -0.020404, -0.004106), 3.76149),
        ("M31", (0.932804, 0.099471, 0.400529, 0.006518), (0.070441, -0.007336, -0.025997, -0.000435), 3.75729),
        ("M32", (0.929783, 0.096450, 0.403550, 0.006518), (0.070624, -0.007153, -0.026180, -0.000435), 3.76249),
        ("M33", (0.938507, 0.105174, 0.394826, 0.006518), (0.070100, -0.007678, -0.025655, -0.000435), 3.74720),
    ],
)
def test_candidate_models_at_f1_10(name, x, dxdu, u_opt):
    from idopt.controller.economic import EconomicProblem

    model = CASE.candidate_models()[name]
    ss = model.solve(np.array([10.0]), CD_IN, GUESS)
    np.testing.assert_allclose(ss.x, x, atol=2e-6)
    np.testing.assert_allclose(ss.dxdu[:, 0], dxdu, atol=2e-6)
    np.testing.assert_allclose(ss.y, ss.x[1:])  # outputs are (C_B, C_C, C_D)
    sol = EconomicProblem(CASE, model).solve(np.array([10.0]), CD_IN, np.zeros(3), np.zeros((3, 1)), ss.x)
    assert sol.result.success
    assert sol.u[0] == pytest.approx(u_opt, abs=1e-4)


def test_m13_equals_the_plant():
    plant = CASE.plant_model().solve(np.array([6.0]), np.zeros(1), GUESS)
    m13 = CASE.candidate_models()["M13"].solve(np.array([6.0]), CD_IN, GUESS)
    np.testing.assert_allclose(m13.x, plant.x, atol=1e-14)


def _obs(u, cd):
    return Observation(1, np.array([u]), np.array([0.02, 0.5, cd]), np.zeros((3, 1)), np.zeros(0))


def test_impurity_from_the_measurement():
    est = ImpurityEstimator(Impurity.measured_mean, f2=5.0)
    first = est.update(_obs(5.0, 0.01), np.zeros(0), None)
    assert first[0] == pytest.approx(0.01 * 10 / 5)
    second = est.update(_obs(5.0, 0.02), np.zeros(0), None)
    assert second[0] == pytest.approx(0.03)  # running mean of 0.02 and 0.04
    assert ImpurityEstimator(Impurity.measured, 5.0).update(_obs(5.0, -0.01), np.zeros(0), None)[0] > 0


def test_true_plant_impurity_needs_a_simulated_plant():
    est = ImpurityEstimator(Impurity.true_plant, f2=5.0)
    truth = PlantTruth(np.array([0.9, 0.02, 0.44, 0.0123]), np.zeros(3), np.zeros((3, 1)), "M13", {"M13": 1.0}, 1)
    assert est.update(_obs(10.0, 0.5), np.zeros(0), truth)[0] == 0.0123
    with pytest.raises(ValueError, match="simulated plant"):
        est.update(_obs(10.0, 0.5), np.zeros(0), None)


def test_parameters_reject_incomplete_kinetics():
    with pytest.raises(ValueError, match="family 2 needs rate constants k4"):
        CstrParameters(models={"X": {"family": 2, "k3": 0.1}})
