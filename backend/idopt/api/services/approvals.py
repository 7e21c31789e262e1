"""Approvals of a supervised run's setpoint changes: each cycle's recommendation is proposed with
the setpoints the plant holds and what the limits allow; an operator approves or rejects it; the
run writes an approved change and records the write. Every step is appended to the setpoint
audit trail (who, role, when, the values) and sent on the run's stream.

::

    pending  --approve--> approved --written--> written
       |                     `------failed----> failed   (the plant refused, or was not reached)
       |--reject--> rejected
       `--expire--> expired   (the plant reached its next steady state first, or the run ended)
    approved --expire--> expired
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from idopt.api import schemas
from idopt.api.db import ApprovalRow, Database, SetpointAuditRow
from idopt.api.services.repository import append_message, locked_run
from idopt.api.services.stream import Broadcaster
from idopt.api.states import ApprovalStatus
from idopt.errors import Conflict, NotFound

#: the statuses each transition is allowed from, and the audit action it writes
TRANSITIONS: dict[ApprovalStatus, tuple[frozenset[ApprovalStatus], str]] = {
    ApprovalStatus.approved: (frozenset({ApprovalStatus.pending}), "approved"),
    ApprovalStatus.rejected: (frozenset({ApprovalStatus.pending}), "rejected"),
    ApprovalStatus.written: (frozenset({ApprovalStatus.approved}), "written"),
    ApprovalStatus.failed: (frozenset({ApprovalStatus.approved}), "write_failed"),
    ApprovalStatus.expired: (frozenset({ApprovalStatus.pending, ApprovalStatus.approved}), "expired"),
}
OPEN = frozenset({ApprovalStatus.pending, ApprovalStatus.approved})
#: an approval and the audit entry of its change
Change = tuple[ApprovalRow, SetpointAuditRow]


class IllegalDecision(Conflict):
    """A decision the approval's status does not allow (HTTP 409)."""


def approval_out(row: ApprovalRow) -> dict[str, Any]:
    return schemas.ApprovalOut.model_validate(row).model_dump(mode="json")


def audit_out(row: SetpointAuditRow) -> dict[str, Any]:
    return schemas.SetpointAuditOut.model_validate(row).model_dump(mode="json")


