"""What one steady-state (SS) cycle of a plant yields: the observation the optimizer sees and,
for a simulated plant, the noise-free truth behind it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Observation:
    """What the optimizer sees of one SS cycle.

    Attributes:
        cycle: SS cycle number, 1-based.
        u: applied input, shape (n_u,).
        y: measured outputs, shape (n_y,).
        dydu: estimated plant gradient, shape (n_y, n_u).
        disturbance: known disturbances, shape (n_d,).
    """

    cycle: int
    u: np.ndarray
    y: np.ndarray
    dydu: np.ndarray
    disturbance: np.ndarray

    def vector(self) -> np.ndarray:
        """f = (y, dy/du_1, ..., dy/du_n): the observation of the likelihood, shape (n_y (1 + n_u),)."""
        return np.concatenate([self.y, self.dydu.T.ravel()])


@dataclass(frozen=True)
class PlantTruth:
    """Noise-free facts of a simulated plant at the operating point (never shown to a policy,
    except through the documented as-coded impurity quirk).

    Attributes:
        x: states, shape (n_x,).  y: outputs, shape (n_y,).  dydu: exact gradient, (n_y, n_u).
        label: the true state at the plant's age (a model name or a blend 'A->B').
        health: weight of each candidate model in the plant, by name.
        plant_cycle: the plant's age in cycles.
    """

    x: np.ndarray
    y: np.ndarray
    dydu: np.ndarray
    label: str
    health: dict[str, float]
    plant_cycle: int


@dataclass(frozen=True)
class Reading:
    """One cycle read from a plant: the observation, the truth where known, the true-state label
    where known (a simulated plant's own, or the label of a recorded cycle), and the measured
    outputs of every evaluation where the plant probed (centre, then u + h e_j and u - h e_j per
    input j; shape (1 + 2 n_u, n_y)), which a plant server publishes."""

    observation: Observation
    truth: PlantTruth | None = None
    label: str | None = None
    evaluations: np.ndarray | None = None
