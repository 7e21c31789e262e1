"""Websocket streams: one per run (cycles, status, alarm changes) and one for every run's alarms.

A client gets a hello, then a snapshot (or, with ``resume_from=<seq>``, only the messages it
missed), then live messages; ``seq`` increases by one per message, so a client can tell a gap.
A client too slow for its bounded queue is closed with code 4008 and can reconnect with
``resume_from``.
"""

from __future__ import annotations

import asyncio
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool
from sqlalchemy import func, select

from idopt.api.db import AlarmRow, AuditRow, CycleRow, RunRow
from idopt.api.deps import websocket_principal
from idopt.api.routes.runs import out
from idopt.api.services.alarms import alarm_message, alarm_out
from idopt.api.services.runs import NotFound, streamed
from idopt.api.services.stream import DROPPED

router = APIRouter()
TOO_SLOW, UNAUTHORIZED, NOT_FOUND = 4008, 4401, 4404


def _run_snapshot(app, run_id: int) -> dict:
    """Run, its cycles and its alarms, read in one transaction (consistent with its seq)."""
    runs = app.state.runs
    with app.state.db.sessions() as s, s.begin():
        row = s.get(RunRow, run_id)
        records = list(s.scalars(select(CycleRow.record).where(CycleRow.run_id == run_id).order_by(CycleRow.cycle)))
        alarms = list(s.scalars(select(AlarmRow).where(AlarmRow.run_id == run_id)))
        seq = row.last_seq
    run = out(runs, runs.get(run_id), with_info=True)
    return {"type": "snapshot", "seq": seq, "run_id": run_id, "run": run,
            "cycles": [streamed(r) for r in records],
            "alarms": [alarm_out(a) for a in alarms]}


def _alarm_snapshot(app) -> dict:
    with app.state.db.sessions() as s, s.begin():
        seq = s.scalar(select(func.max(AuditRow.id))) or 0
        alarms = list(s.scalars(select(AlarmRow).where(AlarmRow.state != "normal")))
    return {"type": "snapshot", "seq": seq, "alarms": [alarm_out(a) for a in alarms]}


def _alarm_backlog(app, after: int) -> list[dict]:
    alarms = app.state.alarms
    return [alarm_message(alarms.get(entry.alarm_id), entry) for entry in alarms.audit(after=after, limit=100000)]


async def _pump(ws: WebSocket, sub, last: int, backlog) -> None:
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
async def run_stream(ws: WebSocket, run_id: int, resume_from: int | None = None):
    # Accept first, then refuse with a code: a browser sees the code (4401, 4404) and can tell a
    # refusal from a server that is down.
    await ws.accept()
    if await websocket_principal(ws) is None:
        await ws.close(code=UNAUTHORIZED, reason="a valid token is required (?token=)")
        return
    app = ws.app
    try:
        app.state.runs.get(run_id)
    except NotFound:
        await ws.close(code=NOT_FOUND, reason=f"run {run_id} not found")
        return
    sub = app.state.broadcaster.subscribe(f"run:{run_id}")  # before reading: nothing falls between
    try:
        row = app.state.runs.get(run_id)
        await ws.send_json({"type": "hello", "run_id": run_id, "seq": row.last_seq, "status": row.status,
                            "server_time": time.time()})
        if resume_from is not None and resume_from >= 0:
            last = resume_from
            for msg in await run_in_threadpool(app.state.runs.messages_after, run_id, resume_from):
                await ws.send_json(msg)
                last = msg["seq"]
        else:
            snapshot = await run_in_threadpool(_run_snapshot, app, run_id)
            await ws.send_json(snapshot)
            last = snapshot["seq"]
        await _pump(ws, sub, last, lambda after: app.state.runs.messages_after(run_id, after))
    except WebSocketDisconnect:
        pass
    finally:
        app.state.broadcaster.unsubscribe(sub)


@router.websocket("/ws/alarms")
async def alarm_stream(ws: WebSocket, resume_from: int | None = None):
    await ws.accept()
    if await websocket_principal(ws) is None:
        await ws.close(code=UNAUTHORIZED, reason="a valid token is required (?token=)")
        return
    app = ws.app
    sub = app.state.broadcaster.subscribe("alarms")
    try:
        await ws.send_json({"type": "hello", "server_time": time.time()})
        if resume_from is not None and resume_from >= 0:
            last = resume_from
            for msg in await run_in_threadpool(_alarm_backlog, app, resume_from):
                await ws.send_json(msg)
                last = msg["seq"]
        else:
            snapshot = await run_in_threadpool(_alarm_snapshot, app)
            await ws.send_json(snapshot)
            last = snapshot["seq"]
        await _pump(ws, sub, last, lambda after: _alarm_backlog(app, after))
    except WebSocketDisconnect:
        pass
    finally:
        app.state.broadcaster.unsubscribe(sub)
