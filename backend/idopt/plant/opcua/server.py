"""A simulated plant served over OPC UA (``idopt plant-server``): the same :class:`SimulatedPlant`
a run steps in-process, with its noise and degradation schedule, behind an asyncua server.

The plant advances one steady-state (SS) cycle when its setpoints are written and ``settle``
seconds have passed without another write, or every ``period`` seconds, or when
:meth:`PlantServer.advance` is called (the plant reaching its next steady state on its own).
Cycle 1 is published at start, at the scenario's initial input. A cycle's values share one
source timestamp; the cycle counter and the steady-state flag are written last. The server's
plant keeps its state over :meth:`PlantServer.stop` and :meth:`PlantServer.start` (an OPC UA
server that goes down and comes back).

Nodes (namespace ``urn:idopt:plant``, string ids ``Plant.<...>``): ``CycleCounter`` (UInt32),
``SteadyState`` (Boolean), ``Setpoints.<u>`` (writable), ``AppliedInputs.<u>``, ``Outputs.<y>``,
``Probes.<u>.Plus.<y>`` and ``Probes.<u>.Minus.<y>`` (with the ``ProbeStep`` property),
``Gradient.<y>.<u>`` (the plant's central-difference estimate), ``Disturbances.<d>``,
``Recommendation.<u>``, ``Recommendation.Identified`` and ``Recommendation.Cycle`` (writable:
where an advisory run publishes), ``Simulation.Truth`` (JSON: the noise-free state, outputs,
gradient, true state and health; a simulation's own facts), ``Info.Scenario``, ``Info.Case``,
``Info.Seed``. Every numeric node carries the ``EngineeringUnits`` and ``EURange`` properties.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar, cast
from urllib.parse import urlparse

import numpy as np
from asyncua import Node, Server, ua
from asyncua.common.callback import CallbackType, ServerItemCallback
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.server.user_managers import UserManager

from idopt.cases._base import Variable
from idopt.errors import InvalidInput
from idopt.plant import PlantFailure, Reading
from idopt.plant.opcua.config import PLANT_NAMESPACE, node_name
from idopt.plant.opcua.loop import start_loop, stop_loop
from idopt.simulator.plant import SimulatedPlant

log = logging.getLogger(__name__)
T = TypeVar("T")
#: the history of published cycles a server keeps (for tests and diagnosis)
HISTORY = 100_000


@dataclass(frozen=True)
class ServerSecurity:
    """Basic256Sha256 sign-and-encrypt only: the server's certificate and key, the folders of the
    client certificates it trusts (DER or PEM files, nothing else), and user names with passwords
    (none: anonymous users are admitted over the secure channel)."""

    certificate: Path
    private_key: Path
    trusted: tuple[Path, ...]
    users: dict[str, str] = field(default_factory=dict)
    application_uri: str = "urn:idopt:plant-server"


class _Users(UserManager):
    """asyncua's user manager: a known user name with its password, or nobody."""

    def __init__(self, users: dict[str, str]) -> None:
        self.users = users

    def get_user(
        self, iserver: Any, username: str | None = None, password: str | None = None, certificate: Any = None
    ) -> User | None:
        if username is not None and self.users.get(username) == password:
            return User(role=UserRole.User, name=username)
        return None


@dataclass(frozen=True)
class PublishedCycle:
    """What the server published for one cycle (its own log, never read by a client)."""

    counter: int
    u: np.ndarray
    reading: Reading | None
    error: str | None = None


def _eu(unit: str) -> ua.EUInformation:
    return ua.EUInformation(
        NamespaceUri="http://www.opcfoundation.org/UA/units/un/cefact",
        UnitId=-1,
        DisplayName=ua.LocalizedText(unit),
        Description=ua.LocalizedText(unit),
    )


def _stamped(value: Any, kind: ua.VariantType, ts: datetime) -> ua.DataValue:
    stamp = cast(ua.DateTime, ts)  # asyncua annotates its own datetime subclass
    return ua.DataValue(ua.Variant(value, kind), SourceTimestamp=stamp, ServerTimestamp=stamp)


