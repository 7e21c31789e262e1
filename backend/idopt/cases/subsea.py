"""Case study 2: subsea gas compression station with a degrading compressor (spec ``subsea.md``).

States x (scaled; SI = scale * x): P_ch [1e7 Pa], q_res [m3/s], q_ci [m3/s], T_co [1e2 K],
P_co [1e7 Pa], nu [-], H [1e1 m], W_c [1e4 W], q_p [1e-1 m3/s], W_p [1e3 W].
Inputs u = (v_ch choke opening [-], N normalized compressor speed [-]).
Outputs y = (P_ch, q_res, q_ci, T_co, P_co, W_c, q_p, W_p) in the scaled units.
Candidate models H, D1, D2 differ only in the compressor-efficiency map nu(qN); the plant's map
is a blend of them that follows a degradation schedule (scenario data).
The economic objective maximizes compressor flow per power: phi = -q_ci / (1e3 W_c).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from idopt._lazy import casadi as ca
from idopt.cases._base import CaseStudy, Constraint, ModelParameterEstimator, Variable
from idopt.model import SteadyStateModel

MODEL_NAMES = ("H", "D1", "D2")

# Parameters of spec section 2 (all SI unless noted).
MOLAR_MASS = 17.79365e-3  # kg/mol, sum z_i M_i of the gas composition
R = 8.31446  # J/(mol K)
R_DENSITY = 8.3144  # the gas-density expression uses this truncated value (as in the original model)
G = 9.80665  # m/s2
RHO_L = 1000.0  # kg/m3
C_CHOKE = 0.4 * 0.4179402833086  # m[kg/s] = v_ch C sqrt(dP[Pa])
AREA = math.pi * (2.0 / 2) ** 2  # separator cross-section, m2 (diameter 2 m)
HEAD_PAR = 4.0
C5, C6, C7 = -0.9937, 2.256, 1.888  # head curve
C14, C15 = 5.0, 7.0  # separator efficiency, used with the density in 1e2 kg/m3
CP = (1.668645, 0.0103028, -2.572975e-6, 0.0)  # mixture Cp/R = c1 + c2 T + c3 T^2 + c4 T^-2
N_H = (0.582, -2.398, 2.75, -3.969, 4.303)
N_D1 = (-0.5, 1.8, -0.85)
N_D2 = (0.43, 0.7, 5.0, 1.0, 2.0)
QN_MIN, QN_MAX = 1.163, 2.286  # bounds on the modified normalized flow q_ci / N [m3/s]
P_CO_MIN_MPA = 10.0  # flow-assurance constraint on the compressor outlet pressure
M_GAS, M_LIQ, T_RES = 90.0, 30.0, 350.0  # feeds [kg/s] and reservoir temperature [K]
OUTPUT_STATES = (0, 1, 2, 3, 4, 7, 8, 9)
#: initial guess of the first plant solve (spec section 9)
X0_GUESS = (
    0.987913152093562,
    1.49990184193191,
    1.46159550354337,
    3.4996,
    0.988360495898890,
    0.798712028891691,
    0.815176284684305,
    0.883677989303943,
    0.000383063383885381,
    1.71361031829183e-05,
)


def efficiency_maps(q):
    """nu of the three candidate compressor maps at normalized flow q [m3/s]."""
    n = N_H
    f_h = (n[0] * q**2 + n[1] * q + n[2]) / (q**2 + n[3] * q + n[4])
    f_d1 = N_D1[0] * q**2 + N_D1[1] * q + N_D1[2]
    n = N_D2
    f_d2 = n[0] + n[1] * q**2 / (n[2] + q**2 * (n[3] + q**2 / n[4]))
    return f_h, f_d1, f_d2


def _cp(t):
    return R * (CP[0] + CP[1] * t + CP[2] * t**2 + CP[3] / t**2)


def residuals(x, u, p_res_scaled, efficiency) -> ca.SX:
    """The 10 steady-state residuals (spec section 3); ``efficiency(qN)`` gives nu of the map."""
    p_ch, q_res, q_ci, t_co = 1e7 * x[0], x[1], x[2], 100 * x[3]
    p_co, nu, head, w_c = 1e7 * x[4], x[5], 10 * x[6], 1e4 * x[7]
    q_p, w_p = 0.1 * x[8], 1e3 * x[9]
    p_res = 1e7 * p_res_scaled
    rho_g = p_ch * MOLAR_MASS / (R_DENSITY * T_RES)
    rho_scaled = rho_g / 100
    k = (q_res / AREA) * ca.sqrt(rho_g / (RHO_L - rho_g))
    alpha = 1 - (rho_scaled / C14) ** 2 - C15 * rho_scaled**2 * k**3
    cp_in, cp_out = _cp(T_RES), _cp(t_co)
    gamma = 0.5 * (cp_in / (cp_in - R) + cp_out / (cp_out - R))
    kappa = nu * gamma / (1 - gamma)
    qn = q_ci / u[1]
    gvf = alpha * (M_GAS / rho_g) / q_ci
    rho_avg = gvf * rho_g + (1 - gvf) * RHO_L
    f_w = 1 / ((rho_avg / rho_g) * ca.sqrt(gvf * rho_avg / rho_g))
    return ca.vertcat(
        (M_GAS + M_LIQ) - u[0] * C_CHOKE * ca.sqrt(p_res - p_ch),
        q_res - (M_GAS / rho_g + M_LIQ / RHO_L),
        q_ci - (alpha * M_GAS / rho_g + (1 - alpha) * M_LIQ / RHO_L),
        x[4] - x[0] * (x[3] / (T_RES / 100)) ** kappa,
        nu - efficiency(qn),
        head - HEAD_PAR * (C5 * qn**2 + C6 * qn + C7) * u[1] ** 2 * f_w,
        w_c - head * q_ci * rho_g * G / nu,
        head - kappa * R * (t_co - T_RES) / (G * MOLAR_MASS),
        q_p - ((1 - alpha) * M_GAS / rho_g + alpha * M_LIQ / RHO_L),
        w_p - q_p * (p_co - p_ch),
    )


#: a cycle of a schedule, and a blend weight
Cycle = Annotated[int, Field(ge=1, le=100_000)]
Weight = Annotated[float, Field(ge=0, le=10)]  # the original code extrapolates past 1


class HealthSegment(BaseModel):
    """Plant health over plant-age cycles [first, last] (last null = onward): one model, or a
    linear blend whose weight of the second model runs from weight[0] at ``first`` to weight[1]
    at ``last``. nu_plant = (1 - w) nu_a + w nu_b (Eq. 18)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    cycles: tuple[Cycle, Cycle | None]
    model: str | None = None
    blend: tuple[str, str] | None = None
    weight: tuple[Weight, Weight] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> HealthSegment:
        if (self.model is None) == (self.blend is None):
            raise ValueError("give either 'model' or 'blend'")
        if self.blend is not None and (self.weight is None or self.cycles[1] is None):
            raise ValueError("a blend needs 'weight' [start, end] and a last cycle")
        if self.cycles[0] < 1 or (self.cycles[1] is not None and self.cycles[1] < self.cycles[0]):
            raise ValueError("cycles must be [first >= 1, last >= first]")
        return self

    @property
    def label(self) -> str:
        if self.model is not None:
            return self.model
        assert self.blend is not None  # one of the two, by the validator
        return "->".join(self.blend)

    def weights(self, cycle: int) -> dict[str, float]:
        if self.model is not None:
            return {self.model: 1.0}
        first, last = self.cycles
        assert self.blend is not None and self.weight is not None and last is not None  # by the validator
        frac = 0.0 if last == first else (cycle - first) / (last - first)
        w = self.weight[0] + (self.weight[1] - self.weight[0]) * frac
        return {self.blend[0]: 1.0 - w, self.blend[1]: w}


