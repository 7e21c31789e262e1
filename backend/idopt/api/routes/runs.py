"""Runs: create, control, read, and the advisory input of an external plant."""

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Query, status
from fastapi.concurrency import run_in_threadpool

from idopt.api.config import Role
from idopt.api.db import RunRow
from idopt.api.deps import Engineer, Operator, Runs, Viewer
from idopt.api.http_errors import RESPONSES
from idopt.api.schemas import Observation, RunCreate, RunOut, RunUpdate
from idopt.api.services.lifecycle import RunAction
from idopt.api.services.runs import RunService
from idopt.api.states import RunStatus
from idopt.cases import get_case_class
from idopt.engine.record import CycleRecord, RunSummary
from idopt.engine.summary import summarize

router = APIRouter(prefix="/api/runs", tags=["runs"])
RunId = Annotated[int, Path(ge=1, le=2**62)]


def out(runs: RunService, row: RunRow, with_info: bool = False) -> dict[str, Any]:
    data = RunOut.model_validate(row, from_attributes=True).model_dump(mode="json")
    if with_info:
        data["info"] = runs.info(row)
    return data


@router.get("", response_model=list[RunOut], summary="Runs, optionally by status or comparison group")
def list_runs(runs: Runs, _: Viewer, status_: Annotated[RunStatus | None, Query(alias="status")] = None,
              group_id: Annotated[int | None, Query(ge=1, le=2**62)] = None) -> list[dict[str, Any]]:
    return [out(runs, r) for r in runs.find(status_, group_id)]


@router.post("", status_code=201, response_model=RunOut, responses=RESPONSES,
             summary="Create a run from a scenario: created waiting for start (start: true starts it at once)")
async def create_run(spec: RunCreate, runs: Runs, who: Operator) -> dict[str, Any]:
    if (spec.scenario_text is not None or spec.advisory or spec.plant is not None) and who.role < Role.engineer:
        raise HTTPException(status.HTTP_403_FORBIDDEN,
                            "inline scenarios, advisory runs and runs of a plant over OPC UA need the engineer role")
    row = await run_in_threadpool(runs.create, spec)
    return out(runs, row, with_info=True)


@router.get("/{run_id}", response_model=RunOut, responses=RESPONSES, summary="A run, with its case facts")
def get_run(run_id: RunId, runs: Runs, _: Viewer) -> dict[str, Any]:
    return out(runs, runs.get(run_id), with_info=True)


@router.patch("/{run_id}", response_model=RunOut, responses=RESPONSES, summary="Change the pace of a run")
def update_run(run_id: RunId, change: RunUpdate, runs: Runs, _: Operator) -> dict[str, Any]:
    return out(runs, runs.set_pace(run_id, change.new_pace))


@router.get("/{run_id}/cycles", response_model=list[CycleRecord], responses=RESPONSES,
            summary="Committed cycle records (full)")
def cycles(run_id: RunId, runs: Runs, _: Viewer, first: Annotated[int, Query(ge=1, le=10**7)] = 1,
           last: Annotated[int | None, Query(ge=1, le=10**7)] = None) -> list[dict[str, Any]]:
    return runs.records(run_id, first, last)


@router.get("/{run_id}/summary", response_model=RunSummary, responses=RESPONSES,
            summary="Identification per phase, economics, failures")
def summary(run_id: RunId, runs: Runs, _: Viewer) -> dict[str, Any]:
    sc = runs.scenario_of(runs.get(run_id))
    case = get_case_class(sc.case).from_parameters(sc.plant)
    records = [CycleRecord.model_validate(r) for r in runs.records(run_id)]
    return summarize(case, records, list(case.model_names)).to_json()


@router.post("/{run_id}/observations", responses=RESPONSES,
             summary="Advisory mode: one cycle's observation of the external plant; returns the advice")
async def observe(run_id: RunId, observation: Observation, runs: Runs, _: Engineer) -> dict[str, Any]:
    return await run_in_threadpool(runs.observe, run_id, observation)


@router.post("/{run_id}/{action}", response_model=RunOut, responses=RESPONSES,
             summary="start, pause, resume, step (one cycle) or stop")
def control(run_id: RunId, action: RunAction, runs: Runs, _: Operator) -> dict[str, Any]:
    return out(runs, runs.control(run_id, action))
