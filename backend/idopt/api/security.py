"""Who may talk to the service from a browser: Host and Origin checks, the content types of
state-changing requests, and the security headers of every response.

A web page the operator happens to visit can make the browser send requests to the service
(CSRF), open websockets to it (cross-site websocket hijacking) or, through DNS rebinding, reach
it under a name of the attacker's. So:

* **Host**: with no tokens configured the service trusts its callers, so it answers only
  requests addressed to a loopback name or address (``localhost``, ``*.localhost``,
  ``127.0.0.0/8``, ``::1``) or one of ``allowed_hosts``; a rebound name is refused (421).
* **Origin**: a browser names the page that makes a request (every websocket and every
  non-GET request carries ``Origin``); it must be the service's own origin or one of
  ``cors_origins``, else 403 (a websocket is refused before it is accepted).
* **Content types**: a state-changing request (POST, PATCH, PUT, DELETE) with a body must
  declare JSON (YAML on the scenario routes); from a browser it must declare it even without a
  body. A cross-site form or ``no-cors`` fetch can only send ``text/plain``, form or multipart
  bodies, so none of them reaches a route (415).
* **Headers**: a CSP that the page satisfies (scripts, styles, images and connections from the
  service only; no framing), ``nosniff``, no referrer, no ``Server`` banner (uvicorn's is
  switched off in :func:`idopt.api.main.serve`).
"""

from __future__ import annotations

import ipaddress
import json

from starlette.datastructures import Headers, MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
JSON_TYPES = frozenset({"application/json"})
YAML_TYPES = frozenset({"application/yaml", "application/x-yaml", "text/yaml", "text/x-yaml"})
#: routes whose body is a scenario, which may be YAML as well as JSON
SCENARIO_ROUTES = frozenset({"/api/scenarios", "/api/scenarios/validate"})
#: the page: everything from the service itself, nothing framed. Plotly sets inline style
#: attributes on its SVG, hence 'unsafe-inline' for styles (never for scripts).
PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
    "font-src 'self' data:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
    "frame-ancestors 'none'"
)
#: the OpenAPI pages (Swagger UI, ReDoc) run an inline start-up script and may load their assets
#: from a CDN; they read the API with the caller's own credentials and are never framed.
DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net https://fonts.googleapis.com; "
    "img-src 'self' data: https://fastapi.tiangolo.com https://cdn.redoc.ly; "
    "font-src 'self' data: https://fonts.gstatic.com; connect-src 'self'; worker-src 'self' blob:; "
    "object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
)
DOCS_PATHS = ("/docs", "/redoc")
HEADERS = {
    "x-content-type-options": "nosniff",
    "x-frame-options": "DENY",
    "referrer-policy": "no-referrer",
    "cross-origin-opener-policy": "same-origin",
    "cross-origin-resource-policy": "same-origin",
}
#: a websocket refused before its handshake: the client sees HTTP 403
WS_POLICY_VIOLATION = 1008


def host_name(host: str) -> str:
    """The name or address of a Host header value, without port or IPv6 brackets, lower case."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    if host.count(":") == 1:
        return host.rsplit(":", 1)[0]
    return host


def is_loopback(name: str) -> bool:
    """A loopback address, ``localhost`` or a name under ``.localhost`` (which resolvers must
    keep on the loopback interface: RFC 6761, so DNS rebinding cannot point one elsewhere)."""
    name = name.rstrip(".")
    if name == "localhost" or name.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def media_type(headers: Headers) -> str | None:
    value = headers.get("content-type")
    return None if value is None else value.split(";", 1)[0].strip().lower()


class RequestGuard:
    """Pure ASGI middleware applying the Host, Origin and content-type rules above.

    Args:
        trust_any_host: tokens are configured (callers authenticate), so any Host is answered.
            Callable, so that tokens created while the service runs count at once.
        allowed_hosts: further host names answered without tokens (a name of this machine).
        allowed_origins: browser origins besides the service's own (``cors_origins``).
    """

    def __init__(
        self, app: ASGIApp, trust_any_host: object, allowed_hosts: list[str], allowed_origins: list[str]
    ) -> None:
        self.app = app
        self.trust_any_host = trust_any_host
        self.allowed_hosts = {h.lower() for h in allowed_hosts}
        self.allowed_origins = {o.rstrip("/").lower() for o in allowed_origins}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        refusal = self._refusal(scope, headers)
        if refusal is None:
            await self.app(scope, receive, send)
            return
        status, detail = refusal
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": WS_POLICY_VIOLATION, "reason": detail[:120]})
            return
        await _json_error(send, status, detail)

    def _refusal(self, scope: Scope, headers: Headers) -> tuple[int, str] | None:
        host = headers.get("host", "")
        name = host_name(host)
        trusted = self.trust_any_host() if callable(self.trust_any_host) else bool(self.trust_any_host)
        if not trusted and not (is_loopback(name) or name in self.allowed_hosts):
            return 421, (
                f"this service answers only requests to a loopback address (no tokens are configured); "
                f"Host {host!r} is not one: configure tokens (idopt token create) to serve other names"
            )
        origin = headers.get("origin")
        if origin is not None:
            secure = scope.get("scheme") in ("https", "wss")
            own = f"{'https' if secure else 'http'}://{host.lower()}"
            if origin.rstrip("/").lower() not in (own, *self.allowed_origins):
                return 403, f"requests from the origin {origin!r} are not allowed (only from {own})"
        if scope["type"] != "http" or scope["method"] not in UNSAFE_METHODS:
            return None
        kind = media_type(headers)
        allowed = JSON_TYPES | YAML_TYPES if scope["path"].rstrip("/") in SCENARIO_ROUTES else JSON_TYPES
        has_body = headers.get("content-length", "0") != "0" or "transfer-encoding" in headers
        if kind is None and not has_body and origin is None:
            return None  # a bodiless command from a program (curl, httpx): not a browser
        if kind not in allowed:
            return 415, (
                f"a {scope['method']} here must send Content-Type: {' or '.join(sorted(allowed))}"
                f" (got {kind or 'none'})"
            )
        return None


class SecurityHeaders:
    """Adds the security headers to every HTTP response (errors included)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp = DOCS_CSP if scope["path"].startswith(DOCS_PATHS) else PAGE_CSP

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                out = MutableHeaders(scope=message)
                out["content-security-policy"] = csp
                for key, value in HEADERS.items():
                    out[key] = value
                if "server" in out:
                    del out["server"]
            await send(message)

        await self.app(scope, receive, with_headers)


async def _json_error(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())],
        }
    )
    await send({"type": "http.response.body", "body": body})


__all__ = ["PAGE_CSP", "RequestGuard", "SecurityHeaders", "host_name", "is_loopback"]
