"""Request ids, and the last line of defence: an unexpected error is a logged 500 that carries one.

Every HTTP response gets an ``X-Request-ID`` header (the caller's, if it sent a well-formed one,
else a new id); the id is in the context of every log line written while serving the request.
An exception that no handler of :mod:`idopt.api.http_errors` claims is a bug: it is logged with
its traceback and answered with a 500 whose body names the request id, never a stack trace.
"""

from __future__ import annotations

import logging
import re
import uuid

from starlette.datastructures import Headers, MutableHeaders
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from idopt.api.logs import current_request

log = logging.getLogger("idopt.api")
HEADER = "X-Request-ID"
#: ids accepted from a caller (a proxy's); anything else is replaced, so logs cannot be forged
WELL_FORMED = re.compile(r"[A-Za-z0-9._:-]{1,128}")


class RequestId:
    """Pure ASGI middleware (it must not buffer streaming responses or websockets)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        given = Headers(scope=scope).get(HEADER)
        request_id = given if given is not None and WELL_FORMED.fullmatch(given) else uuid.uuid4().hex
        token = current_request.set(request_id)
        started = False

        async def send_with_id(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                MutableHeaders(scope=message)[HEADER] = request_id
            await send(message)

        try:
            if scope["type"] == "websocket":
                await self.app(scope, receive, send)
                return
            try:
                await self.app(scope, receive, send_with_id)
            except Exception:
                if started:  # too late for a response of our own; the server closes the connection
                    raise
                log.exception(
                    "unexpected error serving %s %s (request %s)",
                    scope["method"],
                    scope["path"],
                    request_id,
                    extra={"request_id": request_id},
                )
                body = {
                    "detail": "internal server error; the service log has the details under this request id",
                    "request_id": request_id,
                }
                await JSONResponse(body, status_code=500)(scope, receive, send_with_id)
        finally:
            current_request.reset(token)
