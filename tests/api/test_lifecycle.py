"""The run life cycle (api/services/lifecycle.py) and the worker seam of the run service: control
actions reach the worker only through the RunWorker protocol, and a worker ends a run through
CycleHost, so another kind of worker (a process) can replace the thread."""

import pytest

from idopt.api.config import ServiceSettings
from idopt.api.db import Database
from idopt.api.schemas import RunCreate
from idopt.api.services.lifecycle import TRANSITIONS, RunAction, next_status
from idopt.api.services.repository import RunRepository
from idopt.api.services.runs import RunService
from idopt.api.services.scenarios import ScenarioService
from idopt.api.states import RunStatus
from idopt.errors import Conflict


@pytest.mark.parametrize("action", list(RunAction))
@pytest.mark.parametrize("status", list(RunStatus))
def test_each_action_is_allowed_from_its_statuses_only(status, action):
    allowed, target = TRANSITIONS[action]
    if status in allowed:
        assert next_status(1, status, action, advisory=False) is target
    else:
        with pytest.raises(Conflict, match=f"cannot {action} run 1: it is {status}"):
            next_status(1, status, action, advisory=False)


def test_an_advisory_run_can_only_be_stopped():
    assert next_status(3, RunStatus.advisory, RunAction.stop, advisory=True) is RunStatus.stopped
    with pytest.raises(Conflict, match="advisory"):
        next_status(3, RunStatus.advisory, RunAction.start, advisory=True)


class RecordingWorker:
    """A RunWorker that only records what it was told."""

    def __init__(self, run_id, pace, host):
        self.run_id, self.pace, self.host, self.calls = run_id, pace, host, []

    def resume(self):
        self.calls.append("resume")

    def pause(self):
        self.calls.append("pause")

    def step_once(self):
        self.calls.append("step_once")

    def stop(self):
        self.calls.append("stop")

    def set_pace(self, pace):
        self.calls.append(("set_pace", pace))

    def join(self, timeout=None):
        self.calls.append("join")


class Messages:
    def __init__(self):
        self.published = []

    def publish(self, topic, message):
        self.published.append((topic, message))


@pytest.fixture
def service(tmp_path):
    db = Database("sqlite://")
    settings = ServiceSettings(data_dir=tmp_path, default_pace=4.0)
    workers = []

    def factory(run_id, pace, host):
        workers.append(RecordingWorker(run_id, pace, host))
        return workers[-1]

    runs = RunService(RunRepository(db), Messages(), ScenarioService(db, settings), settings, worker_factory=factory)
    yield runs, workers
    db.dispose()


def test_control_actions_reach_the_worker_through_its_protocol(service):
    runs, workers = service
    run = runs.create(RunCreate(scenario="cstr_paper", algorithm="baseline"))
    assert workers == []  # a created run has no worker yet
    assert runs.control(run.id, RunAction.step).status is RunStatus.paused
    (worker,) = workers
    assert (worker.run_id, worker.pace, worker.host) == (run.id, 4.0, runs)
    runs.control(run.id, RunAction.resume)
    runs.set_pace(run.id, 10.0)
    runs.control(run.id, RunAction.pause)
    runs.control(run.id, RunAction.stop)
    assert worker.calls == ["step_once", "resume", ("set_pace", 10.0), "pause", "stop"]
    assert len(workers) == 1 and runs.get(run.id).status is RunStatus.stopped
    statuses = [m["status"] for topic, m in runs.broadcaster.published if m["type"] == "status"]
    assert statuses == ["paused", "running", "paused", "stopped"]  # one stream message per change


def test_a_worker_ends_its_run_through_the_host(service):
    runs, workers = service
    run = runs.create(RunCreate(scenario="cstr_paper", algorithm="baseline", start=True))
    (worker,) = workers
    worker.host.worker_ended(run.id, RunStatus.failed, "cycle 3: no steady state")
    row = runs.get(run.id)
    assert (row.status, row.error) == (RunStatus.failed, "cycle 3: no steady state")
    assert run.id not in runs.workers
    with pytest.raises(Conflict):
        runs.control(run.id, RunAction.resume)  # a failed run stays failed
    worker.host.worker_ended(run.id, RunStatus.finished)  # a late report changes nothing
    assert runs.get(run.id).status is RunStatus.failed
