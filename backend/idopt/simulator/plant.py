"""The simulated plant of one steady-state (SS) cycle: root solve, noise, finite-difference gradient."""

from __future__ import annotations

import numpy as np

from idopt.cases import CaseStudy
from idopt.model import SteadyState
from idopt.plant import Observation, PlantFailure, PlantTruth, Reading
from idopt.simulator.noise import NoiseSource


class SimulatedPlant:
    """The case's plant model, stepped one SS cycle at a time (implements :class:`idopt.plant.Plant`).

    Args:
        case: the case study (its plant model and schedules).
        noise: source of standard normals.
        sigma: noise standard deviation, in output units (or a fraction of |y| if ``relative``).
        step: finite-difference step per input, shape (n_u,).
        u0: initial input, used to solve the initial plant state.
    """

    def __init__(
        self,
        case: CaseStudy,
        noise: NoiseSource,
        sigma: float,
        step: np.ndarray,
        u0: np.ndarray,
        relative: bool = False,
    ):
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

    applies_inputs = True
    simulated = True

    def known_disturbance(self, cycle: int) -> np.ndarray | None:
        return None

    def state(self) -> dict:
        return {"x": self.x.tolist()}

    def restore(self, state: dict) -> None:
        self.x = np.array(state["x"], dtype=float)

    def steady_state(self, u: np.ndarray, plant_cycle: int, disturbance: np.ndarray, guess: np.ndarray) -> SteadyState:
        return self.model.solve(u, self.case.plant_theta(plant_cycle, disturbance), guess)

    def observe(
        self, cycle: int, u: np.ndarray, plant_cycle: int | None = None, disturbance: np.ndarray | None = None
    ) -> Reading:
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
        gradient = np.column_stack(
            [(y_meas[1 + 2 * j] - y_meas[2 + 2 * j]) / (2 * self.step[j]) for j in range(len(u))]
        )
        observation = Observation(cycle, u, y_meas[0], gradient, disturbance)
        label = self.case.plant_label(plant_cycle)
        truth = PlantTruth(centre.x, centre.y, centre.dydu, label, self.case.plant_health(plant_cycle), plant_cycle)
        return Reading(observation, truth, label, y_meas)
