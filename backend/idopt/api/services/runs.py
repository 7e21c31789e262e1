"""Runs behind the service: one worker thread per stepping run, persistence, stream messages.

Each cycle is committed (its record, the engine state after it, the stream message, the alarm
transitions) in one transaction before anything is broadcast. The engine state makes a run
resumable after a restart with the trajectory it would have had uninterrupted.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

from sqlalchemy import select

from idopt.api import schemas
from idopt.api.config import Settings
from idopt.api.db import CycleRow, Database, GroupRow, MessageRow, RunRow
from idopt.api.logs import current_run
from idopt.api.services import alarms as alarm_rules
from idopt.api.services.scenarios import ScenarioService
from idopt.api.services.stream import Broadcaster
from idopt.cases import get_case_class
from idopt.engine import CycleRecord, Run, RunError
from idopt.engine.output import sanitize
from idopt.engine.record import NOT_STREAMED
from idopt.plant.recorded import ReplayError, observation_from_values
from idopt.scenario import ScenarioError, ScenarioProblem, parse_scenario

log = logging.getLogger(__name__)

TERMINAL = frozenset({"finished", "stopped", "failed"})
#: status each control action moves a run to, and the statuses it is allowed from
TRANSITIONS = {
    "start": ({"created", "paused"}, "running"),
    "resume": ({"paused"}, "running"),
    "pause": ({"running"}, "paused"),
    "step": ({"created", "paused"}, "paused"),
    "stop": ({"created", "running", "paused", "advisory"}, "stopped"),
}


def streamed(record: dict) -> dict:
    """A stored record without what the live stream leaves out (``NOT_STREAMED``)."""
    out = {}
    for key, value in record.items():
        rule = NOT_STREAMED.get(key)
        if rule is True:
            continue
        if isinstance(rule, dict) and isinstance(value, dict):
            value = {k: v for k, v in value.items() if rule.get(k) is not True}
        out[key] = value
    return out


class NotFound(LookupError):
    pass


class Conflict(Exception):
    """The request is valid but the resource's state forbids it (HTTP 409)."""


class InvalidInput(ValueError):
    """Bad input naming its fields (HTTP 422): ``problems`` is a list of (loc, msg)."""

    def __init__(self, problems: list[tuple[tuple, str]]):
        self.problems = problems
        super().__init__("; ".join(f"{'.'.join(map(str, loc))}: {msg}" for loc, msg in problems))


def scenario_problems(exc: ScenarioError, prefix: tuple = ()) -> InvalidInput:
    return InvalidInput([((*prefix, *p.loc.split(".")) if p.loc else prefix, p.message) for p in exc.problems])


@dataclass
class Worker:
    """Control state of a run's worker thread."""

    thread: threading.Thread
    cond: threading.Condition
    mode: str = "paused"
    steps: int = 0
    stopping: bool = False
    pace: float | None = None


