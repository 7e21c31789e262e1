"""The subsea plant against spec subsea.md sections 3, 5, 6 and 8."""

import numpy as np
import pytest

from idopt.cases.subsea import SubseaCase, efficiency_maps
from idopt.controller.economic import PlantOptimum
from idopt.scenario import parse_scenario

HEALTHY = np.array([1.1, 1.0, 0.0, 0.0])  # P_res [1e7 Pa] and the weights of (H, D1, D2)


def case(method="paper"):
    return SubseaCase.from_parameters(
        parse_scenario(
            {"case": "subsea", "method": method, "name": "t", "covariance": {"estimate": {"observations": 30}}}
        ).plant
    )


def test_healthy_steady_state_check_values():
    c = case()
    ss = c.plant_model().solve(np.array([0.8, 0.9]), HEALTHY, c.initial_state_guess(None))
    assert ss.success
    np.testing.assert_allclose(
        ss.x,
        [1.0194929, 1.4737507, 1.4149701, 3.4994830, 1.0200775, 0.7825298, 0.9559670, 1.0567208, 0.5878057, 0.3436379],
        atol=1e-6,
    )


@pytest.mark.parametrize(
    ("p_res", "weights", "u_star", "ratio"),
    [
        (1.1, (1, 0, 0), (0.716589, 0.75), 2.31642e-3),
        (1.2, (1, 0, 0), (0.507134, 0.75), 2.31642e-3),
        (1.1, (0, 1, 0), (0.716589, 0.75), 2.23824e-3),
        (1.1, (0, 0, 1), (0.716589, 0.75), 1.75199e-3),
    ],
)
def test_plant_optimum(p_res, weights, u_star, ratio):
    c = case()
    opt = PlantOptimum(c).solve(np.array([p_res, *weights]))
    assert opt.result.success
    np.testing.assert_allclose(opt.u, u_star, atol=1e-4)
    assert -opt.phi == pytest.approx(ratio, rel=1e-5)


def test_models_differ_only_in_the_efficiency_map():
    c = case()
    models = c.candidate_models()
    for i, name in enumerate(("H", "D1", "D2")):
        ss = models[name].solve(np.array([0.8, 0.9]), np.array([1.1]), c.initial_state_guess(None))
        qn = ss.x[2] / 0.9
        assert ss.x[5] == pytest.approx(float(efficiency_maps(qn)[i]), abs=1e-10)
    maps = efficiency_maps(1.6)
    assert maps[0] > maps[1] > maps[2]  # healthy is most efficient at this flow


def test_paper_schedule_follows_eq_18():
    c = case("paper")
    np.testing.assert_allclose(c.health_weights(50), [1, 0, 0])
    np.testing.assert_allclose(c.health_weights(75), [0.5, 0.5, 0])  # d = (75 - 50) / 50
    np.testing.assert_allclose(c.health_weights(100), [0, 1, 0])
    np.testing.assert_allclose(c.health_weights(175), [0, 0.5, 0.5])
    np.testing.assert_allclose(c.health_weights(500), [0, 0, 1])
    assert [c.plant_label(k) for k in (1, 51, 101, 151, 201)] == ["H", "H->D1", "D1", "D1->D2", "D2"]
    assert [c.disturbance_at(k)[0] for k in (1, 50, 51, 100, 101, 151, 201)] == [11, 11, 12, 12, 11, 12, 11]


def test_as_coded_schedule_extrapolates():
    c = case("as_coded")
    for k in (51, 75, 100):
        np.testing.assert_allclose(c.health_weights(k), [1 - (k - 30) / 30, (k - 30) / 30, 0], atol=1e-12)
    for k in (151, 180, 200):
        np.testing.assert_allclose(c.health_weights(k), [0, 1 - (k - 90) / 30, (k - 90) / 30], atol=1e-12)


def test_as_coded_pressure_is_the_square_wave(reference_run):
    c = case("as_coded")
    recorded = reference_run("subsea_baseline")["P_res"]
    assert [c.disturbance_at(k)[0] / 10 for k in range(1, 251)] == pytest.approx(recorded)
