"""The simulated plant of one steady-state (SS) cycle: root solve, noise, finite-difference gradient."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from idopt.cases import CaseStudy
from idopt.errors import SolverFailure
from idopt.model import SteadyState
from idopt.simulator.noise import NoiseSource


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
    """Noise-free facts of the simulated plant at the operating point (never shown to algorithms,
    except through the documented as-coded impurity quirk)."""

    x: np.ndarray
    y: np.ndarray
    dydu: np.ndarray
    label: str
    plant_cycle: int


class PlantFailure(SolverFailure):
    """The plant steady state could not be solved at the requested input."""


class SimulatedPlant:
    """Steps the plant one SS cycle at a time.

    Args:
        case: the case study (its plant model and schedules).
        noise: source of standard normals.
        sigma: noise standard deviation, in output units (or a fraction of |y| if ``relative``).
        step: finite-difference step per input, shape (n_u,).
        u0: initial input, used to solve the initial plant state.
    """

    def __init__(self, case: CaseStudy, noise: NoiseSource, sigma: float, step: np.ndarray,
                 u0: np.ndarray, relative: bool = False):
        self.case = case
        self.model = case.plant_model()
        self.noise = noise
        self.sigma = float(sigma)
        self.relative = relative
        self.step = np.asarray(step, dtype=float)
        guess = case.initial_state_guess(np.asarray(u0, dtype=float))
        initial = self.model.solve(u0, case.plant_theta(1, case.disturbance_at(1)), guess)
        if not initial.success:
            raise PlantFailure(f"initial plant steady state not found at u0 = {u0} ({initial.status})")
        self.x = initial.x

    def steady_state(self, u: np.ndarray, plant_cycle: int, disturbance: np.ndarray,
                     guess: np.ndarray) -> SteadyState:
        return self.model.solve(u, self.case.plant_theta(plant_cycle, disturbance), guess)

    def observe(self, cycle: int, u: np.ndarray, plant_cycle: int | None = None,
                disturbance: np.ndarray | None = None) -> tuple[Observation, PlantTruth]:
        """Run the plant at u (centre) and at the 2 n_u probes; return the observation and truth.

        ``plant_cycle`` is the age of the plant for its health schedule (it restarts after a
        repair); it defaults to ``cycle``, as the disturbance defaults to the schedule's at ``cycle``.
        Raises :class:`PlantFailure` if a steady state is not found.
        """
        plant_cycle = cycle if plant_cycle is None else plant_cycle
        u = np.asarray(u, dtype=float)
        disturbance = self.case.disturbance_at(cycle) if disturbance is None else disturbance
        centre = self.steady_state(u, plant_cycle, disturbance, self.x)
        if not centre.success:
            raise PlantFailure(f"plant steady state not found at u = {u} ({centre.status})")
        evaluations = [centre]
        for j in range(len(u)):
            for sign in (+1.0, -1.0):
                probe_u = u.copy()
                probe_u[j] += sign * self.step[j]  # probes are not clipped to the input bounds
                probe = self.steady_state(probe_u, plant_cycle, disturbance, centre.x)
                if not probe.success:
                    raise PlantFailure(f"plant steady state not found at probe u = {probe_u} ({probe.status})")
                evaluations.append(probe)
        self.x = centre.x
        y_true = np.array([e.y for e in evaluations])  # (1 + 2 n_u, n_y)
        z = self.noise.standard_normals(cycle, *y_true.shape)
        sigma = self.sigma * np.abs(y_true) if self.relative else self.sigma
        y_meas = y_true + sigma * z
        gradient = np.column_stack([
            (y_meas[1 + 2 * j] - y_meas[2 + 2 * j]) / (2 * self.step[j]) for j in range(len(u))
        ])
        observation = Observation(cycle, u, y_meas[0], gradient, disturbance)
        truth = PlantTruth(centre.x, centre.y, centre.dydu, self.case.plant_label(plant_cycle), plant_cycle)
        return observation, truth
