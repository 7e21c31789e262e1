"""The belief over candidate models: a Bayes filter (Eq. 10 of the paper) in log space.

All arithmetic is on log-probabilities, so a posterior never underflows to 0/0: when every
likelihood underflows the relative evidence is still exact, and a model is never ruled out by
rounding alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from idopt.arrays import FloatArray


def logsumexp(a: FloatArray, axis: int | None = None) -> FloatArray:
    """SciPy's, imported on first use (SciPy takes a second to import; ``idopt validate`` never needs it)."""
    from scipy.special import logsumexp as scipy_logsumexp

    return np.asarray(scipy_logsumexp(a, axis=axis), dtype=np.float64)


def normalize_log(log_p: FloatArray) -> FloatArray:
    """Log-probabilities that sum to one in probability; all -inf becomes uniform."""
    log_p = np.asarray(log_p, dtype=float)
    log_p = np.where(np.isnan(log_p), -np.inf, log_p)
    if not np.any(np.isfinite(log_p)):
        return np.full(log_p.shape, -np.log(log_p.size))
    # Shift by the maximum first: subtracting a large logsumexp directly loses digits.
    shifted = log_p - np.max(log_p)
    return shifted - logsumexp(shifted)


def update(log_prior: FloatArray, log_likelihood: FloatArray) -> FloatArray:
    """Bayes' rule in log space: log rho_k = log p(f_k | m) + log rho_{k-1} - log normalizer.

    Args:
        log_prior: shape (M,), log rho_{k-1}.
        log_likelihood: shape (M,), log p(f_k | m); -inf allowed, NaN treated as -inf.
    Returns:
        log rho_k, shape (M,). If every term is -inf the prior is kept.
    """
    log_prior = normalize_log(log_prior)
    ll = np.where(np.isnan(log_likelihood), -np.inf, np.asarray(log_likelihood, dtype=float))
    joint = log_prior + ll
    if not np.any(np.isfinite(joint)):
        return log_prior
    return normalize_log(joint)


def apply_floor(log_p: FloatArray, floor: float) -> FloatArray:
    """Raise every probability below ``floor`` to it, then renormalize (a forgetting device)."""
    p = np.exp(normalize_log(log_p))
    p = np.maximum(p, floor)
    log_floored: FloatArray = np.log(p / p.sum())
    return log_floored


def predict(log_p: FloatArray, transition: FloatArray) -> FloatArray:
    """Markov prediction rho^- = T^T rho, with T[i, j] = P(model j at k | model i at k-1)."""
    log_t = np.log(
        np.asarray(transition, dtype=float), where=transition > 0, out=np.full(np.shape(transition), -np.inf)
    )
    return normalize_log(logsumexp(normalize_log(log_p)[:, None] + log_t, axis=0))


@dataclass(frozen=True)
class SkipRule:
    """The original subsea code's rule: skip the update when the sum of the densities
    N(sqrt(scale) r; 0, scale Sigma) over the models is at most ``threshold``."""

    threshold: float = 1e-7
    scale: float = 50.0


class Belief:
    """Posterior over models, updated once per SS cycle.

    Args:
        names: model names, shape (M,).
        prior: prior probabilities, shape (M,), positive, summing to 1.
        floor: optional lower limit on every probability after an update.
        transition: optional Markov matrix T (M, M), rows summing to 1, applied before each update.
        skip: optional :class:`SkipRule` (as-coded subsea only).
    """

    def __init__(
        self,
        names: list[str],
        prior: FloatArray,
        floor: float | None = None,
        transition: FloatArray | None = None,
        skip: SkipRule | None = None,
    ):
        self.names = list(names)
        self.prior = np.asarray(prior, dtype=float)
        self.log_p = normalize_log(np.log(self.prior))
        self.floor = floor
        self.transition = None if transition is None else np.asarray(transition, dtype=float)
        self.skip = skip
        self.last_skipped = False

    @property
    def probabilities(self) -> FloatArray:
        return np.exp(self.log_p)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.names, self.probabilities.tolist(), strict=True))

    def predicted(self) -> FloatArray:
        """The belief the next update scores against: rho after the Markov prediction (if any), shape (M,)."""
        return np.exp(self.log_p if self.transition is None else predict(self.log_p, self.transition))

    def reset(self) -> None:
        self.log_p = normalize_log(np.log(self.prior))

    def step(self, log_likelihood: FloatArray, log_density_scaled: FloatArray | None = None) -> None:
        """Predict with the transition (if any), then update with the cycle's log-likelihoods.

        ``log_density_scaled`` are the log densities that the skip rule tests (as coded).
        """
        if self.transition is not None:
            self.log_p = predict(self.log_p, self.transition)
        self.last_skipped = bool(
            self.skip is not None
            and log_density_scaled is not None
            and logsumexp(log_density_scaled) <= np.log(self.skip.threshold)
        )
        if self.last_skipped:
            return
        self.log_p = update(self.log_p, log_likelihood)
        if self.floor is not None:
            self.log_p = apply_floor(self.log_p, self.floor)

    def map_estimate(self) -> str:
        """argmax rho (Eq. 17); the lowest index wins a tie."""
        return self.names[int(np.argmax(self.log_p))]
