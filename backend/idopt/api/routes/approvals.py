"""Approvals of a supervised run's setpoint changes: the pending recommendation beside the current
setpoints, approve or reject it, and the setpoint audit trail."""

from typing import Annotated

from fastapi import APIRouter, Path, Query

from idopt.api.db import ApprovalRow, SetpointAuditRow
from idopt.api.deps import Approvals, Operator, Runs, Viewer, actor
from idopt.api.http_errors import RESPONSES
from idopt.api.schemas import ApprovalOut, Approve, Reject, SetpointAuditOut
from idopt.api.states import ApprovalStatus

router = APIRouter(tags=["approvals"])
Id = Annotated[int, Path(ge=1, le=2**62)]


@router.get(
    "/api/runs/{run_id}/approvals",
    response_model=list[ApprovalOut],
    responses=RESPONSES,
    summary="A supervised run's recommended setpoint changes, newest first (status=pending: the open one)",
)
def run_approvals(
    run_id: Id,
    runs: Runs,
    approvals: Approvals,
    _: Viewer,
    status: ApprovalStatus | None = None,
    limit: Annotated[int, Query(ge=1, le=10000)] = 100,
) -> list[ApprovalRow]:
    runs.get(run_id)  # 404 for a run that does not exist
    return approvals.find(run_id, status, limit)


@router.get(
    "/api/approvals/audit",
    response_model=list[SetpointAuditOut],
    summary="The append-only setpoint audit trail: proposals, decisions (who, role), writes",
)
def setpoint_audit(
    approvals: Approvals,
    _: Viewer,
    run_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    approval_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    after: Annotated[int, Query(ge=0, le=2**62)] = 0,
    limit: Annotated[int, Query(ge=1, le=10000)] = 1000,
) -> list[SetpointAuditRow]:
    return approvals.audit(run_id, approval_id, after, limit)


@router.get("/api/approvals/{approval_id}", response_model=ApprovalOut, responses=RESPONSES)
def get_approval(approval_id: Id, approvals: Approvals, _: Viewer) -> ApprovalRow:
    return approvals.get(approval_id)


@router.post(
    "/api/approvals/{approval_id}/approve",
    response_model=ApprovalOut,
    responses=RESPONSES,
    summary="Approve: the proposed setpoints (the recommendation within the limits) are written",
)
def approve(approval_id: Id, body: Approve, approvals: Approvals, who: Operator) -> ApprovalRow:
    return approvals.decide(approval_id, True, actor(who, body.operator), who.role.name, body.comment)


@router.post(
    "/api/approvals/{approval_id}/reject",
    response_model=ApprovalOut,
    responses=RESPONSES,
    summary="Reject (a comment is required): nothing is written, the setpoints are held",
)
def reject(approval_id: Id, body: Reject, approvals: Approvals, who: Operator) -> ApprovalRow:
    return approvals.decide(approval_id, False, actor(who, body.operator), who.role.name, body.comment)
