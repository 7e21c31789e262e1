"""Request and response models of the REST API (with the examples shown in the OpenAPI docs)."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator, model_validator

from idopt.api.config import MAX_PACE, MIN_PACE
from idopt.api.states import AlarmState, ApprovalStatus, Priority, RunStatus
from idopt.controller.policies import ALGORITHMS
from idopt.plant.opcua.config import PlantConnection


def _utc(v: object) -> object:
    # SQLite returns naive datetimes; every time the service stores is UTC.
    if isinstance(v, datetime) and v.tzinfo is None:
        return v.replace(tzinfo=UTC)
    return v


Time = Annotated[datetime, BeforeValidator(_utc)]
#: a policy of the registry (idopt.controller.policies)
Algorithm = Literal[ALGORITHMS]  # type: ignore[valid-type]
Name = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")


#: a measured value: a JSON number (a string such as "8" is refused, not converted)
Measured = Annotated[float, Field(strict=True)]
Pace = Field(default=None, ge=MIN_PACE, le=MAX_PACE, description="cycles per second; null: as fast as possible")


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")

    @field_validator("*", mode="after")
    @classmethod
    def _no_nul(cls, v: object) -> object:
        if isinstance(v, str) and "\x00" in v:
            raise ValueError("must not contain NUL characters")
        return v


class RunCreate(Strict):
    """A run of a named scenario, or of an inline scenario (YAML text)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"scenario": "cstr_paper", "algorithm": "jsdr", "seed": 3, "pace": 2.0, "start": True},
                {"scenario": "subsea_paper", "algorithm": "ecm", "advisory": True},
                {
                    "scenario": "cstr_paper",
                    "plant": {
                        "opcua": {
                            "endpoint": "opc.tcp://127.0.0.1:4840/idopt/",
                            "mode": "supervised",
                            "limits": {"F1": {"max_step": 0.5}},
                        }
                    },
                    "start": True,
                },
            ]
        },
    )
    scenario: str | None = Field(
        default=None,
        min_length=1,
        max_length=100,
        pattern=r"^[A-Za-z0-9_.-]+$",
        description="name of a built-in or uploaded scenario",
    )
    scenario_text: str | None = Field(default=None, max_length=262144, description="an inline scenario (YAML)")
    algorithm: Algorithm | None = Field(default=None, description="default: the scenario's")
    seed: int | None = Field(default=None, ge=0, lt=2**63)
    pace: float | None = Field(
        default=None,
        ge=MIN_PACE,
        le=MAX_PACE,
        description="cycles per second; null: as fast as possible; left out: the "
        "service's default pace (IDOPT_DEFAULT_PACE)",
    )
    as_fast_as_possible: bool = Field(default=False, description="the same as pace: null")
    advisory: bool = Field(default=False, description="an external plant: observations are POSTed per cycle")
    plant: PlantConnection | None = Field(
        default=None, description="the plant behind an OPC UA server (advisory or supervised); None: simulated"
    )
    start: bool = Field(
        default=False,
        description="false (the default): the run is created and waits for "
        "start, step or resume; true: it starts stepping at once",
    )

    def requested_pace(self, default: float | None) -> float | None:
        """The pace asked for: null (or as_fast_as_possible) is as fast as possible, a pace left
        out is ``default``."""
        return requested_pace(self, default)


def requested_pace(spec: RunCreate | GroupCreate, default: float | None) -> float | None:
    if spec.as_fast_as_possible or ("pace" in spec.model_fields_set and spec.pace is None):
        return None
    return default if spec.pace is None else spec.pace


class GroupCreate(Strict):
    """Baseline, ECM and JSDR on the same scenario and noise (the same seed), side by side."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"scenario": "subsea_paper", "seed": 1, "pace": 5.0, "start": True}]},
    )
    scenario: str = Name
    seed: int | None = Field(default=None, ge=0, lt=2**63)
    pace: float | None = Field(
        default=None,
        ge=MIN_PACE,
        le=MAX_PACE,
        description="cycles per second of each run; null: as fast as possible; left out: the service's default pace",
    )
    as_fast_as_possible: bool = Field(default=False, description="the same as pace: null")
    start: bool = Field(default=False, description="false (the default): created, waiting for start; true: started")


class RunUpdate(Strict):
    """A new pace: ``pace`` in cycles per second, or null (or ``as_fast_as_possible``) for as fast as possible."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"pace": 10.0}, {"pace": None}]})
    pace: float | None = Pace
    as_fast_as_possible: bool = Field(default=False, description="the same as pace: null")

    @model_validator(mode="after")
    def _something(self) -> RunUpdate:
        if "pace" not in self.model_fields_set and not self.as_fast_as_possible:
            raise ValueError(
                "give 'pace' (cycles per second, or null for as fast as possible) or 'as_fast_as_possible': true"
            )
        return self

    @property
    def new_pace(self) -> float | None:
        return None if self.as_fast_as_possible else self.pace


