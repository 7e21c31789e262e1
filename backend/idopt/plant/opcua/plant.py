"""A plant reached over OPC UA: :class:`OpcUaPlant` implements :class:`idopt.plant.Plant` for the
engine, which is synchronous; the asyncua session runs on the plant's own event loop in a daemon
thread, and every call waits at most its bound.

The run's cycles follow the plant's: cycle 1 is the plant's steady state when the run first reads
it, each next cycle the plant's next steady state (its counter is kept in :meth:`state`, so a run
resumed after a restart continues with the plant's next cycle; none is read twice). A cycle whose
data are not usable (Bad, stale, out of range) is not used: :class:`PlantUnavailable` of kind
``data``, and the run's next cycle is the plant's next one.

``applies_inputs=True`` writes each cycle's input to the setpoints before waiting for the cycle
(unsupervised closed loop, within the limits; for simulated plants, tests and benchmarks). The
service never uses it: there a setpoint is written only after an operator approved it
(:meth:`write_setpoints`).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import threading
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

import numpy as np

from idopt.cases import CaseStudy
from idopt.errors import InvalidInput
from idopt.plant import Observation, PlantTruth, PlantUnavailable, Reading
from idopt.plant.opcua.config import OpcUaConnection
from idopt.plant.opcua.limits import LimitedSetpoints, limit_setpoints
from idopt.plant.opcua.link import Link
from idopt.plant.opcua.loop import start_loop, stop_loop

log = logging.getLogger(__name__)
T = TypeVar("T")
#: plant cycles remembered as skipped (data not usable), for the record
SKIPPED_KEPT = 100


class OpcUaPlant:
    """The plant behind an OPC UA server.

    Args:
        connection: endpoint, security, node map, limits, timing.
        case: the run's case study (names, units, input bounds).
        applies_inputs: write every cycle's input (unsupervised closed loop), else only read.
    """

    def __init__(self, connection: OpcUaConnection, case: CaseStudy, applies_inputs: bool = False) -> None:
        problems = connection.problems(case)
        if problems:
            raise InvalidInput(problems=problems)
        self.connection, self.case = connection, case
        self.nodes = connection.node_map(case)
        self.timing = connection.timing
        self.applies_inputs = applies_inputs
        #: the server publishes a simulation's truth: the engine scores economics against it
        self.simulated = self.nodes.truth is not None
        self.last_counter: int | None = None  # the plant's counter of the run's last cycle
        self.skipped: list[int] = []  # plant cycles whose data were not used
        self.available = False  # the plant has a steady state the run has not read yet
        self._lost = True  # no session (or it broke)
        self._listeners: list[Callable[[], None]] = []
        self._link: Link | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._guard = threading.Lock()
        self._current: concurrent.futures.Future[Any] | None = None
        self._interrupted = False

    # --- the plant protocol --------------------------------------------------------------------------
    def observe(self, cycle: int, u: np.ndarray, plant_cycle: int) -> Reading:
        """Cycle ``cycle``: the plant's next steady state (after writing u, with ``applies_inputs``)."""
        t = self.timing
        target = np.asarray(u, dtype=float)
        return self._call(lambda: self._observe(cycle, target), t.cycle_timeout + t.freshness + 4 * t.request_timeout)

    def known_disturbance(self, cycle: int) -> np.ndarray | None:
        return None

    def state(self) -> dict:
        return {"last_counter": self.last_counter, "skipped": self.skipped[-SKIPPED_KEPT:]}

    def restore(self, state: dict) -> None:
        self.last_counter = state.get("last_counter")
        self.skipped = list(state.get("skipped", []))

    # --- beyond the protocol: the service's supervised loop ---------------------------------------------
    def connect(self) -> None:
        """Open the session now (else the first read does); :class:`PlantUnavailable` if it fails."""
        self._call(self._open, 4 * self.timing.request_timeout + self.timing.freshness)

    def setpoints(self) -> np.ndarray:
        """The setpoints as the plant holds them now, shape (n_u,)."""
        return self._call(self._setpoints, 4 * self.timing.request_timeout + self.timing.freshness)

    def limited(self, target: np.ndarray) -> tuple[np.ndarray, LimitedSetpoints]:
        """The current setpoints and what the limits allow of ``target`` (n_u,) from them."""
        current = self.setpoints()
        return current, limit_setpoints(self.case.inputs, self.connection.limits, current, np.asarray(target, float))

    def write_setpoints(self, values: np.ndarray) -> np.ndarray:
        """Write approved setpoints (n_u,); refused (:class:`PlantUnavailable` of kind ``write``)
        when the limits do not allow them from the setpoints the plant holds now. Returns the
        setpoints before the write."""
        return self._call(
            lambda: self._write_approved(np.asarray(values, dtype=float)),
            4 * self.timing.request_timeout + self.timing.freshness,
        )

    def publish_recommendation(self, cycle: int, u: np.ndarray, identified: str | None) -> bool:
        """Write the recommendation to its nodes (those mapped); False when none is mapped."""
        return self._call(
            lambda: self._publish(cycle, np.asarray(u, dtype=float), identified),
            4 * self.timing.request_timeout + self.timing.freshness,
        )

    def add_listener(self, listener: Callable[[], None]) -> None:
        """``listener()`` is called (from the plant's thread) on every change: a notification, a
        lost connection. It must be quick and thread-safe (set an event)."""
        self._listeners.append(listener)

    def interrupt(self) -> None:
        """Make the current wait, and every one until :meth:`clear_interrupt`, end at once with
        :class:`PlantUnavailable` of kind ``interrupted`` (a pause or a stop)."""
        with self._guard:
            self._interrupted = True
            if self._current is not None:
                self._current.cancel()

    def clear_interrupt(self) -> None:
        with self._guard:
            self._interrupted = False

    def close(self, timeout: float = 10.0) -> None:
        """End the session and the plant's thread."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None:
            return
        if self._link is not None:
            link, self._link = self._link, None
            try:
                asyncio.run_coroutine_threadsafe(link.close(), loop).result(timeout)
            except Exception as exc:  # closing a dead session is best effort
                log.debug("closing the OPC UA session: %s", exc)
        stop_loop(loop, thread, timeout)
        self._loop = self._thread = None

    # --- on the plant's loop -------------------------------------------------------------------------------
    def _call(self, fn: Callable[[], Awaitable[T]], timeout: float) -> T:
        with self._guard:
            if self._interrupted:
                raise PlantUnavailable("interrupted", kind="interrupted")
            if self._loop is None:
                self._loop, self._thread = start_loop("opcua-plant")

            async def run() -> T:
                return await fn()

            future = asyncio.run_coroutine_threadsafe(run(), self._loop)
            self._current = future
        try:
            return future.result(timeout)
        except concurrent.futures.CancelledError:
            raise PlantUnavailable("interrupted", kind="interrupted") from None
        except TimeoutError:
            future.cancel()
            raise PlantUnavailable(f"{self.connection.endpoint}: no answer within {timeout:g} s") from None
        finally:
            with self._guard:
                if self._current is future:
                    self._current = None

    async def _open(self) -> Link:
        if self._link is not None and self._link.lost is None:
            return self._link
        if self._link is not None:
            old, self._link = self._link, None
            await old.close()
        link = Link(self.connection, self.nodes, self._changed)
        await link.open()
        self._link = link
        self._changed()
        return link

    def _changed(self) -> None:
        """After a notification: tell the listeners when a new cycle became available or the link broke."""
        link = self._link
        minimum = 1 if self.last_counter is None else self.last_counter + 1
        available = link is not None and link.lost is None and link.cycle_ready(minimum) is not None
        lost = link is None or link.lost is not None
        if available != self.available or lost != self._lost:
            self.available, self._lost = available, lost
            for listener in self._listeners:
                listener()

    async def _setpoints(self) -> np.ndarray:
        """The setpoints the plant holds; refused when one is not readable (no write without it)."""
        link = await self._open()
        values = {n: link.value(f"setpoints.{n}") for n in self.case.input_names}
        unknown = [f"setpoints.{n} ({link.watched[f'setpoints.{n}'].text})" for n, v in values.items() if v is None]
        if unknown:
            raise PlantUnavailable(
                f"{self.connection.endpoint}: {', '.join(unknown)} not readable (not Good); "
                "nothing is written without the current setpoint",
                kind="data",
                source="setpoints",
            )
        return np.array([values[n] for n in self.case.input_names], dtype=float)

    async def _observe(self, cycle: int, u: np.ndarray) -> Reading:
        link = await self._open()
        minimum = 1 if self.last_counter is None else self.last_counter + 1
        if self.applies_inputs and self.last_counter is not None and link.cycle_ready(minimum) is None:
            current = await self._setpoints()
            limited = limit_setpoints(self.case.inputs, self.connection.limits, current, u)
            await self._write(link, limited.values)
        counter = await link.wait_cycle(minimum, self.timing.cycle_timeout)
        if self.last_counter is not None and counter > minimum:
            log.warning("plant cycles %d-%d were not read (the plant moved on meanwhile)", minimum, counter - 1)
        try:
            values = await link.read_cycle(counter)
        except PlantUnavailable as exc:
            if exc.kind == "data":  # this plant cycle is not used; the run's cycle is the plant's next
                self.last_counter = counter
                self.skipped = [*self.skipped, counter][-SKIPPED_KEPT:]
                self._changed()
            raise
        self.last_counter = counter
        self._changed()
        # an input without a node of its applied value ran at its setpoint
        setpoints = None if all(i.applied for i in self.nodes.inputs.values()) else await self._setpoints()
        return self._reading(cycle, values, setpoints)

    async def _write(self, link: Link, values: np.ndarray) -> None:
        await link.write(
            {f"setpoints.{n}": float(v) for n, v in zip(self.case.input_names, values, strict=True)}, "the setpoints"
        )

    async def _write_approved(self, values: np.ndarray) -> np.ndarray:
        current = await self._setpoints()
        allowed = limit_setpoints(self.case.inputs, self.connection.limits, current, values)
        beyond = [
            f"{n} = {v:.6g} (allowed {a:.6g} from the current {c:.6g})"
            for n, v, a, c in zip(self.case.input_names, values, allowed.values, current, strict=True)
            if a != v
        ]
        if beyond:
            raise PlantUnavailable(
                "the limits do not allow the approved setpoints from the setpoints the plant "
                f"holds now: {'; '.join(beyond)}",
                kind="write",
                source="limits",
            )
        await self._write(await self._open(), values)
        return current

    async def _publish(self, cycle: int, u: np.ndarray, identified: str | None) -> bool:
        link = await self._open()
        values: dict[str, Any] = {
            f"recommendation.{n}": float(v)
            for n, v in zip(self.case.input_names, u, strict=True)
            if self.nodes.inputs[n].recommendation
        }
        if self.nodes.identified and identified is not None:
            values["identified"] = identified
        if self.nodes.recommendation_cycle:
            values["recommendation_cycle"] = cycle
        if values:
            await link.write(values, "the recommendation")
        return bool(values)

    def _reading(self, cycle: int, values: dict[str, Any], setpoints: np.ndarray | None) -> Reading:
        case, nodes = self.case, self.nodes
        ins, outs = case.input_names, case.output_names
        u = np.array(
            [
                values[f"applied.{n}"] if nodes.inputs[n].applied or setpoints is None else setpoints[j]
                for j, n in enumerate(ins)
            ],
            dtype=float,
        )
        y = np.array([values[f"outputs.{o}"] for o in outs])
        evaluations = None
        if nodes.probes is not None:
            plus = np.array([[values[f"probes.{i}.plus.{o}"] for o in outs] for i in ins])  # (n_u, n_y)
            minus = np.array([[values[f"probes.{i}.minus.{o}"] for o in outs] for i in ins])
            step = [nodes.probes[i].step for i in ins]
            dydu = np.column_stack([(plus[j] - minus[j]) / (2 * step[j]) for j in range(len(ins))])
            evaluations = np.vstack([y[None, :], np.stack([plus, minus], axis=1).reshape(-1, len(outs))])
        else:
            dydu = np.array([[values[f"gradient.{o}.{i}"] for i in ins] for o in outs])
        scheduled = case.disturbance_at(cycle)
        d = np.array(
            [values.get(f"disturbances.{n}", scheduled[k]) for k, n in enumerate(case.disturbance_names)], dtype=float
        )
        truth = None
        facts = values.get("truth")
        if facts:
            truth = PlantTruth(
                np.array(facts["x"], dtype=float),
                np.array(facts["y"], dtype=float),
                np.array(facts["dydu"], dtype=float),
                facts["state"],
                dict(facts["health"]),
                int(facts["plant_cycle"]),
            )
        return Reading(Observation(cycle, u, y, dydu, d), truth, truth.label if truth else None, evaluations)


__all__ = ["OpcUaPlant"]
