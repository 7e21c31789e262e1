"""Alarm life cycle after ISA-18.2 / IEC 62682.

States: ``unacknowledged`` (active, not acknowledged), ``acknowledged`` (active),
``rtn_unacknowledged`` (returned to normal, not acknowledged), ``shelved`` (hidden by an
operator until an expiry), ``suppressed`` (by design: raised while the plant is shut down) and
``normal`` (closed). The engine's records drive activation and return to normal; operators
acknowledge, shelve and unshelve. Every transition is appended to the audit trail.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from idopt.api import schemas
from idopt.api.db import AlarmRow, AuditRow, Database
from idopt.api.services.repository import append_message, locked_run
from idopt.api.services.stream import Broadcaster
from idopt.api.states import ATTENTION_ORDER, PRIORITY_ORDER, AlarmState, Priority
from idopt.engine.alarms import AlarmKind
from idopt.errors import Conflict, InvalidInput

#: most messages a reconnecting client of the alarm stream is sent at once
BACKLOG = 100_000
#: where an alarm goes when its condition clears
RETURN_TO_NORMAL = {AlarmState.unacknowledged: AlarmState.rtn_unacknowledged,
                    AlarmState.acknowledged: AlarmState.normal, AlarmState.suppressed: AlarmState.normal}
SHELVABLE = frozenset({AlarmState.unacknowledged, AlarmState.acknowledged, AlarmState.rtn_unacknowledged,
                       AlarmState.shelved})
#: an alarm and the audit entry of its transition
Change = tuple[AlarmRow, AuditRow]


class IllegalTransition(Conflict):
    """An operator action that the alarm's state does not allow (HTTP 409)."""


def _now() -> datetime:
    return datetime.now(UTC)


def _aware(t: datetime) -> datetime:
    return t.replace(tzinfo=UTC) if t.tzinfo is None else t


def alarm_out(alarm: AlarmRow) -> dict[str, Any]:
    return schemas.AlarmOut.model_validate(alarm).model_dump(mode="json")


def audit_out(entry: AuditRow) -> dict[str, Any]:
    return schemas.AuditOut.model_validate(entry).model_dump(mode="json")


def alarm_change(alarm: AlarmRow, entry: AuditRow) -> dict[str, Any]:
    """A transition as a stream message: on a run's stream (which numbers it), or on the alarm
    stream with ``seq`` set to the audit entry's id by :func:`alarm_message`."""
    return {"type": "alarm", "action": entry.action, "alarm": alarm_out(alarm), "audit": audit_out(entry)}


def alarm_message(alarm: AlarmRow, entry: AuditRow) -> dict[str, Any]:
    """A transition on the alarm stream of every run, numbered by its audit entry."""
    return {"seq": entry.id, **alarm_change(alarm, entry)}


def _audit(s: Session, alarm: AlarmRow, actor: str, role: str, action: str, before: AlarmState | None,
           comment: str | None = None) -> AuditRow:
    row = AuditRow(actor=actor, role=role, action=action, alarm_id=alarm.id, run_id=alarm.run_id,
                   from_state=before, to_state=alarm.state, comment=comment, at=_now())
    s.add(row)
    s.flush()
    return row


def apply_engine_events(s: Session, run_id: int, events: list[dict[str, Any]],
                        plant_running: bool) -> list[Change]:
    """Activation and return to normal from a cycle's engine records; returns (alarm, audit) pairs."""
    changes: list[Change] = []
    for ev in events:
        if ev["event"] == "raised":
            suppressed = not plant_running and ev["kind"] != AlarmKind.shutdown
            alarm = AlarmRow(run_id=run_id, engine_id=ev["id"], kind=ev["kind"], source=ev.get("source", ""),
                             priority=Priority(ev["priority"]),
                             state=AlarmState.suppressed if suppressed else AlarmState.unacknowledged, active=True,
                             message=ev["message"], values=ev.get("values", {}), raised_cycle=ev["cycle"])
            s.add(alarm)
            s.flush()
            changes.append((alarm, _audit(s, alarm, "engine", "system", "activate", None)))
            continue
        raised = s.scalar(select(AlarmRow).where(AlarmRow.run_id == run_id, AlarmRow.engine_id == ev["id"]))
        if raised is None or not raised.active:
            continue
        before = raised.state
        raised.active = False
        raised.cleared_cycle = ev["cycle"]
        raised.state = RETURN_TO_NORMAL.get(before, before)
        changes.append((raised, _audit(s, raised, "engine", "system", "return_to_normal", before)))
    return changes


def acknowledge(s: Session, alarm: AlarmRow, operator: str, role: str, comment: str) -> AuditRow | None:
    """Acknowledge; None when it was already acknowledged (idempotent)."""
    before = alarm.state
    if before == AlarmState.acknowledged or (before == AlarmState.normal and alarm.acked_by is not None):
        return None
    if before not in (AlarmState.unacknowledged, AlarmState.rtn_unacknowledged):
        raise IllegalTransition(f"alarm {alarm.id} is {before}; only an unacknowledged alarm can be acknowledged")
    alarm.state = AlarmState.acknowledged if before == AlarmState.unacknowledged else AlarmState.normal
    alarm.acked_by, alarm.ack_comment, alarm.acked_at = operator, comment, _now()
    return _audit(s, alarm, operator, role, "acknowledge", before, comment)