class VariableOut(BaseModel):
    name: str
    unit: str
    lower: float | None
    upper: float | None
    description: str = ""

    @field_validator("lower", "upper", mode="before")
    @classmethod
    def _finite(cls, v: float | None) -> float | None:
        return None if v is None or not math.isfinite(v) else v


class CaseInfo(BaseModel):
    case: str
    method: str
    inputs: list[VariableOut]
    outputs: list[VariableOut]
    disturbances: list[VariableOut]
    models: list[str]
    constraints: list[VariableOut]
    objective_unit: str
    production_unit: str | None
    degraded: dict[str, str] = Field(description="alarm priority of each degraded model")
    schedule: list[dict] = Field(description="per cycle: the plant's true state and health weights (simulated)")
    shutdown: dict | None = Field(default=None, description="the shutdown rule: {model, consecutive}")
    maintenance: dict = Field(default_factory=dict, description="{cycle, replace_and_continue, after_shutdown}")


class RunOut(BaseModel):
    id: int
    scenario: str
    algorithm: str
    seed: int
    status: RunStatus
    pace: float | None
    group_id: int | None
    advisory: bool
    horizon: int
    cycles: int
    last_seq: int
    shutdown_cycle: int | None
    error: str | None
    created_at: Time
    updated_at: Time
    plant: PlantConnection | None = None
    info: CaseInfo | None = None


class GroupOut(BaseModel):
    id: int
    scenario: str
    seed: int
    runs: list[RunOut]


class ScenarioSummary(BaseModel):
    name: str
    source: Literal["builtin", "uploaded"]
    valid: bool
    case: str | None = None
    method: str | None = None
    description: str = ""
    algorithm: str | None = None
    cycles: int | None = None
    problems: list[str] = Field(default_factory=list, description="why the scenario cannot run here")


class ScenarioOut(ScenarioSummary):
    text: str
    resolved: dict | None


class ValidationOut(BaseModel):
    valid: bool
    name: str
    resolved: dict


class Observation(Strict):
    """One cycle of an external plant, as in a replay CSV row."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "cycle": 1,
                    "u": {"F1": 8.0},
                    "y": {"Cb": 0.023, "Cc": 0.49, "Cd": 0.031},
                    "dydu": {"Cb": {"F1": -0.0015}, "Cc": {"F1": -0.021}, "Cd": {"F1": -0.0046}},
                    "d": {},
                }
            ]
        },
    )
    cycle: int = Field(ge=1, le=10**7)
    u: dict[str, Measured] = Field(max_length=50)
    y: dict[str, Measured] = Field(max_length=50)
    dydu: dict[str, Annotated[dict[str, Measured], Field(max_length=50)]] = Field(max_length=50)
    d: dict[str, Measured] = Field(default_factory=dict, max_length=50)
    label: str | None = Field(default=None, max_length=100, description="the true model, for scoring only")


#: who acts: only without tokens (loopback mode); with a token, the token's name is the actor
Actor = Field(
    default=None,
    min_length=1,
    max_length=100,
    description="who acts, without tokens; with a token the audit names the token's identity",
)


class Acknowledge(Strict):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"operator": "A. Operator", "comment": "compressor inspection requested"},
                {"operator": "A. Operator"},
            ]
        },
    )
    operator: str | None = Actor
    comment: str | None = Field(default=None, max_length=2000, description="optional")


class AcknowledgeMany(Acknowledge):
    """Acknowledge the alarms an operator sees: those listed that are unacknowledged change, the
    others are left as they are."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [{"operator": "A. Operator", "ids": [3, 4, 9], "comment": "seen, following up"}]
        },
    )
    ids: list[Annotated[int, Field(ge=1, le=2**62)]] = Field(min_length=1, max_length=10_000)


class Shelve(Strict):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [{"operator": "A. Operator", "comment": "known during maintenance", "minutes": 60}]
        },
    )
    operator: str | None = Actor
    comment: str = Field(min_length=1, max_length=2000, description="why it is shelved (required)")
    minutes: float = Field(gt=0, le=7 * 24 * 60, description="shelved for this long, then it annunciates again")


