"""Case study 1: isothermal CSTR, A + B -> C, with 9 rival kinetic models (spec ``cstr.md``).

States x = (C_A, C_B, C_C, C_D) [mol/L]; input u = F1 [L/min]; outputs y = (C_B, C_C, C_D).
The economic objective is phi = -C_C [mol/L] (maximize the product concentration).
"""

from __future__ import annotations

from enum import StrEnum
from typing import ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from idopt._lazy import casadi as ca
from idopt.cases._base import CaseStudy, ModelParameterEstimator, Variable
from idopt.model import SteadyStateModel

#: lower limit of an estimated impurity concentration [mol/L]
MIN_IMPURITY = 1e-6
MODEL_NAMES = ("M11", "M12", "M13", "M21", "M22", "M23", "M31", "M32", "M33")


class Impurity(StrEnum):
    """How the family-3 models (D enters as an impurity of F2) get the impurity C_D,in."""

    #: the true, noise-free plant C_D at the current input (what the original code does)
    true_plant = "true_plant"
    #: C_D,in = measured C_D * (F1 + F2) / F2 at the current cycle
    measured = "measured"
    #: running mean over all cycles so far of that estimate (the default of the paper method)
    measured_mean = "measured_mean"


class Kinetics(BaseModel):
    """Rate constants of one model. Families 1 and 3: L/(mol min); family 2: L^2/(mol^2 min)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    family: Literal[1, 2, 3]
    k1: float | None = Field(default=None, gt=0, le=1e4)
    k2: float | None = Field(default=None, gt=0, le=1e4)
    k3: float | None = Field(default=None, gt=0, le=1e4)
    k4: float | None = Field(default=None, gt=0, le=1e4)

    @model_validator(mode="after")
    def _rates_of_family(self) -> Kinetics:
        needed = {1: ("k1", "k2"), 2: ("k3", "k4"), 3: ("k1",)}[self.family]
        missing = [k for k in needed if getattr(self, k) is None]
        if missing:
            raise ValueError(f"family {self.family} needs rate constants {', '.join(missing)}")
        return self


#: Candidate rate constants, by source. ``code``: the original code's ``par.k`` (spec cstr.md
#: section 3), what the recorded runs used. ``paper_table1``: the paper's Table 1 (spec cstr.md
#: section 16): M12 k2 = 1.20, family 2 ten times the code's, family 3 rounded.
MODEL_TABLES: dict[str, dict[str, dict[str, float | int]]] = {
    "code": {
        "M11": {"family": 1, "k1": 0.75, "k2": 1.2},
        "M12": {"family": 1, "k1": 0.72, "k2": 1.5},
        "M13": {"family": 1, "k1": 0.75, "k2": 1.5},
        "M21": {"family": 2, "k3": 0.0254, "k4": 0.0166},
        "M22": {"family": 2, "k3": 0.02, "k4": 0.02},
        "M23": {"family": 2, "k3": 0.028, "k4": 0.02},
        "M31": {"family": 3, "k1": 0.1295},
        "M32": {"family": 3, "k1": 0.135},
        "M33": {"family": 3, "k1": 0.12},
    },
    "paper_table1": {
        "M11": {"family": 1, "k1": 0.75, "k2": 1.20},
        "M12": {"family": 1, "k1": 0.72, "k2": 1.20},
        "M13": {"family": 1, "k1": 0.75, "k2": 1.50},
        "M21": {"family": 2, "k3": 0.25, "k4": 0.17},
        "M22": {"family": 2, "k3": 0.20, "k4": 0.20},
        "M23": {"family": 2, "k3": 0.28, "k4": 0.20},
        "M31": {"family": 3, "k1": 0.13},
        "M32": {"family": 3, "k1": 0.14},
        "M33": {"family": 3, "k1": 0.12},
    },
}


def model_table(name: str) -> dict[str, Kinetics]:
    """The candidate models of a named parameter table (see :data:`MODEL_TABLES`)."""
    return {m: Kinetics.model_validate(k) for m, k in MODEL_TABLES[name].items()}


def _default_models() -> dict[str, Kinetics]:
    return model_table("code")


class CstrParameters(BaseModel):
    """Plant and model data of the CSTR case (scenario section ``plant``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    volume: float = Field(default=500.0, gt=0, le=1e6, description="reactor volume V [L]")
    f2: float = Field(default=5.0, gt=0, le=1e4, description="B feed flow F2 [L/min]")
    ca_in: float = Field(default=2.0, gt=0, le=10, description="C_A,in [mol/L]")
    cb_in: float = Field(default=1.5, gt=0, le=10, description="C_B,in [mol/L]")
    k1: float = Field(default=0.75, gt=0, le=1e4, description="plant rate constant of A + B -> C [L/(mol min)]")
    k2: float = Field(default=1.5, gt=0, le=1e4, description="plant rate constant of 2B -> D [L/(mol min)]")
    true_model: str = Field(default="M13", description="candidate that the plant equals (for scoring)")
    impurity: Impurity = Field(default=Impurity.measured_mean, description="family-3 impurity source")
    model_table: Literal["code", "paper_table1"] = Field(
        default="code",
        description="candidate rate constants: the original code's table or the paper's Table 1 "
        "(docs/method.md); 'models' given explicitly wins",
    )
    models: dict[str, Kinetics] = Field(default_factory=_default_models, min_length=1, max_length=50)

    @model_validator(mode="after")
    def _models_of_table(self) -> CstrParameters:
        if "models" not in self.model_fields_set:
            self.models = model_table(self.model_table)
        return self


class CstrCase(CaseStudy):
    name = "cstr"
    parameters_model = CstrParameters
    inputs = (Variable("F1", "L/min", 0.1, 10.0, "feed flow of pure A"),)
    outputs = (
        Variable("Cb", "mol/L", description="outlet concentration of B"),
        Variable("Cc", "mol/L", description="outlet concentration of C"),
        Variable("Cd", "mol/L", description="outlet concentration of D"),
    )
    #: outlet concentrations: never negative, never above the model's state bound
    measured_ranges: ClassVar[dict[str, tuple[float, float]]] = {n: (0.0, 10.0) for n in ("Cb", "Cc", "Cd")}
    states = (
        Variable("Ca", "mol/L", 1e-8, 10.0),
        Variable("Cb", "mol/L", 1e-8, 10.0),
        Variable("Cc", "mol/L", 1e-8, 10.0),
        Variable("Cd", "mol/L", 1e-8, 10.0),
    )
    objective_unit = "mol/L"
    #: |phi| at the plant optimum (C_C* = 0.554 mol/L)
    objective_scale = 0.554

    def __init__(self, parameters: CstrParameters | None = None):
        self.parameters = parameters or CstrParameters()
        self.model_names = tuple(self.parameters.models)
        self._h = np.eye(4)[1:]

    @classmethod
    def from_parameters(cls, parameters: CstrParameters) -> CstrCase:
        return cls(parameters)

    def check_parameters(self) -> list[tuple[str, str]]:
        if self.parameters.true_model not in self.parameters.models:
            return [("true_model", f"must be one of {list(self.parameters.models)}")]
        return []

    def _residual(self, name: str, kinetics: Kinetics) -> ca.Function:
        p = self.parameters
        x = ca.SX.sym("x", 4)
        u = ca.SX.sym("u", 1)
        theta = ca.SX.sym("theta", 1)  # C_D,in of the impurity models [mol/L]
        ca_, cb, cc, cd = x[0], x[1], x[2], x[3]
        dil = (u + p.f2) / p.volume
        feed_a = u * p.ca_in / p.volume
        feed_b = p.f2 * p.cb_in / p.volume
        if kinetics.family == 1:
            assert kinetics.k1 is not None and kinetics.k2 is not None  # by Kinetics' validator
            r1, r2 = kinetics.k1 * ca_ * cb, kinetics.k2 * cb**2
            f = ca.vertcat(feed_a - dil * ca_ - r1, feed_b - dil * cb - r1 - 2 * r2, -dil * cc + r1, -dil * cd + r2)
        elif kinetics.family == 2:
            # "A + B -> 2C" and "C + 2B -> D", both third order as in the original models.
            assert kinetics.k3 is not None and kinetics.k4 is not None
            r3, r4 = kinetics.k3 * ca_ * cb**2, kinetics.k4 * cc * cb**2
            f = ca.vertcat(
                feed_a - dil * ca_ - r3, feed_b - dil * cb - r3 - 2 * r4, -dil * cc + 2 * r3 - r4, -dil * cd + r4
            )
        else:
            assert kinetics.k1 is not None
            r1 = kinetics.k1 * ca_ * cb
            f = ca.vertcat(
                feed_a - dil * ca_ - r1, feed_b - dil * cb - r1, -dil * cc + r1, p.f2 * theta / p.volume - dil * cd
            )
        return ca.Function(name, [x, u, theta], [f])

    def candidate_models(self) -> dict[str, SteadyStateModel]:
        return {
            name: SteadyStateModel(name, self._residual(name, k), self._h, self.x_lb, self.x_ub)
            for name, k in self.parameters.models.items()
        }

    def plant_model(self) -> SteadyStateModel:
        plant = Kinetics(family=1, k1=self.parameters.k1, k2=self.parameters.k2)
        return SteadyStateModel("plant", self._residual("plant", plant), self._h, self.x_lb, self.x_ub)

    def plant_theta(self, cycle: int, disturbance: np.ndarray) -> np.ndarray:
        return np.zeros(1)

    def plant_label(self, cycle: int) -> str:
        return self.parameters.true_model

    def parameter_estimator(self) -> ModelParameterEstimator:
        return ImpurityEstimator(self.parameters.impurity, self.parameters.f2)

    def objective(self, u: ca.SX, y: ca.SX) -> ca.SX:
        return -y[1]

    def output_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(3, 1e-8), np.full(3, 10.0)

    def initial_state_guess(self, u: np.ndarray) -> np.ndarray:
        return np.array([0.9, 0.02, 0.44, 0.02])


class ImpurityEstimator(ModelParameterEstimator):
    """C_D,in for the impurity family, from the plant truth or from the measured C_D."""

    def __init__(self, mode: Impurity, f2: float):
        self.mode = Impurity(mode)
        self.f2 = f2
        self._estimates: list[float] = []

    def state(self) -> dict:
        return {"estimates": list(self._estimates)}

    def restore(self, state: dict) -> None:
        self._estimates = [float(v) for v in state.get("estimates", [])]

    def update(self, observation, disturbance, truth) -> np.ndarray:
        if self.mode is Impurity.true_plant:
            if truth is None:
                raise ValueError("impurity 'true_plant' needs a simulated plant; use 'measured_mean'")
            return np.array([truth.x[3]])
        # Family-3 steady state: C_D = F2 C_D,in / (F1 + F2), so C_D,in = C_D (F1 + F2) / F2.
        estimate = float(observation.y[2] * (observation.u[0] + self.f2) / self.f2)
        self._estimates.append(estimate)
        value = estimate if self.mode is Impurity.measured else float(np.mean(self._estimates))
        # Noise can make the estimate negative; a concentration stays positive.
        return np.array([max(value, MIN_IMPURITY)])
