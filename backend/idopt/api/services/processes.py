"""Runs stepped in a pool of worker processes, one per core, behind the RunWorker protocol.

Threads of one process share the GIL and the process-wide symbolic lock (CasADi builds one
expression graph at a time), so ten runs in threads use one core and a long start-up (a
covariance estimate) stops every other run. In the pool each process steps its runs in turn,
one cycle at a time, with its own symbolic lock; the service process only commits and streams,
so its event loop never waits on a run.

The protocol between the service and a worker process (tuples over a pipe):

* service -> worker: ``("open", run_id, spec, pace)``, ``("resume"|"pause"|"step"|"stop", run_id)``,
  ``("pace", run_id, pace)``, ``("ack", run_id)`` (the last cycle is committed: step on);
* worker -> service: ``("cycle", run_id, outcome)``, ``("failed", run_id, error)``,
  ``("stopped", run_id)``.

A run has at most one cycle in flight: the worker steps it again only after the service
acknowledged the commit of the last one, so a commit that waits for storage holds the run at
its cycle (nothing is lost, nothing stepped twice). A worker process that dies (killed, out
of memory, a crash in native code) fails each of its runs with the reason, and raises an alarm
on each; a new process takes the next runs.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import threading
import time
from multiprocessing.connection import Connection
from typing import Any

from idopt.api.logs import current_run
from idopt.api.services.worker import Commands, CommitAbandoned, CycleHost, CycleOutcome, EngineSpec, build_engine
from idopt.api.services.worker import step as step_engine
from idopt.api.states import RunStatus

log = logging.getLogger(__name__)
_CONTEXT = multiprocessing.get_context("spawn")  # no fork of a threaded server


def describe_exit(code: int | None) -> str:
    if code is None:
        return "it stopped answering"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (out of memory, or killed)" if -code == signal.SIGKILL else ""
        return f"it was killed by {name}{hint}"
    return f"it exited with code {code}"


# --- the worker process -------------------------------------------------------------------------
class _Stepping:
    """A run inside a worker process: its engine, commands, and whether a cycle awaits its ack."""

    def __init__(self, engine: Any, pace: float | None) -> None:
        self.engine = engine
        self.commands = Commands(pace)
        self.in_flight = False


def worker_main(conn: Connection, log_json: bool, niceness: int = 0) -> None:
    """The loop of a worker process: apply commands, and step the run whose cycle is most
    overdue, one cycle at a time; exit when the service's end of the pipe closes (also when the
    service is killed: the kernel closes it). ``niceness`` is added to the process's own."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service stops its workers itself
    # Below the service's priority: with every core busy stepping, the event loop still gets
    # the CPU at once (benchmarks/process_workers.py: /healthz p95, and the cycles/s).
    os.nice(niceness)
    from idopt.api import logs

    logs.configure(log_json)
    runs: dict[int, _Stepping] = {}
    while True:
        now = time.monotonic()
        ready = [(r.commands.due, rid) for rid, r in runs.items() if not r.in_flight and r.commands.ready(now)]
        if ready and not conn.poll(0):
            _, run_id = min(ready)
            _step(conn, runs, run_id)
            continue
        waits = [w for r in runs.values() if not r.in_flight and (w := r.commands.wait(now)) is not None]
        try:
            if not conn.poll(min(waits) if waits else None):
                continue
            message = conn.recv()
        except (EOFError, OSError):
            return  # the service is gone
        if message[0] == "exit":
            return
        _apply(conn, runs, message)


def _apply(conn: Connection, runs: dict[int, _Stepping], message: tuple[Any, ...]) -> None:
    kind, run_id = message[0], message[1]
    if kind == "open":
        spec: EngineSpec = message[2]
        current_run.set(run_id)
        try:
            runs[run_id] = _Stepping(build_engine(spec), message[3])
        except Exception as exc:  # a broken scenario or solver set-up: this run fails, the others go on
            log.exception("run %d could not start", run_id)
            conn.send(("failed", run_id, f"could not start: {exc}"))
        return
    run = runs.get(run_id)
    if run is None:
        return  # a command for a run that has ended here
    commands = run.commands
    if kind == "resume":
        commands.running = True
    elif kind == "pause":
        commands.running = False
    elif kind == "step":
        commands.steps += 1
    elif kind == "pace":
        commands.pace = message[2]
    elif kind == "ack":
        run.in_flight = False
    elif kind == "stop":
        del runs[run_id]
        conn.send(("stopped", run_id))


def _step(conn: Connection, runs: dict[int, _Stepping], run_id: int) -> None:
    run = runs[run_id]
    current_run.set(run_id)
    started = time.monotonic()
    try:
        outcome = step_engine(run.engine)
    except Exception as exc:
        cycle = run.engine.cycle
        log.exception("run %d failed at cycle %d", run_id, cycle, extra={"cycle": cycle})
        del runs[run_id]
        conn.send(("failed", run_id, f"cycle {cycle}: {exc}"))
        return
    run.commands.stepped(started)
    run.in_flight = True
    if outcome.finished:
        del runs[run_id]
    conn.send(("cycle", run_id, outcome))


