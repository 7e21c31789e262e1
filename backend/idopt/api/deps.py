"""Dependencies of the routes, in one place: the services and access control."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket, status
from starlette.websockets import WebSocketDisconnect

from idopt.api.config import Role, ServiceSettings
from idopt.api.services.alarms import AlarmService
from idopt.api.services.approvals import ApprovalService
from idopt.api.services.runs import RunService
from idopt.api.services.scenarios import ScenarioService
from idopt.api.services.tokens import Principal, TokenService
from idopt.errors import InvalidInput


def get_runs(request: Request) -> RunService:
    return request.app.state.runs


def get_alarms(request: Request) -> AlarmService:
    return request.app.state.alarms


def get_scenarios(request: Request) -> ScenarioService:
    return request.app.state.scenarios


def get_approvals(request: Request) -> ApprovalService:
    return request.app.state.approvals


def bearer(authorization: str | None) -> str | None:
    scheme, _, token = (authorization or "").partition(" ")
    return token.strip() if scheme.lower() == "bearer" else None


def require(minimum: Role) -> Callable[[Request], Principal]:
    """A dependency that admits bearer tokens with at least ``minimum``."""

    def check(request: Request) -> Principal:
        tokens: TokenService = request.app.state.tokens
        who = tokens.principal(bearer(request.headers.get("authorization")))
        if who is None:
            raise HTTPException(
                status.HTTP_401_UNAUTHORIZED, "a valid bearer token is required", headers={"WWW-Authenticate": "Bearer"}
            )
        if who.role < minimum:
            raise HTTPException(
                status.HTTP_403_FORBIDDEN,
                f"this needs the {minimum.name} role; the token of {who.name} has {who.role.name}",
            )
        return who

    return check


def actor(who: Principal, typed: str | None) -> str:
    """Who the audit names: the token's identity; without tokens (loopback mode, nobody
    authenticates) the name the operator typed, else ``local``."""
    return who.name if who.authenticated else (typed or who.name)


class WebSocketRefused(InvalidInput):
    """Why a websocket is closed before its stream begins (no valid token)."""


async def websocket_principal(ws: WebSocket) -> Principal:
    """The caller of an accepted websocket. Programs may send ``Authorization: Bearer``; a page
    sends ``{"type": "auth", "token": "..."}`` as its first message (never in the URL, which
    access logs and proxies keep). Raises :class:`WebSocketRefused` with the reason."""
    tokens: TokenService = ws.app.state.tokens
    settings: ServiceSettings = ws.app.state.settings
    if "token" in ws.query_params:
        raise WebSocketRefused(
            'a token in the URL is not accepted: send {"type": "auth", "token": ...} as the first message'
        )
    if not tokens.configured():
        who = tokens.principal(None)
        assert who is not None
        return who
    token = bearer(ws.headers.get("authorization"))
    if token is None:
        try:
            first = await asyncio.wait_for(ws.receive_text(), settings.websocket_auth_timeout)
        except TimeoutError:
            raise WebSocketRefused(f"no token within {settings.websocket_auth_timeout:g} s") from None
        except (WebSocketDisconnect, RuntimeError, KeyError):
            raise WebSocketRefused("closed before sending a token") from None
        try:
            message = json.loads(first) if len(first) <= 4096 else None
        except ValueError:
            message = None
        if not isinstance(message, dict) or message.get("type") != "auth" or not isinstance(message.get("token"), str):
            raise WebSocketRefused('the first message must be {"type": "auth", "token": "..."}')
        token = message["token"]
    who = tokens.principal(token)
    if who is None:
        raise WebSocketRefused("a valid token is required")
    return who


Runs = Annotated[RunService, Depends(get_runs)]
Alarms = Annotated[AlarmService, Depends(get_alarms)]
Scenarios = Annotated[ScenarioService, Depends(get_scenarios)]
Approvals = Annotated[ApprovalService, Depends(get_approvals)]
Viewer = Annotated[Principal, Depends(require(Role.viewer))]
Operator = Annotated[Principal, Depends(require(Role.operator))]
Engineer = Annotated[Principal, Depends(require(Role.engineer))]
