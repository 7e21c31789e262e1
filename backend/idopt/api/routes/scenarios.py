"""Scenarios: list, get, validate, upload."""

from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request, status
from fastapi.concurrency import run_in_threadpool

from idopt.api.deps import Engineer, Scenarios, Viewer
from idopt.api.http_errors import RESPONSES
from idopt.api.schemas import ErrorOut, ScenarioOut, ScenarioSummary, ValidationOut
from idopt.api.services.scenarios import scenario_problems
from idopt.scenario import ScenarioError
from idopt.scenario.loader import resolved_dict

router = APIRouter(prefix="/api/scenarios", tags=["scenarios"])

SCENARIO_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "a scenario as YAML (or JSON) text",
        "content": {
            "application/yaml": {
                "schema": {"type": "string"},
                "example": "name: my_cstr\ncase: cstr\nmethod: paper\nalgorithm: ecm\nseed: 4\n",
            },
            "application/json": {
                "schema": {"type": "object"},
                "example": {"name": "my_cstr", "case": "cstr", "method": "paper"},
            },
        },
    }
}
ERRORS: dict[int | str, dict[str, Any]] = {**RESPONSES, 413: {"model": ErrorOut}}


async def _text(request: Request) -> str:
    limit = request.app.state.settings.max_upload_bytes
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise HTTPException(status.HTTP_413_CONTENT_TOO_LARGE, f"a scenario is at most {limit} bytes")
    chunks, size = [], 0
    async for chunk in request.stream():
        chunks.append(chunk)
        size += len(chunk)
        if size > limit:
            raise HTTPException(status.HTTP_413_CONTENT_TOO_LARGE, f"a scenario is at most {limit} bytes")
    body = b"".join(chunks)
    try:
        return body.decode("utf-8")
    except UnicodeDecodeError:
        detail = [{"loc": ["body"], "msg": "the scenario must be UTF-8 text", "type": "value_error"}]
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail) from None


@router.get("", response_model=list[ScenarioSummary], summary="Built-in and uploaded scenarios")
def list_scenarios(scenarios: Scenarios, _: Viewer) -> list[dict[str, Any]]:
    return [scenarios.describe(src) for src in scenarios.names()]


@router.get("/{name}", response_model=ScenarioOut, responses=ERRORS, summary="One scenario, as text and resolved")
def get_scenario(name: str, scenarios: Scenarios, _: Viewer) -> dict[str, Any]:
    src = scenarios.get(name)  # 404 when there is none
    return {"text": src.text, "resolved": None, **scenarios.describe(src)}


@router.post(
    "/validate",
    response_model=ValidationOut,
    responses=ERRORS,
    openapi_extra=SCENARIO_BODY,
    summary="Validate a scenario without storing it; 422 names every bad field",
)
async def validate(request: Request, scenarios: Scenarios, _: Viewer) -> dict[str, Any]:
    text = await _text(request)
    try:  # parsing and validating is CPU work: off the event loop
        sc = await run_in_threadpool(scenarios.parse, text, "body")
    except ScenarioError as exc:
        raise scenario_problems(exc, ("body",)) from None
    return {"valid": True, "name": sc.name, "resolved": resolved_dict(sc)}


@router.post(
    "",
    status_code=201,
    response_model=ScenarioOut,
    responses=ERRORS,
    openapi_extra=SCENARIO_BODY,
    summary="Upload a scenario (engineer); nothing is stored from a rejected upload",
)
async def upload(
    request: Request,
    scenarios: Scenarios,
    _: Engineer,
    replace: bool = Query(default=False, description="overwrite an uploaded scenario of that name"),
) -> dict[str, Any]:
    text = await _text(request)
    try:
        src = await run_in_threadpool(scenarios.upload, text, replace)  # a name taken is a Conflict: 409
    except ScenarioError as exc:
        raise scenario_problems(exc, ("body",)) from None
    return {"text": src.text, "resolved": None, **await run_in_threadpool(scenarios.describe, src)}
