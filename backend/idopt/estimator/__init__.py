"""Estimation of which model the plant is in: the belief and the Gaussian observation model."""

from idopt.estimator.belief import Belief, SkipRule
from idopt.estimator.likelihood import CovarianceError, GaussianObservationModel

__all__ = ["Belief", "CovarianceError", "GaussianObservationModel", "SkipRule"]
