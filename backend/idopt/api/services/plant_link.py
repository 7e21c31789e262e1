"""Runs whose plant is behind an OPC UA server: their worker, the alarms of the link, and the
supervised loop's approvals.

The plant sets the pace: the worker reads each cycle when the plant reaches it (``pace`` does not
apply). In advisory mode it publishes each recommendation to the plant's recommendation nodes; in
supervised mode it proposes each change (the recommendation within the limits, beside the current
setpoints), waits for an operator's decision, and writes an approved change before it reads the
next cycle. A recommendation still pending when the plant reaches its next steady state expires.

A fault (the server down, the connection lost, a node missing or of the wrong type, data not
usable, a write refused) holds the inputs (nothing is written), raises an alarm that says what
failed, and is retried with exponential back-off; the run goes on from its last committed cycle
with the plant's next cycle, so no cycle is lost or read twice. The alarm returns to normal when
the link is back (connection, configuration) or at the next good cycle (data, writes).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from functools import partial
from typing import Any, TypeVar

import numpy as np
from sqlalchemy import func, select

from idopt.api.db import AlarmRow, ApprovalRow
from idopt.api.logs import current_run
from idopt.api.services import alarms as alarm_rules
from idopt.api.services.approvals import ApprovalService
from idopt.api.services.repository import RunRepository, append_message, locked_run
from idopt.api.services.stream import Broadcaster
from idopt.api.services.worker import CommitAbandoned, CycleHost, CycleOutcome, build_engine
from idopt.api.states import ApprovalStatus, Priority, RunStatus
from idopt.engine import CycleRecord, Run
from idopt.plant import PlantUnavailable
from idopt.plant.opcua import Mode, OpcUaPlant

log = logging.getLogger(__name__)
T = TypeVar("T")

#: a fault of the link -> the alarm kind it raises, its priority, and what the run does about it
FAULT_ALARMS: dict[str, tuple[str, Priority, str]] = {
    "connection": ("plant_connection", Priority.medium, "inputs held; reconnecting with back-off"),
    "timeout": ("plant_connection", Priority.medium, "inputs held; still waiting for the plant"),
    "security": (
        "plant_connection",
        Priority.high,
        "inputs held; retrying with back-off (check the certificates and the user)",
    ),
    "node_map": ("plant_configuration", Priority.high, "inputs held; retrying with back-off (check the node map)"),
    "data": ("plant_data", Priority.medium, "that cycle's data are not used; inputs held"),
    "write": ("plant_write", Priority.high, "nothing was written; setpoints held"),
}
PLANT_ALARM_KINDS = frozenset(kind for kind, _, _ in FAULT_ALARMS.values())
#: alarms that return to normal once a session is open again (the others at the next good cycle)
LINK_KINDS = frozenset({"plant_connection", "plant_configuration"})
#: a change smaller than this (in the input's unit) is no change: nothing to approve
NO_CHANGE = 1e-12
#: what the run's link alarms are called when storage cannot take them
LINK_ALARMS = "an alarm of the plant link"
#: longest wait between checks of a pending approval (decisions and the plant wake the worker at once)
APPROVAL_POLL = 1.0


class Backoff:
    """Exponential back-off: ``initial``, twice that, ... up to ``maximum`` seconds."""

    def __init__(self, initial: float, maximum: float) -> None:
        self.initial, self.maximum, self.attempts = initial, maximum, 0

    def next(self) -> float:
        delay = min(self.initial * 2.0 ** min(self.attempts, 60), self.maximum)
        self.attempts += 1
        return delay

    def reset(self) -> None:
        self.attempts = 0


def named(names: list[str], values: np.ndarray) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, values, strict=True)}


class PlantLinks:
    """The service's side of OPC UA runs: makes their workers, raises and clears their link
    alarms, and wakes a worker when its approval is decided."""

    def __init__(self, repo: RunRepository, broadcaster: Broadcaster, approvals: ApprovalService) -> None:
        self.repo, self.broadcaster, self.approvals = repo, broadcaster, approvals
        self.workers: dict[int, PlantLinkWorker] = {}
        approvals.on_decided = self.wake

    def worker(self, run_id: int, pace: float | None, host: CycleHost) -> PlantLinkWorker:
        """A :data:`~idopt.api.services.worker.WorkerFactory` for runs with a plant over OPC UA."""
        worker = self.workers[run_id] = PlantLinkWorker(run_id, host, self)
        return worker

    def wake(self, run_id: int) -> None:
        worker = self.workers.get(run_id)
        if worker is not None:
            worker.wake()

    def ended(self, run_id: int, worker: PlantLinkWorker) -> None:
        if self.workers.get(run_id) is worker:
            del self.workers[run_id]

    # --- alarms of the link -------------------------------------------------------------------------
    def fault(self, run_id: int, cycle: int, exc: PlantUnavailable) -> None:
        """Raise the fault's alarm (once while it stays active)."""
        kind, priority, action = FAULT_ALARMS.get(exc.kind, FAULT_ALARMS["connection"])
        source = exc.source or exc.kind
        event = {
            "event": "raised",
            "cycle": cycle,
            "kind": kind,
            "source": source,
            "priority": priority.value,
            "message": f"{exc}; {action}",
            "values": {"fault": exc.kind},
        }
        with self.repo.transaction() as s:
            row = locked_run(s, run_id)
            active = s.scalar(
                select(AlarmRow.id).where(
                    AlarmRow.run_id == run_id,
                    AlarmRow.kind == kind,
                    AlarmRow.source == source,
                    AlarmRow.active.is_(True),
                )
            )
            if active is not None:
                return
            # the service's alarms of a run are numbered -1, -2, ...: never an engine id (1, 2, ...)
            lowest = s.scalar(select(func.min(AlarmRow.engine_id)).where(AlarmRow.run_id == run_id)) or 0
            changes = alarm_rules.apply_engine_events(
                s, run_id, [{**event, "id": min(lowest, 0) - 1}], plant_running=True
            )
            messages = self._messages(s, row, changes)
        self._publish(run_id, messages)

    def cleared(self, run_id: int, cycle: int, kinds: frozenset[str] = PLANT_ALARM_KINDS) -> None:
        """The active link alarms of these kinds return to normal."""
        with self.repo.transaction() as s:
            row = locked_run(s, run_id)
            active = list(
                s.scalars(
                    select(AlarmRow).where(
                        AlarmRow.run_id == run_id,
                        AlarmRow.kind.in_(kinds),
                        AlarmRow.active.is_(True),
                        AlarmRow.engine_id < 0,
                    )
                )
            )
            if not active:
                return
            changes = alarm_rules.apply_engine_events(
                s, run_id, [{"event": "cleared", "id": a.engine_id, "cycle": cycle} for a in active], plant_running=True
            )
            messages = self._messages(s, row, changes)
        self._publish(run_id, messages)

    @staticmethod
    def _messages(s: Any, row: Any, changes: list[alarm_rules.Change]) -> list[tuple[dict, dict]]:
        return [
            (append_message(s, row, alarm_rules.alarm_change(a, e)), alarm_rules.alarm_message(a, e))
            for a, e in changes
        ]

    def _publish(self, run_id: int, messages: list[tuple[dict, dict]]) -> None:
        for run_msg, alarm_msg in messages:
            self.broadcaster.publish(f"run:{run_id}", run_msg)
            self.broadcaster.publish("alarms", alarm_msg)


