"""What a policy is: its input at a cycle (:class:`CycleContext`), its output (:class:`Decision`),
the protocol every policy implements, and how the registry builds one (:class:`PolicySpec`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict

from idopt.arrays import FloatArray
from idopt.cases import CaseStudy
from idopt.controller.modifiers import Modifiers
from idopt.controller.nlp import NlpResult
from idopt.data import Record
from idopt.estimator.belief import Belief
from idopt.estimator.likelihood import GaussianObservationModel
from idopt.model import SteadyState, SteadyStateModel
from idopt.plant import Observation


class Settings(BaseModel):
    """Base of a policy's settings: its section of the scenario (no unknown fields, every number finite)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class OnFailure(StrEnum):
    """What a run does when the policy's solve fails (IPOPT reports no success)."""

    #: hold the previous input and raise an alarm (the paper method: no move without a solver behind it)
    hold = "hold"
    #: baseline and ECM use the point IPOPT returned anyway (the original CSTR code never checked);
    #: JSDR stops, as its original did
    apply_returned = "apply_returned"
    #: the run stops with the solver's error (the original subsea code, and every original JSDR)
    stop = "stop"


class NlpStart(StrEnum):
    """Where every model's steady-state solve and NLP (MA, ECM, JSDR) starts at cycle k."""

    #: each model's own steady state (and sensitivity) at u_k, a feasible point of its equations
    model_states = "model_states"
    #: x = the current noise-free plant state for every model, u = u_k, S = the model's
    #: sensitivity at u_k (the original code; needs a simulated plant)
    plant_state = "plant_state"


@dataclass
class CycleContext:
    """Everything a policy may use at cycle k (never the plant truth, except the as-coded start)."""

    cycle: int
    observation: Observation
    thetas: FloatArray  # (M, n_theta) per-model parameters of this cycle
    predictions: list[SteadyState]  # each model's steady state at u_k
    modifiers: Modifiers
    belief: Belief
    #: the state x each model's NLP starts from, (M, n_x); None: the model's own steady state at u_k.
    #: The as-coded start (scenario field ``nlp_start: plant_state``) is the noise-free plant state.
    start_states: FloatArray | None = None
    #: the input filter gain the engine will apply to the target: u_{k+1} = u_k + gain (u* - u_k)
    input_gain: float = 1.0

    @property
    def u_k(self) -> FloatArray:
        return self.observation.u

    def start_state(self, i: int) -> FloatArray:
        """The state model i's NLPs and steady-state solves start from, shape (n_x,)."""
        return self.predictions[i].x if self.start_states is None else self.start_states[i]

    def raw_residuals(self) -> tuple[FloatArray, FloatArray]:
        """y_p - y_m (M, n_y) and dy_p/du - dy_m/du (M, n_y, n_u) at u_k, unfiltered."""
        y = np.array([p.y for p in self.predictions])
        g = np.array([p.dydu for p in self.predictions])
        return self.observation.y[None] - y, self.observation.dydu[None] - g


@dataclass
class Decision:
    """Outcome of a policy at one cycle.

    Attributes:
        u_target: target input u* before the input filter, shape (n_u,); None if no solve succeeded.
        identified: the reported model.
        status: "ok", or the failed solver's status.
        seconds: wall-clock time spent in NLP solves.
        details: the policy's own figures (its ``details`` record), or None.
        target_band: (lower, upper) of the targets the policy weighed, each shape (n_u,), or None
            (JSDR: the optima over its alphas; the engine records them filtered as ``u_band``).
        input_gain: the filter gain to apply to this target instead of the engine's (1: the whole
            move, an exploring JSDR target with ``input_filter: skip_exploring``); None: the engine's.
        stop: the run must stop (``on_solver_failure: stop``, or JSDR under ``apply_returned``).
    """

    u_target: FloatArray | None
    identified: str
    status: str = "ok"
    seconds: float = 0.0
    details: Record | None = None
    target_band: tuple[FloatArray, FloatArray] | None = None
    input_gain: float | None = None
    stop: bool = False


class Policy(Protocol):
    """Turns one cycle's context into a decision."""

    name: str

    def decide(self, ctx: CycleContext) -> Decision: ...


class NlpOutcome(Record):
    """IPOPT's outcome of one solve."""

    status: str
    iterations: int


def nlp_outcome(result: NlpResult) -> NlpOutcome:
    return NlpOutcome(status=result.status, iterations=result.iterations)


@dataclass(frozen=True)
class Build:
    """What a policy is built from.

    Attributes:
        case, models: the case study and its candidate models (belief order).
        settings: the policy's scenario section (None for a policy without settings).
        observation_model: the likelihood's Gaussian model (Sigma).
        seed: the run's seed (a policy's own random stream).
        horizon: the run's number of cycles.
        rebuild: rebuild every NLP at every solve (only to measure what building once saves).
        on_failure: what a failed solve leads to (the scenario's ``on_solver_failure``).
    """

    case: CaseStudy
    models: list[SteadyStateModel]
    settings: Any
    observation_model: GaussianObservationModel
    seed: int
    horizon: int
    rebuild: bool = False
    on_failure: OnFailure = OnFailure.hold


@dataclass(frozen=True)
class PolicySpec:
    """A policy in the registry: its name, its scenario section and details record, its factory.

    Attributes:
        name: the ``algorithm`` of a scenario.
        build: makes the policy.
        settings: the pydantic model of its scenario section ``<name>:`` (None: no section).
        details: the record of its per-cycle figures (a :class:`idopt.data.Record` with a
            ``kind`` field equal to ``name``).
        description: one line for users.
        identifies_by_belief: whether the policy's identification is the belief's most probable
            model; a policy that identifies otherwise (the baseline) still reports a belief, as a
            monitor only (``CycleRecord.belief_monitor_only``).
    """

    name: str
    build: Callable[[Build], Policy]
    details: type[Record]
    settings: type[Settings] | None = None
    description: str = ""
    identifies_by_belief: bool = True
