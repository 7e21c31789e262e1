"""The Gaussian observation model and covariance handling (estimator/likelihood.py)."""

import json

import numpy as np
import pytest
from scipy import stats

from idopt.estimator.likelihood import (
    CovarianceError,
    GaussianObservationModel,
    load_covariance,
    observation_order,
    sample_covariance,
)

RNG = np.random.default_rng(7)
A = RNG.standard_normal((4, 4))
COV = A @ A.T + 4 * np.eye(4)


def test_log_density_matches_scipy():
    model = GaussianObservationModel(COV)
    r = RNG.standard_normal((5, 4))
    np.testing.assert_allclose(model.log_density(r), stats.multivariate_normal(np.zeros(4), COV).logpdf(r))


def test_scaled_density_is_the_scaled_gaussian():
    model = GaussianObservationModel(COV)
    r = RNG.standard_normal((3, 4))
    expected = stats.multivariate_normal(np.zeros(4), 50 * COV).logpdf(np.sqrt(50) * r)
    np.testing.assert_allclose(model.log_density(r, scale=50), expected)


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (np.ones((2, 3)), "square"),
        (np.array([[1.0, 2.0], [0.0, 1.0]]), "symmetric"),
        (np.array([[1.0, 2.0], [2.0, 1.0]]), "positive definite"),
    ],
)
def test_bad_covariances_are_rejected(matrix, message):
    with pytest.raises(CovarianceError, match=message):
        GaussianObservationModel(matrix)


def test_outlier_threshold_is_the_chi_square_quantile():
    assert GaussianObservationModel(COV).outlier_threshold(1e-3) == pytest.approx(stats.chi2.isf(1e-3, 4))


def test_covariance_file_order_must_match(tmp_path):
    path = tmp_path / "cov.json"
    path.write_text(json.dumps({"order": ["a", "b"], "matrix": [[1, 0], [0, 1]]}))
    assert load_covariance(path, ["a", "b"]).shape == (2, 2)
    with pytest.raises(CovarianceError, match="order"):
        load_covariance(path, ["b", "a"])


def test_observation_order_names_gradients_per_input():
    assert observation_order(["y1", "y2"], ["u1", "u2"]) == ["y1", "y2", "dy1/du1", "dy2/du1", "dy1/du2", "dy2/du2"]


def test_sample_covariance_needs_more_samples_than_entries():
    with pytest.raises(CovarianceError, match="more observations"):
        sample_covariance(np.zeros((3, 3)))
