"""Data access for runs, their cycles and stream messages, and comparison groups (SQLAlchemy).

Reads open a session each; writes go through :meth:`RunRepository.transaction`, which holds the
database's single-writer lock, so that one cycle (record, engine state, alarm transitions,
stream message) is one transaction.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from idopt.api.db import AlarmRow, CycleRow, Database, GroupRow, MessageRow, ObservationRow, RunAuditRow, RunRow
from idopt.api.states import RunStatus
from idopt.errors import NotFound


def append_message(s: Session, row: RunRow, payload: dict[str, Any]) -> dict[str, Any]:
    """Number ``payload`` as the run's next stream message and store it with the transaction."""
    row.last_seq += 1
    msg = {"seq": row.last_seq, "run_id": row.id, **payload}
    s.add(MessageRow(run_id=row.id, seq=row.last_seq, payload=msg))
    return msg


def locked_run(s: Session, run_id: int) -> RunRow:
    """The run's row, locked for update in this transaction."""
    row = s.get(RunRow, run_id, with_for_update=True)
    if row is None:
        raise NotFound(f"run {run_id} not found")
    return row


class RunRepository:
    def __init__(self, db: Database) -> None:
        self.db = db

    @contextlib.contextmanager
    def transaction(self) -> Iterator[Session]:
        """One write transaction, committed at the end of the block (rolled back on an error)."""
        with self.db.write_lock, self.db.sessions.begin() as s:
            yield s

    # --- runs ----------------------------------------------------------------------------------
    def get(self, run_id: int) -> RunRow:
        with self.db.sessions() as s:
            row = s.get(RunRow, run_id)
        if row is None:
            raise NotFound(f"run {run_id} not found")
        return row

    def find(self, status: RunStatus | None = None, group_id: int | None = None) -> list[RunRow]:
        with self.db.sessions() as s:
            q = select(RunRow).order_by(RunRow.id)
            if status is not None:
                q = q.where(RunRow.status == status)
            if group_id is not None:
                q = q.where(RunRow.group_id == group_id)
            return list(s.scalars(q))

    def add(self, row: RunRow) -> RunRow:
        with self.transaction() as s:
            s.add(row)
        return row

    def set_pace(self, run_id: int, pace: float | None) -> RunRow:
        with self.transaction() as s:
            locked_run(s, run_id).pace = pace
        return self.get(run_id)

    def set_status(
        self, run_id: int, status: RunStatus, error: str | None = None, clear_error: bool = False
    ) -> dict[str, Any]:
        """Store the status (and the error, or clear the last one) with its stream message;
        returns the message."""
        with self.transaction() as s:
            row = locked_run(s, run_id)
            row.status = status
            if error is not None or clear_error:
                row.error = error
            return append_message(
                s, row, {"type": "status", "status": status.value, "cycles": row.cycles, "error": error}
            )

    # --- cycles and messages -------------------------------------------------------------------
    def records(
        self, run_id: int, first: int = 1, last: int | None = None, limit: int | None = None
    ) -> list[dict[str, Any]]:
        """The run's committed cycle records, ``first`` to ``last`` (at most ``limit`` of them)."""
        self.get(run_id)
        with self.db.sessions() as s:
            q = select(CycleRow.record).where(CycleRow.run_id == run_id, CycleRow.cycle >= first)
            if last is not None:
                q = q.where(CycleRow.cycle <= last)
            q = q.order_by(CycleRow.cycle)
            if limit is not None:
                q = q.limit(limit)
            return list(s.scalars(q))

    def last_state(self, run_id: int, after: int | None = None) -> dict[str, Any] | None:
        """The engine state after the run's last committed cycle (or after cycle ``after``); None
        before its first."""
        with self.db.sessions() as s:
            q = select(CycleRow.state).where(CycleRow.run_id == run_id)
            if after is not None:
                q = q.where(CycleRow.cycle <= after)
            return s.scalar(q.order_by(CycleRow.cycle.desc()).limit(1))

    @staticmethod
    def add_cycle(s: Session, run_id: int, record: dict[str, Any], state: dict[str, Any]) -> None:
        s.add(CycleRow(run_id=run_id, cycle=record["cycle"], record=record, state=state))

    @staticmethod
    def group_baseline_record(s: Session, group_id: int, cycle: int) -> dict[str, Any] | None:
        """The record of the group's baseline run at ``cycle``, once it has got there."""
        base = s.scalar(select(RunRow.id).where(RunRow.group_id == group_id, RunRow.algorithm == "baseline"))
        other = s.get(CycleRow, (base, cycle)) if base is not None else None
        return other.record if other is not None else None

    def messages_after(self, run_id: int, seq: int) -> list[dict[str, Any]]:
        with self.db.sessions() as s:
            q = select(MessageRow.payload).where(MessageRow.run_id == run_id, MessageRow.seq > seq)
            return list(s.scalars(q.order_by(MessageRow.seq)))

    def snapshot(self, run_id: int) -> tuple[int, list[dict[str, Any]], list[AlarmRow]]:
        """The run's last seq, cycle records and alarms, read in one transaction (consistent)."""
        with self.db.sessions() as s, s.begin():
            row = s.get(RunRow, run_id)
            if row is None:
                raise NotFound(f"run {run_id} not found")
            records = list(s.scalars(select(CycleRow.record).where(CycleRow.run_id == run_id).order_by(CycleRow.cycle)))
            alarms = list(s.scalars(select(AlarmRow).where(AlarmRow.run_id == run_id)))
            return row.last_seq, records, alarms

    # --- audit, observations, alarms -----------------------------------------------------------
    def add_run_audit(
        self, run_id: int, actor: str, role: str, action: str, cycle: int | None, comment: str | None
    ) -> None:
        with self.transaction() as s:
            s.add(RunAuditRow(run_id=run_id, actor=actor, role=role, action=action, cycle=cycle, comment=comment))

    def run_audit(self, run_id: int, after: int = 0, limit: int = 1000) -> list[RunAuditRow]:
        with self.db.sessions() as s:
            return list(
                s.scalars(
                    select(RunAuditRow)
                    .where(RunAuditRow.run_id == run_id, RunAuditRow.id > after)
                    .order_by(RunAuditRow.id)
                    .limit(limit)
                )
            )

    def observations(self, run_id: int, first: int = 1) -> list[ObservationRow]:
        """An advisory run's observations as received, from cycle ``first`` on."""
        with self.db.sessions() as s:
            return list(
                s.scalars(
                    select(ObservationRow)
                    .where(ObservationRow.run_id == run_id, ObservationRow.cycle >= first)
                    .order_by(ObservationRow.cycle)
                )
            )

    def alarm_ids(self, run_id: int) -> dict[int, bool]:
        """The engine's alarms of a run (by engine id) and whether each is active."""
        with self.db.sessions() as s:
            return dict(
                s.execute(
                    select(AlarmRow.engine_id, AlarmRow.active).where(AlarmRow.run_id == run_id, AlarmRow.engine_id > 0)
                ).all()
            )

    # --- groups --------------------------------------------------------------------------------
    def add_group(self, scenario: str, seed: int) -> GroupRow:
        with self.transaction() as s:
            group = GroupRow(scenario=scenario, seed=seed)
            s.add(group)
        return group

    def group(self, group_id: int) -> GroupRow:
        with self.db.sessions() as s:
            group = s.get(GroupRow, group_id)
        if group is None:
            raise NotFound(f"group {group_id} not found")
        return group

    def groups(self) -> list[GroupRow]:
        with self.db.sessions() as s:
            return list(s.scalars(select(GroupRow).order_by(GroupRow.id)))


__all__ = ["RunRepository", "append_message", "locked_run"]
