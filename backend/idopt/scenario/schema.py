"""Pydantic models of a scenario: everything that defines a run, together with a seed.

A scenario names a case study and a method. The method (``paper`` or ``as_coded``) supplies
defaults for every decision point (see ``presets.py`` and ``docs/method.md``); any field written
in the scenario overrides its preset.
"""

from __future__ import annotations

from enum import StrEnum
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    create_model,
    field_validator,
    model_validator,
)

from idopt.cases import CASES, CaseStudy
from idopt.controller.policies import ALGORITHMS, POLICIES, NlpStart, OnFailure

if TYPE_CHECKING:
    from idopt.controller.policies.baseline import BaselineSettings
    from idopt.controller.policies.jsdr import JsdrSettings
from idopt.files import DataFile, resolve_data_file

#: the longest horizon of a run, in SS cycles
MAX_CYCLES = 100_000
#: the most plant observations a covariance estimate may take at start-up (each is a plant solve)
MAX_COVARIANCE_OBSERVATIONS = 1000


class Method(StrEnum):
    paper = "paper"
    as_coded = "as_coded"


#: the policies of the registry (``idopt.controller.policies.POLICIES``)
AlgorithmName = StrEnum("AlgorithmName", {name: name for name in ALGORITHMS})  # type: ignore[misc]


class Strict(BaseModel):
    # Every number finite: an infinite pace, sigma or weight is never meant.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class NoiseSettings(Strict):
    sigma: float = Field(
        gt=0,
        le=1e6,
        description="measurement noise standard deviation (output units), or a fraction of |y| when relative",
    )
    relative: bool = Field(default=False, description="sigma is a fraction of the current |y|")
    recorded: DataFile = Field(default=None, description="recorded standard normals; replaces the seeded noise")

    _resolve = field_validator("recorded", mode="after")(resolve_data_file)


class FilterSettings(Strict):
    k_eps: float = Field(gt=0, le=1, description="zeroth-order modifier filter gain")
    k_lambda: float = Field(gt=0, le=1, description="first-order modifier filter gain")
    k_u: float = Field(gt=0, le=1, description="input filter gain")


class CovarianceEstimate(Strict):
    observations: int = Field(
        ge=2,
        le=MAX_COVARIANCE_OBSERVATIONS,
        description="independent plant observations at the initial input (each one is a plant solve at start-up)",
    )


class CovarianceSettings(Strict):
    """Sigma of the observation f = (y, dy/du): a file, estimated at start-up, or the simulated
    noise model's own (``exact``: a benchmark; a real plant has no such thing)."""

    file: DataFile = None
    estimate: CovarianceEstimate | None = None
    exact: bool = Field(
        default=False,
        description="the noise model's true Sigma at the initial input (diagonal: "
        "independent draws per output and evaluation)",
    )

    _resolve = field_validator("file", mode="after")(resolve_data_file)

    @model_validator(mode="after")
    def _exactly_one(self) -> CovarianceSettings:
        if sum((self.file is not None, self.estimate is not None, self.exact)) != 1:
            raise ValueError("give exactly one of 'file', 'estimate' or 'exact: true'")
        return self


class TransitionKind(StrEnum):
    #: stay with probability 1 - p, move to each other model with p / (M - 1)
    sticky = "sticky"
    #: models in order are successive degradation states: move to the next with probability p
    left_to_right = "left_to_right"
    #: an explicit matrix T[i][j] = P(j at k | i at k-1)
    matrix = "matrix"


class TransitionSettings(Strict):
    kind: TransitionKind
    probability: float | None = Field(default=None, ge=0, le=1)
    matrix: list[Annotated[list[float], Field(max_length=100)]] | None = Field(default=None, max_length=100)

    @model_validator(mode="after")
    def _complete(self) -> TransitionSettings:
        if self.kind is TransitionKind.matrix:
            if self.matrix is None:
                raise ValueError("kind 'matrix' needs 'matrix'")
            for i, row in enumerate(self.matrix):
                if any(v < 0 for v in row) or abs(sum(row) - 1) > 1e-9:
                    raise ValueError(f"matrix row {i} must be non-negative and sum to 1")
        elif self.probability is None:
            raise ValueError(f"kind '{self.kind}' needs 'probability'")
        return self


