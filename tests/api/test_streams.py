"""Websocket streams: reconnecting with resume_from misses nothing and repeats nothing; a slow
client is dropped without slowing the run; the alarm stream."""

import pytest

from .conftest import CSTR_SHORT, SUBSEA_QUICK, upload, wait_for


def cycles_of(messages):
    return [m["cycle"] for m in messages if m["type"] == "cycle"]


def test_reconnect_with_resume_from_misses_no_cycle_and_repeats_none(client):
    upload(client, CSTR_SHORT)
    run = client.post("/api/runs", json={"scenario": "cstr_short", "algorithm": "baseline", "pace": 20,
                                         "start": True}).json()
    seen = []
    with client.websocket_connect(f"/ws/runs/{run['id']}") as ws:
        assert ws.receive_json()["type"] == "hello"
        snapshot = ws.receive_json()
        seen += [c["cycle"] for c in snapshot["cycles"]]
        last = snapshot["seq"]
        while len(cycles_of_seen := seen) < 4:
            msg = ws.receive_json()
            last = msg["seq"]
            if msg["type"] == "cycle":
                seen.append(msg["cycle"])
    # The client is gone while the run goes on.
    wait_for(lambda: client.get(f"/api/runs/{run['id']}").json()["cycles"] >= len(cycles_of_seen) + 3)
    with client.websocket_connect(f"/ws/runs/{run['id']}?resume_from={last}") as ws:
        assert ws.receive_json()["type"] == "hello"
        msgs = []
        while not any(m.get("status") == "finished" for m in msgs):
            msgs.append(ws.receive_json())
    assert [m["seq"] for m in msgs] == list(range(last + 1, last + 1 + len(msgs)))
    seen += cycles_of(msgs)
    assert seen == list(range(1, 13))


def test_a_full_queue_drops_only_that_subscriber():
    import asyncio

    from idopt.api.services.stream import DROPPED, Broadcaster

    async def scenario():
        b = Broadcaster(asyncio.get_running_loop(), queue_size=4)
        slow, fast = b.subscribe("run:1"), b.subscribe("run:1")
        for seq in range(1, 11):
            b.publish("run:1", {"seq": seq})  # returns at once: never waits for a client
            await asyncio.sleep(0)
            if not fast.queue.empty():
                fast.queue.get_nowait()
        assert slow.dropped and slow.queue.get_nowait() is DROPPED and slow.queue.empty()
        assert not fast.dropped

    asyncio.run(scenario())


def test_a_slow_client_is_closed_and_the_run_goes_on(tmp_path, monkeypatch):
    """This client's link stalls once it has its snapshot (sending to it waits on a gate); the run
    goes on to its end meanwhile, overflowing the client's queue of 8: when the link comes back,
    the client is closed with 4008, and every cycle is committed."""
    import asyncio
    import threading

    from starlette.websockets import WebSocket, WebSocketDisconnect

    from idopt.api import create_app

    from .conftest import LocalClient, make_settings

    send = WebSocket.send_text
    link = threading.Event()
    link.set()

    async def stalling_send(self, data):
        while not link.is_set():
            await asyncio.sleep(0.01)
        await send(self, data)

    monkeypatch.setattr(WebSocket, "send_text", stalling_send)
    with LocalClient(create_app(make_settings(tmp_path, websocket_queue=8))) as client:
        upload(client, CSTR_SHORT.replace("cycles: 12", "cycles: 60"))
        run = client.post("/api/runs", json={"scenario": "cstr_short", "algorithm": "baseline",
                                             "as_fast_as_possible": True}).json()
        with client.websocket_connect(f"/ws/runs/{run['id']}") as ws:
            ws.receive_json()
            ws.receive_json()
            link.clear()
            client.post(f"/api/runs/{run['id']}/start")
            wait_for(lambda: client.get(f"/api/runs/{run['id']}").json()["status"] == "finished")
            link.set()
            received = []
            with pytest.raises(WebSocketDisconnect) as closed:
                while len(received) < 100:  # a few messages, then the close
                    received.append(ws.receive_json())
        assert closed.value.code == 4008
        assert len(received) < 60
        assert len(client.get(f"/api/runs/{run['id']}/cycles").json()) == 60


def test_alarm_stream_snapshot_and_changes(client):
    upload(client, SUBSEA_QUICK)
    with client.websocket_connect("/ws/alarms") as ws:
        assert ws.receive_json()["type"] == "hello"
        snap = ws.receive_json()
        assert snap["type"] == "snapshot" and snap["alarms"] == []
        client.post("/api/runs", json={"scenario": "subsea_quick", "algorithm": "baseline",
                                       "as_fast_as_possible": True, "start": True})
        msg = ws.receive_json()
        assert msg["type"] == "alarm" and msg["seq"] > snap["seq"] and msg["alarm"]["state"] in (
            "unacknowledged", "suppressed")
