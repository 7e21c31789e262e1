"""Unknown query parameters are refused (422 naming them) instead of silently ignored: a caller
who writes ``?run=9`` for ``?run_id=9`` must not get every alarm back."""

from __future__ import annotations

from fastapi.routing import APIRoute
from starlette.requests import HTTPConnection

from idopt.errors import InvalidInput


def _declared(route: APIRoute) -> set[str]:
    names: set[str] = set()
    stack = [route.dependant]
    while stack:
        dep = stack.pop()
        names.update(p.alias for p in dep.query_params)
        stack.extend(dep.dependencies)
    return names


async def reject_unknown_query(conn: HTTPConnection) -> None:
    """An app-wide dependency: every query parameter must be one the route declares (websockets
    are left alone: their routes read ``token`` and ``resume_from``)."""
    route = conn.scope.get("route")
    if not isinstance(route, APIRoute) or not route.include_in_schema:  # the page takes ?run= and ?group=
        return
    unknown = sorted(set(conn.query_params) - _declared(route))
    if unknown:
        allowed = sorted(_declared(route))
        hint = f"; this endpoint takes {', '.join(allowed)}" if allowed else "; this endpoint takes none"
        raise InvalidInput(problems=[(("query", name), f"unknown query parameter{hint}") for name in unknown])
