"""Dependencies of the routes, in one place: the services and access control."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket, status

from idopt.api.config import Role, ServiceSettings
from idopt.api.services.alarms import AlarmService
from idopt.api.services.approvals import ApprovalService
from idopt.api.services.runs import RunService
from idopt.api.services.scenarios import ScenarioService


@dataclass(frozen=True)
class Principal:
    role: Role
    token_configured: bool

    @property
    def name(self) -> str:
        return self.role.name if self.token_configured else "local"


def get_runs(request: Request) -> RunService:
    return request.app.state.runs


def get_alarms(request: Request) -> AlarmService:
    return request.app.state.alarms


def get_scenarios(request: Request) -> ScenarioService:
    return request.app.state.scenarios


def get_approvals(request: Request) -> ApprovalService:
    return request.app.state.approvals


def principal_for(settings: ServiceSettings, token: str | None) -> Principal | None:
    """The caller of a token; None if tokens are configured and this one is not among them."""
    if not settings.tokens:
        return Principal(Role.engineer, False)  # no tokens: loopback only, everything allowed
    role = settings.tokens.get(token or "")
    return Principal(role, True) if role is not None else None


def require(minimum: Role) -> Callable[[Request], Principal]:
    """A dependency that admits bearer tokens with at least ``minimum``."""

    def check(request: Request) -> Principal:
        settings: ServiceSettings = request.app.state.settings
        scheme, _, token = request.headers.get("authorization", "").partition(" ")
        who = principal_for(settings, token if scheme.lower() == "bearer" else None)
        if who is None:
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a valid bearer token is required",
                                headers={"WWW-Authenticate": "Bearer"})
        if who.role < minimum:
            raise HTTPException(status.HTTP_403_FORBIDDEN, f"this needs the {minimum.name} role; "
                                                           f"the token has {who.role.name}")
        return who

    return check


async def websocket_principal(ws: WebSocket) -> Principal | None:
    """Browsers cannot set headers on a websocket: the token comes as ``?token=`` (or the header)."""
    settings: ServiceSettings = ws.app.state.settings
    scheme, _, token = ws.headers.get("authorization", "").partition(" ")
    return principal_for(settings, token if scheme.lower() == "bearer" else ws.query_params.get("token"))


Runs = Annotated[RunService, Depends(get_runs)]
Alarms = Annotated[AlarmService, Depends(get_alarms)]
Scenarios = Annotated[ScenarioService, Depends(get_scenarios)]
Approvals = Annotated[ApprovalService, Depends(get_approvals)]
Viewer = Annotated[Principal, Depends(require(Role.viewer))]
Operator = Annotated[Principal, Depends(require(Role.operator))]
Engineer = Annotated[Principal, Depends(require(Role.engineer))]