class ApprovalService:
    """Approvals in the database; ``on_decided(run_id)`` is called after an operator's decision
    (the run's worker waits for it)."""

    def __init__(self, db: Database, broadcaster: Broadcaster, on_decided: Callable[[int], None] | None = None) -> None:
        self.db, self.broadcaster, self.on_decided = db, broadcaster, on_decided
        self._lock = threading.Lock()

    # --- reading -----------------------------------------------------------------------------------
    def get(self, approval_id: int) -> ApprovalRow:
        with self.db.sessions() as s:
            row = s.get(ApprovalRow, approval_id)
        if row is None:
            raise NotFound(f"approval {approval_id} not found")
        return row

    def find(self, run_id: int, status: ApprovalStatus | None = None, limit: int = 100) -> list[ApprovalRow]:
        """The run's approvals, newest first."""
        with self.db.sessions() as s:
            q = select(ApprovalRow).where(ApprovalRow.run_id == run_id)
            if status is not None:
                q = q.where(ApprovalRow.status == status)
            return list(s.scalars(q.order_by(ApprovalRow.id.desc()).limit(limit)))

    def latest(self, run_id: int, cycle: int) -> ApprovalRow | None:
        """The newest approval of the recommendation of ``cycle``."""
        with self.db.sessions() as s:
            return s.scalar(
                select(ApprovalRow)
                .where(ApprovalRow.run_id == run_id, ApprovalRow.cycle == cycle)
                .order_by(ApprovalRow.id.desc())
                .limit(1)
            )

    def audit(
        self, run_id: int | None = None, approval_id: int | None = None, after: int = 0, limit: int = 1000
    ) -> list[SetpointAuditRow]:
        with self.db.sessions() as s:
            q = select(SetpointAuditRow).where(SetpointAuditRow.id > after)
            if run_id is not None:
                q = q.where(SetpointAuditRow.run_id == run_id)
            if approval_id is not None:
                q = q.where(SetpointAuditRow.approval_id == approval_id)
            return list(s.scalars(q.order_by(SetpointAuditRow.id).limit(limit)))

    # --- the run's worker ----------------------------------------------------------------------------
    def propose(
        self,
        run_id: int,
        cycle: int,
        recommended: dict[str, float],
        current: dict[str, float],
        proposed: dict[str, float],
        limited_by: dict[str, str],
    ) -> ApprovalRow:
        """A new pending approval (an open one of the run expires: only the newest counts)."""

        def add(s: Session) -> tuple[ApprovalRow, list[Change]]:
            changes = [
                (
                    old,
                    self._transition(
                        s,
                        old,
                        ApprovalStatus.expired,
                        "engine",
                        "system",
                        {},
                        "superseded by the recommendation of a later cycle",
                    ),
                )
                for old in s.scalars(
                    select(ApprovalRow).where(ApprovalRow.run_id == run_id, ApprovalRow.status.in_(OPEN))
                )
            ]
            row = ApprovalRow(
                run_id=run_id,
                cycle=cycle,
                status=ApprovalStatus.pending,
                recommended=recommended,
                current=current,
                proposed=proposed,
                limited_by=limited_by,
            )
            s.add(row)
            s.flush()
            changes.append(
                (
                    row,
                    self._entry(
                        s,
                        row,
                        "proposed",
                        "engine",
                        "system",
                        {
                            "recommended": recommended,
                            "current": current,
                            "proposed": proposed,
                            "limited_by": limited_by,
                        },
                        None,
                    ),
                )
            )
            return row, changes

        return self._change(run_id, add)

    def written(self, approval_id: int, written: dict[str, float], before: dict[str, float]) -> ApprovalRow:
        def change(s: Session, row: ApprovalRow) -> list[SetpointAuditRow]:
            row.written, row.written_at = written, datetime.now(UTC)
            return [
                self._transition(
                    s,
                    row,
                    ApprovalStatus.written,
                    "engine",
                    "system",
                    {"written": written, "before": before},
                    f"approved by {row.decided_by} ({row.decided_role})",
                )
            ]

        return self._on(approval_id, change)

    def failed(self, approval_id: int, message: str) -> ApprovalRow:
        def change(s: Session, row: ApprovalRow) -> list[SetpointAuditRow]:
            row.message = message
            return [
                self._transition(s, row, ApprovalStatus.failed, "engine", "system", {"proposed": row.proposed}, message)
            ]

        return self._on(approval_id, change)

    def expire(self, approval_id: int, reason: str) -> ApprovalRow:
        def change(s: Session, row: ApprovalRow) -> list[SetpointAuditRow]:
            row.message = reason
            return [self._transition(s, row, ApprovalStatus.expired, "engine", "system", {}, reason)]

        return self._on(approval_id, change)

    def expire_open(self, run_id: int, reason: str) -> None:
        """Every open approval of a run expires (the run ended)."""
        for row in self.find(run_id):
            if row.status in OPEN:
                with contextlib.suppress(IllegalDecision):  # decided meanwhile
                    self.expire(row.id, reason)

    # --- operators ---------------------------------------------------------------------------------------
    def decide(self, approval_id: int, approve: bool, operator: str, role: str, comment: str | None) -> ApprovalRow:
        """Approve (the proposed values will be written) or reject (the setpoints are held)."""
        status = ApprovalStatus.approved if approve else ApprovalStatus.rejected

        def change(s: Session, row: ApprovalRow) -> list[SetpointAuditRow]:
            row.decided_by, row.decided_role, row.decided_at, row.comment = operator, role, datetime.now(UTC), comment
            return [
                self._transition(
                    s, row, status, operator, role, {"proposed": row.proposed, "current": row.current}, comment
                )
            ]

        row = self._on(approval_id, change)
        if self.on_decided is not None:
            self.on_decided(row.run_id)
        return row

    # --- transitions -------------------------------------------------------------------------------------
    def _transition(
        self,
        s: Session,
        row: ApprovalRow,
        to: ApprovalStatus,
        actor: str,
        role: str,
        values: dict[str, Any],
        comment: str | None,
    ) -> SetpointAuditRow:
        allowed, action = TRANSITIONS[to]
        if row.status not in allowed:
            verb = {"approved": "approve", "rejected": "reject"}.get(to.value, f"mark {to.value}")
            raise IllegalDecision(f"cannot {verb} approval {row.id}: it is {row.status}")
        row.status = to
        return self._entry(s, row, action, actor, role, values, comment)

    @staticmethod
    def _entry(
        s: Session, row: ApprovalRow, action: str, actor: str, role: str, values: dict[str, Any], comment: str | None
    ) -> SetpointAuditRow:
        entry = SetpointAuditRow(
            run_id=row.run_id,
            approval_id=row.id,
            cycle=row.cycle,
            action=action,
            actor=actor,
            role=role,
            values=values,
            comment=comment,
            at=datetime.now(UTC),
        )
        s.add(entry)
        s.flush()
        return entry

    def _on(self, approval_id: int, change: Callable[[Session, ApprovalRow], list[SetpointAuditRow]]) -> ApprovalRow:
        run_id = self.get(approval_id).run_id

        def apply(s: Session) -> tuple[ApprovalRow, list[Change]]:
            row = s.get(ApprovalRow, approval_id, with_for_update=True)
            assert row is not None
            return row, [(row, e) for e in change(s, row)]

        return self._change(run_id, apply)

    def _change(self, run_id: int, apply: Callable[[Session], tuple[ApprovalRow, list[Change]]]) -> ApprovalRow:
        """Apply a change in one transaction with its stream messages; broadcast after the commit."""
        with self._lock, self.db.write_lock, self.db.sessions.begin() as s:
            run = locked_run(s, run_id)
            row, changes = apply(s)
            messages = [
                append_message(s, run, {"type": "approval", "approval": approval_out(a), "audit": audit_out(e)})
                for a, e in changes
            ]
        for m in messages:
            self.broadcaster.publish(f"run:{run_id}", m)
        return row


__all__ = ["TRANSITIONS", "ApprovalService", "IllegalDecision", "approval_out", "audit_out"]
