"""Websocket streams: reconnecting with resume_from misses nothing and repeats nothing; a client
that does not read is dropped without slowing the run; the alarm stream."""

import threading

import anyio
import pytest

from .conftest import CSTR_SHORT, SUBSEA_QUICK, receive_json, upload, wait_for


def cycles_of(messages):
    return [m["cycle"] for m in messages if m["type"] == "cycle"]


def test_reconnect_with_resume_from_misses_no_cycle_and_repeats_none(client):
    upload(client, CSTR_SHORT)
    # Created paused, so the first snapshot is empty and every cycle is a live message of one seq.
    run = client.post("/api/runs", json={"scenario": "cstr_short", "algorithm": "baseline", "pace": 20}).json()
    seen = []
    with client.websocket_connect(f"/ws/runs/{run['id']}") as ws:
        assert receive_json(ws, "the hello")["type"] == "hello"
        snapshot = receive_json(ws, "the snapshot")
        assert snapshot["cycles"] == []
        last = snapshot["seq"]
        assert client.post(f"/api/runs/{run['id']}/start").status_code == 200
        while len(seen) < 4:
            msg = receive_json(ws, f"cycle {len(seen) + 1} of the first connection")
            last = msg["seq"]
            if msg["type"] == "cycle":
                seen.append(msg["cycle"])
    # The client is gone while the run goes on.
    wait_for(
        lambda: client.get(f"/api/runs/{run['id']}").json()["cycles"] >= len(seen) + 3,
        what="three more cycles committed after the client left",
    )
    with client.websocket_connect(f"/ws/runs/{run['id']}?resume_from={last}") as ws:
        assert receive_json(ws, "the hello of the resumed connection")["type"] == "hello"
        msgs = []
        while not any(m.get("status") == "finished" for m in msgs):
            msgs.append(receive_json(ws, "the messages after the resume, up to the run's end"))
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


def test_a_client_that_does_not_read_is_closed_and_the_run_goes_on(tmp_path, monkeypatch):
    """The client's link stalls: the server's send of its first live message blocks until the test
    releases it, so the client provably reads nothing more. Meanwhile the run goes to its end (60
    cycles: more messages than the client's queue of 8), so the queue overflows by construction.
    Released, the client gets the stalled message and then the close 4008; every cycle is committed."""
    import json

    from starlette.websockets import WebSocket, WebSocketDisconnect

    from idopt.api import create_app

    from .conftest import WAIT_SECONDS, LocalClient, make_settings

    stalled, release = threading.Event(), threading.Event()
    send = WebSocket.send_text  # the service sends its messages encoded (off the event loop)

    async def stalling_send(self, data):
        if json.loads(data).get("type") not in ("hello", "snapshot") and not release.is_set():
            stalled.set()
            if not await anyio.to_thread.run_sync(release.wait, WAIT_SECONDS):
                raise AssertionError("the test never released the stalled send")
        await send(self, data)

    monkeypatch.setattr(WebSocket, "send_text", stalling_send)
    app = create_app(make_settings(tmp_path, websocket_queue=8))
    with LocalClient(app) as client:
        upload(client, CSTR_SHORT.replace("cycles: 12", "cycles: 60"))
        run = client.post(
            "/api/runs", json={"scenario": "cstr_short", "algorithm": "baseline", "as_fast_as_possible": True}
        ).json()
        with client.websocket_connect(f"/ws/runs/{run['id']}") as ws:
            assert receive_json(ws, "the hello")["type"] == "hello"
            assert receive_json(ws, "the snapshot")["type"] == "snapshot"
            client.post(f"/api/runs/{run['id']}/start")
            assert stalled.wait(WAIT_SECONDS), "the server never sent a live message"
            # The run is not slowed by the stalled client: it finishes while the send is blocked.
            wait_for(
                lambda: client.get(f"/api/runs/{run['id']}").json()["status"] == "finished",
                what="the run to finish while its client is stalled",
            )
            subscribers = app.state.broadcaster.topics[f"run:{run['id']}"]
            assert len(subscribers) == 1 and all(sub.dropped for sub in subscribers)
            release.set()
            received = []
            with pytest.raises(WebSocketDisconnect) as closed:
                while True:
                    received.append(receive_json(ws, "the stalled message, then the close 4008"))
        assert closed.value.code == 4008
        assert len(received) == 1 and received[0]["type"] in ("status", "cycle")
        assert len(client.get(f"/api/runs/{run['id']}/cycles").json()) == 60


def test_alarm_stream_snapshot_and_changes(client):
    upload(client, SUBSEA_QUICK)
    with client.websocket_connect("/ws/alarms") as ws:
        assert receive_json(ws, "the hello")["type"] == "hello"
        snap = receive_json(ws, "the snapshot")
        assert snap["type"] == "snapshot" and snap["alarms"] == []
        client.post(
            "/api/runs",
            json={"scenario": "subsea_quick", "algorithm": "baseline", "as_fast_as_possible": True, "start": True},
        )
        msg = receive_json(ws, "the first alarm of a subsea run that degrades to D2")
        assert (
            msg["type"] == "alarm"
            and msg["seq"] > snap["seq"]
            and msg["alarm"]["state"] in ("unacknowledged", "suppressed")
        )


def test_a_message_that_never_comes_fails_naming_what_was_awaited(client):
    """The bounded receive every test uses: a timeout is a failure that says what it waited for,
    and the session goes on (the cancelled receive lost nothing)."""
    upload(client, SUBSEA_QUICK)
    with client.websocket_connect("/ws/alarms") as ws:
        receive_json(ws, "the hello")
        receive_json(ws, "the snapshot")
        with pytest.raises(AssertionError, match=r"within 0\.2 s while waiting for an alarm nobody raised"):
            receive_json(ws, "an alarm nobody raised", timeout=0.2)
        client.post(
            "/api/runs",
            json={"scenario": "subsea_quick", "algorithm": "baseline", "as_fast_as_possible": True, "start": True},
        )
        assert receive_json(ws, "the first alarm of a subsea run that degrades to D2")["type"] == "alarm"
