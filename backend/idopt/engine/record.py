"""What one steady-state cycle is: the typed cycle record, and the run result that holds them.

These pydantic models are the single definition of a cycle. The run file (``idopt run --out``),
the service's stored records, its REST responses and the JSON Schema the page is checked against
(``docs/schema/cycle.json``, exported by ``python -m idopt.engine.schema``) all derive from them.

Units are those of the case study (see its ``inputs``, ``outputs`` and ``objective_unit``);
named vectors are ``{name: value}`` mappings in the case's order.
"""

from __future__ import annotations

from enum import StrEnum
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

from pydantic import Field

from idopt.controller.policies import POLICIES
from idopt.data import Named, Number, Record


class PlantState(StrEnum):
    """Whether the plant produces at a cycle."""

    running = "running"
    #: shut down by the shutdown rule, until a repair (or the end of the run)
    shutdown = "shutdown"


class SolverOutcome(Record):
    """How the cycle's optimization went."""

    status: str = Field(description="'ok', or the status of the failed solve (the input is then held)")
    seconds: Number = Field(default=None, description="wall-clock seconds in NLP solves (null with --no-timings)")
    message: str | None = Field(default=None, description="what failed, in words")


class AlarmEvent(Record):
    """An alarm raised, updated (its model or priority changed) or cleared at this cycle (the service
    drives the ISA-18.2 life cycle)."""

    id: int = Field(description="engine alarm id: one per condition and run, kept when it re-activates")
    event: Literal["raised", "updated", "cleared"]
    cycle: int
    kind: str = Field(description="degraded_state, shutdown, solver_failure, constraint_violation, outside_model_set")
    source: str = Field(description="tells apart conditions of one kind (the model, the constraint)")
    priority: str = Field(description="low, medium, high or critical")
    message: str
    values: dict[str, Any] = Field(default_factory=dict)


class TruthRecord(Record):
    """Noise-free facts of a simulated plant at the operating point; never seen by the policy."""

    state: str = Field(description="the plant's true state at its age: a model name, or 'A->B' while it blends")
    health: Named = Field(
        default_factory=dict,
        description="weight of each candidate model in the plant (blend "
        "weights); empty in records stored before this field existed",
    )
    y: Named = Field(description="noise-free outputs")
    phi: float = Field(description="economic cost at the applied input with the noise-free outputs")
    constraint_margins: Named = Field(default_factory=dict, description="margins of the true constraint values")
    production: Number = None


class InformationRecord(Record):
    """What this cycle's measurement told about the models (nats): expected, from the models'
    predictions at the applied input, and realised, by the belief update."""

    entropy_prior: float = Field(description="H of the belief the measurement updated (after the Markov prediction)")
    entropy: float = Field(description="H of the belief after the update")
    gain: float = Field(description="entropy_prior - entropy: the information realised")
    js: float = Field(
        description="JS of the predictions at the applied input under the prior belief: the "
        "information expected (variational approximation, <= entropy_prior)"
    )
    saturation: Number = Field(
        default=None,
        description="js / entropy_prior: near 1, any input would settle the belief (null: prior entropy 0)",
    )
    pairwise_kl: dict[str, float] = Field(
        default_factory=dict,
        description="KL(N_m || N_n) = 1/2 |dz|^2_Sigma "
        "of the predictions at the applied input, per pair 'm|n' (m before n)",
    )


class OptimumRecord(Record):
    """The true plant optimum at this cycle's plant parameters (a benchmark, never used for control)."""

    u: Named
    phi: float
    production: Number = Field(default=None, description="production rate at the optimum (cases with a production)")


class InputBand(Record):
    """Range of the filtered inputs of the targets the policy weighed (JSDR: its alphas; the
    paper's red band)."""

    lower: Named
    upper: Named


#: the per-cycle figures of the policy that ran, told apart by ``kind`` (each policy's ``details``)
if TYPE_CHECKING:  # the union is built from the registry at run time
    PolicyDetails = Record
else:
    PolicyDetails = Annotated[
        Union[tuple(spec.details for spec in POLICIES.values())],  # noqa: UP007
        Field(discriminator="kind"),
    ]