class PressureSegment(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    cycles: tuple[Cycle, Cycle]
    value: float = Field(gt=0, le=1000, description="reservoir pressure [MPa]")


class PressureSchedule(BaseModel):
    """Reservoir pressure by cycle, known to the optimizer; repeats with period ``repeat_every``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    segments: list[PressureSegment] = Field(min_length=1, max_length=1000)
    repeat_every: int | None = Field(default=None, ge=1, le=100_000)

    def at(self, cycle: int) -> float:
        k = cycle
        if self.repeat_every is not None:
            k = (cycle - 1) % self.repeat_every + 1
        for seg in self.segments:
            if seg.cycles[0] <= k <= seg.cycles[1]:
                return seg.value
        return self.segments[-1].value  # beyond the schedule: hold the last value


class SubseaParameters(BaseModel):
    """Schedules of the subsea case (scenario section ``plant``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    degradation: list[HealthSegment] = Field(min_length=1, max_length=1000)
    reservoir_pressure: PressureSchedule

    @model_validator(mode="after")
    def _contiguous(self) -> SubseaParameters:
        expected = 1
        for i, seg in enumerate(self.degradation):
            if seg.cycles[0] != expected:
                raise ValueError(f"degradation segment {i} must start at cycle {expected}")
            if seg.cycles[1] is None and i != len(self.degradation) - 1:
                raise ValueError(f"only the last degradation segment may be open-ended (segment {i})")
            expected = (seg.cycles[1] or 0) + 1
        return self


class SubseaCase(CaseStudy):
    name = "subsea"
    parameters_model = SubseaParameters
    inputs = (
        Variable("v_ch", "-", 0.5, 1.0, "choke opening"),
        Variable("N", "-", 0.75, 1.05, "normalized compressor speed"),
    )
    outputs = (
        Variable("P_ch", "10 MPa", description="choke outlet pressure"),
        Variable("q_res", "m3/s", description="reservoir fluid flow at choke outlet"),
        Variable("q_ci", "m3/s", description="compressor inlet flow"),
        Variable("T_co", "100 K", description="compressor outlet temperature"),
        Variable("P_co", "10 MPa", description="compressor outlet pressure"),
        Variable("W_c", "10 kW", description="compressor power"),
        Variable("q_p", "0.1 m3/s", description="pump inlet flow"),
        Variable("W_p", "kW", description="pump power"),
    )
    states = tuple(
        Variable(n, u, lo, hi)
        for n, u, lo, hi in (
            ("P_ch", "10 MPa", 1e-6, 1e3),
            ("q_res", "m3/s", 1e-6, 1e4),
            ("q_ci", "m3/s", 1e-6, 1e4),
            ("T_co", "100 K", 1e-2, 100),
            ("P_co", "10 MPa", 1e-6, 1e5),
            ("nu", "-", 1e-6, 1.05),
            ("H", "10 m", 1e-6, 1e4),
            ("W_c", "10 kW", 1e-12, 1e3),
            ("q_p", "0.1 m3/s", 1e-6, 1e4),
            ("W_p", "kW", 1e-12, 1e3),
        )
    )
    disturbances = (Variable("P_res", "MPa", description="reservoir pressure"),)
    #: pressures, flows, temperature and powers are positive; the upper ends are far beyond the station
    measured_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "P_ch": (0.0, 100.0),
        "q_res": (0.0, 1e4),
        "q_ci": (0.0, 1e4),
        "T_co": (0.0, 100.0),
        "P_co": (0.0, 100.0),
        "W_c": (0.0, 1e3),
        "q_p": (0.0, 1e4),
        "W_p": (0.0, 1e3),
        "P_res": (0.0, 1000.0),
    }
    model_names = MODEL_NAMES
    objective_unit = "(m3/s)/(10 W)"  # phi = -q_ci / (1e3 W_c) in the scaled units: W_c in 10 W
    #: |phi| at the healthy plant optimum at 11 MPa
    objective_scale = 2.3164e-3
    production_unit = "m3/h"

    def __init__(self, parameters: SubseaParameters):
        self.parameters = parameters
        self._h = np.eye(10)[list(OUTPUT_STATES)]

    @classmethod
    def from_parameters(cls, parameters: SubseaParameters) -> SubseaCase:
        return cls(parameters)

    def check_parameters(self) -> list[tuple[str, str]]:
        out = []
        for i, seg in enumerate(self.parameters.degradation):
            for name in [seg.model] if seg.model else list(seg.blend or ()):
                if name not in MODEL_NAMES:
                    out.append((f"degradation.{i}", f"unknown model {name!r}; expected one of {list(MODEL_NAMES)}"))
        return out

    def _model(self, name: str, efficiency, n_theta: int) -> SteadyStateModel:
        x, u, theta = ca.SX.sym("x", 10), ca.SX.sym("u", 2), ca.SX.sym("theta", n_theta)
        f = residuals(x, u, theta[0], lambda q: efficiency(q, theta))
        return SteadyStateModel(
            name, ca.Function(name, [x, u, theta], [f]), self._h, self.x_lb, self.x_ub, nominal_guess=np.array(X0_GUESS)
        )

    def candidate_models(self) -> dict[str, SteadyStateModel]:
        return {
            name: self._model(name, lambda q, _th, i=i: efficiency_maps(q)[i], 1) for i, name in enumerate(MODEL_NAMES)
        }

    def plant_model(self) -> SteadyStateModel:
        def blended(q, theta):
            return sum(theta[1 + i] * f for i, f in enumerate(efficiency_maps(q)))

        return self._model("plant", blended, 4)

    def _segment(self, plant_cycle: int) -> HealthSegment:
        for seg in self.parameters.degradation:
            if seg.cycles[0] <= plant_cycle and (seg.cycles[1] is None or plant_cycle <= seg.cycles[1]):
                return seg
        return self.parameters.degradation[-1]  # beyond a closed schedule: hold its last state

    def health_weights(self, plant_cycle: int) -> np.ndarray:
        """Weights of (H, D1, D2) in the plant's efficiency map at a plant age."""
        seg = self._segment(plant_cycle)
        if seg.cycles[1] is not None and plant_cycle > seg.cycles[1]:
            plant_cycle = seg.cycles[1]
        w = seg.weights(plant_cycle)
        return np.array([w.get(name, 0.0) for name in MODEL_NAMES])

    def plant_health(self, cycle: int) -> dict[str, float]:
        return dict(zip(MODEL_NAMES, self.health_weights(cycle).tolist(), strict=True))

    def plant_theta(self, cycle: int, disturbance: np.ndarray) -> np.ndarray:
        return np.concatenate([[disturbance[0] / 10.0], self.health_weights(cycle)])

    def plant_label(self, cycle: int) -> str:
        return self._segment(cycle).label

    def disturbance_at(self, cycle: int) -> np.ndarray:
        return np.array([self.parameters.reservoir_pressure.at(cycle)])

    def parameter_estimator(self) -> ModelParameterEstimator:
        return ReservoirPressure()

    def initial_state_guess(self, u: np.ndarray) -> np.ndarray:
        return np.array(X0_GUESS)

    def objective(self, u: ca.SX, y: ca.SX) -> ca.SX:
        return -y[2] / (1e3 * y[5])

    def constraints(self) -> tuple[Constraint, ...]:
        return (Constraint("P_co_min", "MPa", P_CO_MIN_MPA, math.inf), Constraint("qN", "m3/s", QN_MIN, QN_MAX))

    def constraint_values(self, u: ca.SX, y: ca.SX) -> ca.SX:
        return ca.vertcat(10 * y[4], y[2] / u[1])

    def production(self, u: np.ndarray, y: np.ndarray) -> float:
        return float(3600.0 * y[1])

    def model_alarm_priority(self) -> dict[str, str]:
        return {"D1": "medium", "D2": "high"}


class ReservoirPressure(ModelParameterEstimator):
    """The models' theta is the known reservoir pressure, in the scaled unit 1e7 Pa."""

    def update(self, observation, disturbance, truth) -> np.ndarray:
        return np.array([disturbance[0] / 10.0])

    def with_disturbance(self, theta, disturbance) -> np.ndarray:
        return np.array([disturbance[0] / 10.0])
