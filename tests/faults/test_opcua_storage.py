"""A supervised OPC UA run under storage faults, with a real ``idopt serve`` on a small file system
and a real plant server in this process. The disk fills up as the plant reaches its next steady
state, or while the run writes an approved change to the plant: the run is held with an alarm,
reads the plant no further and writes nothing; when space returns the cycle (or the write's
record) is stored once and the run goes on as the in-process run, every change written once and
the plant advanced once per cycle."""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import Iterator

import httpx
import pytest

from idopt.plant.opcua import PlantServer, PlantServerThread
from tests.api.test_opcua_runs import SCENARIO, in_process
from tests.opcua_helpers import TEST_TIMING, assert_same_records, endpoint, free_port

from .conftest import fill, tmpfs, wait_for

pytestmark = pytest.mark.slow

YAML = {"content-type": "application/yaml"}
CSTR_SHORT = "name: cstr_short\ncase: cstr\nmethod: paper\ncycles: 12\ncovariance: {estimate: {observations: 30}}\n"
SEED, FAULT = 6, 4  # the fault comes with the plant's cycle 4
DECISION = {"operator": "a.operator", "comment": "within the envelope"}


class GatedPlant:
    """A plant server that reaches its next steady state only when told (``settle=None``: no
    timer, no write advances it) and can hold a setpoint write's answer until the test opens it."""

    def __init__(self) -> None:
        self.srv = PlantServer.from_scenario(SCENARIO, seed=SEED, settle=None, endpoint=endpoint(free_port()))
        self.armed, self.entered, self.gate = False, threading.Event(), threading.Event()
        post_write = self.srv._post_write

        async def gated(event, dispatcher) -> None:  # the client waits for this write's answer
            await post_write(event, dispatcher)
            if self.armed and event.is_external:
                self.armed = False
                self.entered.set()
                await asyncio.to_thread(self.gate.wait, 60)

        self.srv._post_write = gated  # subscribed at start
        self.thread = PlantServerThread(self.srv)

    def advance(self) -> None:
        self.thread.call(self.srv.advance)


class SupervisedRun:
    """A supervised run of cstr_short on the service at ``url``, driven through its REST API."""

    def __init__(self, api: httpx.Client, plant: GatedPlant) -> None:
        self.api, self.plant = api, plant
        r = api.post("/api/scenarios", content=CSTR_SHORT, headers=YAML)
        assert r.status_code == 201, r.text
        r = api.post(
            "/api/runs",
            json={
                "scenario": "cstr_short",
                "algorithm": "baseline",
                "seed": SEED,
                "plant": {"opcua": {"endpoint": plant.srv.endpoint, "mode": "supervised", "timing": TEST_TIMING}},
                "start": True,
            },
        )
        assert r.status_code == 201, r.text
        self.id = r.json()["id"]

    def row(self) -> dict:
        return self.api.get(f"/api/runs/{self.id}").json()

    def pending(self, k: int) -> dict:
        def find() -> dict | None:
            rows = self.api.get(f"/api/runs/{self.id}/approvals", params={"status": "pending"}).json()
            return rows[0] if rows and rows[0]["cycle"] == k else None

        return wait_for(find, 120, what=f"the approval of cycle {k}'s change")

    def approve(self, k: int, gate: bool = False) -> dict:
        a = self.pending(k)  # proposed after the cycle's recommendation was published
        self.plant.armed = gate  # the next write to the plant is then this change
        decided = self.api.post(f"/api/approvals/{a['id']}/approve", json=DECISION)
        assert decided.status_code == 200, decided.text
        return a

    def written(self, approval: dict) -> None:
        wait_for(
            lambda: self.api.get(f"/api/approvals/{approval['id']}").json()["status"] == "written",
            60,
            what=f"cycle {approval['cycle']}'s change written",
        )

    def cycles(self, first: int, last: int) -> None:
        """Approve the changes of cycles first..last, the plant settling after each."""
        for k in range(first, last + 1):
            self.written(self.approve(k))
            assert self.plant.srv.writes == k
            self.plant.advance()

    def held(self, cycle: int) -> dict:
        held = wait_for(lambda: (r := self.row())["status"] == "paused" and r, 60, what="the run being held")
        assert held["error"].startswith(f"storage: cycle {cycle} could not be stored (database or disk is full)")
        return held

    def finish(self) -> tuple[list[dict], list[dict], list[dict]]:
        """The rest of the run: its cycles, the setpoint audit trail, its storage alarms."""
        wait_for(lambda: self.row()["status"] == "finished", 120, what="the run finishing")
        api = self.api
        assert api.get("/readyz").status_code == 200
        return (
            api.get(f"/api/runs/{self.id}/cycles").json(),
            api.get("/api/approvals/audit", params={"run_id": self.id}).json(),
            [a for a in api.get("/api/alarms", params={"run_id": self.id}).json() if a["kind"] == "storage_fault"],
        )


