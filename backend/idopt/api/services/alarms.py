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
from idopt.api.db import AlarmRow, AuditRow, Database, RunRow
from idopt.api.services.repository import append_message, locked_run
from idopt.api.services.stream import Broadcaster
from idopt.api.states import ATTENTION_ORDER, PRIORITY_ORDER, AlarmState, Priority, RunStatus
from idopt.engine.alarms import AlarmKind
from idopt.errors import Conflict, InvalidInput

#: most messages a reconnecting client of the alarm stream is sent at once
BACKLOG = 100_000
#: where an alarm goes when its condition clears
RETURN_TO_NORMAL = {
    AlarmState.unacknowledged: AlarmState.rtn_unacknowledged,
    AlarmState.acknowledged: AlarmState.normal,
    AlarmState.suppressed: AlarmState.normal,
}
#: what an operator reads for each state (the page takes these from /api/console)
STATE_TEXT = {
    AlarmState.unacknowledged: "Active, not acknowledged",
    AlarmState.acknowledged: "Active, acknowledged",
    AlarmState.rtn_unacknowledged: "Cleared, not acknowledged",
    AlarmState.shelved: "Shelved",
    AlarmState.suppressed: "Suppressed (plant shut down)",
    AlarmState.normal: "Normal",
}
SHELVABLE = frozenset(
    {AlarmState.unacknowledged, AlarmState.acknowledged, AlarmState.rtn_unacknowledged, AlarmState.shelved}
)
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


def _audit(
    s: Session,
    alarm: AlarmRow,
    actor: str,
    role: str,
    action: str,
    before: AlarmState | None,
    comment: str | None = None,
) -> AuditRow:
    row = AuditRow(
        actor=actor,
        role=role,
        action=action,
        alarm_id=alarm.id,
        run_id=alarm.run_id,
        from_state=before,
        to_state=alarm.state,
        comment=comment,
        at=_now(),
    )
    s.add(row)
    s.flush()
    return row


def _activate(alarm: AlarmRow, ev: dict[str, Any], suppressed: bool) -> None:
    alarm.kind, alarm.source, alarm.priority = ev["kind"], ev.get("source", ""), Priority(ev["priority"])
    alarm.message, alarm.active, alarm.raised_cycle, alarm.cleared_cycle = ev["message"], True, ev["cycle"], None
    alarm.values = {
        **ev.get("values", {}),
        "activations": int((alarm.values or {}).get("activations", 0)) + 1,
        "first_cycle": (alarm.values or {}).get("first_cycle", ev["cycle"]),
    }
    if alarm.state is not AlarmState.shelved:  # a shelved alarm stays hidden until its shelving ends
        alarm.state = AlarmState.suppressed if suppressed else AlarmState.unacknowledged
        alarm.acked_by = alarm.ack_comment = alarm.acked_at = None


def apply_engine_events(s: Session, run_id: int, events: list[dict[str, Any]], plant_running: bool) -> list[Change]:
    """Activation, update and return to normal from a cycle's engine records; returns (alarm,
    audit) pairs. One alarm per condition and run: a condition that comes back re-activates its
    alarm (found by its engine id) instead of raising a new one."""
    changes: list[Change] = []
    for ev in events:
        raised = s.scalar(select(AlarmRow).where(AlarmRow.run_id == run_id, AlarmRow.engine_id == ev["id"]))
        if ev["event"] == "raised":
            suppressed = not plant_running and ev["kind"] != AlarmKind.shutdown
            if raised is None:
                raised = AlarmRow(run_id=run_id, engine_id=ev["id"], state=AlarmState.normal, values={})
                s.add(raised)
            before = None if raised.id is None else raised.state
            _activate(raised, ev, suppressed)
            s.flush()
            action = "activate" if before is None else "reactivate"
            changes.append((raised, _audit(s, raised, "engine", "system", action, before)))
            continue
        if raised is None or not raised.active:
            continue
        before = raised.state
        if ev["event"] == "updated":
            escalated = PRIORITY_ORDER[Priority(ev["priority"])] < PRIORITY_ORDER[raised.priority]
            raised.source, raised.priority = ev.get("source", ""), Priority(ev["priority"])
            raised.message = ev["message"]
            raised.values = {**(raised.values or {}), **ev.get("values", {})}
            if escalated and before is AlarmState.acknowledged:
                raised.state = AlarmState.unacknowledged  # a higher priority annunciates again
                raised.acked_by = raised.ack_comment = raised.acked_at = None
            changes.append(
                (
                    raised,
                    _audit(s, raised, "engine", "system", "escalate" if escalated else "update", before, ev["message"]),
                )
            )
            continue
        changes.append(_return_to_normal(s, raised, ev["cycle"], "engine", None))
    return changes


def _return_to_normal(s: Session, alarm: AlarmRow, cycle: int | None, actor: str, comment: str | None) -> Change:
    before = alarm.state
    alarm.active = False
    alarm.cleared_cycle = cycle
    alarm.state = RETURN_TO_NORMAL.get(before, before)
    return alarm, _audit(s, alarm, actor, "system", "return_to_normal", before, comment)


def end_run(s: Session, run_id: int, cycle: int | None, why: str) -> list[Change]:
    """A run ended (finished, stopped, failed): its active alarms return to normal (an
    unacknowledged one still waits for its acknowledgement, as ISA-18.2 asks)."""
    rows = s.scalars(select(AlarmRow).where(AlarmRow.run_id == run_id, AlarmRow.active.is_(True)))
    return [_return_to_normal(s, a, cycle, "engine", why) for a in rows]