class RunService:
    def __init__(self, db: Database, broadcaster: Broadcaster, scenarios: ScenarioService, settings: Settings):
        self.db, self.broadcaster, self.scenarios, self.settings = db, broadcaster, scenarios, settings
        self.workers: dict[int, Worker] = {}
        self.advisory: dict[int, Run] = {}
        self._lock = threading.RLock()
        self._run_locks: dict[int, threading.Lock] = {}
        self._info: dict[int, dict] = {}

    # --- reading -------------------------------------------------------------------------------
    def get(self, run_id: int) -> RunRow:
        with self.db.sessions() as s:
            row = s.get(RunRow, run_id)
        if row is None:
            raise NotFound(f"run {run_id} not found")
        return row

    def list(self, status: str | None = None, group_id: int | None = None) -> list[RunRow]:
        with self.db.sessions() as s:
            q = select(RunRow).order_by(RunRow.id)
            if status is not None:
                q = q.where(RunRow.status == status)
            if group_id is not None:
                q = q.where(RunRow.group_id == group_id)
            return list(s.scalars(q))

    def records(self, run_id: int, first: int = 1, last: int | None = None) -> list[dict]:
        self.get(run_id)
        with self.db.sessions() as s:
            q = select(CycleRow.record).where(CycleRow.run_id == run_id, CycleRow.cycle >= first)
            if last is not None:
                q = q.where(CycleRow.cycle <= last)
            return list(s.scalars(q.order_by(CycleRow.cycle)))

    def messages_after(self, run_id: int, seq: int) -> list[dict]:
        with self.db.sessions() as s:
            q = select(MessageRow.payload).where(MessageRow.run_id == run_id, MessageRow.seq > seq)
            return list(s.scalars(q.order_by(MessageRow.seq)))

    def scenario_of(self, row: RunRow):
        return parse_scenario(row.scenario_data, f"run {row.id}", row.base_dir)

    def info(self, row: RunRow) -> dict:
        """Case facts the page needs: variables with units, models, constraints, the schedule."""
        if row.id not in self._info:
            sc = self.scenario_of(row)
            case = get_case_class(sc.case).from_parameters(sc.plant)

            def var(v) -> dict:
                return {"name": v.name, "unit": v.unit, "lower": v.lower, "upper": v.upper,
                        "description": v.description}

            schedule = [] if row.advisory else [
                {"cycle": k, "state": case.plant_label(k), "health": case.plant_health(k),
                 "disturbance": dict(zip([d.name for d in case.disturbances], case.disturbance_at(k).tolist(),
                                         strict=True))}
                for k in range(1, row.horizon + 1)]
            self._info[row.id] = schemas.CaseInfo(
                case=sc.case, method=sc.method.value, inputs=[var(v) for v in case.inputs],
                outputs=[var(v) for v in case.outputs], disturbances=[var(v) for v in case.disturbances],
                models=list(case.model_names),
                constraints=[{"name": c.name, "unit": c.unit, "lower": c.lower, "upper": c.upper}
                             for c in case.constraints()],
                objective_unit=case.objective_unit, production_unit=case.production_unit,
                degraded=case.model_alarm_priority(), schedule=schedule,
                shutdown=sc.shutdown.model_dump() if sc.shutdown else None,
                maintenance=sc.maintenance.model_dump()).model_dump(mode="json")
        return self._info[row.id]

    # --- creating ------------------------------------------------------------------------------
    def create(self, spec: schemas.RunCreate, group_id: int | None = None) -> RunRow:
        if (spec.scenario is None) == (spec.scenario_text is None):
            raise InvalidInput([(("body", "scenario"), "give exactly one of 'scenario' or 'scenario_text'")])
        if spec.scenario is not None:
            src = self._named_scenario(spec.scenario)
            text, base_dir, where = src.text, src.base_dir, ("body", "scenario")
        else:
            text, base_dir, where = spec.scenario_text, str(self.scenarios.folder), ("body", "scenario_text")
        try:
            data = self.scenarios.data(text, where[-1])
            sc = parse_scenario(data, where[-1], base_dir)
        except ScenarioError as exc:
            raise scenario_problems(exc, where) from None
        if spec.advisory:
            problems = []
            if sc.covariance.file is None:
                problems.append(((*where, "covariance", "file"), "an advisory run needs a covariance file"))
            if getattr(sc.plant, "impurity", None) == "true_plant":
                problems.append(((*where, "plant", "impurity"), "'true_plant' needs a simulated plant"))
            if problems:
                raise InvalidInput(problems)
        pace = None if spec.as_fast_as_possible else (spec.pace or self.settings.default_pace)
        with self.db.write_lock, self.db.sessions.begin() as s:
            row = RunRow(scenario=sc.name, scenario_data=data, base_dir=base_dir,
                         algorithm=spec.algorithm or sc.algorithm.value,
                         seed=sc.seed if spec.seed is None else spec.seed, advisory=spec.advisory,
                         status="advisory" if spec.advisory else "created", pace=pace, group_id=group_id,
                         horizon=sc.cycles)
            s.add(row)
        log.info("run %d created: %s %s seed %d", row.id, row.scenario, row.algorithm, row.seed,
                 extra={"run_id": row.id})
        if spec.start and not spec.advisory:
            return self.control(row.id, "start")
        return row

    def _named_scenario(self, name: str):
        try:
            return self.scenarios.get(name)
        except KeyError:
            raise InvalidInput([(("body", "scenario"), f"no scenario named {name!r}")]) from None

    def create_group(self, spec: schemas.GroupCreate) -> tuple[GroupRow, list[RunRow]]:
        src = self._named_scenario(spec.scenario)
        try:
            sc = self.scenarios.parse(src.text, spec.scenario)
        except ScenarioError as exc:
            raise scenario_problems(exc, ("body", "scenario")) from None
        seed = sc.seed if spec.seed is None else spec.seed
        with self.db.write_lock, self.db.sessions.begin() as s:
            group = GroupRow(scenario=sc.name, seed=seed)
            s.add(group)
        runs = [self.create(schemas.RunCreate(scenario=spec.scenario, algorithm=alg, seed=seed, pace=spec.pace,
                                              as_fast_as_possible=spec.as_fast_as_possible), group_id=group.id)
                for alg in ("baseline", "ecm", "jsdr")]
        if spec.start:
            runs = [self.control(r.id, "start") for r in runs]
        return group, runs

    def groups(self) -> list[tuple[GroupRow, list[RunRow]]]:
        with self.db.sessions() as s:
            rows = list(s.scalars(select(GroupRow).order_by(GroupRow.id)))
        return [(g, self.list(group_id=g.id)) for g in rows]

    def group(self, group_id: int) -> tuple[GroupRow, list[RunRow]]:
        with self.db.sessions() as s:
            group = s.get(GroupRow, group_id)
        if group is None:
            raise NotFound(f"group {group_id} not found")
        return group, self.list(group_id=group_id)

    # --- control -------------------------------------------------------------------------------
    def control(self, run_id: int, action: str) -> RunRow:
        with self._lock:
            row = self.get(run_id)
            allowed, target = TRANSITIONS[action]
            if row.advisory and action != "stop":
                raise Conflict(f"run {run_id} is advisory: POST its observations; only 'stop' applies")
            if row.status not in allowed:
                raise Conflict(f"cannot {action} run {run_id}: it is {row.status}")
            row = self._set_status(run_id, target)
            if row.advisory:
                self.advisory.pop(run_id, None)
                return row
            worker = self.workers.get(run_id)
            if worker is None and action != "stop":
                worker = self._spawn(row)
            if worker is not None:
                with worker.cond:
                    if action in ("start", "resume"):
                        worker.mode = "running"
                    elif action == "pause":
                        worker.mode = "paused"
                    elif action == "step":
                        worker.steps += 1
                    else:
                        worker.stopping = True
                    worker.cond.notify_all()
            return row

    def set_pace(self, run_id: int, pace: float | None) -> RunRow:
        row = self.get(run_id)
        if row.status in TERMINAL:
            raise Conflict(f"run {run_id} is {row.status}")
        with self.db.write_lock, self.db.sessions.begin() as s:
            s.get(RunRow, run_id).pace = pace
        worker = self.workers.get(run_id)
        if worker is not None:
            with worker.cond:
                worker.pace = pace
                worker.cond.notify_all()
        return self.get(run_id)

    def _set_status(self, run_id: int, status: str, error: str | None = None) -> RunRow:
        with self.db.write_lock, self.db.sessions.begin() as s:
            row = s.get(RunRow, run_id, with_for_update=True)
            row.status = status
            if error is not None:
                row.error = error
            msg = self._message(s, row, {"type": "status", "status": status, "cycles": row.cycles, "error": error})
        self.broadcaster.publish(f"run:{run_id}", msg)
        return self.get(run_id)

    @staticmethod
    def _message(s, row: RunRow, payload: dict) -> dict:
        row.last_seq += 1
        msg = {"seq": row.last_seq, "run_id": row.id, **payload}
        s.add(MessageRow(run_id=row.id, seq=row.last_seq, payload=msg))
        return msg

    # --- stepping ------------------------------------------------------------------------------
    def build_engine(self, row: RunRow) -> Run:
        """The run's engine, continued from its last committed cycle."""
        engine = Run(self.scenario_of(row), algorithm=row.algorithm, seed=row.seed, external=row.advisory)
        with self.db.sessions() as s:
            last = s.scalar(select(CycleRow).where(CycleRow.run_id == row.id).order_by(CycleRow.cycle.desc()).limit(1))
        if last is not None:
            engine.restore(last.state, [CycleRecord.model_validate(r) for r in self.records(row.id)])
        return engine

    def _spawn(self, row: RunRow) -> Worker:
        worker = Worker(thread=None, cond=threading.Condition(), pace=row.pace)  # type: ignore[arg-type]
        worker.thread = threading.Thread(target=self._work, args=(row.id, worker), name=f"run-{row.id}", daemon=True)
        self.workers[row.id] = worker
        worker.thread.start()
        return worker

    def _work(self, run_id: int, w: Worker) -> None:
        current_run.set(run_id)
        try:
            engine = self.build_engine(self.get(run_id))
        except Exception as exc:  # a broken scenario or solver set-up: the run fails, the service stays
            log.exception("run %d could not start", run_id)
            self._end(run_id, "failed", f"could not start: {exc}")
            return
        due = time.monotonic()
        while True:
            with w.cond:
                while not w.stopping:
                    if w.steps > 0:
                        break
                    if w.mode == "running":
                        wait = due - time.monotonic() if w.pace else 0.0
                        if wait <= 0:
                            break
                        w.cond.wait(wait)
                    else:
                        w.cond.wait()
                if w.stopping:
                    break
                single = w.steps > 0 and w.mode != "running"
                if single:
                    w.steps -= 1
                pace = w.pace
            try:
                record = engine.step()
                self.commit_cycle(run_id, engine, record)
            except Exception as exc:
                log.exception("run %d failed at cycle %d", run_id, engine.cycle, extra={"cycle": engine.cycle})
                self._end(run_id, "failed", f"cycle {engine.cycle}: {exc}")
                return
            due = time.monotonic() + (1.0 / pace if pace else 0.0)
            if engine.finished:
                self._end(run_id, "finished")
                return
        self.workers.pop(run_id, None)

    def _end(self, run_id: int, status: str, error: str | None = None) -> None:
        self.workers.pop(run_id, None)
        if self.get(run_id).status not in TERMINAL:
            self._set_status(run_id, status, error)

    def commit_cycle(self, run_id: int, engine: Run, cycle: CycleRecord) -> dict:
        """Commit a cycle, its engine state, alarm transitions and stream message; then broadcast."""
        record = cycle.to_json()
        with self.db.write_lock, self.db.sessions.begin() as s:
            row = s.get(RunRow, run_id, with_for_update=True)
            if row.group_id is not None:  # the service's annotation; the engine record is left as it is
                record["phi_vs_baseline"] = self._phi_vs_baseline(s, row, record)
            s.add(CycleRow(run_id=run_id, cycle=record["cycle"], record=record, state=sanitize(engine.state())))
            changes = alarm_rules.apply_engine_events(s, run_id, record.get("alarms", []),
                                                      plant_running=record.get("plant_state") == "running")
            row.cycles = record["cycle"]
            if engine.shutdown_cycles and row.shutdown_cycle is None:
                row.shutdown_cycle = engine.shutdown_cycles[0]
            data = streamed(record)
            msg = self._message(s, row, {"type": "cycle", "cycle": record["cycle"], "data": data,
                                         "alarms": [alarm_rules.alarm_out(a) for a, _ in changes]})
            alarm_msgs = [alarm_rules.alarm_message(a, audit) for a, audit in changes]
        committed_at = time.time()
        self.broadcaster.publish(f"run:{run_id}", {**msg, "committed_at": committed_at})
        for m in alarm_msgs:
            self.broadcaster.publish("alarms", {**m, "committed_at": committed_at})
        return record

    @staticmethod
    def _phi_vs_baseline(s, row: RunRow, record: dict) -> float | None:
        """phi minus the phi of the group's baseline run at the same cycle (when it has got there);
        ``row`` is a run of a group."""
        if row.algorithm == "baseline" or record.get("phi") is None:
            return None
        base = s.scalar(select(RunRow.id).where(RunRow.group_id == row.group_id, RunRow.algorithm == "baseline"))
        other = s.get(CycleRow, (base, record["cycle"])) if base is not None else None
        if other is None or other.record.get("phi") is None:
            return None
        return record["phi"] - other.record["phi"]

    # --- advisory ------------------------------------------------------------------------------
    def observe(self, run_id: int, obs: schemas.Observation) -> dict:
        """One cycle of an external plant; a bad observation changes nothing."""
        lock = self._run_locks.setdefault(run_id, threading.Lock())
        with lock:
            row = self.get(run_id)
            if not row.advisory:
                raise Conflict(f"run {run_id} simulates its plant; it takes no observations")
            if row.status != "advisory":
                raise Conflict(f"run {run_id} is {row.status}")
            engine = self.advisory.get(run_id) or self.build_engine(row)
            self.advisory[run_id] = engine
            if obs.cycle != engine.cycle + 1:
                raise Conflict(f"expected the observation of cycle {engine.cycle + 1}, got cycle {obs.cycle}")
            observation = self._observation(engine, obs)
            try:
                record = engine.step(observation, obs.label)
                record = self.commit_cycle(run_id, engine, record)
            except Exception:
                self.advisory.pop(run_id, None)  # rebuilt from the last committed cycle next time
                raise
            if engine.finished:
                self.advisory.pop(run_id, None)
                self._end(run_id, "finished")
            return record

    @staticmethod
    def _observation(engine: Run, obs: schemas.Observation):
        case = engine.case
        problems = []
        for field, given, known in (("u", obs.u, case.input_names), ("y", obs.y, case.output_names),
                                    ("dydu", obs.dydu, case.output_names),
                                    ("d", obs.d, [d.name for d in case.disturbances])):
            problems += [(("body", field, k), f"unknown; expected one of {known}") for k in given if k not in known]
        for o, row in obs.dydu.items():
            problems += [(("body", "dydu", o, i), f"unknown input; expected one of {case.input_names}")
                         for i in row if i not in case.input_names]
        if obs.label is not None and not all(p in case.model_names for p in obs.label.split("->")):
            problems.append((("body", "label"), f"not a model of {case.name} or a blend 'A->B'"))
        values = {f"u:{k}": v for k, v in obs.u.items()} | {f"y:{k}": v for k, v in obs.y.items()}
        values |= {f"dydu:{o}:{i}": v for o, r in obs.dydu.items() for i, v in r.items()}
        values |= {f"d:{k}": v for k, v in obs.d.items()}
        try:
            observation = observation_from_values(case, obs.cycle, values)
        except ReplayError as exc:
            for part in str(exc).split("; "):
                col, _, msg = part.partition(": ")
                kind, *names = col.split(":")
                problems.append((("body", kind, *names), msg))
            observation = None
        if problems:
            raise InvalidInput(problems)
        return observation

    # --- service life cycle ----------------------------------------------------------------------
    def recover(self) -> list[int]:
        """After a restart, runs that were running come back paused at their last committed cycle."""
        ids = [r.id for r in self.list(status="running")]
        for run_id in ids:
            self._set_status(run_id, "paused")
            log.info("run %d paused after a restart at its last committed cycle", run_id, extra={"run_id": run_id})
        return ids

    def close(self, timeout: float = 10.0) -> None:
        """Stop the workers; their runs are left paused so that they can resume after a restart."""
        workers = list(self.workers.items())
        for _, w in workers:
            with w.cond:
                w.stopping = True
                w.cond.notify_all()
        for run_id, w in workers:
            w.thread.join(timeout)
            if self.get(run_id).status == "running":
                self._set_status(run_id, "paused")


__all__ = ["Conflict", "InvalidInput", "NotFound", "RunError", "RunService", "ScenarioProblem"]
