"""Websocket streams: one per run (cycles, status, alarm changes) and one for every run's alarms.

A client gets a hello, then a snapshot (or, with ``resume_from=<seq>``, only the messages it
missed), then live messages; ``seq`` increases by one per message, so a client can tell a gap.
A client too slow for its bounded queue is closed with code 4008 and can reconnect with
``resume_from``.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool

from idopt.api.deps import websocket_principal
from idopt.api.routes.runs import out
from idopt.api.services.alarms import AlarmService, alarm_out
from idopt.api.services.runs import RunService, streamed
from idopt.api.services.stream import DROPPED, Subscriber
from idopt.errors import NotFound

router = APIRouter()
TOO_SLOW, UNAUTHORIZED, NOT_FOUND = 4008, 4401, 4404
#: the messages of a stream after a seq, from the database
Backlog = Callable[[int], list[dict[str, Any]]]


def _run_snapshot(runs: RunService, run_id: int) -> dict[str, Any]:
    """Run, its cycles and its alarms, read in one transaction (consistent with its seq)."""
    seq, records, alarms = runs.snapshot(run_id)
    return {"type": "snapshot", "seq": seq, "run_id": run_id, "run": out(runs, runs.get(run_id), with_info=True),
            "cycles": [streamed(r) for r in records], "alarms": [alarm_out(a) for a in alarms]}


def _alarm_snapshot(alarms: AlarmService) -> dict[str, Any]:
    seq, rows = alarms.snapshot()
    return {"type": "snapshot", "seq": seq, "alarms": [alarm_out(a) for a in rows]}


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
            msg = getter.result()
            if msg is DROPPED:
                await ws.close(code=TOO_SLOW, reason="client too slow; reconnect with resume_from")
                return
            if msg["seq"] <= last:
                continue
            if msg["seq"] > last + 1:
                for missed in await run_in_threadpool(backlog, last):
                    if last < missed["seq"] < msg["seq"]:
                        await ws.send_json(missed)
            await ws.send_json(msg)
            last = msg["seq"]
    except WebSocketDisconnect:
        pass
    finally:
        receiver.cancel()


@router.websocket("/ws/runs/{run_id}")
async def run_stream(ws: WebSocket, run_id: int, resume_from: int | None = None) -> None:
    # Accept first, then refuse with a code: a browser sees the code (4401, 4404) and can tell a
    # refusal from a server that is down.
    await ws.accept()
    if await websocket_principal(ws) is None:
        await ws.close(code=UNAUTHORIZED, reason="a valid token is required (?token=)")
        return
    runs: RunService = ws.app.state.runs
    broadcaster = ws.app.state.broadcaster
    try:
        runs.get(run_id)
    except NotFound:
        await ws.close(code=NOT_FOUND, reason=f"run {run_id} not found")
        return
    sub = broadcaster.subscribe(f"run:{run_id}")  # before reading: nothing falls between
    try:
        row = runs.get(run_id)
        await ws.send_json({"type": "hello", "run_id": run_id, "seq": row.last_seq, "status": row.status.value,
                            "server_time": time.time()})
        if resume_from is not None and resume_from >= 0:
            last = resume_from
            for msg in await run_in_threadpool(runs.messages_after, run_id, resume_from):
                await ws.send_json(msg)
                last = msg["seq"]
        else:
            snapshot = await run_in_threadpool(_run_snapshot, runs, run_id)
            await ws.send_json(snapshot)
            last = snapshot["seq"]
        await _pump(ws, sub, last, lambda after: runs.messages_after(run_id, after))
    except WebSocketDisconnect:
        pass
    finally:
        broadcaster.unsubscribe(sub)


@router.websocket("/ws/alarms")
async def alarm_stream(ws: WebSocket, resume_from: int | None = None) -> None:
    await ws.accept()
    if await websocket_principal(ws) is None:
        await ws.close(code=UNAUTHORIZED, reason="a valid token is required (?token=)")
        return
    alarms: AlarmService = ws.app.state.alarms
    broadcaster = ws.app.state.broadcaster
    sub = broadcaster.subscribe("alarms")
    try:
        await ws.send_json({"type": "hello", "server_time": time.time()})
        if resume_from is not None and resume_from >= 0:
            last = resume_from
            for msg in await run_in_threadpool(alarms.messages_after, resume_from):
                await ws.send_json(msg)
                last = msg["seq"]
        else:
            snapshot = await run_in_threadpool(_alarm_snapshot, alarms)
            await ws.send_json(snapshot)
            last = snapshot["seq"]
        await _pump(ws, sub, last, alarms.messages_after)
    except WebSocketDisconnect:
        pass
    finally:
        broadcaster.unsubscribe(sub)
