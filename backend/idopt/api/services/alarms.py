"""Alarm life cycle after ISA-18.2 / IEC 62682.

States: ``unacknowledged`` (active, not acknowledged), ``acknowledged`` (active),
``rtn_unacknowledged`` (returned to normal, not acknowledged), ``shelved`` (hidden by an
operator until an expiry), ``suppressed`` (by design: raised while the plant is shut down) and
``normal`` (closed). The engine's records drive activation and return to normal; operators
acknowledge, shelve and unshelve. Every transition is appended to the audit trail.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from idopt.api import schemas
from idopt.api.db import AlarmRow, AuditRow, RunRow

UNACK, ACK, RTN_UNACK, SHELVED, SUPPRESSED, NORMAL = (
    "unacknowledged", "acknowledged", "rtn_unacknowledged", "shelved", "suppressed", "normal")
STATES = (UNACK, ACK, RTN_UNACK, SHELVED, SUPPRESSED, NORMAL)
PRIORITY_ORDER = {"critical": 0, "high": 1, "medium": 2, "low": 3}


class IllegalTransition(Exception):
    """An operator action that the alarm's state does not allow (HTTP 409)."""


def _now() -> datetime:
    return datetime.now(UTC)


def _aware(t: datetime | None) -> datetime | None:
    return t.replace(tzinfo=UTC) if t is not None and t.tzinfo is None else t


def alarm_out(alarm: AlarmRow) -> dict:
    return schemas.AlarmOut.model_validate(alarm).model_dump(mode="json")


def audit_out(entry: AuditRow) -> dict:
    return schemas.AuditOut.model_validate(entry).model_dump(mode="json")


def alarm_change(alarm: AlarmRow, entry: AuditRow) -> dict:
    """A transition as a stream message: on a run's stream (which numbers it), or on the alarm
    stream with ``seq`` set to the audit entry's id by :func:`alarm_message`."""
    return {"type": "alarm", "action": entry.action, "alarm": alarm_out(alarm), "audit": audit_out(entry)}


def alarm_message(alarm: AlarmRow, entry: AuditRow) -> dict:
    """A transition on the alarm stream of every run, numbered by its audit entry."""
    return {"seq": entry.id, **alarm_change(alarm, entry)}


def _audit(s: Session, alarm: AlarmRow, actor: str, role: str, action: str, before: str | None,
           comment: str | None = None) -> AuditRow:
    row = AuditRow(actor=actor, role=role, action=action, alarm_id=alarm.id, run_id=alarm.run_id,
                   from_state=before, to_state=alarm.state, comment=comment, at=_now())
    s.add(row)
    s.flush()
    return row


def apply_engine_events(s: Session, run_id: int, events: list[dict], plant_running: bool) -> list[tuple]:
    """Activation and return to normal from a cycle's engine records; returns (alarm, audit) pairs."""
    changes = []
    for ev in events:
        if ev["event"] == "raised":
            suppressed = not plant_running and ev["kind"] != "shutdown"
            alarm = AlarmRow(run_id=run_id, engine_id=ev["id"], kind=ev["kind"], source=ev.get("source", ""),
                             priority=ev["priority"], state=SUPPRESSED if suppressed else UNACK, active=True,
                             message=ev["message"], values=ev.get("values", {}), raised_cycle=ev["cycle"])
            s.add(alarm)
            s.flush()
            changes.append((alarm, _audit(s, alarm, "engine", "system", "activate", None)))
            continue
        alarm = s.scalar(select(AlarmRow).where(AlarmRow.run_id == run_id, AlarmRow.engine_id == ev["id"]))
        if alarm is None or not alarm.active:
            continue
        before = alarm.state
        alarm.active = False
        alarm.cleared_cycle = ev["cycle"]
        alarm.state = {UNACK: RTN_UNACK, ACK: NORMAL, SUPPRESSED: NORMAL}.get(before, before)
        changes.append((alarm, _audit(s, alarm, "engine", "system", "return_to_normal", before)))
    return changes


