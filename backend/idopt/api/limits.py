"""Bounded request bodies: a size limit for every body, and for JSON a nesting limit and no
duplicate keys, checked before any route parses it.

The body is read (at most ``max_bytes``: a declared length above is refused unread, a stream
that grows past it is cut off) and, when it is JSON, checked: more than ``max_depth`` nested
arrays and objects is a 422 (Python's parser would otherwise recurse until a
``RecursionError``), a key given twice in one object is a 422 that names it (with its path),
instead of the last one silently winning. The route then gets the same bytes.
"""

from __future__ import annotations

import json
import re
from typing import Any

import anyio.to_thread
from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from idopt.api.security import UNSAFE_METHODS, media_type
from idopt.errors import InvalidInput

#: bodies above this are checked in a worker thread, so the event loop never waits on them
THREAD_ABOVE = 64 * 1024
_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


class BodyProblem(InvalidInput):
    """A body refused before any route reads it: too large (413), too deep or with a key twice (422)."""

    def __init__(self, status: int, loc: list[str | int], msg: str) -> None:
        super().__init__(msg, problems=[(tuple(loc), msg)])
        self.status, self.loc, self.msg = status, loc, msg


class _Pairs(list):
    """An object's (key, value) pairs as parsed, before they become a dict."""


def json_depth_exceeds(body: bytes, max_depth: int) -> bool:
    """Whether ``body`` nests arrays and objects deeper than ``max_depth`` (strings are skipped)."""
    depth = 0
    for b in _STRING.sub(b'""', body).translate(None, _NOT_BRACKETS):
        if b in b"[{":
            depth += 1
            if depth > max_depth:
                return True
        else:
            depth -= 1
    return False


def _duplicate(node: Any, path: list[str | int]) -> tuple[list[str | int], str] | None:
    """The path and name of the first key given twice in one object, or None."""
    stack = [(node, path)]
    while stack:
        value, where = stack.pop()
        if isinstance(value, _Pairs):
            seen: set[str] = set()
            for key, item in value:
                if key in seen:
                    return where, key
                seen.add(key)
                stack.append((item, [*where, key]))
        elif isinstance(value, list):
            stack.extend((item, [*where, i]) for i, item in enumerate(value))
    return None


def check_json(body: bytes, max_depth: int) -> None:
    """Raise :class:`BodyProblem` for a body nested too deep or with a duplicate key; a body that
    is not JSON at all is left to the route (which says so)."""
    if json_depth_exceeds(body, max_depth):
        raise BodyProblem(422, ["body"], f"JSON nested deeper than {max_depth} levels")
    try:
        tree = json.loads(body, object_pairs_hook=_Pairs)
    except (ValueError, RecursionError):
        return
    found = _duplicate(tree, ["body"])
    if found is not None:
        where, key = found
        raise BodyProblem(422, where, f"duplicate key {key!r}: give each field once")


class BodyLimits:
    """Pure ASGI middleware enforcing the limits above on state-changing HTTP requests."""

    def __init__(self, app: ASGIApp, max_bytes: int, max_depth: int = 32) -> None:
        self.app, self.max_bytes, self.max_depth = app, max_bytes, max_depth

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in UNSAFE_METHODS:
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        try:
            declared = int(headers.get("content-length", "0"))
        except ValueError:
            declared = 0
        try:
            if declared > self.max_bytes:
                raise BodyProblem(413, ["body"], f"a request body is at most {self.max_bytes} bytes")
            body, more = await self._read(receive)
            if media_type(headers) == "application/json" and body:
                if len(body) > THREAD_ABOVE:
                    await anyio.to_thread.run_sync(check_json, body, self.max_depth)
                else:
                    check_json(body, self.max_depth)
        except BodyProblem as problem:
            await _problem_response(send, problem)
            return

        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await more()

        await self.app(scope, replay, send)

    async def _read(self, receive: Receive) -> tuple[bytes, Receive]:
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away: let the route see it
                return b"".join(chunks), _repeat(message)
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                raise BodyProblem(413, ["body"], f"a request body is at most {self.max_bytes} bytes")
            chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks), receive


def _repeat(message: Message) -> Receive:
    async def again() -> Message:
        return message

    return again


async def _problem_response(send: Send, problem: BodyProblem) -> None:
    detail: Any = (
        problem.msg if problem.status == 413 else [{"loc": problem.loc, "msg": problem.msg, "type": "value_error"}]
    )
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": problem.status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


__all__ = ["BodyLimits", "check_json", "json_depth_exceeds"]
