"""The fault-injection suite: real `idopt serve` processes, real files, sockets and file systems.

Every wait is bounded (:func:`wait_for` raises after its timeout), so a fault that is not
survived fails its test instead of hanging it. A full or read-only disk is a small tmpfs mounted
over the data directory (this needs the right to mount: root, as CI runs; without it those tests
skip with the reason, and fail where ``IDOPT_REQUIRE_FAULTS=1``).
"""

from __future__ import annotations

import contextlib
import os
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.api.server import Server, free_port

QUICK_SUBSEA = """
name: subsea_faults
case: subsea
method: paper
cycles: {cycles}
covariance: {{estimate: {{observations: 60}}}}
shutdown: {{model: D2, consecutive: 4}}
plant:
  degradation:
    - {{cycles: [1, 4], model: H}}
    - {{cycles: [5, 8], blend: [H, D1], weight: [0.25, 1.0]}}
    - {{cycles: [9, null], model: D2}}
"""
FAST_CSTR = (
    "name: cstr_faults\ncase: cstr\nmethod: paper\nalgorithm: baseline\ncycles: {cycles}\n"
    "covariance: {{estimate: {{observations: 30}}}}\n"
)
YAML = {"content-type": "application/yaml"}


def wait_for(predicate, timeout: float, interval: float = 0.05, what: str = "the condition"):
    """Poll ``predicate()`` until it is truthy (its value is returned) or ``timeout`` s passed."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not hold within {timeout} s")
        time.sleep(interval)


def serve_once(data_dir: Path, timeout: float = 60, **env: str) -> subprocess.CompletedProcess:
    """``idopt serve`` that is expected to refuse to start: its exit code and output."""
    full = {**os.environ, "IDOPT_DATA_DIR": str(data_dir), "IDOPT_PORT": str(free_port()), **env}
    return subprocess.run(
        [sys.executable, "-m", "idopt", "serve"], env=full, capture_output=True, text=True, timeout=timeout
    )


def error_lines(done: subprocess.CompletedProcess) -> list[str]:
    """The lines of a refusal that are not the log of the start-up (JSON lines)."""
    return [line for line in done.stderr.splitlines() if line.strip() and not line.startswith("{")]


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(entry.name))
    return out


def worker_pids(server: Server) -> list[int]:
    """The server's pool processes (not multiprocessing's resource tracker)."""
    pids = []
    for pid in children(server.proc.pid):
        with contextlib.suppress(OSError):
            if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                pids.append(pid)
    return pids


@contextlib.contextmanager
def tmpfs(path: Path, size: str) -> Iterator[Path]:
    """A small file system of its own at ``path`` (a disk that can fill up or turn read-only)."""
    path.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(path)], capture_output=True, text=True
    )
    if done.returncode != 0:
        reason = f"cannot mount a tmpfs here ({done.stderr.strip() or done.returncode}): needs root"
        if os.environ.get("IDOPT_REQUIRE_FAULTS") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def remount(path: Path, options: str) -> None:
    subprocess.run(["mount", "-o", f"remount,{options}", str(path)], check=True, capture_output=True)


def fill(folder: Path) -> Path:
    """Fill the file system of ``folder`` to the last byte; the filler file is returned."""
    filler = folder / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        for size in (1 << 20, 1 << 12, 1):
            with contextlib.suppress(OSError):
                while os.write(fd, b"\0" * size):
                    pass
    finally:
        os.close(fd)
    return filler


def upload(api: httpx.Client, text: str) -> None:
    r = api.post("/api/scenarios", content=text, headers=YAML)
    assert r.status_code == 201, r.text


def strip(record: dict) -> dict:
    """A record without its wall-clock fields."""
    return {k: strip(v) if isinstance(v, dict) else v for k, v in record.items() if k != "seconds"}


class RawWebSocket:
    """A websocket client on a bare TCP socket, so that a test decides when (and whether) it reads."""

    def __init__(self, port: int, path: str, receive_buffer: int = 4096) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)  # before connect
        self.sock.settimeout(10)
        self.sock.connect(("127.0.0.1", port))
        self.sock.sendall(
            (
                f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                f"Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        assert head.startswith(b"HTTP/1.1 101"), head
        self.buffer = b""

    def _take(self, n: int) -> bytes:
        while len(self.buffer) < n:
            data = self.sock.recv(65536)
            if not data:
                raise EOFError("closed by the server")
            self.buffer += data
        out, self.buffer = self.buffer[:n], self.buffer[n:]
        return out

    def frame(self) -> tuple[int, bytes]:
        """The next data or close frame: (opcode, payload); pings are answered on the way."""
        while True:
            first, second = self._take(2)
            length = second & 0x7F
            if length == 126:
                length = struct.unpack("!H", self._take(2))[0]
            elif length == 127:
                length = struct.unpack("!Q", self._take(8))[0]
            opcode, payload = first & 0x0F, self._take(length)
            if opcode != 0x9:
                return opcode, payload
            mask = os.urandom(4)  # a client masks what it sends
            self.sock.sendall(
                bytes([0x8A, 0x80 | len(payload)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
            )

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()


@pytest.fixture
def running(tmp_path):
    """Start servers for a test and stop every one at its end, however it ends."""
    started: list[Server] = []

    def start(data_dir: Path | None = None, **env: str) -> Server:
        server = Server(data_dir or tmp_path / "data", env={"IDOPT_LOG_JSON": "false", **env}).start()
        started.append(server)
        return server

    yield start
    for server in started:
        if server.proc is not None and server.proc.poll() is None:
            server.kill()