class SkipSettings(Strict):
    threshold: float = Field(gt=0, le=1e6)
    scale: float = Field(gt=0, le=1e6)


class BeliefSettings(Strict):
    prior: Literal["uniform"] | Annotated[dict[str, float], Field(max_length=100)] = "uniform"
    floor: float | None = Field(default=None, ge=0, lt=1, description="lower limit on every probability")
    transition: TransitionSettings | None = None
    skip: SkipSettings | None = Field(default=None, description="as-coded subsea skip rule")

    @field_validator("prior")
    @classmethod
    def _prior(cls, v):
        if isinstance(v, dict):
            if any(p <= 0 for p in v.values()):
                raise ValueError("prior probabilities must be positive")
            if abs(sum(v.values()) - 1) > 1e-6:
                raise ValueError("prior probabilities must sum to 1")
        return v


#: on- and off-delay (cycles) of each alarm kind by default: a degraded state must be identified
#: 3 cycles in a row to alarm and be gone 5; a solver failure or a shutdown alarms at once
DEFAULT_ALARM_DELAYS = {
    "degraded_state": (3, 5),
    "constraint_violation": (2, 3),
    "outside_model_set": (2, 3),
    "solver_failure": (1, 2),
    "shutdown": (1, 1),
}


class AlarmDelay(Strict):
    on_delay: int = Field(default=1, ge=1, le=10_000, description="cycles a condition must hold before it alarms")
    off_delay: int = Field(default=1, ge=1, le=10_000, description="cycles it must be absent to return to normal")


class AlarmSettings(Strict):
    outside_model_set_p_value: float = Field(
        default=1e-3, gt=0, lt=1, description="chi-square level below which no model explains f"
    )
    constraint_deadband_sigmas: float = Field(
        default=3.0, ge=0, le=100, description="violation only beyond this many noise sigmas"
    )
    constraint_clear_sigmas: float = Field(
        default=1.0,
        ge=0,
        description="an active violation returns to normal only within this many sigmas of the limit (deadband)",
    )
    degraded_belief: float = Field(
        default=0.5,
        ge=0,
        le=1,
        description="a belief policy's degraded-state alarm needs at least this belief in the identified model",
    )
    degraded_belief_deadband: float = Field(
        default=0.2, ge=0, le=1, description="an active degraded-state alarm holds down to degraded_belief minus this"
    )
    delays: dict[str, AlarmDelay] = Field(
        default_factory=lambda: {
            k: AlarmDelay(on_delay=on, off_delay=off) for k, (on, off) in DEFAULT_ALARM_DELAYS.items()
        },
        description="on- and off-delay in cycles per alarm kind (a kind left out keeps its default)",
    )
    chatter_activations: int = Field(
        default=3, ge=2, description="activations within chatter_window that make an alarm chattering (latched)"
    )
    chatter_window: int = Field(default=50, ge=1, description="cycles over which activations are counted")
    chatter_off_delay: int = Field(
        default=20, ge=1, description="cycles without its condition a chattering alarm needs to return to normal"
    )

    @field_validator("delays")
    @classmethod
    def _known_kinds(cls, v: dict[str, AlarmDelay]) -> dict[str, AlarmDelay]:
        unknown = sorted(set(v) - set(DEFAULT_ALARM_DELAYS))
        if unknown:
            raise ValueError(f"unknown alarm kinds {unknown}; known: {sorted(DEFAULT_ALARM_DELAYS)}")
        defaults = {k: AlarmDelay(on_delay=on, off_delay=off) for k, (on, off) in DEFAULT_ALARM_DELAYS.items()}
        return {**defaults, **v}  # a kind left out keeps its default


class ShutdownSettings(Strict):
    model: str = Field(description="the identified model that counts towards a shutdown")
    consecutive: int = Field(ge=1, le=MAX_CYCLES, description="consecutive identifications that shut the plant down")