@contextlib.contextmanager
def supervised(tmp_path, running) -> Iterator[tuple[SupervisedRun, GatedPlant]]:
    data = tmp_path / "data"
    plant = GatedPlant()
    with tmpfs(data, "16m"):
        plant.thread.start()
        try:
            service = running(data, IDOPT_STORAGE_RETRY_SECONDS="0.3")
            with httpx.Client(base_url=service.url, timeout=30) as api:
                yield SupervisedRun(api, plant), plant
        finally:
            plant.gate.set()
            plant.thread.stop()


def assert_as_if_storage_never_failed(got, trail, alarms, plant: GatedPlant, cycle: int, what: str) -> None:
    assert [c["cycle"] for c in got] == list(range(1, 13))  # nothing lost, nothing twice
    # the plant advanced once a cycle and each approved change was written once
    assert [c.counter for c in plant.srv.history] == list(range(1, 13)) and plant.srv.writes == 11
    assert_same_records(got, in_process("baseline", SEED, 12))
    actions = [(e["cycle"], e["action"]) for e in trail]
    assert actions == [(k, action) for k in range(1, 12) for action in ("proposed", "approved", "written")]
    (alarm,) = alarms
    assert alarm["raised_cycle"] == cycle and alarm["state"] == "rtn_unacknowledged"
    assert f"storage failed to take {what}" in alarm["message"] and "database or disk is full" in alarm["message"]
    assert "nothing lost" in alarm["message"]


def test_a_full_disk_at_a_cycle_holds_the_run_and_the_plant_is_read_once(tmp_path, running):
    with supervised(tmp_path, running) as (run, plant):
        srv = plant.srv
        run.cycles(1, FAULT - 2)
        run.written(run.approve(FAULT - 1))
        filler = fill(tmp_path / "data")
        plant.advance()  # the plant's cycle FAULT: read, and not stored
        assert run.held(FAULT)["cycles"] == FAULT - 1
        ready = run.api.get("/readyz")
        assert ready.status_code == 503 and "not writable" in ready.json()["storage"]
        time.sleep(2.0)  # several retries later: the plant not read again, nothing written or published
        assert (srv.counter, srv.writes, srv.value("Recommendation", "Cycle")) == (FAULT, FAULT - 1, FAULT - 1)
        assert run.row()["cycles"] == FAULT - 1
        filler.unlink()  # space returns: the held cycle is committed and its change proposed, once
        run.pending(FAULT)
        assert run.row()["status"] == "running" and run.row()["error"] is None
        assert (srv.counter, srv.writes, srv.value("Recommendation", "Cycle")) == (FAULT, FAULT - 1, FAULT)
        run.cycles(FAULT, 11)
        got, trail, alarms = run.finish()
    assert_as_if_storage_never_failed(got, trail, alarms, plant, FAULT, f"cycle {FAULT}")


def test_a_full_disk_while_a_change_is_written_holds_the_run_and_the_change_is_written_once(tmp_path, running):
    """The plant has taken an approved change when the disk fills up, before the service could
    record the write: the run is held; when space returns the write is recorded, and the change
    is not written again."""
    with supervised(tmp_path, running) as (run, plant):
        srv = plant.srv
        run.cycles(1, FAULT - 2)
        approval = run.approve(FAULT - 1, gate=True)
        assert plant.entered.wait(60), "the change was not written to the plant"
        filler = fill(tmp_path / "data")
        plant.gate.set()  # the plant answers the write; the service cannot store that it wrote it
        held = wait_for(lambda: (r := run.row())["status"] == "paused" and r, 60, what="the run being held")
        assert held["error"].startswith(
            f"storage: the write of cycle {FAULT - 1}'s change could not be stored (database or disk is full)"
        )
        time.sleep(2.0)  # several retries later: not written again
        assert (srv.counter, srv.writes) == (FAULT - 1, FAULT - 1)
        assert run.api.get(f"/api/approvals/{approval['id']}").json()["status"] == "approved"
        filler.unlink()
        run.written(approval)
        wait_for(lambda: run.row()["status"] == "running", 60, what="the run going on")
        assert srv.writes == FAULT - 1
        plant.advance()
        run.cycles(FAULT, 11)
        got, trail, alarms = run.finish()
    assert_as_if_storage_never_failed(got, trail, alarms, plant, FAULT - 1, f"the write of cycle {FAULT - 1}'s change")
