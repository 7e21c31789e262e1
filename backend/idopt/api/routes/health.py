"""Liveness and readiness."""

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

router = APIRouter(tags=["operations"])


@router.get("/healthz", summary="Liveness: the process answers")
def healthz() -> dict:
    return {"status": "ok"}


@router.get("/readyz", summary="Readiness: the database answers and the scenarios are readable",
            responses={503: {"description": "not ready"}})
def readyz(request: Request):
    checks = {}
    try:
        checks["database"] = "ok" if request.app.state.db.ping() else "failed"
    except Exception as exc:  # any database error means not ready
        checks["database"] = f"failed: {exc.__class__.__name__}"
    folder = request.app.state.scenarios.folder
    checks["scenarios"] = "ok" if folder.is_dir() else f"missing: {folder}"
    ready = all(v == "ok" for v in checks.values())
    return JSONResponse({"status": "ready" if ready else "not ready", **checks}, status_code=200 if ready else 503)
