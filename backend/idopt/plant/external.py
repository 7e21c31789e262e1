"""An external plant (advisory mode): each cycle's observation is handed in from outside."""

from __future__ import annotations

import numpy as np

from idopt.errors import InvalidInput
from idopt.plant.observation import Observation, Reading


class ExternalPlant:
    """A plant the engine only advises: :meth:`put` gives it the next cycle's observation."""

    applies_inputs = False
    simulated = False

    def __init__(self) -> None:
        self._next: Reading | None = None

    def put(self, observation: Observation, label: str | None = None) -> None:
        self._next = Reading(observation, None, label)

    def observe(self, cycle: int, u: np.ndarray, plant_cycle: int) -> Reading:
        reading, self._next = self._next, None
        if reading is None:
            raise InvalidInput("an external plant needs an observation for every cycle")
        return reading

    def known_disturbance(self, cycle: int) -> np.ndarray | None:
        return None

    def state(self) -> dict:
        return {}

    def restore(self, state: dict) -> None:
        self._next = None