def acknowledge(s: Session, alarm: AlarmRow, operator: str, role: str, comment: str | None) -> AuditRow | None:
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
    due = [
        a
        for a in s.scalars(select(AlarmRow).where(AlarmRow.state == AlarmState.shelved))
        if a.shelved_until is not None and _aware(a.shelved_until) <= now
    ]
    return [(a, unshelve(s, a, "system", "system", "shelve expired")) for a in due]


#: an operator action: (session, alarm, *arguments) -> its audit entry, or None when nothing changed
Action = Callable[..., AuditRow | None]
#: the statuses of a run that has ended (its alarms' conditions can no longer hold)
ENDED = (RunStatus.finished, RunStatus.stopped, RunStatus.failed)


def _publish(
    broadcaster: Broadcaster, run_msgs: list[tuple[int, dict[str, Any]]], stream_msgs: list[dict[str, Any]]
) -> None:
    for run_id, msg in run_msgs:
        broadcaster.publish(f"run:{run_id}", msg)
    for msg in stream_msgs:
        broadcaster.publish("alarms", msg)


def close_ended_runs(db: Database, broadcaster: Broadcaster, run_id: int | None = None) -> int:
    """Return to normal the active alarms of ended runs (of ``run_id`` only, if given): a run that
    finished, stopped or failed has no condition left. Returns how many alarms changed.

    For one run (it just ended) the changes go on its stream too; for all (at start, alarms that
    runs ended with before this rule existed) only on the alarm stream, so the ended runs' streams
    and their ``last_seq`` are left as they were."""
    with db.write_lock, db.sessions.begin() as s:
        q = (
            select(AlarmRow)
            .join(RunRow, RunRow.id == AlarmRow.run_id)
            .where(AlarmRow.active.is_(True), RunRow.status.in_([st.value for st in ENDED]))
        )
        if run_id is not None:
            q = q.where(AlarmRow.run_id == run_id)
        changes = []
        for alarm in s.scalars(q):
            run = s.get_one(RunRow, alarm.run_id)
            changes.append(_return_to_normal(s, alarm, run.cycles or None, "engine", f"run {run.status}"))
        run_msgs = (
            []
            if run_id is None
            else [(a.run_id, append_message(s, locked_run(s, a.run_id), alarm_change(a, e))) for a, e in changes]
        )
        stream_msgs = [alarm_message(a, e) for a, e in changes]
    _publish(broadcaster, run_msgs, stream_msgs)
    return len(changes)


class AlarmService:
    """Operator actions on alarms; each commits the transition and its audit entry, then
    broadcasts it on the alarm stream and on the run's stream."""

    def __init__(self, db: Database, broadcaster: Broadcaster) -> None:
        self.db, self.broadcaster = db, broadcaster

    def find(
        self,
        run_id: int | None = None,
        state: AlarmState | None = None,
        priority: Priority | None = None,
        active_only: bool = False,
    ) -> list[AlarmRow]:
        """By priority, unacknowledged first within a priority, then newest first (ISA-101's alarm
        summary: an acknowledged critical alarm stays above an unacknowledged medium one)."""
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
        return sorted(rows, key=lambda a: (PRIORITY_ORDER.get(a.priority, 9), ATTENTION_ORDER[a.state], -a.id))

    def get(self, alarm_id: int) -> AlarmRow | None:
        with self.db.sessions() as s:
            return s.get(AlarmRow, alarm_id)

    def audit(
        self, alarm_id: int | None = None, run_id: int | None = None, after: int = 0, limit: int = 1000
    ) -> list[AuditRow]:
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

    def act_many(self, alarm_ids: list[int], action: Action, *args: Any) -> list[AlarmRow]:
        """Apply ``action`` to each alarm that exists and allows it, in one transaction (e.g.
        acknowledge every alarm the operator sees); returns the alarms that changed."""
        changed: list[AlarmRow] = []
        run_msgs: list[tuple[int, dict[str, Any]]] = []
        stream_msgs: list[dict[str, Any]] = []
        with self.db.write_lock, self.db.sessions.begin() as s:
            for alarm_id in dict.fromkeys(alarm_ids):
                alarm = s.get(AlarmRow, alarm_id)
                if alarm is None:
                    continue
                try:
                    entry = action(s, alarm, *args)
                except IllegalTransition:
                    continue
                if entry is None:
                    continue
                changed.append(alarm)
                run_msgs.append(
                    (alarm.run_id, append_message(s, locked_run(s, alarm.run_id), alarm_change(alarm, entry)))
                )
                stream_msgs.append(alarm_message(alarm, entry))
        _publish(self.broadcaster, run_msgs, stream_msgs)
        return changed

    def close_ended_runs(self, run_id: int | None = None) -> int:
        return close_ended_runs(self.db, self.broadcaster, run_id)

    def expire(self) -> None:
        """Unshelve the alarms whose shelving expired (called on reads and by a periodic task)."""
        with self.db.sessions() as s:  # a cheap read first: most calls have nothing to do
            due = s.scalar(
                select(AlarmRow.id).where(AlarmRow.state == AlarmState.shelved, AlarmRow.shelved_until <= _now())
            )
        if due is None:
            return
        with self.db.write_lock, self.db.sessions.begin() as s:
            done = expire_shelves(s)
            msgs = [alarm_message(a, e) for a, e in done]
        for m in msgs:
            self.broadcaster.publish("alarms", m)
