"""One session with a plant's OPC UA server (asyncua): connect with the configured security, check
the node map against the server (every node exists and holds the right type), subscribe to every
mapped node, and read a cycle's values from the subscription once its counter moves.

Every failure is a :class:`~idopt.plant.PlantUnavailable` whose message names the endpoint, the
node and what is wrong; every wait is bounded by the connection's ``timing``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from asyncua import Client, ua
from asyncua.common.subscription import DataChangeEvent, StatusChangeEvent, Subscription
from asyncua.crypto import security_policies

from idopt.errors import InvalidInput
from idopt.plant import PlantUnavailable
from idopt.plant.opcua.config import NodeMap, OpcUaConnection

log = logging.getLogger(__name__)

#: OPC UA built-in data types (ns=0) by what a mapped node must hold
NUMBER = frozenset(range(2, 12))  # SByte .. Double
INTEGER = frozenset(range(2, 10))
FLOATING = frozenset({10, 11})
TYPE_OF = {
    "number": NUMBER,
    "integer": INTEGER,
    "floating": FLOATING,
    "boolean": frozenset({1}),
    "string": frozenset({12}),
}
TYPE_WORDS = {
    "number": "a number",
    "integer": "an integer",
    "floating": "a floating-point number",
    "boolean": "a Boolean",
    "string": "a string",
}


@dataclass(frozen=True)
class Watched:
    """A mapped node: what it is (``role``, e.g. ``outputs.Cb``), its id, the type it must hold."""

    role: str
    text: str
    kind: str
    node: ua.NodeId | None = None
    dtype: int = 11  # the built-in data type the server holds (Double until checked)


@dataclass(frozen=True)
class Sample:
    """The latest value of a node from the subscription."""

    value: Any
    status: ua.StatusCode
    time: datetime | None  # source timestamp (the server's where the source gives none)


def watched_nodes(nodes: NodeMap) -> list[Watched]:
    """Every node of the map with its role and the type it must hold."""
    out = [Watched("cycle", nodes.cycle, "integer")]
    if nodes.steady:
        out.append(Watched("steady", nodes.steady, "boolean"))
    for name, inp in nodes.inputs.items():
        out.append(Watched(f"setpoints.{name}", inp.setpoint, "floating"))
        if inp.applied:
            out.append(Watched(f"applied.{name}", inp.applied, "number"))
        if inp.recommendation:
            out.append(Watched(f"recommendation.{name}", inp.recommendation, "floating"))
    out += [Watched(f"outputs.{o}", n, "number") for o, n in nodes.outputs.items()]
    for o, row in (nodes.gradient or {}).items():
        out += [Watched(f"gradient.{o}.{i}", n, "number") for i, n in row.items()]
    for i, p in (nodes.probes or {}).items():
        out += [Watched(f"probes.{i}.plus.{o}", n, "number") for o, n in p.plus.items()]
        out += [Watched(f"probes.{i}.minus.{o}", n, "number") for o, n in p.minus.items()]
    out += [Watched(f"disturbances.{d}", n, "number") for d, n in nodes.disturbances.items()]
    if nodes.identified:
        out.append(Watched("identified", nodes.identified, "string"))
    if nodes.recommendation_cycle:
        out.append(Watched("recommendation_cycle", nodes.recommendation_cycle, "integer"))
    if nodes.truth:
        out.append(Watched("truth", nodes.truth, "string"))
    return out


#: roles written by the client, not read with a cycle
WRITTEN = ("setpoints.", "recommendation.", "identified", "recommendation_cycle")


class Link:
    """A connected session; :meth:`open` it, then read cycles and write until :meth:`close`.

    ``on_change`` is called (on this loop) after every notification and when the connection is lost.
    """

    def __init__(self, connection: OpcUaConnection, nodes: NodeMap, on_change: Callable[[], None]) -> None:
        self.conn, self.nodes, self.timing = connection, nodes, connection.timing
        self.endpoint = connection.endpoint
        self.on_change = on_change
        self.watched: dict[str, Watched] = {}
        self.samples: dict[str, Sample] = {}
        self.validity: dict[str, tuple[float, float]] = {}
        self.lost: str | None = None  # why the connection is gone (None while it holds)
        self._client: Client | None = None
        self._subscription: Subscription | None = None
        self._consumer: asyncio.Task[None] | None = None
        self._changed = asyncio.Event()

    # --- connecting --------------------------------------------------------------------------------
    async def open(self) -> None:
        t = self.timing
        client = Client(self.endpoint, timeout=t.request_timeout, watchdog_intervall=min(1.0, t.request_timeout))
        client.connection_lost_callback = self._connection_lost
        client.session_timeout = 600_000  # ms: what asyncua servers grant at most (no warning at connect)
        sec = self.conn.security
        try:
            if sec is not None:
                client.application_uri = sec.application_uri
                if sec.username is not None:
                    client.set_user(sec.username)
                    client.set_password(sec.password() or "")
                await client.set_security(
                    security_policies.SecurityPolicyBasic256Sha256,
                    sec.certificate,
                    sec.private_key,
                    server_certificate=sec.server_certificate,
                    mode=getattr(ua.MessageSecurityMode, sec.mode),
                )
        except InvalidInput as exc:
            raise PlantUnavailable(f"{self.endpoint}: {exc}", kind="security") from None
        except (OSError, ValueError) as exc:
            raise PlantUnavailable(
                f"{self.endpoint}: the security files cannot be read: {exc}", kind="security"
            ) from None
        try:
            await asyncio.wait_for(client.connect(), t.request_timeout * 2)
        except (ua.UaStatusCodeError, ua.UaError) as exc:
            kind = "security" if _security_code(exc) else "connection"
            raise PlantUnavailable(f"{self.endpoint} refused the session: {_describe(exc)}", kind=kind) from None
        except (OSError, TimeoutError) as exc:
            raise PlantUnavailable(f"cannot connect to {self.endpoint}: {_describe(exc)}") from None
        self._client = client
        try:
            await self._check_nodes(client)
            await self._subscribe(client)
            await self._first_values()
        except BaseException:
            await self.close()
            raise
        log.info("connected to %s (%d nodes)", self.endpoint, len(self.watched))

    async def _check_nodes(self, client: Client) -> None:
        """Resolve every node id and check that it exists and holds the type its role needs."""
        resolved = [Watched(w.role, w.text, w.kind, await self._resolve(client, w)) for w in watched_nodes(self.nodes)]
        data_types = await self._request(
            client.read_attributes([client.get_node(_id(w)) for w in resolved], ua.AttributeIds.DataType),
            "reading the node map",
        )
        for w, dv in zip(resolved, data_types, strict=True):
            if dv.StatusCode is not None and not dv.StatusCode.is_good():
                raise PlantUnavailable(
                    f"{self.endpoint}: node {w.text} ({w.role}) does not exist on the server ({dv.StatusCode.name})",
                    kind="node_map",
                    source=w.role,
                )
            dtype = dv.Value.Value if dv.Value is not None else None
            ok = isinstance(dtype, ua.NodeId) and dtype.NamespaceIndex == 0 and dtype.Identifier in TYPE_OF[w.kind]
            if not ok:
                raise PlantUnavailable(
                    f"{self.endpoint}: node {w.text} ({w.role}) holds {_type_name(dtype)}; "
                    f"it must hold {TYPE_WORDS[w.kind]}",
                    kind="node_map",
                    source=w.role,
                )
            assert isinstance(dtype, ua.NodeId)
            self.watched[w.role] = Watched(w.role, w.text, w.kind, w.node, int(dtype.Identifier))
        for name in self.nodes.outputs:
            self.validity[name] = await self._validity(client, name)

    async def _resolve(self, client: Client, w: Watched) -> ua.NodeId:
        parsed = ua.NodeId.from_string(w.text)
        uri = getattr(parsed, "NamespaceUri", None)
        if not uri:
            return ua.NodeId(parsed.Identifier, parsed.NamespaceIndex, parsed.NodeIdType)
        try:
            index = await self._request(client.get_namespace_index(uri), "reading the namespaces")
        except ValueError:
            raise PlantUnavailable(
                f"{self.endpoint}: namespace {uri} of node {w.text} ({w.role}) is not on the server",
                kind="node_map",
                source=w.role,
            ) from None
        return ua.NodeId(parsed.Identifier, index, parsed.NodeIdType)

    async def _validity(self, client: Client, output: str) -> tuple[float, float]:
        """The configured validity range of an output, else its node's EURange property, else none."""
        given = self.conn.validity.get(output)
        if given is not None:
            return (-math.inf if given.lower is None else given.lower, math.inf if given.upper is None else given.upper)
        node = client.get_node(_id(self.watched[f"outputs.{output}"]))
        try:
            prop = await self._request(node.get_child(ua.QualifiedName("EURange", 0)), "reading EURange")
            value = await self._request(prop.read_value(), "reading EURange")
        except ua.UaStatusCodeError:
            return (-math.inf, math.inf)
        if isinstance(value, ua.Range):
            return (float(value.Low), float(value.High))
        return (-math.inf, math.inf)

    async def _subscribe(self, client: Client) -> None:
        t = self.timing
        sub = await self._request(
            client.create_subscription(t.publishing_interval * 1000, None, queue_maxsize=10_000),
            "creating the subscription",
        )
        roles = list(self.watched)
        requests = []
        for handle, role in enumerate(roles, start=1):
            params = ua.MonitoringParameters(
                ClientHandle=handle,
                SamplingInterval=0.0,
                QueueSize=1,
                DiscardOldest=True,
                # a cycle re-stamps a value that did not change: the timestamp must notify too
                Filter=ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp),
            )
            requests.append(
                ua.MonitoredItemCreateRequest(
                    ItemToMonitor=ua.ReadValueId(NodeId=self.watched[role].node, AttributeId=ua.AttributeIds.Value),
                    MonitoringMode=ua.MonitoringMode.Reporting,
                    RequestedParameters=params,
                )
            )
        results = await self._request(sub.create_monitored_items(requests), "subscribing")
        for role, result in zip(roles, results, strict=True):
            if isinstance(result, ua.StatusCode):
                w = self.watched[role]
                raise PlantUnavailable(
                    f"{self.endpoint}: node {w.text} ({role}) cannot be monitored ({result.name})",
                    kind="node_map",
                    source=role,
                )
        self._subscription = sub
        self._consumer = asyncio.create_task(self._consume(sub, roles))

    async def _first_values(self) -> None:
        """Wait for the subscription's first value of every node (the state the session starts from)."""
        deadline = asyncio.get_running_loop().time() + self.timing.request_timeout + self.timing.freshness
        while (missing := [r for r in self.watched if r not in self.samples]) and await self._wait_change(deadline):
            self._check_alive()
        self._check_alive()
        if missing:
            raise PlantUnavailable(
                f"{self.endpoint}: no value of {', '.join(missing)} arrived by subscription",
                kind="node_map",
                source=",".join(missing),
            )

    async def _consume(self, sub: Subscription, roles: list[str]) -> None:
        try:
            async for event in sub:
                if isinstance(event, DataChangeEvent):
                    item = event.data.monitored_item
                    dv = item.Value
                    role = roles[item.ClientHandle - 1]
                    self.samples[role] = Sample(
                        dv.Value.Value if dv.Value is not None else None,
                        dv.StatusCode or ua.StatusCode(),
                        dv.SourceTimestamp or dv.ServerTimestamp,
                    )
                elif isinstance(event, StatusChangeEvent) and not event.notification.Status.is_good():
                    self._set_lost(f"the server ended the subscription ({event.notification.Status.name})")
                self._notify()
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # the iterator ends with the connection
            self._set_lost(f"the subscription failed: {_describe(exc)}")

    async def _connection_lost(self, exc: Exception) -> None:
        self._set_lost(_describe(exc))

    def _set_lost(self, why: str) -> None:
        if self.lost is None:
            self.lost = why
            log.warning("connection to %s lost: %s", self.endpoint, why)
        self._notify()

    def _notify(self) -> None:
        self._changed.set()
        self._changed = asyncio.Event()
        self.on_change()

    async def close(self) -> None:
        """End the session (quietly: the connection may be gone already)."""
        if self._consumer is not None:
            self._consumer.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._consumer
            self._consumer = None
        client, self._client = self._client, None
        if client is not None:
            client.connection_lost_callback = None
            try:
                await asyncio.wait_for(client.disconnect(), self.timing.request_timeout)
            except Exception as exc:  # already gone, or the server stopped answering
                log.debug("disconnect from %s: %s", self.endpoint, _describe(exc))
                client.disconnect_socket()
        self.lost = self.lost or "closed"

    # --- reading ---------------------------------------------------------------------------------------
    async def _request(self, coro: Any, what: str) -> Any:
        try:
            return await asyncio.wait_for(coro, self.timing.request_timeout)
        except TimeoutError:
            raise PlantUnavailable(
                f"{self.endpoint} did not answer within {self.timing.request_timeout} s ({what})"
            ) from None
        except (ConnectionError, OSError) as exc:
            raise PlantUnavailable(f"lost the connection to {self.endpoint} ({what}): {_describe(exc)}") from None

    def counter(self) -> int | None:
        """The plant's cycle counter as last notified (None: not yet, or not Good)."""
        s = self.samples.get("cycle")
        return int(s.value) if s is not None and s.status.is_good() and isinstance(s.value, int) else None

    def cycle_ready(self, minimum: int) -> int | None:
        """The counter if it is at least ``minimum`` and the plant is at steady state (else None)."""
        counter = self.counter()
        if counter is None or counter < minimum:
            return None
        if "steady" in self.watched:
            steady, stamp = self.samples.get("steady"), self.samples["cycle"].time
            if steady is None or steady.value is not True or not steady.status.is_good():
                return None
            if stamp is not None and steady.time is not None and steady.time < stamp:
                return None
        return counter

    def _check_alive(self) -> None:
        if self.lost is not None:
            raise PlantUnavailable(f"lost the connection to {self.endpoint}: {self.lost}")

    async def _wait_change(self, deadline: float) -> bool:
        """Wait for the next notification until the loop time ``deadline``; False when it passed."""
        remaining = deadline - asyncio.get_running_loop().time()
        if remaining <= 0:
            return False
        try:
            await asyncio.wait_for(self._changed.wait(), remaining)
        except TimeoutError:
            return False
        return True

    async def wait_cycle(self, minimum: int, timeout: float) -> int:
        """Wait until the plant is at a steady state numbered ``minimum`` or more; its counter."""
        deadline = asyncio.get_running_loop().time() + timeout
        while True:
            self._check_alive()
            counter = self.cycle_ready(minimum)
            if counter is not None:
                return counter
            now = self.counter()
            if now is not None and now < minimum - 1:
                raise PlantUnavailable(
                    f"{self.endpoint}: the plant's cycle counter went back from {minimum - 1} to "
                    f"{now} (its server restarted without its state?); the run holds",
                    kind="connection",
                    source="cycle",
                )
            if not await self._wait_change(deadline):
                self._check_alive()
                raise PlantUnavailable(
                    f"{self.endpoint}: no steady-state cycle {minimum} from the plant within "
                    f"{timeout:g} s (counter at {self.counter()})",
                    kind="timeout",
                )

    async def read_cycle(self, counter: int) -> dict[str, Any]:
        """The values of cycle ``counter`` by role; every one Good, fresh and in its validity range.

        Waits (at most ``timing.freshness``) for every value stamped with this cycle; raises
        :class:`PlantUnavailable` of kind ``data`` naming each value that is not usable.
        """
        roles = [r for r in self.watched if r not in ("cycle", "steady") and not r.startswith(WRITTEN)]
        stamp = self.samples["cycle"].time
        oldest = None if stamp is None else stamp - timedelta(seconds=self.timing.max_age)

        def stale(role: str) -> bool:
            s = self.samples.get(role)
            return s is None or (oldest is not None and s.time is not None and s.time < oldest)

        deadline = asyncio.get_running_loop().time() + self.timing.freshness
        while any(stale(r) for r in roles) and await self._wait_change(deadline):
            self._check_alive()
        self._check_alive()
        if self.counter() != counter:
            raise PlantUnavailable(
                f"{self.endpoint}: the plant moved on to cycle {self.counter()} while cycle {counter} was read",
                kind="data",
                source="cycle",
            )
        problems, values = [], {}
        for role in roles:
            s = self.samples.get(role)
            w = self.watched[role]
            if s is None or stale(role):
                when = "never" if s is None or s.time is None else s.time.isoformat()
                problems.append((role, f"{role} ({w.text}) is stale: last updated {when}, before cycle {counter}"))
            elif not s.status.is_good():
                problems.append((role, f"{role} ({w.text}) is {s.status.name} at cycle {counter}"))
            elif role == "truth":
                values[role] = json.loads(s.value) if isinstance(s.value, str) and s.value != "{}" else None
            elif not isinstance(s.value, int | float) or isinstance(s.value, bool) or not math.isfinite(s.value):
                problems.append((role, f"{role} ({w.text}) = {s.value!r} at cycle {counter}: not a finite number"))
            else:
                values[role] = float(s.value)
                kind, _, name = role.partition(".")
                low, high = (
                    self.validity.get(name, (-math.inf, math.inf)) if kind == "outputs" else (-math.inf, math.inf)
                )
                if not low <= s.value <= high:
                    problems.append(
                        (
                            role,
                            f"{role} = {s.value:.6g} at cycle {counter} is outside its validity "
                            f"range [{low:g}, {high:g}]",
                        )
                    )
        if problems:
            raise PlantUnavailable(
                "; ".join(m for _, m in problems), kind="data", source=",".join(r for r, _ in problems)
            )
        return values

    def value(self, role: str) -> float | None:
        """The latest Good value of a node (e.g. ``setpoints.F1``), else None."""
        s = self.samples.get(role)
        if s is None or not s.status.is_good() or not isinstance(s.value, int | float):
            return None
        return float(s.value)

    # --- writing ------------------------------------------------------------------------------------------
    async def write(self, values: dict[str, Any], what: str) -> None:
        """Write ``{role: value}`` in one request; every node must accept its value."""
        self._check_alive()
        assert self._client is not None
        roles = list(values)
        nodes = [self._client.get_node(_id(self.watched[r])) for r in roles]
        dvs = [ua.DataValue(_variant(self.watched[r], values[r])) for r in roles]
        try:
            results = await self._request(
                self._client.uaclient.write_attributes([n.nodeid for n in nodes], dvs, ua.AttributeIds.Value), what
            )
        except ua.UaStatusCodeError as exc:
            raise PlantUnavailable(f"{self.endpoint} refused {what}: {_describe(exc)}", kind="write") from None
        refused = [
            f"{r} ({self.watched[r].text}): {st.name}" for r, st in zip(roles, results, strict=True) if not st.is_good()
        ]
        if refused:
            raise PlantUnavailable(
                f"{self.endpoint} refused {what}: {'; '.join(refused)}", kind="write", source=",".join(roles)
            )


def _id(w: Watched) -> ua.NodeId:
    assert w.node is not None, f"{w.role} is not resolved"
    return w.node


def _variant(w: Watched, value: Any) -> ua.Variant:
    """``value`` as the node's own data type (a server refuses a write of another type)."""
    kind = ua.VariantType(w.dtype)
    if w.kind == "string":
        return ua.Variant(str(value), kind)
    if w.kind == "integer":
        return ua.Variant(int(value), kind)
    return ua.Variant(float(value), kind)


def _type_name(dtype: Any) -> str:
    if isinstance(dtype, ua.NodeId) and dtype.NamespaceIndex == 0 and isinstance(dtype.Identifier, int):
        try:
            return ua.VariantType(dtype.Identifier).name
        except ValueError:
            return f"data type {dtype.to_string()}"
    return f"data type {dtype}"


def _security_code(exc: Exception) -> bool:
    """A refusal for security reasons (asyncua names its error classes after the status code)."""
    text = f"{type(exc).__name__} {exc}"
    return any(word in text for word in ("Certificate", "Security", "UserAccessDenied", "IdentityToken", "endpoints"))


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


__all__ = ["Link", "Sample", "Watched", "watched_nodes"]
