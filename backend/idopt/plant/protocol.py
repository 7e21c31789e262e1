"""The protocol between the engine and a plant."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from idopt.errors import IdoptError, SolverFailure
from idopt.plant.observation import Reading


class PlantFailure(SolverFailure):
    """The plant steady state could not be obtained at the requested input."""


class PlantUnavailable(IdoptError, RuntimeError):
    """The plant could not be read (or written) now: connection lost, a node missing, data not
    usable. Nothing of the cycle happened; the run stays at its last cycle and may try again.

    ``kind`` says what failed, for the operator's alarm: ``connection``, ``security``,
    ``node_map``, ``data``, ``write``, or ``interrupted`` (asked to stop waiting; not a fault).
    ``source`` tells apart faults of one kind (a node, a variable).
    """

    def __init__(self, message: str, kind: str = "connection", source: str = "") -> None:
        super().__init__(message)
        self.kind, self.source = kind, source

    @property
    def interrupted(self) -> bool:
        return self.kind == "interrupted"


class Plant(Protocol):
    """A plant stepped one SS cycle at a time.

    ``applies_inputs``: the engine's recommended input is what the plant runs next (a simulated
    plant); otherwise the engine only advises and each observation carries the input that was
    applied (recorded data, an external plant). ``simulated``: the reading carries the noise-free
    truth, so the engine can score economics against the true optimum.
    """

    applies_inputs: bool
    simulated: bool

    def observe(self, cycle: int, u: np.ndarray, plant_cycle: int) -> Reading:
        """Run (or read) cycle ``cycle`` at input u; ``plant_cycle`` is the plant's age.
        Raises :class:`PlantFailure` when no steady state is found, :class:`PlantUnavailable`
        when the plant cannot be reached (the cycle did not happen)."""
        ...

    def known_disturbance(self, cycle: int) -> np.ndarray | None:
        """The known disturbance of a coming cycle where the plant knows it (recorded data);
        None: the case's schedule applies."""
        ...

    def state(self) -> dict:
        """What :meth:`restore` needs to continue exactly (JSON-ready)."""
        ...

    def restore(self, state: dict) -> None: ...