def _bad(code: int, ts: datetime) -> ua.DataValue:
    stamp = cast(ua.DateTime, ts)
    return ua.DataValue(StatusCode=ua.StatusCode(ua.UInt32(code)), SourceTimestamp=stamp, ServerTimestamp=stamp)


def _nid(name: str, idx: int) -> ua.NodeId:
    return ua.NodeId(ua.String(name), ua.Int16(idx))


class PlantServer:
    """An OPC UA server around a simulated plant.

    Args:
        plant: the simulated plant (see :func:`idopt.engine.assembly.simulated_plant`).
        u0: the initial setpoints, shape (n_u,).
        endpoint: where to listen, ``opc.tcp://host:port/path``.
        settle: seconds from the last setpoint write to the next cycle; None: writes do not advance.
        period: seconds between cycles without a write; None: no timer.
        security: None serves without security (a loopback demo); else Basic256Sha256 only.
        info: ``Info.*`` strings (scenario, case, seed).
    """

    def __init__(
        self,
        plant: SimulatedPlant,
        u0: np.ndarray,
        endpoint: str = "opc.tcp://127.0.0.1:4840/idopt/",
        settle: float | None = 1.0,
        period: float | None = None,
        security: ServerSecurity | None = None,
        info: dict[str, str] | None = None,
    ) -> None:
        self.plant, self.case = plant, plant.case
        self.endpoint, self.settle, self.period, self.security = endpoint, settle, period, security
        self.info = info or {}
        self.u = np.array(u0, dtype=float)
        self.counter = 0
        self.history: list[PublishedCycle] = []
        #: sensor faults to publish: {(counter, node name): "bad" | "frozen" | a value}
        self.faults: dict[tuple[int, str], str | float] = {}
        self._server: Server | None = None
        self._nodes: dict[str, Node] = {}
        self._last: dict[str, ua.DataValue] = {}  # the current value of every node, republished after a restart
        self._setpoints: dict[ua.NodeId, int] = {}
        self._lock = asyncio.Lock()
        self._pending: asyncio.Task[None] | None = None
        self._timer: asyncio.Task[None] | None = None
        self._last_cycle_at = 0.0
        self._cycle_event: asyncio.Event | None = None
        self.writes = 0  # setpoint writes by clients so far

    @classmethod
    def from_scenario(
        cls, scenario, seed: int | None = None, noise_file: str | None = None, **kwargs: Any
    ) -> PlantServer:
        """The server of a scenario's simulated plant (its noise from ``seed``, default the scenario's)."""
        from idopt.engine.assembly import initial_input, simulated_plant

        plant, _ = simulated_plant(scenario, seed, noise_file, horizon=None)
        info = {"Scenario": scenario.name, "Case": scenario.case, "Seed": str(scenario.seed if seed is None else seed)}
        return cls(plant, initial_input(plant.case, scenario), info=info, **kwargs)

    # --- life cycle ----------------------------------------------------------------------------------
    async def start(self) -> None:
        """Listen; publish cycle 1 (first start) or the last cycle again (after :meth:`stop`)."""
        server = Server(user_manager=_Users(self.security.users) if self.security and self.security.users else None)
        await server.init()
        server.set_server_name("idopt simulated plant")
        server.set_endpoint(self.endpoint)
        if self.security is None:
            server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
            server.set_identity_tokens([ua.AnonymousIdentityToken])
        else:
            sec = self.security
            await server.set_application_uri(sec.application_uri)
            server.set_security_policy([ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt])
            server.set_identity_tokens([ua.UserNameIdentityToken] if sec.users else [ua.AnonymousIdentityToken])
            await server.load_certificate(str(sec.certificate))
            await server.load_private_key(str(sec.private_key))
            store = TrustStore(list(sec.trusted), [])
            try:
                await store.load()
            except ValueError:  # asyncua: "can't create an empty store"
                raise InvalidInput(
                    f"no trusted client certificate (DER or PEM) in {', '.join(map(str, sec.trusted))}: "
                    "put each client's certificate there"
                ) from None
            server.set_certificate_validator(
                CertificateValidator(
                    CertificateValidatorOptions.TRUSTED_VALIDATION | CertificateValidatorOptions.PEER_CLIENT, store
                )
            )
        idx = await server.register_namespace(PLANT_NAMESPACE)
        await self._build(server, idx)
        server.subscribe_server_callback(CallbackType.PostWrite, self._post_write)
        await server.start()
        self._server = server
        self._cycle_event = asyncio.Event()
        for name, value in self._last.items():
            await server.write_attribute_value(self._nodes[name].nodeid, value)
        if self.counter == 0:
            await self.advance()
        if self.period is not None:
            self._timer = asyncio.create_task(self._tick())
        log.info("plant server listening on %s (cycle %d)", self.endpoint, self.counter)

    async def stop(self) -> None:
        """Stop listening (connected clients lose their connection); the plant keeps its state."""
        for task in (self._pending, self._timer):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        self._pending = self._timer = None
        if self._server is not None:
            await self._server.stop()
            self._server = None

    async def __aenter__(self) -> PlantServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # --- address space ---------------------------------------------------------------------------------
    async def _build(self, server: Server, idx: int) -> None:
        case = self.case
        self._nodes, self._setpoints = {}, {}
        root = await server.nodes.objects.add_object(_nid(node_name(), idx), ua.QualifiedName("Plant", idx))
        folders: dict[str, Node] = {}

        async def folder(*parts: str) -> Node:
            key = ".".join(parts)
            if key not in folders:
                parent = await folder(*parts[:-1]) if len(parts) > 1 else root
                folders[key] = await parent.add_folder(_nid(node_name(*parts), idx), ua.QualifiedName(parts[-1], idx))
            return folders[key]

        async def var(
            parts: tuple[str, ...], value: ua.Variant, writable: bool = False, meta: Variable | None = None
        ) -> Node:
            parent = await folder(*parts[:-1]) if len(parts) > 1 else root
            name = node_name(*parts)
            node = await parent.add_variable(_nid(name, idx), ua.QualifiedName(parts[-1], idx), value)
            if writable:
                await node.set_writable()
            if meta is not None:
                await node.add_property(
                    _nid(f"{name}.EngineeringUnits", idx), ua.QualifiedName("EngineeringUnits", 0), _eu(meta.unit)
                )
                await node.add_property(
                    _nid(f"{name}.EURange", idx),
                    ua.QualifiedName("EURange", 0),
                    ua.Range(float(meta.lower), float(meta.upper)),
                )
            self._nodes[name] = node
            return node

        def dbl(v: float = 0.0) -> ua.Variant:
            return ua.Variant(float(v), ua.VariantType.Double)

        for key, text in self.info.items():
            await var(("Info", key), ua.Variant(text, ua.VariantType.String))
        await var(("CycleCounter",), ua.Variant(self.counter, ua.VariantType.UInt32))
        await var(("SteadyState",), ua.Variant(False, ua.VariantType.Boolean))
        for j, v in enumerate(case.inputs):
            sp = await var(("Setpoints", v.name), dbl(self.u[j]), writable=True, meta=v)
            self._setpoints[sp.nodeid] = j
            await var(("AppliedInputs", v.name), dbl(self.u[j]), meta=v)
            await var(("Recommendation", v.name), dbl(self.u[j]), writable=True, meta=v)
        await var(("Recommendation", "Identified"), ua.Variant("", ua.VariantType.String), writable=True)
        await var(("Recommendation", "Cycle"), ua.Variant(0, ua.VariantType.UInt32), writable=True)
        for y in case.outputs:
            await var(("Outputs", y.name), dbl(), meta=y)
        for j, u in enumerate(case.inputs):
            probes = await folder("Probes", u.name)
            await probes.add_property(
                _nid(f"{node_name('Probes', u.name)}.ProbeStep", idx),
                ua.QualifiedName("ProbeStep", idx),
                float(self.plant.step[j]),
            )
            for side in ("Plus", "Minus"):
                for y in case.outputs:
                    await var(("Probes", u.name, side, y.name), dbl(), meta=y)
        for y in case.outputs:
            for u in case.inputs:
                await var(("Gradient", y.name, u.name), dbl(), meta=Variable(y.name, f"({y.unit})/({u.unit})"))
        for d in case.disturbances:
            await var(("Disturbances", d.name), dbl(), meta=d)
        await var(("Simulation", "Truth"), ua.Variant("{}", ua.VariantType.String))

    # --- writes and cycles -----------------------------------------------------------------------------------
    async def _post_write(self, event: ServerItemCallback, _dispatcher: Any) -> None:
        """A client wrote setpoints: the plant leaves its steady state and settles again."""
        if not event.is_external:
            return
        written = [
            w.NodeId
            for w, status in zip(event.request_params.NodesToWrite, event.response_params, strict=True)
            if status.is_good() and w.AttributeId == ua.AttributeIds.Value
        ]
        if not any(nid in self._setpoints for nid in written):
            self._wake()  # a recommendation was published
            return
        self.writes += 1
        await self._write(node_name("SteadyState"), _stamped(False, ua.VariantType.Boolean, datetime.now(UTC)))
        self._wake()
        if self.settle is None:
            return
        if self._pending is not None:
            self._pending.cancel()  # settling starts again from the last write
        self._pending = asyncio.create_task(self._advance_after(self.settle))

    async def _advance_after(self, delay: float) -> None:
        await asyncio.sleep(delay)
        self._pending = None  # from here on a new write schedules a new cycle and cannot cancel this one
        await self.advance()

    async def _tick(self) -> None:
        assert self.period is not None
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(max(0.0, self._last_cycle_at + self.period - loop.time()))
            if self._pending is None and loop.time() >= self._last_cycle_at + self.period:
                await self.advance()

    def _current_setpoints(self) -> np.ndarray:
        assert self._server is not None
        u = self.u.copy()
        for nodeid, j in self._setpoints.items():
            value = self._server.read_attribute_value(nodeid).Value
            if value is not None and isinstance(value.Value, float):
                u[j] = value.Value
        return u

    async def advance(self) -> int:
        """One SS cycle at the current setpoints; returns its counter."""
        async with self._lock:
            k = self.counter + 1
            self.u = u = self._current_setpoints()
            try:
                reading: Reading | None = await asyncio.to_thread(self.plant.observe, k, u)
                error = None
            except PlantFailure as exc:  # no steady state at these setpoints: the sensors fail
                reading, error = None, str(exc)
                log.warning("plant cycle %d: %s", k, exc)
            await self._publish(k, u, reading)
            self.counter = k
            self.history.append(PublishedCycle(k, u.copy(), reading, error))
            del self.history[:-HISTORY]
            self._last_cycle_at = asyncio.get_running_loop().time()
            self._wake()
            return k

    async def wait_for(self, what: str, done: Callable[[], bool], timeout: float) -> None:
        """Wait (at most ``timeout`` s) until ``done()``, checked after every cycle and write."""

        async def reached() -> None:
            while not done():
                assert self._cycle_event is not None
                await self._cycle_event.wait()

        try:
            await asyncio.wait_for(reached(), timeout)
        except TimeoutError:
            raise TimeoutError(
                f"the plant server: {what} did not happen within {timeout} s (at cycle "
                f"{self.counter}, {self.writes} setpoint writes)"
            ) from None

    async def wait_cycle(self, counter: int, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until cycle ``counter`` is published."""
        await self.wait_for(f"cycle {counter}", lambda: self.counter >= counter, timeout)

    async def wait_writes(self, count: int, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until clients wrote the setpoints ``count`` times in all."""
        await self.wait_for(f"setpoint write {count}", lambda: self.writes >= count, timeout)

    def _wake(self) -> None:
        if self._cycle_event is not None:
            self._cycle_event.set()
            self._cycle_event = asyncio.Event()

    async def _publish(self, k: int, u: np.ndarray, reading: Reading | None) -> None:
        case, ts = self.case, datetime.now(UTC)
        values: dict[str, float] = {}
        for j, v in enumerate(case.inputs):
            values[node_name("AppliedInputs", v.name)] = u[j]
        if reading is not None:
            obs, ev = reading.observation, reading.evaluations
            assert ev is not None
            for i, y in enumerate(case.outputs):
                values[node_name("Outputs", y.name)] = obs.y[i]
                for j, v in enumerate(case.inputs):
                    values[node_name("Probes", v.name, "Plus", y.name)] = ev[1 + 2 * j, i]
                    values[node_name("Probes", v.name, "Minus", y.name)] = ev[2 + 2 * j, i]
                    values[node_name("Gradient", y.name, v.name)] = obs.dydu[i, j]
            for i, d in enumerate(case.disturbances):
                values[node_name("Disturbances", d.name)] = obs.disturbance[i]
        names = [node_name("AppliedInputs", v.name) for v in case.inputs]
        names += [node_name("Outputs", y.name) for y in case.outputs]
        names += [
            node_name("Probes", v.name, s, y.name) for v in case.inputs for s in ("Plus", "Minus") for y in case.outputs
        ]
        names += [node_name("Gradient", y.name, v.name) for y in case.outputs for v in case.inputs]
        names += [node_name("Disturbances", d.name) for d in case.disturbances]
        for name in names:  # a value missing (no steady state) is published Bad
            await self._publish_value(k, name, values.get(name), ts)
        truth = (
            "{}"
            if reading is None or reading.truth is None
            else json.dumps(
                {
                    "state": reading.truth.label,
                    "health": reading.truth.health,
                    "plant_cycle": reading.truth.plant_cycle,
                    "x": reading.truth.x.tolist(),
                    "y": reading.truth.y.tolist(),
                    "dydu": reading.truth.dydu.tolist(),
                }
            )
        )
        await self._write(node_name("Simulation", "Truth"), _stamped(truth, ua.VariantType.String, ts))
        await self._write(node_name("CycleCounter"), _stamped(k, ua.VariantType.UInt32, ts))
        await self._write(node_name("SteadyState"), _stamped(True, ua.VariantType.Boolean, ts))

    async def _publish_value(self, k: int, name: str, value: float | None, ts: datetime) -> None:
        fault = self.faults.pop((k, name), None)
        if fault == "frozen":
            return
        if value is None or fault == "bad":  # no value (no steady state) or a failed sensor
            code = ua.StatusCodes.BadSensorFailure if fault == "bad" else ua.StatusCodes.BadDeviceFailure
            await self._write(name, _bad(code, ts))
            return
        shown = float(fault) if isinstance(fault, float) else float(value)  # a fault's value: a sensor out of range
        await self._write(name, _stamped(shown, ua.VariantType.Double, ts))

    async def _write(self, name: str, value: ua.DataValue) -> None:
        assert self._server is not None
        self._last[name] = value
        await self._server.write_attribute_value(self._nodes[name].nodeid, value)

    @property
    def port(self) -> int:
        port = urlparse(self.endpoint).port
        assert port is not None, f"no port in {self.endpoint}"
        return port

    def value(self, *parts: str) -> Any:
        """The current value of ``Plant.<parts>`` (None when it has none or is Bad)."""
        dv = self.server.read_attribute_value(self.node_id(*parts))
        return dv.Value.Value if dv.Value is not None else None

    def node_id(self, *parts: str) -> ua.NodeId:
        """The node id of ``Plant.<parts>`` on the running server."""
        return self._nodes[node_name(*parts)].nodeid

    @property
    def server(self) -> Server:
        assert self._server is not None, "the plant server is not running"
        return self._server


class PlantServerThread:
    """A :class:`PlantServer` on its own event loop in a daemon thread, for synchronous callers
    (``idopt serve --plant-server``, tests). Every call waits at most its ``timeout``."""

    def __init__(self, server: PlantServer) -> None:
        self.server = server
        self._loop, self._thread = start_loop("plant-server")

    def start(self, timeout: float = 60.0) -> PlantServerThread:
        try:
            self.call(self.server.start, timeout)
        except BaseException:
            stop_loop(self._loop, self._thread, timeout)
            raise
        return self

    def call(self, fn: Callable[[], Awaitable[T]], timeout: float = 30.0) -> T:
        """Run ``fn()`` on the server's loop; its result (or its exception)."""

        async def run() -> T:
            return await fn()

        return asyncio.run_coroutine_threadsafe(run(), self._loop).result(timeout)

    def stop(self, timeout: float = 30.0) -> None:
        if not self._thread.is_alive():
            return
        try:
            self.call(self.server.stop, timeout)
        finally:
            stop_loop(self._loop, self._thread, timeout)


__all__ = ["PlantServer", "PlantServerThread", "PublishedCycle", "ServerSecurity"]
