"""Kill the service mid-run (SIGKILL), start it again: every committed cycle and alarm is there,
the run is paused at its last committed cycle, and resuming gives the uninterrupted trajectory."""

import httpx
import pytest
import yaml

from idopt import Run, parse_scenario

from .conftest import wait_for
from .server import Server

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]  # two server starts and two bounded waits
SCENARIO = """
name: subsea_restart
case: subsea
method: paper
cycles: 30
covariance: {estimate: {observations: 60}}
shutdown: {model: D2, consecutive: 4}
plant:
  degradation:
    - {cycles: [1, 4], model: H}
    - {cycles: [5, 8], blend: [H, D1], weight: [0.25, 1.0]}
    - {cycles: [9, null], model: D2}
"""
DROP = {"seconds"}


def strip(record: dict) -> dict:
    """A record without its wall-clock fields (the only non-deterministic ones)."""
    return {k: strip(v) if isinstance(v, dict) else v for k, v in record.items() if k not in DROP}


def test_kill_restart_resume(tmp_path):
    data = tmp_path / "data"
    first = Server(data).start()
    try:
        with httpx.Client(base_url=first.url, timeout=30) as api:
            created = api.post("/api/scenarios", content=SCENARIO, headers={"content-type": "application/yaml"})
            assert created.status_code == 201
            run = api.post(
                "/api/runs",
                json={"scenario": "subsea_restart", "algorithm": "ecm", "seed": 5, "pace": 8, "start": True},
            ).json()
            wait_for(lambda: api.get(f"/api/runs/{run['id']}").json()["cycles"] >= 14, timeout=120)
            before_cycles = api.get(f"/api/runs/{run['id']}/cycles").json()
            before_alarms = api.get("/api/alarms", params={"run_id": run["id"]}).json()
    finally:
        first.kill()
    assert before_cycles and before_alarms

    second = Server(data, port=first.port).start()
    try:
        with httpx.Client(base_url=second.url, timeout=30) as api:
            row = api.get(f"/api/runs/{run['id']}").json()
            assert row["status"] == "paused"
            committed = api.get(f"/api/runs/{run['id']}/cycles").json()
            assert len(committed) == row["cycles"] >= len(before_cycles)  # cycles may land between read and kill
            assert committed[: len(before_cycles)] == before_cycles
            alarms = {a["id"] for a in api.get("/api/alarms", params={"run_id": run["id"]}).json()}
            assert {a["id"] for a in before_alarms} <= alarms
            assert api.post(f"/api/runs/{run['id']}/resume").status_code == 200
            wait_for(lambda: api.get(f"/api/runs/{run['id']}").json()["status"] == "finished", timeout=180)
            resumed = api.get(f"/api/runs/{run['id']}/cycles").json()
    finally:
        second.stop()

    uninterrupted = Run(parse_scenario(yaml.safe_load(SCENARIO)), algorithm="ecm", seed=5).run()
    assert [strip(c) for c in resumed] == [strip(c.to_json()) for c in uninterrupted.cycles]
