"""Alarms (ISA-18.2 life cycle): list, acknowledge, shelve, unshelve, audit trail."""

from datetime import UTC, datetime, timedelta
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query

from idopt.api.db import AlarmRow, AuditRow
from idopt.api.deps import Alarms, Operator, Viewer, actor
from idopt.api.http_errors import RESPONSES
from idopt.api.schemas import Acknowledge, AcknowledgeMany, AlarmOut, AuditOut, Shelve, Unshelve
from idopt.api.services import alarms as rules
from idopt.api.services.alarms import AlarmService
from idopt.api.states import AlarmState, Priority
from idopt.errors import NotFound

router = APIRouter(prefix="/api/alarms", tags=["alarms"])
AlarmId = Annotated[int, Path(ge=1, le=2**62)]


def _act(alarms: AlarmService, alarm_id: int, action: rules.Action, *args: Any) -> dict[str, Any]:
    alarm, _ = alarms.act(alarm_id, action, *args)  # an illegal transition is a Conflict: 409
    if alarm is None:
        raise NotFound(f"alarm {alarm_id} not found")
    return AlarmOut.model_validate(alarm).model_dump()


@router.get(
    "",
    response_model=list[AlarmOut],
    summary="Alarms by priority, unacknowledged first within one (filter by run, state, priority)",
)
def list_alarms(
    alarms: Alarms,
    _: Viewer,
    run_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    state: AlarmState | None = None,
    priority: Priority | None = None,
    active: bool = False,
) -> list[AlarmRow]:
    return alarms.find(run_id, state, priority, active_only=active)


@router.get("/audit", response_model=list[AuditOut], summary="The append-only audit trail")
def audit(
    alarms: Alarms,
    _: Viewer,
    alarm_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    run_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    after: Annotated[int, Query(ge=0, le=2**62)] = 0,
    limit: Annotated[int, Query(ge=1, le=10000)] = 1000,
) -> list[AuditRow]:
    return alarms.audit(alarm_id, run_id, after, limit)


@router.post(
    "/acknowledge",
    response_model=list[AlarmOut],
    responses=RESPONSES,
    summary="Acknowledge the listed alarms (those the operator sees); returns the ones that changed",
)
def acknowledge_many(body: AcknowledgeMany, alarms: Alarms, who: Operator) -> list[dict[str, Any]]:
    changed = alarms.act_many(body.ids, rules.acknowledge, actor(who, body.operator), who.role.name, body.comment)
    return [AlarmOut.model_validate(a).model_dump() for a in changed]


@router.get("/{alarm_id}", response_model=AlarmOut, responses=RESPONSES)
def get_alarm(alarm_id: AlarmId, alarms: Alarms, _: Viewer) -> AlarmRow:
    alarm = alarms.get(alarm_id)
    if alarm is None:
        raise NotFound(f"alarm {alarm_id} not found")
    return alarm


@router.post(
    "/{alarm_id}/acknowledge",
    response_model=AlarmOut,
    responses=RESPONSES,
    summary="Acknowledge (comment optional; acknowledging twice changes nothing)",
)
def acknowledge(alarm_id: AlarmId, body: Acknowledge, alarms: Alarms, who: Operator) -> dict[str, Any]:
    return _act(alarms, alarm_id, rules.acknowledge, actor(who, body.operator), who.role.name, body.comment)


@router.post(
    "/{alarm_id}/shelve",
    response_model=AlarmOut,
    responses=RESPONSES,
    summary="Shelve until an expiry; it annunciates again after it",
)
def shelve(alarm_id: AlarmId, body: Shelve, alarms: Alarms, who: Operator) -> dict[str, Any]:
    until = datetime.now(UTC) + timedelta(minutes=body.minutes)
    return _act(alarms, alarm_id, rules.shelve, actor(who, body.operator), who.role.name, body.comment, until)


@router.post("/{alarm_id}/unshelve", response_model=AlarmOut, responses=RESPONSES)
def unshelve(alarm_id: AlarmId, body: Unshelve, alarms: Alarms, who: Operator) -> dict[str, Any]:
    return _act(alarms, alarm_id, rules.unshelve, actor(who, body.operator), who.role.name, body.comment)