class CycleRecord(Record):
    """One steady-state cycle: what was applied and measured, what the policy believed and decided."""

    cycle: int = Field(ge=1, description="run cycle, 1-based")
    plant_cycle: int = Field(description="the plant's age in cycles (restarts at a repair)")
    plant_state: PlantState
    true_state: str | None = Field(
        default=None, description="the plant's true state (simulated) or the given label (replay); null if unknown"
    )
    disturbance: Named = Field(default_factory=dict, description="known disturbances of the cycle")
    u_applied: Named = Field(description="input applied at this cycle")
    y_measured: Named | None = None
    dydu_measured: dict[str, Named] | None = Field(
        default=None, description="gradient estimate, {output: {input: value}}"
    )
    belief: Named | None = Field(default=None, description="posterior over the models after this cycle")
    belief_skipped: bool = Field(default=False, description="the as-coded skip rule left the belief unchanged")
    belief_monitor_only: bool = Field(
        default=False,
        description="true when the policy does not identify or decide by this belief (the "
        "baseline: least total modifier); the belief is then a monitor, not its identification (see identified)",
    )
    identified: str | None = None
    u_target: Named | None = Field(default=None, description="the policy's target u* before the input filter")
    u_next: Named = Field(description="input for the next cycle (held at a failure)")
    mahalanobis2: Named | None = Field(default=None, description="r^T Sigma^-1 r of each model's residual")
    phi: Number = Field(default=None, description="economic cost with the measured outputs")
    constraint_margins: Named = Field(default_factory=dict, description="measured margins (negative: violated)")
    production: Number = Field(default=None, description="production rate with the measured outputs")
    solver: SolverOutcome
    u_band: InputBand | None = Field(default=None, description="filtered range of the targets the policy weighed")
    policy: PolicyDetails | None = Field(default=None, description="the policy's own figures")
    information: InformationRecord | None = Field(default=None, description="expected and realised information")
    truth: TruthRecord | None = Field(default=None, description="simulated plants only")
    optimum: OptimumRecord | None = Field(default=None, description="simulated plants only")
    economic_gap: Number = Field(
        default=None,
        description="truth.phi - optimum.phi; at a shut-down cycle 0 - optimum.phi (a stopped "
        "plant produces nothing: the optimum's whole value is lost)",
    )
    alarms: list[AlarmEvent] = Field(default_factory=list)
    seconds: Number = Field(default=None, description="wall-clock seconds of the cycle (null with --no-timings)")
    phi_vs_baseline: Number = Field(
        default=None, description="service only: phi minus that of the group's baseline run at this cycle"
    )

    @property
    def running(self) -> bool:
        return self.plant_state is PlantState.running

    @property
    def alpha(self) -> float | None:
        """The applied JSDR weight (None for other policies)."""
        return getattr(self.policy, "alpha", None)


#: record fields left out of the live stream (large, and the page does not draw them)
NOT_STREAMED: dict[str, Any] = {
    "dydu_measured": True,
    "mahalanobis2": True,
    "information": {"pairwise_kl": True},
    "policy": {"alphas": True, "expected_cost": True},
}


class ConstraintInfo(Record):
    name: str
    unit: str
    lower: Number
    upper: Number


class PhaseSummary(Record):
    """A maximal run of operating cycles with one true state."""

    state: str
    start: int
    end: int
    cycles: int
    most_identified: str | None
    identified_counts: dict[str, int]
    fraction_correct: Number
    first_correct_cycle: int | None
    held_from_cycle: int | None


class RunSummary(Record):
    phases: list[PhaseSummary]
    cycles: int
    operating_cycles: int
    mean_economic_gap: Number
    total_economic_gap: Number
    objective_unit: str
    total_production: Number
    production_unit: str | None
    solver_failures: int
    alarms_raised: dict[str, int]


class RunResult(Record):
    """A whole run: what produced it and every cycle (the ``idopt run --out`` file)."""

    scenario: str
    case: str
    algorithm: str
    method: str
    seed: int
    noise: str | None = Field(default=None, description="recorded noise file, if any")
    models: list[str]
    inputs: list[str]
    outputs: list[str]
    constraints: list[ConstraintInfo] = Field(default_factory=list)
    cycles: list[CycleRecord]
    shutdown_cycle: int | None = None
    shutdown_cycles: list[int] = Field(default_factory=list)
    shutdown_model: str | None = None
    summary: RunSummary
    observations: str | None = Field(default=None, description="replay: the observations file")
    numerics: dict[str, Any] | None = Field(
        default=None,
        description="how the NLPs were solved: the numerics profile and its IPOPT options (idopt.model.numerics)",
    )
    resolved_scenario: dict[str, Any] | None = Field(
        default=None, description="the scenario exactly as run, every field explicit (idopt run of it repeats the run)"
    )
