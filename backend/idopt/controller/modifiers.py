"""Filtered zeroth- and first-order output modifiers (Eq. 4-5 of the paper, with filters)."""

from __future__ import annotations

import numpy as np

from idopt.arrays import FloatArray


class Modifiers:
    """Modifiers of every candidate model, updated each cycle whichever model is used.

    epsilon: shape (M, n_y), bias y_p - y_m.  lam: shape (M, n_y, n_u), gradient dy_p/du - dy_m/du.
    The modified model is y_ad,m(u) = y_m(u) + epsilon_m + lam_m (u - u_k).
    """

    def __init__(self, n_models: int, n_y: int, n_u: int, k_eps: float, k_lambda: float):
        self.k_eps = float(k_eps)
        self.k_lambda = float(k_lambda)
        self.epsilon = np.zeros((n_models, n_y))
        self.lam = np.zeros((n_models, n_y, n_u))

    def update(
        self, y_plant: FloatArray, dydu_plant: FloatArray, y_models: FloatArray, dydu_models: FloatArray
    ) -> None:
        """First-order filter towards the raw mismatch.

        Args:
            y_plant: measured outputs, shape (n_y,).  dydu_plant: gradient estimate, (n_y, n_u).
            y_models: model outputs at u_k, (M, n_y).  dydu_models: model sensitivities, (M, n_y, n_u).
        """
        self.epsilon = (1 - self.k_eps) * self.epsilon + self.k_eps * (y_plant[None] - y_models)
        self.lam = (1 - self.k_lambda) * self.lam + self.k_lambda * (dydu_plant[None] - dydu_models)

    def reset(self) -> None:
        self.epsilon[:] = 0.0
        self.lam[:] = 0.0
