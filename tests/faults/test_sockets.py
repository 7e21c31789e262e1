"""Real sockets against a real server: a client that never reads is closed within a bounded
time (code 4008 when it reads again in time) while the run and the other clients go on; and the
browser attacks of the audit on uvicorn itself (Host, Origin, content type, banner, logs)."""

from __future__ import annotations

import json
import socket
import threading
import time

import httpx
import pytest

from .conftest import FAST_CSTR, RawWebSocket, upload, wait_for

pytestmark = pytest.mark.slow
SEND_TIMEOUT = 2.0
GRACE = 15.0
CLOSE = 0x8


class Reader:
    """A client that reads every message, on a thread of its own."""

    def __init__(self, port: int, path: str) -> None:
        self.ws = RawWebSocket(port, path, receive_buffer=1 << 20)
        self.count, self.error = 0, None
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        try:
            while not self.stop.is_set():
                opcode, _ = self.ws.frame()
                if opcode == CLOSE:
                    raise EOFError("closed")
                self.count += 1
        except Exception as exc:
            if not self.stop.is_set():
                self.error = exc

    def close(self) -> None:
        self.stop.set()
        self.ws.close()
        self.thread.join(10)


def too_slow_lines(server) -> int:
    return server.log.read_text().count("closed: the client read nothing")


def aborted(server, client_port: int) -> bool:
    return any(
        f":{client_port} - " in line and "aborted: the client took nothing" in line
        for line in server.log.read_text().splitlines()
    )


def test_a_client_that_never_reads_is_closed_and_the_run_goes_on(running):
    # Small buffers, so that a few dozen messages fill them (the default holds 256 KB twice per client).
    server = running(
        IDOPT_WEBSOCKET_SEND_TIMEOUT=str(SEND_TIMEOUT),
        IDOPT_WEBSOCKET_SEND_BUFFER="16384",
        IDOPT_WEBSOCKET_CLOSE_GRACE=str(GRACE),
    )
    with httpx.Client(base_url=server.url, timeout=30) as api:
        upload(api, FAST_CSTR.format(cycles=20000))  # far more than the test lasts: it is stopped
        run = api.post("/api/runs", json={"scenario": "cstr_faults", "as_fast_as_possible": True, "start": True}).json()
        wait_for(lambda: api.get(f"/api/runs/{run['id']}").json()["cycles"] >= 3, 120, what="three cycles")
        reader = Reader(server.port, f"/ws/runs/{run['id']}")
        stalled = RawWebSocket(server.port, f"/ws/runs/{run['id']}")  # reads nothing from here on
        late = RawWebSocket(server.port, f"/ws/runs/{run['id']}")  # reads again once it is closed
        opened = time.monotonic()
        wait_for(lambda: too_slow_lines(server) >= 2, 120, what="the send timeout closing both stalled clients")
        closed_after = time.monotonic() - opened
        # The late client reads again within the grace: what was queued, then the close, code 4008.
        while (frame := late.frame())[0] != CLOSE:
            pass
        assert int.from_bytes(frame[1][:2], "big") == 4008 and b"too slow" in frame[1]
        late.close()
        # The one that never reads is aborted after the grace (the server says when): its socket ends.
        stalled_port = stalled.sock.getsockname()[1]
        wait_for(lambda: aborted(server, stalled_port), GRACE + 60, what="the stalled client being aborted")
        with pytest.raises((ConnectionResetError, EOFError)):
            while True:
                stalled.frame()
        row = api.get(f"/api/runs/{run['id']}").json()
        assert row["status"] == "running"  # the run was not slowed, nor stopped
        seen = reader.count
        wait_for(lambda: reader.count > seen, 60, what="the reading client receiving more")
        assert reader.error is None
        api.post(f"/api/runs/{run['id']}/stop", headers={"content-type": "application/json"})
    for client in (stalled, late):
        client.close()
    reader.close()
    assert SEND_TIMEOUT <= closed_after < 60


def test_the_browser_attacks_on_the_real_server(running):
    server = running()
    base = server.url
    with httpx.Client(base_url=base, timeout=30) as api:
        upload(api, FAST_CSTR.format(cycles=5))
        run = api.post("/api/runs", json={"scenario": "cstr_faults"}).json()
        evil = {"origin": "http://evil.example"}
        assert (
            api.post("/api/scenarios", content="name: x", headers={**evil, "content-type": "text/plain"}).status_code
            == 403
        )
        assert api.post(f"/api/runs/{run['id']}/start", headers=evil).status_code == 403
        assert (
            api.post(
                f"/api/runs/{run['id']}/stop",
                content="a=1",
                headers={"content-type": "application/x-www-form-urlencoded"},
            ).status_code
            == 415
        )
        assert api.get("/api/runs", headers={"host": "attacker.example"}).status_code == 421
        page = api.get("/")
        assert "server" not in page.headers and "frame-ancestors 'none'" in page.headers["content-security-policy"]
        assert api.get(f"/api/runs/{run['id']}").json()["status"] == "created"
    for headers in (f"Origin: http://evil.example\r\nHost: 127.0.0.1:{server.port}", "Host: attacker.example"):
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
            sock.sendall(
                (
                    f"GET /ws/runs/{run['id']} HTTP/1.1\r\n{headers}\r\nUpgrade: websocket\r\n"
                    f"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                    f"Sec-WebSocket-Version: 13\r\n\r\n"
                ).encode()
            )
            answer = sock.recv(4096)
        assert answer.startswith(b"HTTP/1.1 403"), answer  # no handshake: no snapshot


def test_tokens_stay_out_of_the_logs(running):
    token = "s3cret-token-0123456789abcdef"
    server = running(IDOPT_TOKENS=json.dumps({token: {"name": "ann", "role": "viewer"}}))
    client = RawWebSocket(server.port, f"/ws/alarms?token={token}")
    opcode, payload = client.frame()
    assert opcode == CLOSE and int.from_bytes(payload[:2], "big") == 4401
    client.close()
    in_url = httpx.get(f"{server.url}/api/runs?token={token}", timeout=10)  # no such parameter: refused
    assert in_url.status_code == 422 and "token" in in_url.text and token not in in_url.text
    assert (
        httpx.get(f"{server.url}/api/runs", headers={"authorization": f"Bearer {token}"}, timeout=10).status_code == 200
    )
    wait_for(lambda: "/api/runs" in server.log.read_text(), 10, what="the access log line")
    log = server.log.read_text()
    assert token not in log and "token=***" in log
