"""Alarms the service raises itself, beside the engine's: a worker process that died, a run a
crash interrupted, storage that failed a commit, a measurement refused as implausible.

They live in the alarms table and follow the same ISA-18.2 life cycle and audit trail as the
engine's, told apart by a negative ``engine_id`` (the engine numbers its own from 1) and by
their kinds below.
"""

from __future__ import annotations

from datetime import UTC, datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from idopt.api.db import AlarmRow, AuditRow
from idopt.api.services.alarms import RETURN_TO_NORMAL, Change
from idopt.api.states import AlarmState, Priority


class ServiceAlarm(StrEnum):
    worker_failed = "worker_failed"
    run_interrupted = "run_interrupted"
    storage_fault = "storage_fault"
    implausible_measurement = "implausible_measurement"


PRIORITY = {
    ServiceAlarm.worker_failed: Priority.high,
    ServiceAlarm.run_interrupted: Priority.medium,
    ServiceAlarm.storage_fault: Priority.high,
    ServiceAlarm.implausible_measurement: Priority.medium,
}
ACTOR = "service"


def _entry(s: Session, alarm: AlarmRow, action: str, before: AlarmState | None, comment: str | None) -> AuditRow:
    entry = AuditRow(
        actor=ACTOR,
        role="system",
        action=action,
        alarm_id=alarm.id,
        run_id=alarm.run_id,
        from_state=before,
        to_state=alarm.state,
        comment=comment,
        at=datetime.now(UTC),
    )
    s.add(entry)
    s.flush()
    return entry


def active(s: Session, run_id: int, kind: ServiceAlarm) -> AlarmRow | None:
    return s.scalar(
        select(AlarmRow).where(AlarmRow.run_id == run_id, AlarmRow.kind == kind.value, AlarmRow.active.is_(True))
    )


def raise_alarm(
    s: Session,
    run_id: int,
    kind: ServiceAlarm,
    message: str,
    cycle: int,
    values: dict[str, Any] | None = None,
    source: str = "service",
) -> list[Change]:
    """Raise ``kind`` on the run (nothing if it is active already); its (alarm, audit) pair."""
    if active(s, run_id, kind) is not None:
        return []
    lowest = s.scalar(select(func.min(AlarmRow.engine_id)).where(AlarmRow.run_id == run_id)) or 0
    alarm = AlarmRow(
        run_id=run_id,
        engine_id=min(lowest, 0) - 1,
        kind=kind.value,
        source=source,
        priority=PRIORITY[kind],
        state=AlarmState.unacknowledged,
        active=True,
        message=message,
        values=values or {},
        raised_cycle=cycle,
    )
    s.add(alarm)
    s.flush()
    return [(alarm, _entry(s, alarm, "activate", None, None))]


def clear_alarm(s: Session, run_id: int, kind: ServiceAlarm, cycle: int, comment: str | None = None) -> list[Change]:
    """Return the active ``kind`` of the run to normal (unacknowledged ones stay to be seen)."""
    alarm = active(s, run_id, kind)
    if alarm is None:
        return []
    before = alarm.state
    alarm.active, alarm.cleared_cycle = False, cycle
    alarm.state = RETURN_TO_NORMAL.get(before, before)
    return [(alarm, _entry(s, alarm, "return_to_normal", before, comment))]


def closed_alarm(
    s: Session, run_id: int, kind: ServiceAlarm, message: str, cycle: int, values: dict[str, Any] | None = None
) -> list[Change]:
    """An alarm of something that happened and is over (a crash, an outage now past): raised and
    returned to normal at once, so that it waits for an acknowledgement."""
    return raise_alarm(s, run_id, kind, message, cycle, values) + clear_alarm(s, run_id, kind, cycle)


__all__ = ["ServiceAlarm", "clear_alarm", "closed_alarm", "raise_alarm"]
