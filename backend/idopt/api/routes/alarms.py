"""Alarms (ISA-18.2 life cycle): list, acknowledge, shelve, unshelve, audit trail."""

from datetime import UTC, datetime, timedelta
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query, status

from idopt.api.deps import Alarms, Operator, Viewer
from idopt.api.schemas import Acknowledge, AlarmOut, AuditOut, ErrorOut, Shelve, Unshelve
from idopt.api.services import alarms as rules

router = APIRouter(prefix="/api/alarms", tags=["alarms"])
ERRORS = {404: {"model": ErrorOut}, 409: {"model": ErrorOut}, 422: {"model": ErrorOut}}
AlarmId = Annotated[int, Path(ge=1, le=2**62)]
State = Literal["unacknowledged", "acknowledged", "rtn_unacknowledged", "shelved", "suppressed", "normal"]
Priority = Literal["low", "medium", "high", "critical"]


def _act(alarms, alarm_id: int, action, *args) -> dict:
    try:
        alarm, _ = alarms.act(alarm_id, action, *args)
    except rules.IllegalTransition as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    if alarm is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"alarm {alarm_id} not found")
    return AlarmOut.model_validate(alarm).model_dump()


@router.get("", response_model=list[AlarmOut],
            summary="Alarms, unacknowledged first, then by priority (filter by run, state, priority)")
def list_alarms(alarms: Alarms, _: Viewer, run_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
                state: State | None = None, priority: Priority | None = None, active: bool = False):
    return alarms.list(run_id, state, priority, active_only=active)


@router.get("/audit", response_model=list[AuditOut], summary="The append-only audit trail")
def audit(alarms: Alarms, _: Viewer, alarm_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
          run_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
          after: Annotated[int, Query(ge=0, le=2**62)] = 0, limit: Annotated[int, Query(ge=1, le=10000)] = 1000):
    return alarms.audit(alarm_id, run_id, after, limit)


@router.get("/{alarm_id}", response_model=AlarmOut, responses=ERRORS)
def get_alarm(alarm_id: AlarmId, alarms: Alarms, _: Viewer):
    alarm = alarms.get(alarm_id)
    if alarm is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"alarm {alarm_id} not found")
    return alarm


@router.post("/{alarm_id}/acknowledge", response_model=AlarmOut, responses=ERRORS,
             summary="Acknowledge (operator name and comment required; acknowledging twice changes nothing)")
def acknowledge(alarm_id: AlarmId, body: Acknowledge, alarms: Alarms, who: Operator):
    return _act(alarms, alarm_id, rules.acknowledge, body.operator, who.name, body.comment)


@router.post("/{alarm_id}/shelve", response_model=AlarmOut, responses=ERRORS,
             summary="Shelve until an expiry; it annunciates again after it")
def shelve(alarm_id: AlarmId, body: Shelve, alarms: Alarms, who: Operator):
    until = datetime.now(UTC) + timedelta(minutes=body.minutes)
    return _act(alarms, alarm_id, rules.shelve, body.operator, who.name, body.comment, until)


@router.post("/{alarm_id}/unshelve", response_model=AlarmOut, responses=ERRORS)
def unshelve(alarm_id: AlarmId, body: Unshelve, alarms: Alarms, who: Operator):
    return _act(alarms, alarm_id, rules.unshelve, body.operator, who.name, body.comment)
