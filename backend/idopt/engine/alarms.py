"""Alarm records raised by the engine: a condition becomes active (``raised``) and later returns
to normal (``cleared``). The service drives the ISA-18.2 life cycle from these events."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum


class Priority(StrEnum):
    low = "low"
    medium = "medium"
    high = "high"
    critical = "critical"


class AlarmKind(StrEnum):
    degraded_state = "degraded_state"
    shutdown = "shutdown"
    solver_failure = "solver_failure"
    constraint_violation = "constraint_violation"
    outside_model_set = "outside_model_set"


@dataclass(frozen=True)
class Condition:
    """An abnormal condition seen at a cycle. ``source`` tells apart conditions of one kind
    (the degraded model, the constraint name)."""

    kind: AlarmKind
    priority: Priority
    message: str
    values: dict = field(default_factory=dict)
    source: str = ""

    @property
    def key(self) -> tuple[str, str]:
        return (self.kind.value, self.source)


class AlarmTracker:
    """Turns each cycle's set of conditions into raise/clear events with stable ids."""

    def __init__(self) -> None:
        self.active: dict[tuple[str, str], dict] = {}
        self.next_id = 1

    def state(self) -> dict:
        return {"active": list(self.active.values()), "next_id": self.next_id}

    def restore(self, state: dict) -> None:
        self.active = {(r["kind"], r["source"]): r for r in state["active"]}
        self.next_id = int(state["next_id"])

    def evaluate(self, cycle: int, conditions: list[Condition]) -> list[dict]:
        """Events of this cycle: ``raised`` for new conditions, ``cleared`` for ended ones."""
        events = []
        seen = set()
        for cond in conditions:
            seen.add(cond.key)
            if cond.key in self.active:
                continue
            record = {"id": self.next_id, "event": "raised", "cycle": cycle, "kind": cond.kind.value,
                      "source": cond.source, "priority": cond.priority.value, "message": cond.message,
                      "values": cond.values}
            self.next_id += 1
            self.active[cond.key] = record
            events.append(record)
        for key in [k for k in self.active if k not in seen]:
            raised = self.active.pop(key)
            events.append({**raised, "event": "cleared", "cycle": cycle,
                           "message": f"returned to normal: {raised['message']}"})
        return events