def shelve(s: Session, alarm: AlarmRow, operator: str, role: str, comment: str, until: datetime) -> AuditRow:
    before = alarm.state
    if before not in SHELVABLE:
        raise IllegalTransition(f"alarm {alarm.id} is {before}; it cannot be shelved")
    if _aware(until) <= _now():
        raise InvalidInput(problems=[(("body", "minutes"), "the shelving must end in the future")])
    alarm.state = AlarmState.shelved
    alarm.shelved_until = until
    return _audit(s, alarm, operator, role, "shelve", before, f"{comment} (until {until.isoformat()})")


def unshelve(s: Session, alarm: AlarmRow, actor: str, role: str, comment: str | None) -> AuditRow:
    before = alarm.state
    if before != AlarmState.shelved:
        raise IllegalTransition(f"alarm {alarm.id} is {before}, not shelved")
    # Back to what the condition says now: an active alarm annunciates again.
    alarm.state = AlarmState.unacknowledged if alarm.active else AlarmState.normal
    alarm.shelved_until = None
    return _audit(s, alarm, actor, role, "unshelve", before, comment)


def expire_shelves(s: Session) -> list[Change]:
    now = _now()
    due = [a for a in s.scalars(select(AlarmRow).where(AlarmRow.state == AlarmState.shelved))
           if a.shelved_until is not None and _aware(a.shelved_until) <= now]
    return [(a, unshelve(s, a, "system", "system", "shelve expired")) for a in due]


#: an operator action: (session, alarm, *arguments) -> its audit entry, or None when nothing changed
Action = Callable[..., AuditRow | None]


class AlarmService:
    """Operator actions on alarms; each commits the transition and its audit entry, then
    broadcasts it on the alarm stream and on the run's stream."""

    def __init__(self, db: Database, broadcaster: Broadcaster) -> None:
        self.db, self.broadcaster = db, broadcaster

    def find(self, run_id: int | None = None, state: AlarmState | None = None, priority: Priority | None = None,
             active_only: bool = False) -> list[AlarmRow]:
        """Unacknowledged first, then by priority, newest first (the order an operator works in)."""
        self.expire()
        with self.db.sessions() as s:
            q = select(AlarmRow)
            if run_id is not None:
                q = q.where(AlarmRow.run_id == run_id)
            if state is not None:
                q = q.where(AlarmRow.state == state)
            if priority is not None:
                q = q.where(AlarmRow.priority == priority)
            if active_only:
                q = q.where(AlarmRow.state != AlarmState.normal)
            rows = list(s.scalars(q))
        return sorted(rows, key=lambda a: (ATTENTION_ORDER[a.state], PRIORITY_ORDER.get(a.priority, 9), -a.id))

    def get(self, alarm_id: int) -> AlarmRow | None:
        with self.db.sessions() as s:
            return s.get(AlarmRow, alarm_id)

    def audit(self, alarm_id: int | None = None, run_id: int | None = None, after: int = 0,
              limit: int = 1000) -> list[AuditRow]:
        with self.db.sessions() as s:
            q = select(AuditRow).where(AuditRow.id > after)
            if alarm_id is not None:
                q = q.where(AuditRow.alarm_id == alarm_id)
            if run_id is not None:
                q = q.where(AuditRow.run_id == run_id)
            return list(s.scalars(q.order_by(AuditRow.id).limit(limit)))

    def snapshot(self) -> tuple[int, list[AlarmRow]]:
        """The alarm stream's last seq (its last audit entry) and every alarm not closed, read together."""
        with self.db.sessions() as s, s.begin():
            seq = s.scalar(select(func.max(AuditRow.id))) or 0
            return seq, list(s.scalars(select(AlarmRow).where(AlarmRow.state != AlarmState.normal)))

    def messages_after(self, seq: int) -> list[dict[str, Any]]:
        """The alarm stream's messages after ``seq``."""
        with self.db.sessions() as s:
            entries = s.scalars(select(AuditRow).where(AuditRow.id > seq).order_by(AuditRow.id).limit(BACKLOG))
            return [alarm_message(s.get_one(AlarmRow, e.alarm_id), e) for e in entries]

    def act(self, alarm_id: int, action: Action, *args: Any) -> tuple[AlarmRow | None, AuditRow | None]:
        """Apply ``action(session, alarm, *args)``; (None, None) if the alarm does not exist."""
        with self.db.write_lock, self.db.sessions.begin() as s:
            alarm = s.get(AlarmRow, alarm_id)
            if alarm is None:
                return None, None
            entry = action(s, alarm, *args)
            if entry is not None:
                run_msg = append_message(s, locked_run(s, alarm.run_id), alarm_change(alarm, entry))
                stream_msg = alarm_message(alarm, entry)
        if entry is not None:
            self.broadcaster.publish(f"run:{alarm.run_id}", run_msg)
            self.broadcaster.publish("alarms", stream_msg)
        return alarm, entry

    def expire(self) -> None:
        """Unshelve the alarms whose shelving expired (called on reads and by a periodic task)."""
        with self.db.sessions() as s:  # a cheap read first: most calls have nothing to do
            due = s.scalar(select(AlarmRow.id).where(AlarmRow.state == AlarmState.shelved,
                                                     AlarmRow.shelved_until <= _now()))
        if due is None:
            return
        with self.db.write_lock, self.db.sessions.begin() as s:
            done = expire_shelves(s)
            msgs = [alarm_message(a, e) for a, e in done]
        for m in msgs:
            self.broadcaster.publish("alarms", m)
