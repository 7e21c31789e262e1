"""Alarm records raised by the engine: a condition becomes active (``raised``), changes what it
says (``updated``) and later returns to normal (``cleared``). The service drives the ISA-18.2 life
cycle from these events.

Alarm management after ISA-18.2 / IEC 62682 (section 10, "advanced alarming"):

* one alarm per condition and run: a condition has one engine id for the whole run, so a
  condition that comes back re-activates its alarm instead of raising a new one, and a change of
  what it says (D1 identified, then D2) updates the alarm;
* on-delay: a condition must hold ``on`` consecutive cycles before its alarm activates;
* off-delay: it must be absent ``off`` consecutive cycles before the alarm returns to normal;
* chattering: an alarm activated ``chatter_activations`` times within ``chatter_window`` cycles is
  latched: it returns to normal only after ``chatter_off_delay`` cycles without the condition.

Deadbands (a condition that holds more easily than it starts) are the conditions' own business:
:class:`~idopt.engine.conditions.AlarmConditions` is told which alarms are active.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any


class Priority(StrEnum):
    low = "low"
    medium = "medium"
    high = "high"
    critical = "critical"


#: the most urgent first
PRIORITY_RANK = {Priority.critical: 0, Priority.high: 1, Priority.medium: 2, Priority.low: 3}


class AlarmKind(StrEnum):
    degraded_state = "degraded_state"
    shutdown = "shutdown"
    solver_failure = "solver_failure"
    constraint_violation = "constraint_violation"
    outside_model_set = "outside_model_set"


#: what each kind of alarm is, in an operator's words (the page shows these; see /api/console)
KIND_TEXT = {
    AlarmKind.degraded_state: "Degraded state identified",
    AlarmKind.shutdown: "Plant shut down",
    AlarmKind.solver_failure: "Optimizer failed",
    AlarmKind.constraint_violation: "Constraint violated",
    AlarmKind.outside_model_set: "Plant outside the model set",
}


@dataclass(frozen=True)
class Condition:
    """An abnormal condition seen at a cycle. ``source`` names what it is about (the degraded
    model, the constraint). Conditions with one ``key`` are one alarm: a degraded state is one
    condition whichever model is identified, a constraint violation one per constraint."""

    kind: AlarmKind
    priority: Priority
    message: str
    values: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    @property
    def key(self) -> tuple[str, str]:
        if self.kind is AlarmKind.degraded_state:
            return (self.kind.value, "")
        return (self.kind.value, self.source)


@dataclass(frozen=True)
class Delays:
    """On- and off-delay of one kind of alarm, in cycles (1: none)."""

    on: int = 1
    off: int = 1


@dataclass(frozen=True)
class AlarmRules:
    """How conditions become alarms (the scenario's ``alarms`` section supplies them)."""

    delays: dict[str, Delays] = field(default_factory=dict)
    chatter_activations: int = 3
    chatter_window: int = 50
    chatter_off_delay: int = 20

    def of(self, kind: str) -> Delays:
        return self.delays.get(kind, Delays())


class AlarmTracker:
    """Turns each cycle's conditions into raise, update and clear events with stable ids."""

    def __init__(self, rules: AlarmRules | None = None) -> None:
        self.rules = rules or AlarmRules()
        self.active: dict[tuple[str, str], dict[str, Any]] = {}  # the record of each active alarm
        self.pending: dict[tuple[str, str], int] = {}  # consecutive cycles a not yet active condition held
        self.absent: dict[tuple[str, str], int] = {}  # consecutive cycles an active condition was absent
        self.activations: dict[tuple[str, str], list[int]] = {}  # recent activation cycles (chattering)
        self.ids: dict[tuple[str, str], int] = {}  # one engine id per condition and run
        self.next_id = 1

    def state(self) -> dict[str, Any]:
        def keyed(d: dict[tuple[str, str], Any]) -> list[list[Any]]:
            return [[k[0], k[1], v] for k, v in d.items()]

        return {
            "active": list(self.active.values()),
            "next_id": self.next_id,
            "pending": keyed(self.pending),
            "absent": keyed(self.absent),
            "activations": keyed(self.activations),
            "ids": keyed(self.ids),
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`state` (a state stored before delays existed has only ``active``)."""

        def unkeyed(rows: list[list[Any]]) -> dict[tuple[str, str], Any]:
            return {(r[0], r[1]): r[2] for r in rows}

        self.active = {_key(r): r for r in state["active"]}
        self.next_id = int(state["next_id"])
        self.pending = unkeyed(state.get("pending", []))
        self.absent = unkeyed(state.get("absent", []))
        self.activations = unkeyed(state.get("activations", []))
        self.ids = unkeyed(state.get("ids", [])) or {k: r["id"] for k, r in self.active.items()}

    def active_keys(self) -> set[tuple[str, str]]:
        return set(self.active)

    def _id(self, key: tuple[str, str]) -> int:
        if key not in self.ids:
            self.ids[key] = self.next_id
            self.next_id += 1
        return self.ids[key]

    def _chattering(self, key: tuple[str, str], cycle: int) -> bool:
        recent = [c for c in self.activations.get(key, []) if c > cycle - self.rules.chatter_window]
        return len(recent) >= self.rules.chatter_activations

    def evaluate(self, cycle: int, conditions: list[Condition]) -> list[dict[str, Any]]:
        """Events of this cycle: ``raised`` when a condition has held its on-delay, ``updated``
        when an active alarm's model or priority changed, ``cleared`` after its off-delay."""
        events: list[dict[str, Any]] = []
        seen: set[tuple[str, str]] = set()
        for cond in conditions:
            key = cond.key
            if key in seen:
                continue
            seen.add(key)
            record: dict[str, Any] = {
                "id": self._id(key),
                "cycle": cycle,
                "kind": cond.kind.value,
                "source": cond.source,
                "priority": cond.priority.value,
                "message": cond.message,
                "values": dict(cond.values),
            }
            if key in self.active:
                self.absent.pop(key, None)
                old = self.active[key]
                if (old["source"], old["priority"]) != (record["source"], record["priority"]):
                    record["values"]["chattering"] = old["values"].get("chattering", False)
                    self.active[key] = record
                    events.append({**record, "event": "updated"})
                continue
            held = self.pending.get(key, 0) + 1
            if held < self.rules.of(key[0]).on:
                self.pending[key] = held
                continue
            self.pending.pop(key, None)
            history = [c for c in self.activations.get(key, []) if c > cycle - self.rules.chatter_window]
            self.activations[key] = [*history, cycle]
            record["values"]["chattering"] = self._chattering(key, cycle)
            record["values"]["held_cycles"] = held
            self.active[key] = record
            events.append({**record, "event": "raised"})
        for key in [k for k in self.pending if k not in seen]:
            del self.pending[key]
        for key in [k for k in self.active if k not in seen]:
            raised = self.active[key]
            gone = self.absent.get(key, 0) + 1
            off = self.rules.of(key[0]).off
            if raised["values"].get("chattering"):
                off = max(off, self.rules.chatter_off_delay)
            if gone < off:
                self.absent[key] = gone
                continue
            self.absent.pop(key, None)
            del self.active[key]
            events.append(
                {**raised, "event": "cleared", "cycle": cycle, "message": f"returned to normal: {raised['message']}"}
            )
        return events


def _key(record: dict[str, Any]) -> tuple[str, str]:
    if record["kind"] == AlarmKind.degraded_state.value:
        return (record["kind"], "")
    return (record["kind"], record["source"])
