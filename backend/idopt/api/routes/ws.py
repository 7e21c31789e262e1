"""Websocket streams: one per run (cycles, status, alarm changes) and one for every run's alarms.

A client gets a hello, then a snapshot (or, with ``resume_from=<seq>``, only the messages it
missed), then live messages; ``seq`` increases by one per message, so a client can tell a gap
(messages without a ``seq``, such as a storage alarm that could not be stored yet, are outside
that order). A client too slow for its bounded queue is closed with code 4008 and can reconnect
with ``resume_from``; one that stops reading altogether is closed by the send timeout of
:mod:`idopt.api.wsproto`. With tokens configured, a page sends its token as the first message
(:func:`idopt.api.deps.websocket_principal`), never in the URL.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Query, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool

from idopt.api.deps import WebSocketRefused, websocket_principal
from idopt.api.routes.runs import out
from idopt.api.services.alarms import AlarmService, alarm_out
from idopt.api.services.runs import RunService, streamed
from idopt.api.services.stream import DROPPED, Subscriber
from idopt.errors import NotFound

router = APIRouter()
TOO_SLOW, UNAUTHORIZED, NOT_FOUND = 4008, 4401, 4404
#: the messages of a stream after a seq, from the database
Backlog = Callable[[int], list[dict[str, Any]]]
#: a seq a client may ask to resume from (the database's integers go no further)
Seq = Annotated[int | None, Query(ge=0, le=2**62)]


def _run_snapshot(runs: RunService, run_id: int) -> tuple[int, str]:
    """Run, its cycles and its alarms, read in one transaction (consistent with its seq), and
    encoded here, in a worker thread (a long run's snapshot is megabytes of JSON)."""
    seq, records, alarms = runs.snapshot(run_id)
    return seq, json.dumps(
        {
            "type": "snapshot",
            "seq": seq,
            "run_id": run_id,
            "run": out(runs, runs.get(run_id), with_info=True),
            "cycles": [streamed(r) for r in records],
            "alarms": [alarm_out(a) for a in alarms],
        }
    )


def _alarm_snapshot(alarms: AlarmService) -> tuple[int, str]:
    seq, rows = alarms.snapshot()
    return seq, json.dumps({"type": "snapshot", "seq": seq, "alarms": [alarm_out(a) for a in rows]})


def _encoded(messages: list[dict[str, Any]]) -> list[tuple[int, str]]:
    return [(m["seq"], json.dumps(m)) for m in messages]


def _missed(backlog: Backlog, after: int) -> list[tuple[int, str]]:
    return _encoded(backlog(after))


async def _pump(ws: WebSocket, sub: Subscriber, last: int, backlog: Backlog) -> None:
    """Send live messages in seq order; fill any gap from the database; stop on a disconnect."""
    receiver = asyncio.ensure_future(ws.receive_text())
    try:
        while True:
            getter = asyncio.ensure_future(sub.queue.get())
            done, _ = await asyncio.wait({getter, receiver}, return_when=asyncio.FIRST_COMPLETED)
            if receiver in done:  # client messages are ignored; a disconnect ends the stream
                getter.cancel()
                receiver.result()
                receiver = asyncio.ensure_future(ws.receive_text())
                continue
            item = getter.result()
            if item is DROPPED:
                await ws.close(code=TOO_SLOW, reason="client too slow; reconnect with resume_from")
                return
            if item.seq is None:  # outside the numbered order
                await ws.send_text(item.text)
                continue
            if item.seq <= last:
                continue
            if item.seq > last + 1:
                missed = await run_in_threadpool(_missed, backlog, last)
                for seq, text in missed:
                    if last < seq < item.seq:
                        await ws.send_text(text)
            await ws.send_text(item.text)
            last = item.seq
    except WebSocketDisconnect:
        pass
    finally:
        receiver.cancel()


async def _authorized(ws: WebSocket) -> bool:
    try:
        await websocket_principal(ws)
    except WebSocketRefused as refused:
        await ws.close(code=UNAUTHORIZED, reason=str(refused)[:120])
        return False
    return True


@router.websocket("/ws/runs/{run_id}")
async def run_stream(ws: WebSocket, run_id: int, resume_from: Seq = None) -> None:
    # Accept first, then refuse with a code: a browser sees the code (4401, 4404) and can tell a
    # refusal from a server that is down.
    await ws.accept()
    if not await _authorized(ws):
        return
    runs: RunService = ws.app.state.runs
    broadcaster = ws.app.state.broadcaster
    try:
        if not 1 <= run_id <= 2**62:
            raise NotFound(f"run {run_id} not found")
        row = await run_in_threadpool(runs.get, run_id)
    except NotFound:
        await ws.close(code=NOT_FOUND, reason=f"run {run_id} not found")
        return
    sub = broadcaster.subscribe(f"run:{run_id}")  # before reading: nothing falls between
    try:
        row = await run_in_threadpool(runs.get, run_id)
        await ws.send_json(
            {
                "type": "hello",
                "run_id": run_id,
                "seq": row.last_seq,
                "status": row.status.value,
                "server_time": time.time(),
            }
        )
        if resume_from is not None:
            last = resume_from
            for seq, text in await run_in_threadpool(lambda: _encoded(runs.messages_after(run_id, resume_from))):
                await ws.send_text(text)
                last = seq
        else:
            last, snapshot = await run_in_threadpool(_run_snapshot, runs, run_id)
            await ws.send_text(snapshot)
        await _pump(ws, sub, last, lambda after: runs.messages_after(run_id, after))
    except WebSocketDisconnect:
        pass
    finally:
        broadcaster.unsubscribe(sub)


@router.websocket("/ws/alarms")
async def alarm_stream(ws: WebSocket, resume_from: Seq = None) -> None:
    await ws.accept()
    if not await _authorized(ws):
        return
    alarms: AlarmService = ws.app.state.alarms
    broadcaster = ws.app.state.broadcaster
    sub = broadcaster.subscribe("alarms")
    try:
        await ws.send_json({"type": "hello", "server_time": time.time()})
        if resume_from is not None:
            last = resume_from
            for seq, text in await run_in_threadpool(lambda: _encoded(alarms.messages_after(resume_from))):
                await ws.send_text(text)
                last = seq
        else:
            last, snapshot = await run_in_threadpool(_alarm_snapshot, alarms)
            await ws.send_text(snapshot)
        await _pump(ws, sub, last, alarms.messages_after)
    except WebSocketDisconnect:
        pass
    finally:
        broadcaster.unsubscribe(sub)