# --- the service's side ---------------------------------------------------------------------------
class _Slot:
    """One worker process, its pipe, the thread that reads it, and the runs it steps."""

    def __init__(self, pool: ProcessPool, index: int) -> None:
        self.pool, self.index = pool, index
        self.conn, child = _CONTEXT.Pipe(duplex=True)
        self.process = _CONTEXT.Process(
            target=worker_main, args=(child, pool.log_json, pool.niceness), daemon=True, name=f"idopt-worker-{index}"
        )
        self.process.start()
        child.close()
        self.send_lock = threading.Lock()
        self.runs: dict[int, ProcessWorker] = {}
        self.alive = True
        self.reader = threading.Thread(target=self._read, name=f"idopt-worker-{index}-reader", daemon=True)
        self.reader.start()

    def send(self, message: tuple[Any, ...]) -> None:
        with self.send_lock:
            if self.alive:
                with contextlib.suppress(OSError, ValueError):  # the process died; the reader reports it
                    self.conn.send(message)

    def _read(self) -> None:
        while True:
            try:
                message = self.conn.recv()
            except (EOFError, OSError):
                break
            worker = self.runs.get(message[1])
            if worker is not None:
                worker.received(message)
        self._died()

    def _died(self) -> None:
        with self.send_lock:
            was_alive, self.alive = self.alive, False
        self.process.join(5.0)
        if not was_alive:  # closed by the pool: its runs were stopped first
            return
        why = f"the worker process (pid {self.process.pid}) died: {describe_exit(self.process.exitcode)}"
        log.error("%s; failing its %d run(s)", why, len(self.runs))
        for worker in list(self.runs.values()):
            worker.died(why)
        self.pool.replace(self)

    def close(self, timeout: float) -> None:
        with self.send_lock:
            was_alive, self.alive = self.alive, False
            if was_alive:
                with contextlib.suppress(OSError, ValueError):
                    self.conn.send(("exit",))
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout)
        self.conn.close()


class ProcessPool:
    """``size`` worker processes; a new run goes to the one with the fewest runs. Processes start
    when the first run needs them."""

    def __init__(self, size: int, log_json: bool = True, niceness: int = 0) -> None:
        self.size, self.log_json, self.niceness = size, log_json, niceness
        self._lock = threading.Lock()
        self._slots: list[_Slot | None] = [None] * size
        self._closed = False

    def factory(self, run_id: int, pace: float | None, host: CycleHost) -> ProcessWorker:
        """A :data:`~idopt.api.services.worker.WorkerFactory` of this pool."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the worker pool is closed")
            live = [s for s in self._slots if s is not None and s.alive]
            idle = min(live, key=lambda s: (len(s.runs), s.index), default=None)
            if idle is None or (idle.runs and len(live) < self.size):  # a process starts when it is needed
                index = next(i for i, s in enumerate(self._slots) if s is None or not s.alive)
                idle = self._slots[index] = _Slot(self, index)
            slot = idle
            worker = ProcessWorker(run_id, host, slot)
            slot.runs[run_id] = worker
        worker.open(pace)
        return worker

    def replace(self, dead: _Slot) -> None:
        with self._lock:
            if not self._closed and self._slots[dead.index] is dead:
                self._slots[dead.index] = None  # a new process starts with the next run

    def pids(self) -> list[int]:
        with self._lock:
            return [s.process.pid for s in self._slots if s is not None and s.alive and s.process.pid]

    def close(self, timeout: float = 10.0) -> None:
        with self._lock:
            self._closed = True
            slots = [s for s in self._slots if s is not None]
        for slot in slots:
            slot.close(timeout)


class ProcessWorker:
    """A :class:`~idopt.api.services.worker.RunWorker` for a run stepped in a pool process."""

    def __init__(self, run_id: int, host: CycleHost, slot: _Slot) -> None:
        self.run_id, self.host, self.slot = run_id, host, slot
        self.ended = threading.Event()

    # RunWorker
    def open(self, pace: float | None) -> None:
        self.slot.send(("open", self.run_id, self.host.engine_spec(self.run_id), pace))

    def resume(self) -> None:
        self.slot.send(("resume", self.run_id))

    def pause(self) -> None:
        self.slot.send(("pause", self.run_id))

    def step_once(self) -> None:
        self.slot.send(("step", self.run_id))

    def stop(self) -> None:
        self.slot.send(("stop", self.run_id))

    def set_pace(self, pace: float | None) -> None:
        self.slot.send(("pace", self.run_id, pace))

    def join(self, timeout: float | None = None) -> None:
        self.ended.wait(timeout)

    # the reader thread's side
    def received(self, message: tuple[Any, ...]) -> None:
        kind = message[0]
        if kind == "cycle":
            outcome: CycleOutcome = message[2]
            try:
                self.host.commit_cycle(self.run_id, outcome)
            except CommitAbandoned:
                self.slot.send(("stop", self.run_id))
                self._end(None)
                return
            except Exception as exc:
                log.exception("run %d: committing cycle %s failed", self.run_id, outcome.record.get("cycle"))
                self.slot.send(("stop", self.run_id))
                self._end(RunStatus.failed, f"cycle {outcome.record.get('cycle')} could not be stored: {exc}")
                return
            if outcome.finished:
                self._end(RunStatus.finished)
            else:
                self.slot.send(("ack", self.run_id))
        elif kind == "failed":
            self._end(RunStatus.failed, message[2])
        elif kind == "stopped":
            self._end(None)

    def died(self, why: str) -> None:
        self._end(RunStatus.failed, why, worker_died=True)

    def _end(self, status: RunStatus | None, error: str | None = None, worker_died: bool = False) -> None:
        if self.ended.is_set():
            return
        self.slot.runs.pop(self.run_id, None)
        try:
            if worker_died:
                died = getattr(self.host, "worker_died", None)
                if died is not None:
                    died(self.run_id, error or "the worker process died")
                    return
            self.host.worker_ended(self.run_id, status, error)
        finally:
            self.ended.set()


__all__ = ["ProcessPool", "ProcessWorker", "describe_exit", "worker_main"]
