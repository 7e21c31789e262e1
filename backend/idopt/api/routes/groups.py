"""Comparison groups: baseline, ECM and JSDR on the same scenario and noise."""

from typing import Annotated, Any

from fastapi import APIRouter, Path, Response
from fastapi.concurrency import run_in_threadpool

from idopt.api.db import GroupRow, RunRow
from idopt.api.deps import Operator, Runs, Viewer
from idopt.api.http_errors import RESPONSES
from idopt.api.routes.runs import json_response, out
from idopt.api.schemas import GroupCreate, GroupOut
from idopt.api.services.lifecycle import RunAction
from idopt.api.services.runs import RunService
from idopt.errors import Conflict

router = APIRouter(prefix="/api/groups", tags=["runs"])
GroupId = Annotated[int, Path(ge=1, le=2**62)]


def group_out(runs: RunService, group: GroupRow, rows: list[RunRow]) -> dict[str, Any]:
    return {
        "id": group.id,
        "scenario": group.scenario,
        "seed": group.seed,
        "runs": [out(runs, r, with_info=True) for r in rows],
    }


@router.post(
    "",
    status_code=201,
    response_model=GroupOut,
    responses=RESPONSES,
    summary="Start baseline, ECM and JSDR side by side on one scenario and seed",
)
async def create_group(spec: GroupCreate, runs: Runs, who: Operator) -> dict[str, Any]:
    group, rows = await run_in_threadpool(runs.create_group, spec, who)
    return await run_in_threadpool(group_out, runs, group, rows)


@router.get("", response_model=list[GroupOut], summary="Every comparison group with its runs")
def list_groups(runs: Runs, _: Viewer) -> Response:
    return json_response([group_out(runs, g, rows) for g, rows in runs.groups()])


@router.get("/{group_id}", response_model=GroupOut, responses=RESPONSES, summary="A comparison group")
def get_group(group_id: GroupId, runs: Runs, _: Viewer) -> Response:
    return json_response(group_out(runs, *runs.group(group_id)))


@router.post(
    "/{group_id}/{action}",
    response_model=GroupOut,
    responses=RESPONSES,
    summary="Control every run of a group (runs for which the action does not apply are left)",
)
def control_group(group_id: GroupId, action: RunAction, runs: Runs, who: Operator) -> Response:
    rows = runs.group(group_id)[1]
    applied = 0
    for row in rows:
        try:
            runs.control(row.id, action, who)
            applied += 1
        except Conflict:
            continue
    if not applied:
        raise Conflict(f"cannot {action} any run of group {group_id}")
    return json_response(group_out(runs, *runs.group(group_id)))
