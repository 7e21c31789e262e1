"""What a case study declares: inputs, outputs, candidate models, objective and constraints."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydantic import BaseModel

from idopt._lazy import casadi as ca
from idopt.model import SYMBOLIC_LOCK, SteadyStateModel
from idopt.plant.observation import Observation, PlantTruth


@dataclass(frozen=True)
class Variable:
    """A named scalar with its unit and bounds."""

    name: str
    unit: str
    lower: float = -math.inf
    upper: float = math.inf
    description: str = ""


@dataclass(frozen=True)
class Constraint:
    """An operating constraint ``lower <= expr(u, y) <= upper`` on the (modified) outputs.

    ``margin`` is reported to operators: the distance to the nearest bound in the constraint's
    own unit, negative when violated.
    """

    name: str
    unit: str
    lower: float
    upper: float

    def margin(self, value: float) -> float:
        return float(min(value - self.lower, self.upper - value))


class ModelParameterEstimator(ABC):
    """Per-cycle parameters ``theta`` of the candidate models that are not inputs.

    Known disturbances (the subsea reservoir pressure) and parameters the models infer from
    measurements (the CSTR impurity concentration) both enter here. ``update`` is called once
    per cycle, after the plant observation and before any model is evaluated.
    """

    @abstractmethod
    def update(self, observation: Observation, disturbance: np.ndarray, truth: PlantTruth | None) -> np.ndarray:
        """Return theta for this cycle, shape (n_theta,)."""

    def state(self) -> dict:
        """What :meth:`restore` needs to continue exactly (JSON-ready)."""
        return {}

    def restore(self, state: dict) -> None:  # noqa: B027 - stateless estimators need nothing
        """Continue from :meth:`state`."""

    def with_disturbance(self, theta: np.ndarray, disturbance: np.ndarray) -> np.ndarray:
        """theta of this cycle with the known disturbance replaced (for the next cycle's optimization)."""
        return theta


class CaseStudy(ABC):
    """A plant, its candidate models and the economic problem, as data and CasADi equations.

    A new case study is one module defining a subclass, plus its line in ``idopt.cases.CASES``.
    """

    name: ClassVar[str]
    #: the pydantic model of the scenario section ``plant`` of this case
    parameters_model: ClassVar[type[BaseModel]]
    #: manipulated variables, with the bounds used in every optimization
    inputs: tuple[Variable, ...]
    #: measured outputs (the order of y)
    outputs: tuple[Variable, ...]
    #: states (the order of x) with the bounds used in every solve
    states: tuple[Variable, ...]
    #: known disturbances that the optimizer uses (the order of d)
    disturbances: tuple[Variable, ...] = ()
    #: candidate model names, in the order of the belief vector
    model_names: tuple[str, ...]
    #: economic objective unit and a nominal magnitude |phi| used to make the JSDR weight unit-free
    objective_unit: str
    objective_scale: float
    #: unit of :meth:`production`, or None for a case without a production figure
    production_unit: str | None = None
    #: physically possible values of measured outputs and disturbances, {name: (lower, upper)}
    #: (advisory input outside them is refused; absent names are unbounded)
    measured_ranges: ClassVar[dict[str, tuple[float, float]]] = {}

    @property
    def input_names(self) -> list[str]:
        return [v.name for v in self.inputs]

    @property
    def output_names(self) -> list[str]:
        return [v.name for v in self.outputs]

    @property
    def disturbance_names(self) -> list[str]:
        return [v.name for v in self.disturbances]

    @property
    def u_lb(self) -> np.ndarray:
        return np.array([v.lower for v in self.inputs])

    @property
    def u_ub(self) -> np.ndarray:
        return np.array([v.upper for v in self.inputs])

    @property
    def x_lb(self) -> np.ndarray:
        return np.array([v.lower for v in self.states])

    @property
    def x_ub(self) -> np.ndarray:
        return np.array([v.upper for v in self.states])

    @classmethod
    @abstractmethod
    def from_parameters(cls, parameters) -> CaseStudy:
        """The case built from its scenario section ``plant``."""

    def check_parameters(self) -> list[tuple[str, str]]:
        """Problems with the case parameters as (field path within ``plant``, message)."""
        return []

    @abstractmethod
    def candidate_models(self) -> dict[str, SteadyStateModel]:
        """The candidate models by name, in ``model_names`` order."""

    @abstractmethod
    def plant_model(self) -> SteadyStateModel:
        """The simulated plant; its theta is given by :meth:`plant_theta`."""

    @abstractmethod
    def initial_state_guess(self, u: np.ndarray) -> np.ndarray:
        """A starting point for the first plant steady-state solve at input u, shape (n_x,)."""

    @abstractmethod
    def plant_theta(self, cycle: int, disturbance: np.ndarray) -> np.ndarray:
        """Plant parameters at a cycle (disturbance and true health)."""

    @abstractmethod
    def plant_label(self, cycle: int) -> str:
        """The true state of the plant at a cycle: a model name, or e.g. ``"H->D1"`` in a blend."""

    def plant_health(self, cycle: int) -> dict[str, float]:
        """Weight of each candidate model in the plant at a plant age (1 for the plant's own model)."""
        return {self.plant_label(cycle): 1.0}

    @abstractmethod
    def parameter_estimator(self) -> ModelParameterEstimator:
        """A fresh estimator of the models' per-cycle parameters for one run."""

    @abstractmethod
    def objective(self, u: ca.SX, y: ca.SX) -> ca.SX:
        """Economic cost phi(u, y) to minimize (negative is profit), in ``objective_unit``."""

    def constraints(self) -> tuple[Constraint, ...]:
        """Operating constraints; evaluated with :meth:`constraint_values`."""
        return ()

    def constraint_values(self, u: ca.SX, y: ca.SX) -> ca.SX:
        """Values of the operating constraints, same order as :meth:`constraints`."""
        return ca.SX(0, 1)

    def output_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Bounds on the modified outputs inside the MA problems, or None."""
        return None

    def production(self, u: np.ndarray, y: np.ndarray) -> float | None:
        """Production rate of a cycle from its outputs, in ``production_unit`` (None if not defined)."""
        return None

    def model_alarm_priority(self) -> dict[str, str]:
        """Alarm priority raised while a model is identified (degraded states), by model name."""
        return {}

    def disturbance_at(self, cycle: int) -> np.ndarray:
        """Known disturbance values at a cycle, shape (n_d,)."""
        return np.zeros(0)

    # Numeric helpers around the symbolic definitions, built once per case.
    def _numeric(self) -> ca.Function:
        with SYMBOLIC_LOCK:
            if not hasattr(self, "_numeric_fn"):
                u = ca.SX.sym("u", len(self.inputs))
                y = ca.SX.sym("y", len(self.outputs))
                self._numeric_fn = ca.Function(
                    "economics", [u, y], [self.objective(u, y), self.constraint_values(u, y)]
                )
        return self._numeric_fn

    def phi(self, u: np.ndarray, y: np.ndarray) -> float:
        """Economic cost at input u with outputs y."""
        return float(self._numeric()(u, y)[0])

    def constraint_margins(self, u: np.ndarray, y: np.ndarray) -> dict[str, float]:
        """Margin of every operating constraint (negative = violated)."""
        values = np.asarray(self._numeric()(u, y)[1]).ravel()
        return {c.name: c.margin(v) for c, v in zip(self.constraints(), values, strict=True)}
