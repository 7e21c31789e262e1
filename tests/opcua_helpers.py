"""Shared by the OPC UA tests: a real asyncua plant server in this process (on its own loop), a TCP
relay that can cut the connection like a pulled cable, certificates made at test time, and the
comparison of two runs' records."""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import Awaitable, Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from idopt.plant.opcua import OpcUaConnection, PlantServer, PlantServerThread, ServerSecurity
from idopt.plant.opcua.certificates import make_certificate
from idopt.plant.opcua.loop import start_loop, stop_loop

#: quick bounds for tests on a loaded machine: short back-off, generous request timeouts
TEST_TIMING = {
    "publishing_interval": 0.01,
    "request_timeout": 10.0,
    "cycle_timeout": 60.0,
    "freshness": 20.0,
    "reconnect_initial": 0.05,
    "reconnect_max": 0.5,
}


def run_client(session: Callable[[], Awaitable[Any]], timeout: float = 30) -> Any:
    """Run an OPC UA client session to its end (at most ``timeout`` s) on a loop of its own thread,
    so it works whether or not the calling thread already runs a loop (playwright's sync API does)."""

    async def bounded() -> Any:
        return await asyncio.wait_for(session(), timeout)

    with ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, bounded()).result(timeout + 10)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"opc.tcp://127.0.0.1:{port}/idopt/"


@contextlib.contextmanager
def plant_server(scenario, seed: int, **kwargs: Any) -> Iterator[PlantServerThread]:
    """A running plant server of ``scenario`` (settling at once after a write unless told)."""
    kwargs.setdefault("settle", 0.0)
    kwargs.setdefault("endpoint", endpoint(free_port()))
    thread = PlantServerThread(PlantServer.from_scenario(scenario, seed=seed, **kwargs)).start()
    try:
        yield thread
    finally:
        thread.stop()


def connection(ep: str, **changes: Any) -> OpcUaConnection:
    return OpcUaConnection.model_validate({"endpoint": ep, "timing": TEST_TIMING, **changes})


class TcpRelay:
    """Forwards a local port to the plant server; :meth:`cut` drops every connection and refuses
    new ones (a network fault, not a protocol mock), :meth:`restore` accepts again."""

    def __init__(self, target_port: int) -> None:
        self.target_port, self.port = target_port, free_port()
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self.connections = 0

    def __enter__(self) -> TcpRelay:
        self._loop, self._thread = start_loop("tcp-relay")
        self.restore()
        return self

    def __exit__(self, *exc: object) -> None:
        self.cut()
        stop_loop(self._loop, self._thread, 10)

    def _run(self, coro: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(10)

    def restore(self) -> None:
        async def listen() -> None:
            self._server = await asyncio.start_server(self._accept, "127.0.0.1", self.port)

        self._run(listen())

    def cut(self) -> None:
        async def drop() -> None:
            if self._server is not None:
                self._server.close()
                await self._server.wait_closed()
                self._server = None
            for w in list(self._writers):
                w.transport.abort()
            self._writers.clear()

        self._run(drop())

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.connections += 1
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.target_port)
        except OSError:
            writer.transport.abort()
            return
        self._writers |= {writer, up_writer}

        async def pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
            try:
                while data := await src.read(65536):
                    dst.write(data)
                    await dst.drain()
            except (OSError, ConnectionError):
                pass
            finally:
                dst.transport.abort()

        await asyncio.gather(pipe(reader, up_writer), pipe(up_reader, writer))


def security_files(folder: Path) -> dict[str, Path]:
    """A server and a client certificate made now (self-signed), the server trusting the client."""
    server_cert, server_key = make_certificate(folder / "server", "server", "urn:idopt:plant-server", server=True)
    client_cert, client_key = make_certificate(folder / "client", "client", "urn:idopt:client", server=False)
    trusted = folder / "trusted"
    trusted.mkdir()
    (trusted / "client.der").write_bytes(client_cert.read_bytes())
    return {
        "server_cert": server_cert,
        "server_key": server_key,
        "client_cert": client_cert,
        "client_key": client_key,
        "trusted": trusted,
    }


def server_security(files: dict[str, Path], users: dict[str, str]) -> ServerSecurity:
    return ServerSecurity(files["server_cert"], files["server_key"], (files["trusted"],), users)


def client_security(
    files: dict[str, Path], username: str = "rto", password_env: str = "IDOPT_TEST_OPCUA_PASSWORD", **changes: Any
) -> dict[str, Any]:
    return {
        "certificate": str(files["client_cert"]),
        "private_key": str(files["client_key"]),
        "server_certificate": str(files["server_cert"]),
        "username": username,
        "password_env": password_env,
        **changes,
    }


#: record fields that differ between two runs by wall-clock time only
TIMINGS = {"seconds"}


def comparable(record: Any) -> Any:
    """A record (or part of it) without its wall-clock fields, floats kept as they are."""
    if isinstance(record, dict):
        return {k: comparable(v) for k, v in record.items() if k not in TIMINGS}
    if isinstance(record, list):
        return [comparable(v) for v in record]
    return record


def assert_same_records(got: list[dict], expected: list[dict], tol: float = 1e-9) -> None:
    """Every field of every record equal, numbers to ``tol`` (absolute and relative)."""
    assert len(got) == len(expected), (len(got), len(expected))

    def same(a: Any, b: Any, where: str) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} != {sorted(b)}"
            for k in a:
                same(a[k], b[k], f"{where}.{k}")
        elif isinstance(a, list) and isinstance(b, list):
            assert len(a) == len(b), f"{where}: {len(a)} != {len(b)} items"
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                same(x, y, f"{where}[{i}]")
        elif isinstance(a, float) and isinstance(b, float):
            assert abs(a - b) <= tol * max(1.0, abs(b)), f"{where}: {a!r} != {b!r}"
        else:
            assert a == b, f"{where}: {a!r} != {b!r}"

    for g, e in zip(got, expected, strict=True):
        same(comparable(g), comparable(e), f"cycle {e['cycle']}")
