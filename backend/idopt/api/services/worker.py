"""Workers: what steps a run's engine in the background, at its pace, committing every cycle.

The run service talks to a worker only through :class:`RunWorker` (resume, pause, one step, stop,
pace, join), and a worker talks back only through :class:`CycleHost` (build the engine, commit a
cycle, report the end). Today each worker is a thread (:class:`ThreadWorker`; CasADi releases the
GIL inside its solvers, so the event loop stays responsive); a worker process can replace it
behind the same two protocols.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from idopt.api.logs import current_run
from idopt.api.states import RunStatus
from idopt.engine import CycleRecord, Run

log = logging.getLogger(__name__)


class CycleHost(Protocol):
    """The side a worker reports to (the run service)."""

    def build_engine(self, run_id: int) -> Run:
        """The run's engine, continued from its last committed cycle."""
        ...

    def commit_cycle(self, run_id: int, engine: Run, cycle: CycleRecord) -> dict[str, Any]:
        """Commit one cycle (and broadcast it); returns the stored record."""
        ...

    def worker_ended(self, run_id: int, status: RunStatus | None, error: str | None = None) -> None:
        """The worker is done: the run ``finished`` or ``failed`` (``error`` says why), or it
        was asked to stop (``None``: its status was set by whoever asked)."""
        ...


class RunWorker(Protocol):
    """Steps one run in the background. Every method returns at once."""

    def resume(self) -> None:
        """Step at the pace until paused, stopped or finished."""
        ...

    def pause(self) -> None:
        """Stop stepping after the current cycle; wait for the next command."""
        ...

    def step_once(self) -> None:
        """One more cycle (while paused), then wait."""
        ...

    def stop(self) -> None:
        """End after the current cycle, without changing the run's status."""
        ...

    def set_pace(self, pace: float | None) -> None:
        """Cycles per second; None: as fast as possible."""
        ...

    def join(self, timeout: float | None = None) -> None:
        """Wait (at most ``timeout`` seconds) for the worker to end."""
        ...


#: makes the worker of a run: (run id, pace, host) -> a worker that starts paused
WorkerFactory = Callable[[int, float | None, CycleHost], RunWorker]


class ThreadWorker:
    """A :class:`RunWorker` on a daemon thread: it builds the engine, then steps it when told to."""

    def __init__(self, run_id: int, pace: float | None, host: CycleHost) -> None:
        self.run_id, self.host = run_id, host
        self._cond = threading.Condition()
        self._running = False  # stepping at the pace (else paused)
        self._steps = 0  # single steps asked for while paused
        self._stopping = False
        self._pace = pace
        self._thread = threading.Thread(target=self._work, name=f"run-{run_id}", daemon=True)
        self._thread.start()

    def resume(self) -> None:
        self._command(running=True)

    def pause(self) -> None:
        self._command(running=False)

    def step_once(self) -> None:
        with self._cond:
            self._steps += 1
            self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify_all()

    def set_pace(self, pace: float | None) -> None:
        with self._cond:
            self._pace = pace
            self._cond.notify_all()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def _command(self, running: bool) -> None:
        with self._cond:
            self._running = running
            self._cond.notify_all()

    def _next_cycle(self, due: float) -> float | None:
        """Wait until a cycle is due (or asked for); its pace, or None when stopping."""
        with self._cond:
            while not self._stopping:
                if self._steps > 0:
                    break
                if self._running:
                    wait = due - time.monotonic() if self._pace else 0.0
                    if wait <= 0:
                        break
                    self._cond.wait(wait)
                else:
                    self._cond.wait()
            if self._stopping:
                return None
            if self._steps > 0 and not self._running:
                self._steps -= 1
            return self._pace or 0.0

    def _work(self) -> None:
        run_id = self.run_id
        current_run.set(run_id)
        try:
            engine = self.host.build_engine(run_id)
        except Exception as exc:  # a broken scenario or solver set-up: the run fails, the service stays
            log.exception("run %d could not start", run_id)
            self.host.worker_ended(run_id, RunStatus.failed, f"could not start: {exc}")
            return
        due = time.monotonic()
        while (pace := self._next_cycle(due)) is not None:
            try:
                record = engine.step()
                self.host.commit_cycle(run_id, engine, record)
            except Exception as exc:
                log.exception("run %d failed at cycle %d", run_id, engine.cycle, extra={"cycle": engine.cycle})
                self.host.worker_ended(run_id, RunStatus.failed, f"cycle {engine.cycle}: {exc}")
                return
            due = time.monotonic() + (1.0 / pace if pace else 0.0)
            if engine.finished:
                self.host.worker_ended(run_id, RunStatus.finished)
                return
        self.host.worker_ended(run_id, None)


__all__ = ["CycleHost", "RunWorker", "ThreadWorker", "WorkerFactory"]
