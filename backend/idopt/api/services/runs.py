"""Runs behind the service: creating them, moving them through their life cycle, committing
their cycles, and the advisory input of an external plant.

The parts: :mod:`~idopt.api.services.repository` stores, :mod:`~idopt.api.services.worker`
steps (one worker per stepping run), :mod:`~idopt.api.services.lifecycle` says which control
action is allowed when. Each cycle is committed (its record, the engine state after it, the
stream message, the alarm transitions) in one transaction before anything is broadcast; the
engine state makes a run resumable after a restart with the trajectory it would have had
uninterrupted.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from sqlalchemy.orm import Session

from idopt.api import schemas
from idopt.api.config import ServiceSettings
from idopt.api.db import AlarmRow, GroupRow, RunRow
from idopt.api.services import alarms as alarm_rules
from idopt.api.services.case_info import case_info
from idopt.api.services.lifecycle import TERMINAL, RunAction, next_status
from idopt.api.services.observations import engine_observation
from idopt.api.services.repository import RunRepository, append_message, locked_run
from idopt.api.services.scenarios import ScenarioNotFound, ScenarioService, ScenarioSource, scenario_problems
from idopt.api.services.stream import Broadcaster
from idopt.api.services.worker import RunWorker, ThreadWorker, WorkerFactory
from idopt.api.states import RunStatus
from idopt.cases import get_case_class
from idopt.controller.policies import ALGORITHMS as POLICY_NAMES
from idopt.engine import CycleRecord, Run
from idopt.engine.output import sanitize
from idopt.engine.record import NOT_STREAMED
from idopt.errors import Conflict, InvalidInput, Loc, NotFound
from idopt.plant.opcua import OpcUaPlant, PlantConnection
from idopt.scenario import Scenario, ScenarioError

log = logging.getLogger(__name__)

#: the runs of a comparison group
ALGORITHMS: tuple[str, ...] = POLICY_NAMES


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


class RunService:
    def __init__(self, repo: RunRepository, broadcaster: Broadcaster, scenarios: ScenarioService,
                 settings: ServiceSettings, worker_factory: WorkerFactory = ThreadWorker) -> None:
        self.repo, self.broadcaster, self.scenarios, self.settings = repo, broadcaster, scenarios, settings
        self.worker_factory = worker_factory
        #: the workers of runs whose plant is over OPC UA (:mod:`~idopt.api.services.plant_link`)
        self.plant_worker_factory: WorkerFactory | None = None
        self.workers: dict[int, RunWorker] = {}
        self.advisory: dict[int, Run] = {}  # advisory runs' engines, between observations
        self._lock = threading.RLock()  # control actions and worker ends, one at a time
        self._run_locks: dict[int, threading.Lock] = {}
        self._info: dict[int, dict[str, Any]] = {}

    # --- reading -------------------------------------------------------------------------------
    def get(self, run_id: int) -> RunRow:
        return self.repo.get(run_id)

    def find(self, status: RunStatus | None = None, group_id: int | None = None) -> list[RunRow]:
        return self.repo.find(status, group_id)

    def records(self, run_id: int, first: int = 1, last: int | None = None) -> list[dict[str, Any]]:
        return self.repo.records(run_id, first, last)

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

    # --- creating ------------------------------------------------------------------------------
    def create(self, spec: schemas.RunCreate, group_id: int | None = None) -> RunRow:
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
            raise InvalidInput(problems=[(("body", "advisory"), "'advisory' is for observations POSTed per cycle; "
                                                                "a plant over OPC UA has its own plant.opcua.mode")])
        real_plant = spec.advisory or (spec.plant is not None and not self._plant_is_simulated(spec.plant, sc))
        if real_plant:
            problems: list[tuple[Loc, str]] = []
            if sc.covariance.file is None:
                problems.append(((*where, "covariance", "file"), "a run of a real plant needs a covariance file"))
            if getattr(sc.plant, "impurity", None) == "true_plant":
                problems.append(((*where, "plant", "impurity"), "'true_plant' needs a simulated plant"))
            if sc.nlp_start == "plant_state":
                problems.append(((*where, "nlp_start"), "'plant_state' needs a simulated plant (the noise-free "
                                                        "plant state); use model_states"))
            if problems:
                raise InvalidInput(problems=problems)
        pace = spec.requested_pace(self.settings.default_pace)
        row = self.repo.add(RunRow(
            scenario=sc.name, scenario_data=data, base_dir=base_dir, algorithm=spec.algorithm or sc.algorithm.value,
            seed=sc.seed if spec.seed is None else spec.seed, advisory=spec.advisory,
            status=RunStatus.advisory if spec.advisory else RunStatus.created, pace=pace, group_id=group_id,
            horizon=sc.cycles, plant=None if spec.plant is None else spec.plant.model_dump(mode="json")))
        log.info("run %d created: %s %s seed %d", row.id, row.scenario, row.algorithm, row.seed,
                 extra={"run_id": row.id})
        if spec.start and not spec.advisory:
            return self.control(row.id, RunAction.start)
        return row

    @staticmethod
    def _plant_is_simulated(plant: PlantConnection, sc: Scenario) -> bool:
        """Check a plant connection against the scenario's case (InvalidInput naming every bad
        field); True when its plant is simulated (the server publishes a simulation's truth)."""
        case = get_case_class(sc.case).from_parameters(sc.plant)
        conn = plant.opcua
        problems = [(("body", "plant", "opcua", *loc), msg) for loc, msg in conn.problems(case)]
        if conn.security is not None:
            problems += [(("body", "plant", "opcua", *loc), msg) for loc, msg in conn.security.file_problems()]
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

    def create_group(self, spec: schemas.GroupCreate) -> tuple[GroupRow, list[RunRow]]:
        """Baseline, ECM and JSDR on one scenario and seed."""
        src = self._named_scenario(spec.scenario)
        try:
            sc = self.scenarios.parse(src.text, spec.scenario)
        except ScenarioError as exc:
            raise scenario_problems(exc, ("body", "scenario")) from None
        seed = sc.seed if spec.seed is None else spec.seed
        group = self.repo.add_group(sc.name, seed)
        pace = schemas.requested_pace(spec, self.settings.default_pace)
        runs = [self.create(schemas.RunCreate(scenario=spec.scenario, algorithm=alg, seed=seed, pace=pace),
                            group_id=group.id) for alg in ALGORITHMS]
        if spec.start:
            runs = [self.control(r.id, RunAction.start) for r in runs]
        return group, runs

    # --- control -------------------------------------------------------------------------------
    def control(self, run_id: int, action: RunAction) -> RunRow:
        """Apply a control action; :class:`Conflict` when the run's status does not allow it."""
        with self._lock:
            row = self.get(run_id)
            row = self._set_status(run_id, next_status(run_id, row.status, action, row.advisory))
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
        row = self.repo.set_pace(run_id, pace)
        worker = self.workers.get(run_id)
        if worker is not None:
            worker.set_pace(pace)
        return row

    def _set_status(self, run_id: int, status: RunStatus, error: str | None = None) -> RunRow:
        self.broadcaster.publish(f"run:{run_id}", self.repo.set_status(run_id, status, error))
        if status in TERMINAL:  # an ended run's alarms return to normal
            alarm_rules.close_ended_runs(self.repo.db, self.broadcaster, run_id)
        return self.get(run_id)

    # --- stepping (the worker's host) ------------------------------------------------------------
    def build_engine(self, run_id: int) -> Run:
        """The run's engine, continued from its last committed cycle."""
        row = self.get(run_id)
        sc = self.scenario_of(row)
        plant = None
        if row.plant is not None:  # the run reads the plant; it writes only what an operator approved
            case = get_case_class(sc.case).from_parameters(sc.plant)
            plant = OpcUaPlant(PlantConnection.model_validate(row.plant).opcua, case, applies_inputs=False)
        engine = Run(sc, algorithm=row.algorithm, seed=row.seed, external=row.advisory, plant=plant)
        state = self.repo.last_state(run_id)
        if state is not None:
            engine.restore(state, [CycleRecord.model_validate(r) for r in self.records(run_id)])
        return engine

    def commit_cycle(self, run_id: int, engine: Run, cycle: CycleRecord) -> dict[str, Any]:
        """Commit a cycle, its engine state, alarm transitions and stream message; then broadcast."""
        record = cycle.to_json()
        with self.repo.transaction() as s:
            row = locked_run(s, run_id)
            if row.group_id is not None:  # the service's annotation; the engine record is left as it is
                record["phi_vs_baseline"] = self._phi_vs_baseline(s, row, record)
            self.repo.add_cycle(s, run_id, record, sanitize(engine.state()))
            changes = alarm_rules.apply_engine_events(s, run_id, record.get("alarms", []),
                                                      plant_running=record.get("plant_state") == "running")
            row.cycles = record["cycle"]
            if engine.shutdown_cycles and row.shutdown_cycle is None:
                row.shutdown_cycle = engine.shutdown_cycles[0]
            msg = append_message(s, row, {"type": "cycle", "cycle": record["cycle"], "data": streamed(record),
                                          "alarms": [alarm_rules.alarm_out(a) for a, _ in changes]})
            alarm_msgs = [alarm_rules.alarm_message(a, audit) for a, audit in changes]
        committed_at = time.time()
        self.broadcaster.publish(f"run:{run_id}", {**msg, "committed_at": committed_at})
        for m in alarm_msgs:
            self.broadcaster.publish("alarms", {**m, "committed_at": committed_at})
        return record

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
            if status is not None and self.get(run_id).status not in TERMINAL:
                self._set_status(run_id, status, error)

    # --- advisory ------------------------------------------------------------------------------
    def observe(self, run_id: int, obs: schemas.Observation) -> dict[str, Any]:
        """One cycle of an external plant; a bad observation changes nothing."""
        lock = self._run_locks.setdefault(run_id, threading.Lock())
        with lock:
            row = self.get(run_id)
            if not row.advisory:
                raise Conflict(f"run {run_id} simulates its plant; it takes no observations")
            if row.status is not RunStatus.advisory:
                raise Conflict(f"run {run_id} is {row.status}")
            engine = self.advisory.get(run_id) or self.build_engine(run_id)
            self.advisory[run_id] = engine
            if obs.cycle != engine.cycle + 1:
                raise Conflict(f"expected the observation of cycle {engine.cycle + 1}, got cycle {obs.cycle}")
            observation = engine_observation(engine.case, obs)
            try:
                record = self.commit_cycle(run_id, engine, engine.step(observation, obs.label))
            except Exception:
                self.advisory.pop(run_id, None)  # rebuilt from the last committed cycle next time
                raise
            if engine.finished:
                self.advisory.pop(run_id, None)
                with self._lock:
                    if self.get(run_id).status not in TERMINAL:
                        self._set_status(run_id, RunStatus.finished)
            return record

    # --- service life cycle ----------------------------------------------------------------------
    def recover(self) -> list[int]:
        """After a restart, runs that were running come back paused at their last committed cycle."""
        alarm_rules.close_ended_runs(self.repo.db, self.broadcaster)  # runs that ended before alarms closed
        ids = [r.id for r in self.find(status=RunStatus.running)]
        for run_id in ids:
            self._set_status(run_id, RunStatus.paused)
            log.info("run %d paused after a restart at its last committed cycle", run_id, extra={"run_id": run_id})
        return ids

    def close(self, timeout: float = 10.0) -> None:
        """Stop the workers; their runs are left paused so that they can resume after a restart."""
        with self._lock:
            workers = list(self.workers.items())
        for _, worker in workers:
            worker.stop()
        for run_id, worker in workers:
            worker.join(timeout)
            if self.get(run_id).status is RunStatus.running:
                self._set_status(run_id, RunStatus.paused)


__all__ = ["NOT_STREAMED", "Conflict", "InvalidInput", "NotFound", "RunService", "streamed"]
