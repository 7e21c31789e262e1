"""Runs: create, control, read, and the advisory input of an external plant."""

import json
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from pydantic import TypeAdapter

from idopt.api.config import Role
from idopt.api.db import RunAuditRow, RunRow
from idopt.api.deps import Engineer, Operator, Runs, Viewer
from idopt.api.http_errors import RESPONSES
from idopt.api.schemas import Observation, Retract, RetractOut, RunAuditOut, RunCreate, RunOut, RunUpdate
from idopt.api.services.lifecycle import RunAction
from idopt.api.services.runs import RunService
from idopt.api.states import RunStatus
from idopt.cases import get_case_class
from idopt.engine.record import CycleRecord, RunSummary
from idopt.engine.summary import summarize

router = APIRouter(prefix="/api/runs", tags=["runs"])
RunId = Annotated[int, Path(ge=1, le=2**62)]
#: most cycle records of one page of GET /cycles
MAX_PAGE = 5000
CYCLES = TypeAdapter(list[CycleRecord])


def out(runs: RunService, row: RunRow, with_info: bool = False) -> dict[str, Any]:
    data = runs.view(row)
    if with_info:
        data["info"] = runs.info(row)
    return data


def json_response(data: Any, headers: dict[str, str] | None = None) -> Response:
    """JSON already encoded (in the worker thread that built ``data``, not in the event loop)."""
    return Response(json.dumps(data, separators=(",", ":")), media_type="application/json", headers=headers)


@router.get("", response_model=list[RunOut], summary="Runs, optionally by status or comparison group")
def list_runs(
    runs: Runs,
    _: Viewer,
    status_: Annotated[RunStatus | None, Query(alias="status")] = None,
    group_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
) -> Response:
    return json_response([out(runs, r) for r in runs.find(status_, group_id)])


@router.post(
    "",
    status_code=201,
    response_model=RunOut,
    responses=RESPONSES,
    summary="Create a run from a scenario: created waiting for start (start: true starts it at once)",
)
async def create_run(spec: RunCreate, runs: Runs, who: Operator) -> dict[str, Any]:
    if (spec.scenario_text is not None or spec.advisory or spec.plant is not None) and who.role < Role.engineer:
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            "inline scenarios, advisory runs and runs of a plant over OPC UA need the engineer role",
        )
    row = await run_in_threadpool(runs.create, spec, None, who)
    return await run_in_threadpool(out, runs, row, True)


@router.get("/{run_id}", response_model=RunOut, responses=RESPONSES, summary="A run, with its case facts")
def get_run(run_id: RunId, runs: Runs, _: Viewer) -> Response:
    return json_response(out(runs, runs.get(run_id), with_info=True))


@router.patch("/{run_id}", response_model=RunOut, responses=RESPONSES, summary="Change the pace of a run")
def update_run(run_id: RunId, change: RunUpdate, runs: Runs, _: Operator) -> dict[str, Any]:
    return out(runs, runs.set_pace(run_id, change.new_pace))


@router.get(
    "/{run_id}/cycles",
    response_model=list[CycleRecord],
    responses=RESPONSES,
    summary='Committed cycle records (full), a page at a time: a `Link: <…>; rel="next"` header names the next page',
)
def cycles(
    request: Request,
    run_id: RunId,
    runs: Runs,
    _: Viewer,
    first: Annotated[int, Query(ge=1, le=10**7)] = 1,
    last: Annotated[int | None, Query(ge=1, le=10**7)] = None,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE, description="records per page")] = 1000,
) -> Response:
    records = runs.records(run_id, first, last, limit + 1)
    headers = {}
    if len(records) > limit:
        records = records[:limit]
        following = records[-1]["cycle"] + 1
        url = request.url.include_query_params(first=following, limit=limit)
        headers["Link"] = f'<{url.path}?{url.query}>; rel="next"'
    # as the response model says (records stored by older versions get the fields added since),
    # validated and encoded here, in the worker thread
    return Response(CYCLES.dump_json(CYCLES.validate_python(records)), media_type="application/json", headers=headers)


@router.get(
    "/{run_id}/summary",
    response_model=RunSummary,
    responses=RESPONSES,
    summary="Identification per phase, economics, failures",
)
def summary(run_id: RunId, runs: Runs, _: Viewer) -> Response:
    sc = runs.scenario_of(runs.get(run_id))
    case = get_case_class(sc.case).from_parameters(sc.plant)
    records = [CycleRecord.model_validate(r) for r in runs.records(run_id)]
    return Response(
        RunSummary.model_validate(summarize(case, records, list(case.model_names)).to_json()).model_dump_json(),
        media_type="application/json",
    )


@router.get(
    "/{run_id}/audit",
    response_model=list[RunAuditOut],
    responses=RESPONSES,
    summary="Who did what to the run: control actions, retracted observations",
)
def audit(
    run_id: RunId,
    runs: Runs,
    _: Viewer,
    after: Annotated[int, Query(ge=0, le=2**62)] = 0,
    limit: Annotated[int, Query(ge=1, le=10000)] = 1000,
) -> list[RunAuditRow]:
    return runs.audit(run_id, after, limit)


@router.post(
    "/{run_id}/observations",
    responses=RESPONSES,
    summary="Advisory mode: one cycle's observation of the external plant; returns the advice "
    "(an implausible one is a 422 naming each field, with an alarm)",
)
async def observe(run_id: RunId, observation: Observation, runs: Runs, who: Engineer) -> dict[str, Any]:
    return await run_in_threadpool(runs.observe, run_id, observation, who)


@router.post(
    "/{run_id}/observations/{cycle}/retract",
    response_model=RetractOut,
    responses=RESPONSES,
    summary="Advisory mode: withdraw a cycle's observation; that cycle and every later one are re-run "
    "without it (audited)",
)
async def retract(
    run_id: RunId, cycle: Annotated[int, Path(ge=1, le=10**7)], body: Retract, runs: Runs, who: Engineer
) -> dict[str, Any]:
    return await run_in_threadpool(runs.retract, run_id, cycle, who, body.comment)


@router.post(
    "/{run_id}/{action}",
    response_model=RunOut,
    responses=RESPONSES,
    summary="start, pause, resume, step (one cycle) or stop",
)
def control(run_id: RunId, action: RunAction, runs: Runs, who: Operator) -> dict[str, Any]:
    return out(runs, runs.control(run_id, action, who))