def acknowledge(s: Session, alarm: AlarmRow, operator: str, role: str, comment: str) -> AuditRow | None:
    """Acknowledge; None when it was already acknowledged (idempotent)."""
    before = alarm.state
    if before in (ACK,) or (before == NORMAL and alarm.acked_by is not None):
        return None
    if before not in (UNACK, RTN_UNACK):
        raise IllegalTransition(f"alarm {alarm.id} is {before}; only an unacknowledged alarm can be acknowledged")
    alarm.state = ACK if before == UNACK else NORMAL
    alarm.acked_by, alarm.ack_comment, alarm.acked_at = operator, comment, _now()
    return _audit(s, alarm, operator, role, "acknowledge", before, comment)


def shelve(s: Session, alarm: AlarmRow, operator: str, role: str, comment: str, until: datetime) -> AuditRow:
    before = alarm.state
    if before not in (UNACK, ACK, RTN_UNACK, SHELVED):
        raise IllegalTransition(f"alarm {alarm.id} is {before}; it cannot be shelved")
    if _aware(until) <= _now():
        raise ValueError("until must be in the future")
    alarm.state = SHELVED
    alarm.shelved_until = until
    return _audit(s, alarm, operator, role, "shelve", before, f"{comment} (until {until.isoformat()})")


def unshelve(s: Session, alarm: AlarmRow, actor: str, role: str, comment: str | None) -> AuditRow:
    before = alarm.state
    if before != SHELVED:
        raise IllegalTransition(f"alarm {alarm.id} is {before}, not shelved")
    # Back to what the condition says now: an active alarm annunciates again.
    alarm.state = UNACK if alarm.active else NORMAL
    alarm.shelved_until = None
    return _audit(s, alarm, actor, role, "unshelve", before, comment)


def expire_shelves(s: Session) -> list[tuple]:
    now = _now()
    due = [a for a in s.scalars(select(AlarmRow).where(AlarmRow.state == SHELVED))
           if a.shelved_until is not None and _aware(a.shelved_until) <= now]
    return [(a, unshelve(s, a, "system", "system", "shelve expired")) for a in due]


class AlarmService:
    """Operator actions on alarms; each commits the transition and its audit entry, then
    broadcasts it on the alarm stream and on the run's stream."""

    def __init__(self, db, broadcaster):
        self.db, self.broadcaster = db, broadcaster

    def list(self, run_id: int | None = None, state: str | None = None, priority: str | None = None,
             active_only: bool = False) -> list[AlarmRow]:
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
                q = q.where(AlarmRow.state != NORMAL)
            rows = list(s.scalars(q))
        # Unacknowledged first, then by priority, newest first (the order an operator works in).
        unack_first = {UNACK: 0, RTN_UNACK: 1, ACK: 2, SHELVED: 3, SUPPRESSED: 4, NORMAL: 5}
        return sorted(rows, key=lambda a: (unack_first[a.state], PRIORITY_ORDER.get(a.priority, 9), -a.id))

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

    def act(self, alarm_id: int, action, *args) -> tuple[AlarmRow | None, AuditRow | None]:
        """Apply ``action(session, alarm, *args)``; (None, None) if the alarm does not exist."""
        from idopt.api.services.runs import RunService  # runs imports this module

        with self.db.write_lock, self.db.sessions.begin() as s:
            alarm = s.get(AlarmRow, alarm_id)
            if alarm is None:
                return None, None
            entry = action(s, alarm, *args)
            run_msg = None
            if entry is not None:
                run = s.get(RunRow, alarm.run_id, with_for_update=True)
                run_msg = RunService._message(s, run, alarm_change(alarm, entry))
                stream_msg = alarm_message(alarm, entry)
        if run_msg is not None:
            self.broadcaster.publish(f"run:{alarm.run_id}", run_msg)
            self.broadcaster.publish("alarms", stream_msg)
        return alarm, entry

    def expire(self) -> None:
        """Unshelve the alarms whose shelving expired (called on reads and by a periodic task)."""
        with self.db.sessions() as s:  # a cheap read first: most calls have nothing to do
            due = s.scalar(select(AlarmRow.id).where(AlarmRow.state == SHELVED, AlarmRow.shelved_until <= _now()))
        if due is None:
            return
        with self.db.write_lock, self.db.sessions.begin() as s:
            done = expire_shelves(s)
            msgs = [alarm_message(a, e) for a, e in done]
        for m in msgs:
            self.broadcaster.publish("alarms", m)