class Unshelve(Strict):
    operator: str | None = Actor
    comment: str | None = Field(default=None, max_length=2000)


class Retract(Strict):
    """Why an observation is withdrawn (kept in the run's audit trail)."""

    model_config = ConfigDict(
        extra="forbid", json_schema_extra={"examples": [{"comment": "analyser Cc was being recalibrated"}]}
    )
    comment: str = Field(min_length=1, max_length=2000)


class RetractOut(BaseModel):
    run_id: int
    retracted_cycle: int
    rerun_cycles: list[int] = Field(description="[first, last] cycles re-run")
    belief: dict | None
    identified: str | None
    u_next: dict | None


class RunAuditOut(BaseModel):
    id: int
    at: Time
    actor: str
    role: str
    run_id: int
    action: str
    cycle: int | None
    comment: str | None

    model_config = ConfigDict(from_attributes=True)


class AlarmOut(BaseModel):
    id: int
    run_id: int
    kind: str
    source: str
    priority: Priority
    state: AlarmState
    active: bool
    message: str
    values: dict
    raised_cycle: int
    cleared_cycle: int | None
    acked_by: str | None
    ack_comment: str | None
    acked_at: Time | None
    shelved_until: Time | None
    created_at: Time
    updated_at: Time

    model_config = ConfigDict(from_attributes=True)


class AuditOut(BaseModel):
    id: int
    at: Time
    actor: str
    role: str
    action: str
    alarm_id: int
    run_id: int
    from_state: AlarmState | None
    to_state: AlarmState
    comment: str | None

    model_config = ConfigDict(from_attributes=True)


class Problem(BaseModel):
    loc: list[str | int]
    msg: str
    type: str = "value_error"


class ErrorOut(BaseModel):
    detail: str | list[Problem]


class Approve(Strict):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"operator": "A. Operator", "comment": "within the day's operating envelope"}]},
    )
    operator: str = Field(min_length=1, max_length=100)
    comment: str | None = Field(default=None, max_length=2000)


class Reject(Strict):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"operator": "A. Operator", "comment": "feed pump on maintenance: hold"}]},
    )
    operator: str = Field(min_length=1, max_length=100)
    comment: str = Field(min_length=1, max_length=2000, description="why the setpoints are held")


class ApprovalOut(BaseModel):
    """A recommended setpoint change: the recommendation beside the setpoints the plant held when
    it was proposed, and ``proposed``, what the limits allow (what an approval writes)."""

    id: int
    run_id: int
    cycle: int
    status: ApprovalStatus
    recommended: dict[str, float]
    current: dict[str, float]
    proposed: dict[str, float]
    limited_by: dict[str, str]
    created_at: Time
    decided_by: str | None
    decided_role: str | None
    decided_at: Time | None
    comment: str | None
    written: dict[str, float] | None
    written_at: Time | None
    message: str | None

    model_config = ConfigDict(from_attributes=True)


class SetpointAuditOut(BaseModel):
    id: int
    at: Time
    run_id: int
    approval_id: int
    cycle: int
    action: str
    actor: str
    role: str
    values: dict
    comment: str | None

    model_config = ConfigDict(from_attributes=True)


class Named(BaseModel):
    value: str
    text: str


class PriorityOut(Named):
    rank: int = Field(description="0 is the most urgent")
    label: str = Field(description="the short label of its badge")
    shape: Literal["diamond", "triangle", "square", "circle"] = Field(description="the badge's shape")


class AlarmStateOut(Named):
    rank: int = Field(description="attention order: 0 needs the operator most")
    needs_ack: bool
    actions: list[Literal["acknowledge", "shelve", "unshelve"]] = Field(description="operator actions allowed")


class RunStatusOut(Named):
    actions: list[str] = Field(description="control actions allowed from this status")
    ended: bool


class AlgorithmOut(Named):
    description: str = ""
    uses_belief: bool = Field(description="identifies by the belief (else: by the least total modifier)")


class ConsoleOut(BaseModel):
    """The service's constants the operator page uses: states, priorities, kinds, the run life
    cycle, the algorithms (one source: the page copies none of them)."""

    priorities: list[PriorityOut]
    alarm_states: list[AlarmStateOut]
    alarm_kinds: list[Named]
    alarm_actions: list[Named]
    run_statuses: list[RunStatusOut]
    run_actions: list[Named]
    algorithms: list[AlgorithmOut]
    default_pace: float | None = Field(description="cycles per second of a new run; null: as fast as possible")
