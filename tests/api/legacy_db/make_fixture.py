"""Write a database with the service of main 58fcff7 (before migrations), and what its REST API and
streams said about it, for ``tests/api/test_migrations.py``.

Run it with that commit's code first on the path (README.md beside this file says how):

    git worktree add /tmp/old 58fcff7
    PYTHONPATH=/tmp/old/backend python tests/api/legacy_db/make_fixture.py tests/api/legacy_db

It writes ``idopt-58fcff7.sqlite3`` (the database, by that commit's ``create_all``) and
``expected-58fcff7.json`` (that service's answers about it).
"""

from __future__ import annotations

import json
import sqlite3
import sys
import time
from pathlib import Path

from fastapi.testclient import TestClient

import idopt
from idopt.api import create_app
from idopt.api.config import Settings

#: a short CSTR run; a high p-value makes the outside-model-set alarm fire within a few cycles
CSTR = """name: cstr_fixture
case: cstr
method: paper
cycles: 5
covariance: {estimate: {observations: 30}}
alarms: {outside_model_set_p_value: 0.9}
"""
DB = "idopt-58fcff7.sqlite3"


def wait_for(predicate, timeout: float = 120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.05)
    raise AssertionError("timed out")


def status(client: TestClient, run_id: int) -> dict:
    return client.get(f"/api/runs/{run_id}").json()


def messages(client: TestClient, run_id: int, count: int) -> list[dict]:
    with client.websocket_connect(f"/ws/runs/{run_id}?resume_from=0") as ws:
        assert ws.receive_json()["type"] == "hello"
        return [ws.receive_json() for _ in range(count)]


def main(out: Path) -> None:
    print("idopt from", idopt.__file__)
    data = out / "data"
    data.mkdir(parents=True, exist_ok=False)
    settings = Settings(data_dir=data, log_json=False, default_pace=None)
    with TestClient(create_app(settings)) as client:
        r = client.post("/api/scenarios", content=CSTR, headers={"content-type": "application/yaml"})
        assert r.status_code == 201, r.text
        # 1: finished, with alarms, one acknowledged
        done = client.post(
            "/api/runs", json={"scenario": "cstr_fixture", "algorithm": "ecm", "seed": 3, "start": True}
        ).json()["id"]
        wait_for(lambda: status(client, done)["status"] == "finished")
        alarms = client.get("/api/alarms", params={"run_id": done}).json()
        assert alarms, "the CSTR run raised no alarm"
        r = client.post(
            f"/api/alarms/{alarms[0]['id']}/acknowledge", json={"operator": "A. Operator", "comment": "fixture"}
        )
        assert r.status_code == 200, r.text
        # 2: paused after three single steps (resumable)
        paused = client.post("/api/runs", json={"scenario": "cstr_fixture", "algorithm": "baseline", "seed": 5}).json()[
            "id"
        ]
        for k in (1, 2, 3):
            assert client.post(f"/api/runs/{paused}/step").status_code == 200
            wait_for(lambda k=k: status(client, paused)["cycles"] == k)
        # 3: stopped before it started
        stopped = client.post("/api/runs", json={"scenario": "cstr_paper"}).json()["id"]
        assert client.post(f"/api/runs/{stopped}/stop").status_code == 200
        # 4-6: a comparison group, finished
        group = client.post("/api/groups", json={"scenario": "cstr_fixture", "seed": 2, "start": True}).json()
        wait_for(lambda: all(status(client, r["id"])["status"] == "finished" for r in group["runs"]))

        runs = client.get("/api/runs").json()
        expected = {
            "commit": "58fcff7",
            "runs": runs,
            "run": {r["id"]: status(client, r["id"]) for r in runs},
            "cycles": {r["id"]: client.get(f"/api/runs/{r['id']}/cycles").json() for r in runs},
            "messages": {r["id"]: messages(client, r["id"], r["last_seq"]) for r in runs},
            "alarms": client.get("/api/alarms").json(),
            "audit": client.get("/api/alarms/audit").json(),
            "groups": client.get("/api/groups").json(),
            "scenario": client.get("/api/scenarios/cstr_fixture").json(),
        }
    # One self-contained file: fold the write-ahead log in, leave no -wal/-shm beside it.
    with sqlite3.connect(data / "idopt.sqlite3") as conn:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    (data / "idopt.sqlite3").rename(out / DB)
    for leftover in data.iterdir():
        leftover.unlink()
    data.rmdir()
    (out / "expected-58fcff7.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")
    print(f"wrote {out / DB} ({(out / DB).stat().st_size} bytes) and expected-58fcff7.json")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
