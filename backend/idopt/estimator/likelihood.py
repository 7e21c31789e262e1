"""Gaussian observation model p(f | m) = N(f; z_m, Sigma) with a fixed covariance Sigma."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from idopt.arrays import FloatArray
from idopt.errors import BadScenario


class CovarianceError(BadScenario):
    pass


class GaussianObservationModel:
    """Log densities and Mahalanobis distances of residuals r = z_m - f.

    Args:
        covariance: Sigma, shape (d, d), symmetric positive definite.
    """

    def __init__(self, covariance: FloatArray):
        cov = np.asarray(covariance, dtype=float)
        if cov.ndim != 2 or cov.shape[0] != cov.shape[1] or not np.all(np.isfinite(cov)):
            raise CovarianceError(f"covariance must be a finite square matrix, got shape {cov.shape}")
        if not np.allclose(cov, cov.T, rtol=1e-8, atol=1e-14):
            raise CovarianceError("covariance must be symmetric")
        try:
            self.cholesky = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise CovarianceError("covariance must be positive definite") from None
        self.covariance = cov
        self.dim = int(cov.shape[0])
        self.log_det = 2.0 * float(np.sum(np.log(np.diag(self.cholesky))))

    def whiten(self, r: FloatArray) -> FloatArray:
        """L^-1 r for residuals of shape (..., d)."""
        r = np.asarray(r, dtype=float)
        flat = r.reshape(-1, self.dim).T
        from scipy.linalg import solve_triangular  # on first use: SciPy takes a second to import

        whitened = np.asarray(solve_triangular(self.cholesky, flat, lower=True), dtype=np.float64)
        return whitened.T.reshape(r.shape)

    def mahalanobis2(self, residuals: FloatArray) -> FloatArray:
        """r^T Sigma^-1 r per row, residuals shape (M, d) -> (M,)."""
        w = self.whiten(residuals)
        squared: FloatArray = np.sum(w * w, axis=-1)
        return squared

    def log_density(self, residuals: FloatArray, scale: float = 1.0) -> FloatArray:
        """log N(sqrt(scale) r; 0, scale Sigma) per row, shape (M,). ``scale`` only shifts it."""
        return (
            -0.5 * self.mahalanobis2(residuals)
            - 0.5 * self.dim * float(np.log(2 * np.pi))
            - 0.5 * (self.log_det + self.dim * float(np.log(scale)))
        )

    def outlier_threshold(self, p_value: float) -> float:
        """Mahalanobis^2 above which an observation is improbable at level p (chi-square, d dof)."""
        from scipy import stats

        return float(stats.chi2.isf(p_value, self.dim))


def load_covariance(path: str | Path, order: list[str]) -> FloatArray:
    """Read a covariance file like ``reference/covariance_*.json``; its ``order`` must match."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CovarianceError(f"{path}: cannot read covariance: {exc}") from exc
    if data.get("order") != order:
        raise CovarianceError(f"{path}: order {data.get('order')} does not match the observation {order}")
    return np.asarray(data["matrix"], dtype=float)


def observation_order(output_names: list[str], input_names: list[str]) -> list[str]:
    """Names of the entries of f = (y, dy/du_1, ..., dy/du_n)."""
    return list(output_names) + [f"d{o}/d{i}" for i in input_names for o in output_names]


def sample_covariance(samples: FloatArray) -> FloatArray:
    """Unbiased sample covariance of observations, shape (N, d) -> (d, d)."""
    samples = np.asarray(samples, dtype=float)
    if samples.shape[0] <= samples.shape[1]:
        raise CovarianceError(
            f"need more observations than the {samples.shape[1]} entries of f; got {samples.shape[0]}"
        )
    return np.cov(samples, rowvar=False, ddof=1)
