"""Runs behind the service: creating them, moving them through their life cycle, committing
their cycles, and the advisory input of an external plant.

The parts: :mod:`~idopt.api.services.repository` stores, :mod:`~idopt.api.services.worker`
steps (one worker per stepping run: a thread, or a run in the pool of worker processes),
:mod:`~idopt.api.services.lifecycle` says which control action is allowed when. Each cycle is
committed (its record, the engine state after it, the stream message, the alarm transitions)
in one transaction before anything is broadcast; the engine state makes a run resumable after a
restart with the trajectory it would have had uninterrupted.

Storage that fails a commit holds the run: its cycle waits (in the worker's hands) and is
committed when storage takes writes again, the run shows paused with the reason meanwhile, and
the outage is recorded as an alarm once it can be; nothing is lost or stepped twice.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any, TypeVar

import numpy as np
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from idopt.api import schemas
from idopt.api.config import ServiceSettings
from idopt.api.db import AlarmRow, CycleRow, GroupRow, ObservationRow, RunAuditRow, RunRow
from idopt.api.services import alarms as alarm_rules
from idopt.api.services import service_alarms
from idopt.api.services.alarms import Change
from idopt.api.services.case_info import case_info
from idopt.api.services.lifecycle import TERMINAL, RunAction, next_status
from idopt.api.services.observations import engine_observation
from idopt.api.services.repository import RunRepository, append_message, locked_run
from idopt.api.services.run_locks import RunBusy, RunLocks
from idopt.api.services.scenarios import ScenarioNotFound, ScenarioService, ScenarioSource, scenario_problems
from idopt.api.services.service_alarms import ServiceAlarm
from idopt.api.services.stream import Broadcaster
from idopt.api.services.tokens import LOCAL, Principal
from idopt.api.services.worker import (
    CommitAbandoned,
    CycleOutcome,
    EngineSpec,
    RunWorker,
    ThreadWorker,
    WorkerFactory,
    build_engine,
)
from idopt.api.states import RunStatus
from idopt.api.storage import PreviousServer, StorageHealth, is_storage_fault
from idopt.cases import get_case_class
from idopt.controller.policies import ALGORITHMS as POLICY_NAMES
from idopt.engine import Run
from idopt.engine.record import NOT_STREAMED
from idopt.errors import Conflict, InvalidInput, Loc, NotFound
from idopt.plant.opcua import PlantConnection
from idopt.scenario import Scenario, ScenarioError

log = logging.getLogger(__name__)

#: the runs of a comparison group
ALGORITHMS: tuple[str, ...] = POLICY_NAMES
#: adds rows of its own to a cycle's transaction; returns alarm changes to stream with it
Extra = Callable[[Session, RunRow], list[Change]]
T = TypeVar("T")
#: a storage outage: since when (time.time()) and why
Outage = tuple[float, str]


def streamed(record: dict[str, Any]) -> dict[str, Any]:
    """A stored cycle record as the streams send it: without what ``NOT_STREAMED`` leaves out."""
    out = {}
    for key, value in record.items():
        rule = NOT_STREAMED.get(key)
        if rule is True:
            continue
        if isinstance(rule, dict) and isinstance(value, dict):
            value = {k: v for k, v in value.items() if rule.get(k) is not True}
        out[key] = value
    return out


def _now() -> str:
    return datetime.now(UTC).isoformat()


class RunService:
    def __init__(
        self,
        repo: RunRepository,
        broadcaster: Broadcaster,
        scenarios: ScenarioService,
        settings: ServiceSettings,
        worker_factory: WorkerFactory = ThreadWorker,
        run_locks: RunLocks | None = None,
        health: StorageHealth | None = None,
    ) -> None:
        self.repo, self.broadcaster, self.scenarios, self.settings = repo, broadcaster, scenarios, settings
        self.worker_factory = worker_factory
        self.locks = run_locks or RunLocks(None)
        self.health = health or StorageHealth()
        #: the workers of runs whose plant is over OPC UA (:mod:`~idopt.api.services.plant_link`)
        self.plant_worker_factory: WorkerFactory | None = None
        self.workers: dict[int, RunWorker] = {}
        self.advisory: dict[int, Run] = {}  # advisory runs' engines, between observations
        self.held: dict[int, str] = {}  # runs whose cycle waits for storage: why
        self._closing = threading.Event()
        self._lock = threading.RLock()  # control actions and worker ends, one at a time
        self._run_locks: dict[int, threading.Lock] = {}
        self._info: dict[int, dict[str, Any]] = {}

    # --- reading -------------------------------------------------------------------------------
    def get(self, run_id: int) -> RunRow:
        return self.repo.get(run_id)

    def find(self, status: RunStatus | None = None, group_id: int | None = None) -> list[RunRow]:
        return self.repo.find(status, group_id)

    def view(self, row: RunRow) -> dict[str, Any]:
        """The run as the API shows it: a run held by a storage fault shows paused, with why."""
        data = schemas.RunOut.model_validate(row, from_attributes=True).model_dump(mode="json")
        held = self.held.get(row.id)
        if held is not None:
            data["status"], data["error"] = RunStatus.paused.value, held
        return data

    def records(
        self, run_id: int, first: int = 1, last: int | None = None, limit: int | None = None
    ) -> list[dict[str, Any]]:
        return self.repo.records(run_id, first, last, limit)

    def messages_after(self, run_id: int, seq: int) -> list[dict[str, Any]]:
        return self.repo.messages_after(run_id, seq)

    def snapshot(self, run_id: int) -> tuple[int, list[dict[str, Any]], list[AlarmRow]]:
        """The run's last seq, cycle records and alarms, read together."""
        return self.repo.snapshot(run_id)

    def scenario_of(self, row: RunRow) -> Scenario:
        return self.scenarios.parse_data(row.scenario_data, f"run {row.id}", row.base_dir)

    def info(self, row: RunRow) -> dict[str, Any]:
        """Case facts the page needs: variables with units, models, constraints, the schedule."""
        if row.id not in self._info:
            nodes = (row.plant or {}).get("opcua", {}).get("nodes")
            real = row.advisory or (row.plant is not None and nodes is not None and not nodes.get("truth"))
            self._info[row.id] = case_info(self.scenario_of(row), row.horizon, real)
        return self._info[row.id]

    def group(self, group_id: int) -> tuple[GroupRow, list[RunRow]]:
        return self.repo.group(group_id), self.repo.find(group_id=group_id)

    def groups(self) -> list[tuple[GroupRow, list[RunRow]]]:
        return [(g, self.repo.find(group_id=g.id)) for g in self.repo.groups()]

    def audit(self, run_id: int, after: int = 0, limit: int = 1000) -> list[RunAuditRow]:
        self.get(run_id)
        return self.repo.run_audit(run_id, after, limit)

    # --- creating ------------------------------------------------------------------------------
    def create(self, spec: schemas.RunCreate, group_id: int | None = None, who: Principal = LOCAL) -> RunRow:
        where: Loc
        if spec.scenario is not None and spec.scenario_text is None:
            src = self._named_scenario(spec.scenario)
            text, base_dir, where = src.text, src.base_dir, ("body", "scenario")
        elif spec.scenario_text is not None and spec.scenario is None:
            text, base_dir, where = spec.scenario_text, str(self.scenarios.folder), ("body", "scenario_text")
        else:
            raise InvalidInput(problems=[(("body", "scenario"), "give exactly one of 'scenario' or 'scenario_text'")])
        source = str(where[-1])
        try:
            data = self.scenarios.data(text, source)
            sc = self.scenarios.parse_data(data, source, base_dir)
        except ScenarioError as exc:
            raise scenario_problems(exc, where) from None
        if spec.advisory and spec.plant is not None:
            raise InvalidInput(
                problems=[
                    (
                        ("body", "advisory"),
                        "'advisory' is for observations POSTed per cycle; "
                        "a plant over OPC UA has its own plant.opcua.mode",
                    )
                ]
            )
        real_plant = spec.advisory or (spec.plant is not None and not self._plant_is_simulated(spec.plant, sc))
        if real_plant:
            problems: list[tuple[Loc, str]] = []
            if sc.covariance.file is None:
                problems.append(((*where, "covariance", "file"), "a run of a real plant needs a covariance file"))
            if getattr(sc.plant, "impurity", None) == "true_plant":
                problems.append(((*where, "plant", "impurity"), "'true_plant' needs a simulated plant"))
            if sc.nlp_start == "plant_state":
                problems.append(
                    (
                        (*where, "nlp_start"),
                        "'plant_state' needs a simulated plant (the noise-free plant state); use model_states",
                    )
                )
            if problems:
                raise InvalidInput(problems=problems)
        pace = spec.requested_pace(self.settings.default_pace)
        row = self.repo.add(
            RunRow(
                scenario=sc.name,
                scenario_data=data,
                base_dir=base_dir,
                algorithm=spec.algorithm or sc.algorithm.value,
                seed=sc.seed if spec.seed is None else spec.seed,
                advisory=spec.advisory,
                status=RunStatus.advisory if spec.advisory else RunStatus.created,
                pace=pace,
                group_id=group_id,
                horizon=sc.cycles,
                plant=None if spec.plant is None else spec.plant.model_dump(mode="json"),
            )
        )
        log.info(
            "run %d created by %s: %s %s seed %d",
            row.id,
            who.name,
            row.scenario,
            row.algorithm,
            row.seed,
            extra={"run_id": row.id},
        )
        self.repo.add_run_audit(row.id, who.name, who.role.name, "create", None, None)
        if spec.start and not spec.advisory:
            return self.control(row.id, RunAction.start, who)
        return row

    def _plant_is_simulated(self, plant: PlantConnection, sc: Scenario) -> bool:
        """Check a plant connection against the scenario's case (InvalidInput naming every bad
        field); True when its plant is simulated (the server publishes a simulation's truth)."""
        case = get_case_class(sc.case).from_parameters(sc.plant)
        conn = plant.opcua
        problems = [(("body", "plant", "opcua", *loc), msg) for loc, msg in conn.problems(case)]
        inputs = {v.name: v for v in case.inputs}
        for name, probe in (conn.node_map(case).probes or {}).items():
            v = inputs.get(name)
            if v is not None and math.isfinite(v.upper - v.lower) and probe.step > (v.upper - v.lower) / 2:
                problems.append(
                    (
                        ("body", "plant", "opcua", "nodes", "probes", name, "step"),
                        f"at most half the input's range [{v.lower}, {v.upper}] {v.unit}",
                    )
                )
        if conn.security is not None:
            problems += [
                (("body", "plant", "opcua", *loc), msg)
                for loc, msg in conn.security.file_problems(self.settings.pki_dir)
            ]
            try:
                conn.security.password()
            except InvalidInput as exc:
                problems += [(("body", "plant", "opcua", *loc), msg) for loc, msg in exc.problems]
        if problems:
            raise InvalidInput(problems=problems)
        return conn.node_map(case).truth is not None

    def _named_scenario(self, name: str) -> ScenarioSource:
        try:
            return self.scenarios.get(name)
        except ScenarioNotFound:
            raise InvalidInput(problems=[(("body", "scenario"), f"no scenario named {name!r}")]) from None

    def create_group(self, spec: schemas.GroupCreate, who: Principal = LOCAL) -> tuple[GroupRow, list[RunRow]]:
        """Baseline, ECM and JSDR on one scenario and seed."""
        src = self._named_scenario(spec.scenario)
        try:
            sc = self.scenarios.parse(src.text, spec.scenario)
        except ScenarioError as exc:
            raise scenario_problems(exc, ("body", "scenario")) from None
        seed = sc.seed if spec.seed is None else spec.seed
        group = self.repo.add_group(sc.name, seed)
        pace = schemas.requested_pace(spec, self.settings.default_pace)
        runs = [
            self.create(
                schemas.RunCreate(scenario=spec.scenario, algorithm=alg, seed=seed, pace=pace),
                group_id=group.id,
                who=who,
            )
            for alg in ALGORITHMS
        ]
        if spec.start:
            runs = [self.control(r.id, RunAction.start, who) for r in runs]
        return group, runs

    # --- control -------------------------------------------------------------------------------
    def control(self, run_id: int, action: RunAction, who: Principal = LOCAL) -> RunRow:
        """Apply a control action; :class:`Conflict` when the run's status does not allow it."""
        with self._lock:
            row = self.get(run_id)
            status = next_status(run_id, RunStatus.paused if run_id in self.held else row.status, action, row.advisory)
            stepping = action in (RunAction.start, RunAction.resume, RunAction.step)
            if run_id in self.workers:
                if stepping:
                    self._still_ours(run_id)
            elif stepping:
                self.locks.acquire(run_id)  # another server stepping it: RunBusy (409), nothing changed
            elif self.locks.held_elsewhere(run_id):
                # its stepper would go on regardless: the action belongs to the server stepping it
                raise RunBusy(f"run {run_id} is being stepped by another server on this database; {action} it there")
            try:
                row = self._set_status(run_id, status, clear_error=action in (RunAction.start, RunAction.resume))
            except BaseException:
                if run_id not in self.workers:
                    self.locks.release(run_id)
                raise
            self.repo.add_run_audit(run_id, who.name, who.role.name, action.value, row.cycles, None)
            if row.advisory:
                self.advisory.pop(run_id, None)
                return row
            worker = self.workers.get(run_id)
            if worker is None and action is not RunAction.stop:
                factory = self.plant_worker_factory if row.plant is not None else self.worker_factory
                if factory is None:
                    raise Conflict(f"run {run_id} reads a plant over OPC UA, which this service does not connect to")
                worker = self.workers[run_id] = factory(run_id, row.pace, self)
            if worker is not None:
                if action in (RunAction.start, RunAction.resume):
                    worker.resume()
                elif action is RunAction.pause:
                    worker.pause()
                elif action is RunAction.step:
                    worker.step_once()
                else:
                    worker.stop()
            return row

    def set_pace(self, run_id: int, pace: float | None) -> RunRow:
        row = self.get(run_id)
        if row.status in TERMINAL:
            raise Conflict(f"run {run_id} is {row.status}")
        if run_id not in self.workers and self.locks.held_elsewhere(run_id):
            # the stepping server's worker keeps its own pace: the change belongs there
            raise RunBusy(f"run {run_id} is being stepped by another server on this database; set its pace there")
        row = self.repo.set_pace(run_id, pace)
        worker = self.workers.get(run_id)
        if worker is not None:
            worker.set_pace(pace)
        return row

    def _still_ours(self, run_id: int) -> None:
        """:class:`RunBusy` when this server's worker of the run lost the run's lock (its connection
        died) and another server took the run: the worker, whose cycle is not the run's last any
        more, is stopped."""
        try:
            self.locks.ensure(run_id)
        except RunBusy:
            self.workers[run_id].stop()
            raise

    def _set_status(
        self, run_id: int, status: RunStatus, error: str | None = None, clear_error: bool = False
    ) -> RunRow:
        self.broadcaster.publish(f"run:{run_id}", self.repo.set_status(run_id, status, error, clear_error))
        if status in TERMINAL:  # an ended run's alarms return to normal
            alarm_rules.close_ended_runs(self.repo.db, self.broadcaster, run_id)
        return self.get(run_id)

    # --- stepping (the worker's host) ------------------------------------------------------------
    def engine_spec(self, run_id: int, after: int | None = None) -> EngineSpec:
        """What the run's engine is built from, continued from its last committed cycle (or from
        cycle ``after``)."""
        row = self.get(run_id)
        # A run of a plant over OPC UA steps in this process (its session lives here) and needs its
        # last record (a supervised run settles that record's recommendation before the next cycle).
        last = row.cycles if after is None else after
        return EngineSpec(
            run_id=run_id,
            scenario=row.scenario_data,
            base_dir=row.base_dir,
            settings=self.settings,
            algorithm=row.algorithm,
            seed=row.seed,
            advisory=row.advisory,
            state=self.repo.last_state(run_id, after),
            plant=row.plant,
            records=self.records(run_id, last, last) if row.plant is not None and last else [],
        )

    def build_engine(self, run_id: int) -> Run:
        return build_engine(self.engine_spec(run_id))

    def commit_cycle(self, run_id: int, cycle: CycleOutcome) -> dict[str, Any]:
        """Commit a cycle, its engine state, alarm transitions and stream message; then broadcast.

        A storage fault holds the run (shown paused, with the reason, an alarm on the streams) and
        the commit is retried every ``storage_retry_seconds`` until storage takes it; then the
        outage is stored as an alarm with the cycle. :class:`CommitAbandoned` if the service
        closes or the run ends meanwhile (the cycle is recomputed, identically, on resume), or if
        this server lost the run's lock on a shared PostgreSQL database to another server."""
        k = cycle.record["cycle"]

        def commit(outage: Outage | None) -> dict[str, Any]:
            if self.locks.ensure(run_id) and self.get(run_id).status is not RunStatus.running:
                # lost meanwhile, and another server paused or stopped the run: its word stands
                raise RunBusy(f"run {run_id} was {self.get(run_id).status} by another server while its lock was lost")
            return self._commit(run_id, cycle, self._outage_alarm(k, outage) if outage else None)

        try:
            record, _ = self._retried(run_id, k, k - 1, f"cycle {k}", commit)
        except RunBusy as busy:  # nothing of this server's is committed: the other server has the run
            log.error("run %d: cycle %d not committed: %s", run_id, k, busy, extra={"run_id": run_id})
            raise CommitAbandoned(f"run {run_id}: cycle {k} not stored: {busy}") from None
        return record

    def store(self, run_id: int, cycle: int, what: str, write: Callable[[], T]) -> T:
        """``write()``, one of the run's writes besides its cycles (an approval, an alarm of its
        plant link), held and retried like :meth:`commit_cycle` while storage fails; the outage is
        then stored as an alarm of ``cycle``. ``what`` names the write for the operator."""
        result, outage = self._retried(run_id, cycle, cycle, what, lambda _: write(), release=False)
        if outage is not None:
            with self.repo.transaction() as s:
                run = locked_run(s, run_id)
                changes = self._outage_alarm(cycle, outage, what)(s, run)
                msgs = [append_message(s, run, alarm_rules.alarm_change(a, e)) for a, e in changes]
                stream = [alarm_rules.alarm_message(a, e) for a, e in changes]
            for m in msgs:
                self.broadcaster.publish(f"run:{run_id}", m)
            for m in stream:
                self.broadcaster.publish("alarms", m)
            self._release(run_id, cycle, what)
        return result

    def _retried(
        self,
        run_id: int,
        cycle: int,
        committed: int,
        what: str,
        write: Callable[[Outage | None], T],
        release: bool = True,
    ) -> tuple[T, Outage | None]:
        """``write(outage)`` until storage takes it: while it fails the run is held (see
        :meth:`_hold`) and it is retried every ``storage_retry_seconds`` with the outage so far
        (since when, why); :class:`CommitAbandoned` if the service closes or the run ends first."""
        outage: Outage | None = None
        while True:
            try:
                result = write(outage)
                break
            except Exception as exc:
                if not is_storage_fault(exc):
                    raise
                reason = self.health.fault(exc)
                if outage is None:
                    outage = (time.time(), reason)
                    self._hold(run_id, cycle, committed, reason, what)
                if self._closing.wait(self.settings.storage_retry_seconds) or self._ended(run_id):
                    raise CommitAbandoned(f"run {run_id}: {what} not stored") from None
        if outage is not None and release:
            self._release(run_id, cycle, what)
        self.health.recovered()
        return result, outage

    def _ended(self, run_id: int) -> bool:
        try:
            return self.get(run_id).status in TERMINAL
        except Exception:  # storage still failing: not known to have ended
            return False

    def _commit(self, run_id: int, cycle: CycleOutcome, extra: Extra | None = None) -> dict[str, Any]:
        record = dict(cycle.record)
        with self.repo.transaction() as s:
            row = locked_run(s, run_id)
            if row.cycles != record["cycle"] - 1:  # another server stepped it while this one's lock was lost
                raise RunBusy(f"run {run_id} has {row.cycles} cycles: cycle {record['cycle']} was stepped elsewhere")
            if row.group_id is not None:  # the service's annotation; the engine record is left as it is
                record["phi_vs_baseline"] = self._phi_vs_baseline(s, row, record)
            self.repo.add_cycle(s, run_id, record, cycle.state)
            changes = alarm_rules.apply_engine_events(
                s, run_id, record.get("alarms", []), plant_running=record.get("plant_state") == "running"
            )
            if extra is not None:
                changes += extra(s, row)
            row.cycles = record["cycle"]
            if cycle.shutdown_cycle is not None and row.shutdown_cycle is None:
                row.shutdown_cycle = cycle.shutdown_cycle
            msg = append_message(
                s,
                row,
                {
                    "type": "cycle",
                    "cycle": record["cycle"],
                    "data": streamed(record),
                    "alarms": [alarm_rules.alarm_out(a) for a, _ in changes],
                },
            )
            alarm_msgs = [alarm_rules.alarm_message(a, audit) for a, audit in changes]
        committed_at = time.time()
        self.broadcaster.publish(f"run:{run_id}", {**msg, "committed_at": committed_at})
        for m in alarm_msgs:
            self.broadcaster.publish("alarms", {**m, "committed_at": committed_at})
        return record

    def _outage_alarm(self, k: int, outage: Outage, what: str | None = None) -> Extra:
        since, reason = outage
        what = what or f"cycle {k}"

        def extra(s: Session, row: RunRow) -> list[Change]:
            held = time.time() - since
            return service_alarms.closed_alarm(
                s,
                row.id,
                ServiceAlarm.storage_fault,
                f"storage failed to take {what} ({reason}); the run was held {held:.0f} s and went on when "
                f"storage returned, nothing lost",
                k,
                {"seconds": round(held, 1), "error": reason},
            )

        return extra

    def _hold(self, run_id: int, cycle: int, committed: int, reason: str, what: str) -> None:
        """The run, ``committed`` cycles stored, is held: ``what`` (a write of ``cycle``) could not be stored."""
        message = (
            f"storage: {what} could not be stored ({reason}); the run is held and goes on by "
            f"itself when storage takes writes again"
        )
        self.held[run_id] = message
        log.error("run %d: %s", run_id, message, extra={"run_id": run_id, "cycle": cycle})
        self.broadcaster.publish(
            f"run:{run_id}",
            {
                "type": "status",
                "run_id": run_id,
                "status": "paused",
                "cycles": committed,
                "error": message,
                "storage_fault": True,
            },
        )
        # Not stored yet (storage is what failed): shown on the alarm stream now, stored on return.
        alarm = {
            "id": -run_id,
            "run_id": run_id,
            "kind": ServiceAlarm.storage_fault.value,
            "source": "storage",
            "priority": "high",
            "state": "unacknowledged",
            "active": True,
            "message": message,
            "values": {},
            "raised_cycle": cycle,
            "cleared_cycle": None,
            "acked_by": None,
            "ack_comment": None,
            "acked_at": None,
            "shelved_until": None,
            "created_at": _now(),
            "updated_at": _now(),
        }
        self.broadcaster.publish("alarms", {"type": "alarm", "action": "activate", "alarm": alarm, "stored": False})

    def _release(self, run_id: int, cycle: int, what: str) -> None:
        self.held.pop(run_id, None)
        log.warning("run %d: storage took %s; the run goes on", run_id, what, extra={"run_id": run_id})
        row = self.get(run_id)
        self.broadcaster.publish(
            f"run:{run_id}",
            {"type": "status", "run_id": run_id, "status": row.status.value, "cycles": row.cycles, "error": None},
        )
        gone = {
            "id": -run_id,
            "run_id": run_id,
            "kind": ServiceAlarm.storage_fault.value,
            "source": "storage",
            "priority": "high",
            "state": "normal",
            "active": False,
            "message": "storage returned",
            "values": {},
            "raised_cycle": cycle,
            "cleared_cycle": cycle,
            "acked_by": None,
            "ack_comment": None,
            "acked_at": None,
            "shelved_until": None,
            "created_at": _now(),
            "updated_at": _now(),
        }
        self.broadcaster.publish(
            "alarms", {"type": "alarm", "action": "return_to_normal", "alarm": gone, "stored": False}
        )

    def _phi_vs_baseline(self, s: Session, row: RunRow, record: dict[str, Any]) -> float | None:
        """phi minus the phi of the group's baseline run at the same cycle (when it has got there);
        ``row`` is a run of a group."""
        if row.algorithm == "baseline" or record.get("phi") is None or row.group_id is None:
            return None
        other = self.repo.group_baseline_record(s, row.group_id, record["cycle"])
        if other is None or other.get("phi") is None:
            return None
        return float(record["phi"] - other["phi"])

    def worker_ended(self, run_id: int, status: RunStatus | None, error: str | None = None) -> None:
        with self._lock:
            self.workers.pop(run_id, None)
            self.held.pop(run_id, None)
            try:
                if status is not None and self.get(run_id).status not in TERMINAL:
                    self._set_status(run_id, status, error)
            finally:
                self.locks.release(run_id)

    def worker_died(self, run_id: int, why: str) -> None:
        """The run's worker process died: the run fails with the reason, and an alarm says so."""
        with self._lock:
            error = why
            try:
                row = self.get(run_id)
                error = f"{why} while stepping cycle {row.cycles + 1}"
                if row.status not in TERMINAL:
                    with self.repo.transaction() as s:
                        changes = service_alarms.raise_alarm(
                            s,
                            run_id,
                            ServiceAlarm.worker_failed,
                            f"run {run_id} failed: {error}",
                            row.cycles,
                            {"error": why},
                        )
                        msgs = [
                            append_message(s, locked_run(s, run_id), alarm_rules.alarm_change(a, e)) for a, e in changes
                        ]
                        stream = [alarm_rules.alarm_message(a, e) for a, e in changes]
                    for m in msgs:
                        self.broadcaster.publish(f"run:{run_id}", m)
                    for m in stream:
                        self.broadcaster.publish("alarms", m)
            finally:
                self.worker_ended(run_id, RunStatus.failed, error)

    # --- advisory ------------------------------------------------------------------------------
    def observe(self, run_id: int, obs: schemas.Observation, who: Principal = LOCAL) -> dict[str, Any]:
        """One cycle of an external plant; a bad observation changes nothing (an implausible one
        raises an alarm, cleared by the next plausible one)."""
        lock = self._run_locks.setdefault(run_id, threading.Lock())
        with lock:
            row = self.get(run_id)
            if not row.advisory:
                raise Conflict(f"run {run_id} simulates its plant; it takes no observations")
            if row.status is not RunStatus.advisory:
                raise Conflict(f"run {run_id} is {row.status}")
            self.locks.acquire(run_id)
            try:
                return self._observe(run_id, row, obs)
            finally:
                self.locks.release(run_id)

    def _observe(self, run_id: int, row: RunRow, obs: schemas.Observation) -> dict[str, Any]:
        engine = self.advisory.get(run_id) or self.build_engine(run_id)
        self.advisory[run_id] = engine
        if obs.cycle != engine.cycle + 1:
            raise Conflict(f"expected the observation of cycle {engine.cycle + 1}, got cycle {obs.cycle}")
        try:
            n_y = len(engine.outputs)
            sigma = np.sqrt(np.diag(engine.observation_model.covariance)[:n_y])
            observation = engine_observation(engine.case, obs, engine.scenario.measurement_ranges, sigma)
        except InvalidInput as bad:
            self._implausible(run_id, engine.cycle + 1, bad)
            raise
        body = obs.model_dump(mode="json")

        def extra(s: Session, run: RunRow) -> list[Change]:
            s.add(ObservationRow(run_id=run.id, cycle=obs.cycle, body=body))
            return service_alarms.clear_alarm(
                s, run.id, ServiceAlarm.implausible_measurement, obs.cycle, "a plausible observation arrived"
            )

        try:
            stored = self._commit(run_id, CycleOutcome.of(engine, engine.step(observation, obs.label)), extra)
            engine.records.clear()
        except Exception as exc:
            self.advisory.pop(run_id, None)  # rebuilt from the last committed cycle next time
            if is_storage_fault(exc):
                self.health.fault(exc)
            raise
        if engine.finished:
            self.advisory.pop(run_id, None)
            with self._lock:
                if self.get(run_id).status not in TERMINAL:
                    self._set_status(run_id, RunStatus.finished)
        return stored

    def _implausible(self, run_id: int, cycle: int, bad: InvalidInput) -> None:
        fields = ", ".join(".".join(map(str, loc[1:])) for loc, _ in bad.problems) or "the observation"
        first = bad.problems[0][1] if bad.problems else str(bad)
        with self.repo.transaction() as s:
            changes = service_alarms.raise_alarm(
                s,
                run_id,
                ServiceAlarm.implausible_measurement,
                f"observation of cycle {cycle} refused: {fields} ({first})",
                cycle,
                {"fields": [".".join(map(str, loc[1:])) for loc, _ in bad.problems]},
            )
            msgs = [append_message(s, locked_run(s, run_id), alarm_rules.alarm_change(a, e)) for a, e in changes]
            stream = [alarm_rules.alarm_message(a, e) for a, e in changes]
        for m in msgs:
            self.broadcaster.publish(f"run:{run_id}", m)
        for m in stream:
            self.broadcaster.publish("alarms", m)

    def retract(self, run_id: int, cycle: int, who: Principal, comment: str) -> dict[str, Any]:
        """Retract the observation of ``cycle`` of an advisory run: its cycle is re-run without it
        (nothing learnt, the input held) and every later cycle is re-run from there on its own
        observation, so the belief and the advice are what they would have been without it.
        Alarms raised from the retracted history are returned to normal; the re-run raises what
        holds now. Audited (who, when, why)."""
        lock = self._run_locks.setdefault(run_id, threading.Lock())
        with lock:
            row = self.get(run_id)
            if not row.advisory:
                raise Conflict(f"run {run_id} simulates its plant; it has no observations to retract")
            if not 1 <= cycle <= row.cycles:
                raise NotFound(f"run {run_id} has no observation of cycle {cycle} (it has {row.cycles} cycles)")
            self.locks.acquire(run_id)
            try:
                return self._retract(run_id, row, cycle, who, comment)
            finally:
                self.locks.release(run_id)

    def _retract(self, run_id: int, row: RunRow, cycle: int, who: Principal, comment: str) -> dict[str, Any]:
        kept = self.repo.observations(run_id, cycle)
        if [o.cycle for o in kept] != list(range(cycle, row.cycles + 1)):
            raise Conflict(
                f"run {run_id}: the observations from cycle {cycle} on were not all kept (they are "
                f"from before this version); they cannot be re-run"
            )
        if kept[0].retracted_at is not None:
            raise Conflict(f"the observation of cycle {cycle} was retracted already (by {kept[0].retracted_by})")
        spec = self.engine_spec(run_id, after=cycle - 1)
        alarms = self.repo.alarm_ids(run_id)
        engine = build_engine(self._with_alarms(spec, alarms))
        reason = f"retracted by {who.name}: {comment}"
        outcomes: list[CycleOutcome] = []
        for o in kept:
            body = schemas.Observation.model_validate(o.body)
            if o.cycle == cycle or o.retracted_at is not None:
                record = engine.withhold(
                    engine_observation(engine.case, body).u,
                    reason if o.cycle == cycle else f"retracted by {o.retracted_by}: {o.retraction_comment}",
                )
            else:
                record = engine.step(engine_observation(engine.case, body), body.label)
            outcomes.append(CycleOutcome.of(engine, record))
        engine.records.clear()
        with self.repo.transaction() as s:
            run = locked_run(s, run_id)
            s.execute(delete(CycleRow).where(CycleRow.run_id == run_id, CycleRow.cycle >= cycle))
            changes: list[Change] = []
            for alarm in s.scalars(
                select(AlarmRow).where(
                    AlarmRow.run_id == run_id,
                    AlarmRow.engine_id > 0,
                    AlarmRow.raised_cycle >= cycle,
                    AlarmRow.active.is_(True),
                )
            ):
                before = alarm.state
                alarm.active, alarm.cleared_cycle = False, cycle
                alarm.state = alarm_rules.RETURN_TO_NORMAL.get(before, before)
                changes.append(
                    (
                        alarm,
                        service_alarms._entry(
                            s, alarm, "return_to_normal", before, f"the observation of cycle {cycle} was retracted"
                        ),
                    )
                )
            obs_row = s.get_one(ObservationRow, (run_id, cycle))
            obs_row.retracted_at, obs_row.retracted_by, obs_row.retraction_comment = (
                datetime.now(UTC),
                who.name,
                comment,
            )
            s.add(
                RunAuditRow(
                    run_id=run_id,
                    actor=who.name,
                    role=who.role.name,
                    action="retract",
                    cycle=cycle,
                    comment=comment,
                    at=datetime.now(UTC),
                )
            )
            msgs = [append_message(s, run, alarm_rules.alarm_change(a, e)) for a, e in changes]
            stream = [alarm_rules.alarm_message(a, e) for a, e in changes]
            for outcome in outcomes:
                rerun = outcome.record
                self.repo.add_cycle(s, run_id, rerun, outcome.state)
                events = alarm_rules.apply_engine_events(s, run_id, rerun.get("alarms", []), plant_running=True)
                msgs.append(
                    append_message(
                        s,
                        run,
                        {
                            "type": "cycle",
                            "cycle": rerun["cycle"],
                            "data": streamed(rerun),
                            "rerun": True,
                            "alarms": [alarm_rules.alarm_out(a) for a, _ in events],
                        },
                    )
                )
                stream += [alarm_rules.alarm_message(a, e) for a, e in events]
            run.shutdown_cycle = outcomes[-1].shutdown_cycle
        self.advisory[run_id] = engine
        for m in msgs:
            self.broadcaster.publish(f"run:{run_id}", m)
        for m in stream:
            self.broadcaster.publish("alarms", m)
        log.info(
            "run %d: observation of cycle %d retracted by %s; cycles %d-%d re-run",
            run_id,
            cycle,
            who.name,
            cycle,
            row.cycles,
            extra={"run_id": run_id},
        )
        last = outcomes[-1].record
        return {
            "run_id": run_id,
            "retracted_cycle": cycle,
            "rerun_cycles": [cycle, row.cycles],
            "belief": last.get("belief"),
            "identified": last.get("identified"),
            "u_next": last.get("u_next"),
        }

    @staticmethod
    def _with_alarms(spec: EngineSpec, alarms: dict[int, bool]) -> EngineSpec:
        """``spec`` with its alarm tracker told which of its alarms are still active (the others
        were closed since) and to number new ones after every alarm the run has had."""
        if spec.state is None:
            return spec
        tracker = dict(spec.state["alarms"])
        tracker["active"] = [a for a in tracker["active"] if alarms.get(a["id"], False)]
        tracker["next_id"] = max([tracker["next_id"], *(i + 1 for i in alarms)])
        return EngineSpec(**{**spec.__dict__, "state": {**spec.state, "alarms": tracker}})

    # --- service life cycle ----------------------------------------------------------------------
    def recover(self, previous: PreviousServer | None = None) -> list[int]:
        """After a restart, runs that were running come back paused at their last committed cycle,
        saying why (a crash of the last server, if its lock file says it did not shut down) and
        with an alarm. On a shared PostgreSQL database, runs another live server steps are left."""
        alarm_rules.close_ended_runs(self.repo.db, self.broadcaster)  # runs that ended before alarms closed
        why = (
            previous.why_interrupted()
            if previous is not None and not previous.clean
            else "the service stopped while it was running"
        )
        ids = []
        for row in self.find(status=RunStatus.running):
            if self.locks.held_elsewhere(row.id):
                continue
            error = f"interrupted at cycle {row.cycles}: {why}; resume to go on from cycle {row.cycles + 1}"
            with self.repo.transaction() as s:
                run = locked_run(s, row.id)
                run.status, run.error = RunStatus.paused, error
                changes = service_alarms.closed_alarm(
                    s, row.id, ServiceAlarm.run_interrupted, f"run {row.id} {error}", row.cycles
                )
                msgs = [
                    append_message(s, run, {"type": "status", "status": "paused", "cycles": run.cycles, "error": error})
                ]
                msgs += [append_message(s, run, alarm_rules.alarm_change(a, e)) for a, e in changes]
            for m in msgs:
                self.broadcaster.publish(f"run:{row.id}", m)
            ids.append(row.id)
            log.warning("run %d paused after a restart: %s", row.id, error, extra={"run_id": row.id})
        return ids

    def close(self, timeout: float = 10.0) -> None:
        """Stop the workers; their runs are left paused so that they can resume after a restart."""
        self._closing.set()
        with self._lock:
            workers = list(self.workers.items())
        for _, worker in workers:
            worker.stop()
        for run_id, worker in workers:
            worker.join(timeout)
            try:
                if self.get(run_id).status is RunStatus.running:
                    self._set_status(run_id, RunStatus.paused)
            except Exception:  # storage failing at shutdown: the next start pauses it
                log.exception("run %d could not be paused at shutdown", run_id)
        self.locks.close()

    def stepping(self) -> int:
        return len(self.workers)


__all__ = ["NOT_STREAMED", "Conflict", "InvalidInput", "NotFound", "RunService", "streamed"]
