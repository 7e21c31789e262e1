"""Workers: what steps a run's engine in the background, at its pace, committing every cycle.

The run service talks to a worker only through :class:`RunWorker` (resume, pause, one step, stop,
pace, join), and a worker talks back only through :class:`CycleHost` (what the engine is built
from, commit a cycle, report the end). A worker builds the engine itself from an
:class:`EngineSpec` (plain data, so that it can cross to another process) and hands each cycle
back as a :class:`CycleOutcome` (plain data too). Two kinds implement the protocol: a thread
(:class:`ThreadWorker`) and a run in a pool of worker processes
(:mod:`idopt.api.services.processes`, the service's default).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

from idopt.api.logs import current_run
from idopt.api.states import RunStatus
from idopt.engine import CycleRecord, Run
from idopt.engine.output import sanitize
from idopt.errors import Conflict
from idopt.scenario import parse_scenario
from idopt.settings import Settings

T = TypeVar("T")
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EngineSpec:
    """Everything a worker needs to build a run's engine where it runs, continued from the run's
    last committed cycle (``state``; None before its first)."""

    run_id: int
    scenario: dict[str, Any]
    base_dir: str
    settings: Settings
    algorithm: str
    seed: int
    advisory: bool = False
    state: dict[str, Any] | None = None
    records: list[dict[str, Any]] = field(default_factory=list)
    #: the run's plant connection (``idopt.plant.opcua.PlantConnection`` as JSON); None: simulated
    plant: dict[str, Any] | None = None


def build_engine(spec: EngineSpec) -> Run:
    """The engine of ``spec`` (holding this process's symbolic lock while it builds)."""
    sc = parse_scenario(spec.scenario, f"run {spec.run_id}", spec.base_dir, spec.settings, confine=True)
    plant = None
    if spec.plant is not None:  # the run reads the plant; it writes only what an operator approved
        from idopt.cases import get_case_class
        from idopt.plant.opcua import OpcUaPlant, PlantConnection

        case = get_case_class(sc.case).from_parameters(sc.plant)
        plant = OpcUaPlant(PlantConnection.model_validate(spec.plant).opcua, case, applies_inputs=False)
    engine = Run(sc, algorithm=spec.algorithm, seed=spec.seed, external=spec.advisory, plant=plant)
    if spec.state is not None:
        engine.restore(spec.state, [CycleRecord.model_validate(r) for r in spec.records])
    return engine


@dataclass(frozen=True)
class CycleOutcome:
    """One stepped cycle as plain data: its record (JSON-ready), the engine state after it, the
    first shutdown cycle so far, and whether the run is over."""

    record: dict[str, Any]
    state: dict[str, Any]
    shutdown_cycle: int | None
    finished: bool

    @classmethod
    def of(cls, engine: Run, record: CycleRecord) -> CycleOutcome:
        return cls(
            record.to_json(),
            sanitize(engine.state()),
            engine.shutdown_cycles[0] if engine.shutdown_cycles else None,
            engine.finished,
        )


def step(engine: Run) -> CycleOutcome:
    """One cycle of a service worker's engine. The service keeps the records (in its database),
    so the engine does not: a long run's memory stays flat."""
    outcome = CycleOutcome.of(engine, engine.step())
    engine.records.clear()
    return outcome


class CycleHost(Protocol):
    """The side a worker reports to (the run service)."""

    def engine_spec(self, run_id: int) -> EngineSpec:
        """What the run's engine is built from, continued from its last committed cycle."""
        ...

    def commit_cycle(self, run_id: int, cycle: CycleOutcome) -> dict[str, Any]:
        """Commit one cycle (and broadcast it); returns the stored record. While storage fails it
        waits and retries (the run shows paused, with an alarm); :class:`CommitAbandoned` when
        the run was stopped or the service closes meanwhile."""
        ...

    def store(self, run_id: int, cycle: int, what: str, write: Callable[[], T]) -> T:
        """``write()`` (another write of the run's), held and retried like a cycle's commit while
        storage fails; :class:`CommitAbandoned` as for a cycle."""
        ...

    def worker_ended(self, run_id: int, status: RunStatus | None, error: str | None = None) -> None:
        """The worker is done: the run ``finished`` or ``failed`` (``error`` says why), or it
        was asked to stop (``None``: its status was set by whoever asked)."""
        ...


class CommitAbandoned(Conflict):
    """A cycle that was not committed because its run stopped or the service closed first (it is
    recomputed, identically, when the run resumes)."""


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


class Commands:
    """The commands of one stepping run (running or paused, single steps, stop, pace) and when
    its next cycle is due; shared by both kinds of worker."""

    def __init__(self, pace: float | None) -> None:
        self.running = False  # stepping at the pace (else paused)
        self.steps = 0  # single steps asked for while paused
        self.stopping = False
        self.pace = pace
        self.due = time.monotonic()

    def ready(self, now: float) -> bool:
        """Whether a cycle should be stepped now."""
        return not self.stopping and (self.steps > 0 or (self.running and (not self.pace or now >= self.due)))

    def wait(self, now: float) -> float | None:
        """Seconds until a cycle may become ready without a new command (None: not before one)."""
        if self.stopping or self.steps > 0:
            return 0.0
        if not self.running:
            return None
        return max(0.0, self.due - now) if self.pace else 0.0

    def stepped(self, started: float) -> None:
        """A cycle that began at ``started`` (time.monotonic(), s) was stepped: use a single step
        up, and set when the next is due. The pace is a rate: cycles begin 1/pace apart, so the
        time a cycle takes is not added to the pause between cycles (a pace of 8 gave 6.5 cycles/s
        when it was); a cycle slower than 1/pace is followed at once, never by a burst."""
        if self.steps > 0 and not self.running:
            self.steps -= 1
        self.due = started + (1.0 / self.pace if self.pace else 0.0)


class ThreadWorker:
    """A :class:`RunWorker` on a daemon thread: it builds the engine, then steps it when told to."""

    def __init__(self, run_id: int, pace: float | None, host: CycleHost) -> None:
        self.run_id, self.host = run_id, host
        self._cond = threading.Condition()
        self._commands = Commands(pace)
        self._thread = threading.Thread(target=self._work, name=f"run-{run_id}", daemon=True)
        self._thread.start()

    def resume(self) -> None:
        self._command(running=True)

    def pause(self) -> None:
        self._command(running=False)

    def step_once(self) -> None:
        with self._cond:
            self._commands.steps += 1
            self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._commands.stopping = True
            self._cond.notify_all()

    def set_pace(self, pace: float | None) -> None:
        with self._cond:
            self._commands.pace = pace
            self._cond.notify_all()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def _command(self, running: bool) -> None:
        with self._cond:
            self._commands.running = running
            self._cond.notify_all()

    def _next_cycle(self) -> bool:
        """Wait until a cycle is due (or asked for); False when stopping."""
        with self._cond:
            while not self._commands.ready(time.monotonic()):
                if self._commands.stopping:
                    return False
                self._cond.wait(self._commands.wait(time.monotonic()))
            return True

    def _work(self) -> None:
        run_id = self.run_id
        current_run.set(run_id)
        try:
            engine = build_engine(self.host.engine_spec(run_id))
        except Exception as exc:  # a broken scenario or solver set-up: the run fails, the service stays
            log.exception("run %d could not start", run_id)
            self.host.worker_ended(run_id, RunStatus.failed, f"could not start: {exc}")
            return
        while self._next_cycle():
            started = time.monotonic()
            try:
                outcome = step(engine)
            except Exception as exc:
                log.exception("run %d failed at cycle %d", run_id, engine.cycle, extra={"cycle": engine.cycle})
                self.host.worker_ended(run_id, RunStatus.failed, f"cycle {engine.cycle}: {exc}")
                return
            with self._cond:
                self._commands.stepped(started)
            try:
                self.host.commit_cycle(run_id, outcome)
            except CommitAbandoned:
                break
            except Exception as exc:
                log.exception("run %d: committing cycle %d failed", run_id, engine.cycle)
                self.host.worker_ended(run_id, RunStatus.failed, f"cycle {engine.cycle} could not be stored: {exc}")
                return
            if outcome.finished:
                self.host.worker_ended(run_id, RunStatus.finished)
                return
        self.host.worker_ended(run_id, None)


__all__ = [
    "CommitAbandoned",
    "CycleHost",
    "CycleOutcome",
    "EngineSpec",
    "RunWorker",
    "ThreadWorker",
    "WorkerFactory",
    "build_engine",
    "step",
]
