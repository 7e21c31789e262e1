"""Liveness and readiness."""

from datetime import UTC, datetime
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from idopt.api.db import Database, ProbeRow
from idopt.api.storage import check_directory, fault_text, quick_check, sqlite_path

router = APIRouter(tags=["operations"])


@router.get("/healthz", summary="Liveness: the process answers")
async def healthz() -> dict:
    return {"status": "ok"}


def _write_probe(db: Database) -> None:
    """A committed write of one row: the database takes writes (disk not full, not read-only)."""
    with db.write_lock, db.sessions.begin() as s:
        probe = s.get(ProbeRow, 1)
        if probe is None:
            s.add(ProbeRow(id=1, at=datetime.now(UTC)))
        else:
            probe.at = datetime.now(UTC)


@router.get(
    "/readyz",
    summary="Readiness: the database answers, takes writes and is intact; the scenarios "
    "are readable; no run waits for storage",
    responses={503: {"description": "not ready"}},
)
def readyz(request: Request) -> JSONResponse:
    state = request.app.state
    db: Database = state.db
    checks: dict[str, Any] = {}
    try:
        checks["database"] = "ok" if db.ping() else "failed"
    except Exception as exc:  # any database error means not ready
        checks["database"] = f"failed: {fault_text(exc)}"
    try:
        _write_probe(db)
        path = sqlite_path(db.url)
        if path is not None:
            check_directory(path.parent)
        checks["storage"] = "ok"
    except Exception as exc:
        checks["storage"] = f"not writable: {fault_text(exc)}"
        state.health.fault(exc)
    path = sqlite_path(db.url)
    if path is not None and state.health.suspect_damage:
        problems = quick_check(path)
        if problems == ["ok"]:
            state.health.damage_cleared()
        else:
            checks["integrity"] = f"damaged: {'; '.join(problems[:3])}"
    held = dict(state.runs.held)
    if held:
        checks["runs"] = f"{len(held)} run(s) wait for storage: {'; '.join(held.values())}"[:500]
    folder = state.scenarios.folder
    checks["scenarios"] = "ok" if folder.is_dir() else f"missing: {folder}"
    ready = all(v == "ok" for v in checks.values())
    if ready:
        state.health.recovered()
    return JSONResponse({"status": "ready" if ready else "not ready", **checks}, status_code=200 if ready else 503)