class MaintenanceSettings(Strict):
    cycle: int | None = Field(
        default=None, ge=1, le=MAX_CYCLES, description="scheduled maintenance: ends the run unless replace_and_continue"
    )
    replace_and_continue: bool = Field(
        default=False, description="maintenance replaces the degraded unit and the run goes on"
    )
    after_shutdown: int | None = Field(
        default=None, ge=1, le=MAX_CYCLES, description="cycles from a shutdown to its repair (replace_and_continue)"
    )


class CommonScenario(Strict):
    """The fields of every scenario; :data:`ScenarioBase` adds each policy's section."""

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = Field(default="", max_length=2000)
    method: Method = Method.paper
    algorithm: AlgorithmName = AlgorithmName["ecm"]
    seed: int = Field(default=0, ge=0, lt=2**63)
    cycles: int = Field(ge=1, le=MAX_CYCLES)
    initial_input: dict[str, float] = Field(max_length=20)
    noise: NoiseSettings
    probe_step: float | Annotated[dict[str, float], Field(max_length=20)] = Field(
        description="finite-difference step h per input (in (0, half the input's range])"
    )
    filters: FilterSettings
    covariance: CovarianceSettings
    belief: BeliefSettings = Field(default_factory=BeliefSettings)
    nlp_start: NlpStart = Field(
        default=NlpStart.model_states,
        description="start of every model solve and NLP: the models' own steady states at u_k, or the "
        "noise-free plant state (as coded; a simulated plant only)",
    )
    on_solver_failure: OnFailure = Field(
        default=OnFailure.hold,
        description="a failed solve: hold the input and alarm, apply the point IPOPT returned (baseline, ECM; "
        "JSDR stops), or stop the run (as the original code did)",
    )
    feedforward_disturbance: bool = Field(
        default=True, description="optimize u_{k+1} for the known disturbance of cycle k+1 (else that of cycle k)"
    )
    alarms: AlarmSettings = Field(default_factory=AlarmSettings)
    shutdown: ShutdownSettings | None = None
    maintenance: MaintenanceSettings = Field(default_factory=MaintenanceSettings)
    measurement_ranges: dict[str, tuple[float, float]] = Field(
        default_factory=dict,
        max_length=100,
        description="advisory input: {variable: [lower, upper]} of plausible measured inputs, outputs and "
        "disturbances; an observation outside is refused (the case's physical ranges always apply)",
    )

    @field_validator("probe_step")
    @classmethod
    def _positive_step(cls, v):
        values = v.values() if isinstance(v, dict) else [v]
        if any(h <= 0 for h in values):
            raise ValueError("probe steps must be positive")
        return v


#: the common fields and one section per policy of the registry that has settings (``baseline``, ``jsdr``)
ScenarioBase: type[CommonScenario] = create_model(  # type: ignore[call-overload]  # fields from the registry
    "ScenarioBase",
    __base__=CommonScenario,
    **{name: (spec.settings, ...) for name, spec in POLICIES.items() if spec.settings is not None},
)


def _has_defaults(model: type[BaseModel]) -> bool:
    return all(not f.is_required() for f in model.model_fields.values())


def case_scenario(case: type[CaseStudy]) -> type[CommonScenario]:
    """The scenario model of one case study: the common fields, ``case`` and its ``plant`` section."""
    params = case.parameters_model
    plant = (params, Field(default_factory=params)) if _has_defaults(params) else (params, ...)
    return create_model(
        f"{case.name.capitalize()}Scenario",
        __base__=ScenarioBase,
        case=(Literal[case.name], ...),  # type: ignore[arg-type]
        plant=plant,
    )


#: a scenario of any registered case study, told apart by its ``case`` field
SCENARIO_MODELS = {name: case_scenario(cls) for name, cls in CASES.items()}

if TYPE_CHECKING:  # the models above are made at run time; to a type checker a scenario is this

    class Scenario(CommonScenario):
        case: str
        plant: Any
        baseline: BaselineSettings
        jsdr: JsdrSettings
else:
    Scenario = Annotated[Union[tuple(SCENARIO_MODELS.values())], Field(discriminator="case")]  # noqa: UP007
