"""The plant's operation: the shutdown rule, scheduled maintenance and repairs (spec subsea.md §13)."""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any

from idopt.scenario.schema import MaintenanceSettings, ShutdownSettings

log = logging.getLogger(__name__)


class After(StrEnum):
    """What the rules decide after a cycle."""

    go_on = "go_on"
    repair = "repair"  # replace the degraded unit and go on
    end = "end"  # the run is over (scheduled maintenance without a repair, or the horizon)


@dataclass
class OperationState:
    """Where the plant is in its operation, JSON-ready through :func:`dataclasses.asdict`."""

    consecutive: int = 0  # consecutive identifications of the shutdown model
    shutdown_cycle: int | None = None  # run cycle of the N-th consecutive identification
    repaired_at: int = 0  # run cycle of the last repair (the plant's age counts from here)
    repairs: int = 0


class Operation:
    """The scenario's operating rules and their state.

    Args:
        shutdown: the shutdown rule (``model``, ``consecutive``), or None.
        maintenance: ``cycle`` (plant age of the scheduled maintenance), ``replace_and_continue``,
            ``after_shutdown`` (cycles from a shutdown to its repair).
        horizon: the run's last cycle.
        can_repair: the engine controls the plant (a simulated one); an advised plant is never repaired.
    """

    def __init__(
        self, shutdown: ShutdownSettings | None, maintenance: MaintenanceSettings, horizon: int, can_repair: bool
    ):
        self.shutdown_rule = shutdown
        self.maintenance = maintenance
        self.horizon = horizon
        self.can_repair = can_repair
        self.state = OperationState()
        self.shutdown_cycles: list[int] = []

    @property
    def running(self) -> bool:
        return self.state.shutdown_cycle is None

    def plant_cycle(self, cycle: int) -> int:
        """The plant's age at run cycle ``cycle``."""
        return cycle - self.state.repaired_at

    def identified(self, cycle: int, model: str | None) -> None:
        """Count an identification towards the shutdown rule; shut down at the N-th in a row."""
        rule = self.shutdown_rule
        if rule is None or not self.running:
            return
        self.state.consecutive = self.state.consecutive + 1 if model == rule.model else 0
        if self.state.consecutive >= rule.consecutive:
            self.state.shutdown_cycle = cycle
            self.shutdown_cycles.append(cycle)
            log.info(
                "cycle %d: plant shut down after %d consecutive %s",
                cycle,
                rule.consecutive,
                rule.model,
                extra={"cycle": cycle},
            )

    def after(self, cycle: int) -> After:
        """The decision after cycle ``cycle``: a repair, the end of the run, or neither."""
        m = self.maintenance
        due = m.cycle is not None and self.plant_cycle(cycle) >= m.cycle
        shut = self.state.shutdown_cycle
        repair_after_shutdown = m.after_shutdown is not None and shut is not None and cycle - shut >= m.after_shutdown
        if (due or repair_after_shutdown) and m.replace_and_continue and self.can_repair:
            self.repair(cycle)
            return After.end if cycle >= self.horizon else After.repair
        if due or cycle >= self.horizon:
            return After.end
        return After.go_on

    def repair(self, cycle: int) -> None:
        log.info("cycle %d: maintenance, unit replaced", cycle, extra={"cycle": cycle})
        self.state = OperationState(repaired_at=cycle, repairs=self.state.repairs + 1)

    def to_state(self) -> dict[str, Any]:
        return {**asdict(self.state), "shutdown_cycles": list(self.shutdown_cycles)}

    def restore(self, state: dict[str, Any]) -> None:
        state = dict(state)
        self.shutdown_cycles = list(state.pop("shutdown_cycles", []))
        self.state = OperationState(**state)