class PlantLinkWorker:
    """A :class:`~idopt.api.services.worker.RunWorker` for a run whose plant is over OPC UA; it
    starts paused. Every method returns at once; a pause or a stop also ends a wait on the plant."""

    def __init__(self, run_id: int, host: CycleHost, links: PlantLinks) -> None:
        self.run_id, self.host, self.links = run_id, host, links
        self._cond = threading.Condition()
        self._running = False
        self._steps = 0
        self._stopping = False
        self._plant: OpcUaPlant | None = None
        self._thread = threading.Thread(target=self._work, name=f"run-{run_id}-opcua", daemon=True)
        self._thread.start()

    # --- RunWorker -------------------------------------------------------------------------------------
    def resume(self) -> None:
        self._command(running=True)

    def pause(self) -> None:
        self._command(running=False)
        self._interrupt()

    def step_once(self) -> None:
        with self._cond:
            self._steps += 1
            self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._interrupt()

    def set_pace(self, pace: float | None) -> None:
        """The plant sets the pace of this run; nothing to do."""

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def wake(self) -> None:
        """Something the worker may wait for happened (a decision, a plant notification)."""
        with self._cond:
            self._cond.notify_all()

    # --- commands ------------------------------------------------------------------------------------------
    def _command(self, running: bool) -> None:
        with self._cond:
            self._running = running
            self._cond.notify_all()

    def _interrupt(self) -> None:
        if self._plant is not None and self._held():
            self._plant.interrupt()

    def _held(self) -> bool:
        """Stopping, or paused with no step asked for: every wait ends."""
        with self._cond:
            return self._stopping or (not self._running and self._steps == 0)

    def _go(self) -> bool:
        """Wait for a cycle to be wanted; False when stopping."""
        with self._cond:
            while not self._stopping and not self._running and self._steps == 0:
                self._cond.wait()
            return not self._stopping

    def _sleep(self, seconds: float) -> None:
        """Wait ``seconds``, or less when paused or stopped."""
        deadline = time.monotonic() + seconds
        with self._cond:
            while not (self._stopping or (not self._running and self._steps == 0)):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return
                self._cond.wait(remaining)

    # --- the loop --------------------------------------------------------------------------------------------
    def _work(self) -> None:
        run_id = self.run_id
        current_run.set(run_id)
        try:
            engine = build_engine(self.host.engine_spec(run_id))  # on this thread: the session lives here
        except Exception as exc:  # a broken scenario or connection: the run fails, the service stays
            log.exception("run %d could not start", run_id)
            self._end(RunStatus.failed, f"could not start: {exc}")
            return
        plant = engine.plant
        assert isinstance(plant, OpcUaPlant)
        self._plant = plant
        plant.add_listener(self.wake)
        backoff = Backoff(plant.timing.reconnect_initial, plant.timing.reconnect_max)
        unpublished: CycleRecord | None = None  # a recommendation not yet on the plant's nodes
        try:
            while self._go():
                plant.clear_interrupt()
                if self._held():
                    continue
                try:
                    plant.connect()
                    self._stored(
                        engine.cycle, LINK_ALARMS, partial(self.links.cleared, run_id, engine.cycle + 1, LINK_KINDS)
                    )
                    if unpublished is not None and self._publish(engine, plant, unpublished):
                        unpublished = None
                    if plant.connection.mode is Mode.supervised and engine.records and not self._settle(engine, plant):
                        continue
                    record = engine.step()
                except PlantUnavailable as exc:
                    if exc.interrupted:
                        continue
                    delay = backoff.next()
                    log.warning("run %d: %s (retry in %g s)", run_id, exc, delay, extra={"cycle": engine.cycle + 1})
                    self._stored(engine.cycle, LINK_ALARMS, partial(self.links.fault, run_id, engine.cycle + 1, exc))
                    if exc.kind != "data":  # the plant's next cycle is read at once after a data fault
                        self._sleep(delay)
                    continue
                try:  # a storage fault holds the run here until storage takes the cycle
                    self.host.commit_cycle(run_id, CycleOutcome.of(engine, record))
                except CommitAbandoned:  # stopped meanwhile: the plant's next cycle is read on resume
                    break
                del engine.records[:-1]  # the database keeps them; settling needs only the last
                self._stored(record.cycle, LINK_ALARMS, partial(self.links.cleared, run_id, record.cycle))
                backoff.reset()
                unpublished = None if self._publish(engine, plant, record) else record
                with self._cond:
                    if not self._running and self._steps > 0:
                        self._steps -= 1
                if engine.finished:
                    self._end(RunStatus.finished)
                    return
            self._end(None)
        except CommitAbandoned:  # stopped (or the service closing) while storage failed
            self._end(None)
        except Exception as exc:
            log.exception("run %d failed at cycle %d", run_id, engine.cycle, extra={"cycle": engine.cycle})
            self._end(RunStatus.failed, f"cycle {engine.cycle}: {exc}")
        finally:
            plant.close()

    def _end(self, status: RunStatus | None, error: str | None = None) -> None:
        try:
            self.links.approvals.expire_open(
                self.run_id, "the run ended" if status else "the run was stopped (or the service shut down)"
            )
        except Exception:  # storage failing: an open approval cannot be decided without its run anyway
            log.exception("run %d: its open approvals could not be expired", self.run_id)
        self.links.ended(self.run_id, self)
        self.host.worker_ended(self.run_id, status, error)

    def _stored(self, cycle: int, what: str, write: Callable[[], T]) -> T:
        """One of the run's writes (after its cycle ``cycle``), held while storage fails."""
        return self.host.store(self.run_id, cycle, what, write)

    def _publish(self, engine: Run, plant: OpcUaPlant, record: CycleRecord) -> bool:
        """The record's recommendation on the plant's recommendation nodes; False when it could not
        be written now (an alarm says why; it is tried again before the next cycle)."""
        try:
            plant.publish_recommendation(record.cycle, self._u(engine, record.u_next), record.identified)
        except PlantUnavailable as exc:
            if not exc.interrupted:
                unpublished = PlantUnavailable(
                    f"the recommendation of cycle {record.cycle} was not published: {exc}", "write", "recommendation"
                )
                self._stored(
                    record.cycle, LINK_ALARMS, partial(self.links.fault, self.run_id, record.cycle, unpublished)
                )
            return False
        return True

    @staticmethod
    def _u(engine: Run, values: dict[str, float]) -> np.ndarray:
        return np.array([values[n] for n in engine.inputs], dtype=float)

    def _settle(self, engine: Run, plant: OpcUaPlant) -> bool:
        """The last cycle's recommendation: proposed, decided, and written when approved, before the
        next cycle is read. False when a pause or a stop ended the wait."""
        approvals, run_id, record = self.links.approvals, self.run_id, engine.records[-1]
        k, what = record.cycle, f"the approval of cycle {record.cycle}'s change"
        row = self._stored(k, what, partial(approvals.latest, run_id, k))
        if row is None or row.status is ApprovalStatus.failed:
            if plant.available:  # the plant moved on first: read it
                return True
            row = self._propose(engine, plant, record)
            if row is None:
                return True
        while row.status is ApprovalStatus.pending:
            if plant.available:
                self._stored(
                    k,
                    what,
                    partial(approvals.expire, row.id, "the plant reached its next steady state before a decision"),
                )
                return True
            if self._held():
                return False
            with self._cond:
                self._cond.wait(APPROVAL_POLL)
            row = self._stored(k, what, partial(approvals.get, row.id))
        if row.status is ApprovalStatus.approved:
            self._write(engine, plant, row)
        return True

    def _propose(self, engine: Run, plant: OpcUaPlant, record: CycleRecord) -> ApprovalRow | None:
        """A new approval of the record's recommendation; None when it changes nothing."""
        target = self._u(engine, record.u_next)
        current, limited = plant.limited(target)
        if np.all(np.abs(limited.values - current) <= NO_CHANGE):
            return None
        ins = engine.inputs
        return self._stored(
            record.cycle,
            f"the approval of cycle {record.cycle}'s change",
            partial(
                self.links.approvals.propose,
                self.run_id,
                record.cycle,
                named(ins, target),
                named(ins, current),
                named(ins, limited.values),
                limited.limited,
            ),
        )

    def _write(self, engine: Run, plant: OpcUaPlant, row: ApprovalRow) -> None:
        values = self._u(engine, row.proposed)
        what = f"the write of cycle {row.cycle}'s change"
        try:
            before = plant.write_setpoints(values)
        except PlantUnavailable as exc:
            if not exc.interrupted:
                self._stored(row.cycle, what, partial(self.links.approvals.failed, row.id, str(exc)))
            raise
        # written to the plant: only its record is retried while storage fails, never the write
        self._stored(
            row.cycle,
            what,
            partial(self.links.approvals.written, row.id, named(engine.inputs, values), named(engine.inputs, before)),
        )
        log.info(
            "run %d: setpoints %s written (approved by %s)",
            self.run_id,
            row.proposed,
            row.decided_by,
            extra={"cycle": row.cycle},
        )


__all__ = ["FAULT_ALARMS", "Backoff", "PlantLinkWorker", "PlantLinks"]
