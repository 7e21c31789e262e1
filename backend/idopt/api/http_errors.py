"""How idopt's errors become HTTP responses.

Only the user-facing kinds of :mod:`idopt.errors` are 4xx; any other exception reaches
:class:`idopt.api.middleware.RequestId` and is a logged 500.

================================  ======  =====================================================
kind                              status  body
================================  ======  =====================================================
``BadScenario``                   422     ``detail``: one ``{loc, msg}`` per bad field, or text
``InvalidInput``                  422     ``detail``: one ``{loc, msg}`` per bad field, or text
request validation (FastAPI)      422     ``detail``: one ``{loc, msg}`` per bad field
``NotFound``                      404     ``detail``: text
``Conflict``                      409     ``detail``: text
``SolverFailure``                 422     ``detail``: text (the input leads where the solver fails)
a storage fault (disk full, I/O   503     ``detail``: text (the database's words); ``Retry-After``
error, read-only, damaged page)
================================  ======  =====================================================
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterable, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DBAPIError

from idopt.api.schemas import ErrorOut
from idopt.api.storage import is_storage_fault
from idopt.errors import BadScenario, Conflict, IdoptError, InvalidInput, Loc, NotFound, SolverFailure
from idopt.scenario import ScenarioError

STATUS: dict[type[IdoptError], int] = {
    BadScenario: 422,
    InvalidInput: 422,
    NotFound: 404,
    Conflict: 409,
    SolverFailure: 422,
}
#: the error responses of an operation, for its OpenAPI description
RESPONSES: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorOut},
    409: {"model": ErrorOut},
    422: {"model": ErrorOut},
}


def problems_response(status: int, problems: Iterable[tuple[Sequence[str | int], str]]) -> JSONResponse:
    return JSONResponse(
        {"detail": [{"loc": list(loc), "msg": msg, "type": "value_error"} for loc, msg in problems]}, status_code=status
    )


def _problems(exc: IdoptError) -> list[tuple[Loc, str]]:
    if isinstance(exc, InvalidInput):
        return exc.problems
    if isinstance(exc, ScenarioError):
        return [(tuple(p.loc.split(".")) if p.loc else (), p.message) for p in exc.problems]
    return []


def install(app: FastAPI) -> None:
    """Register the handlers of the user-facing kinds (and of FastAPI's request validation)."""

    def handler(status: int) -> Callable[[Request, Exception], Awaitable[JSONResponse]]:
        async def respond(_: Request, exc: Exception) -> JSONResponse:
            assert isinstance(exc, IdoptError)
            problems = _problems(exc)
            if problems:
                return problems_response(status, problems)
            return JSONResponse({"detail": str(exc)}, status_code=status)

        return respond

    for kind, status in STATUS.items():
        app.add_exception_handler(kind, handler(status))

    async def request_invalid(_: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        return problems_response(422, [(e["loc"], e["msg"]) for e in exc.errors()])

    app.add_exception_handler(RequestValidationError, request_invalid)

    async def storage_failed(request: Request, exc: Exception) -> JSONResponse:
        if not is_storage_fault(exc):
            raise exc  # a bug (a constraint, a bad statement): the logged 500 of the middleware
        text = request.app.state.health.fault(exc)
        return JSONResponse(
            {"detail": f"storage unavailable: {text}; nothing was changed, try again later"},
            status_code=503,
            headers={"Retry-After": "5"},
        )

    app.add_exception_handler(DBAPIError, storage_failed)


__all__ = ["RESPONSES", "STATUS", "install", "problems_response"]
