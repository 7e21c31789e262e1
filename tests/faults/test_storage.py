"""Storage faults on real files and file systems: a database that is empty, damaged or on a
read-only disk keeps the server from starting (one clear line); a disk that fills up mid-run
holds the run with an alarm, and the cycle is committed when space returns, nothing lost or
repeated; a page damaged while serving is a 503 and readiness says so."""

from __future__ import annotations

import contextlib
import json
import sqlite3
import threading

import httpx
import pytest
import yaml
from websockets.sync.client import connect

from idopt import Run, parse_scenario

from .conftest import (
    QUICK_SUBSEA,
    error_lines,
    fill,
    remount,
    serve_once,
    strip,
    tmpfs,
    upload,
    wait_for,
)

pytestmark = pytest.mark.slow


def test_an_empty_database_file_refuses_to_start(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    (data / "idopt.sqlite3").write_bytes(b"")
    done = serve_once(data)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    (line,) = error_lines(done)
    assert "is an empty file (0 bytes)" in line and str(data / "idopt.sqlite3") in line
    assert (data / "idopt.sqlite3").stat().st_size == 0  # left as it was


def finished_database(running, data) -> tuple[int, int]:
    """A database holding one finished run (its id and cycles), its server stopped cleanly."""
    server = running(data)
    with httpx.Client(base_url=server.url, timeout=30) as api:
        upload(api, QUICK_SUBSEA.format(cycles=12))
        run = api.post(
            "/api/runs",
            json={"scenario": "subsea_faults", "algorithm": "baseline", "as_fast_as_possible": True, "start": True},
        ).json()
        wait_for(lambda: api.get(f"/api/runs/{run['id']}").json()["status"] == "finished", 180, what="the run")
    server.stop()
    return run["id"], 12


def damage(path, table: str) -> None:
    """Overwrite the root page of ``table`` with garbage, as a failing disk would."""
    with sqlite3.connect(path) as conn:
        page_size = conn.execute("PRAGMA page_size").fetchone()[0]
        root = conn.execute("SELECT rootpage FROM sqlite_master WHERE name = ?", (table,)).fetchone()[0]
    with path.open("r+b") as f:
        f.seek((root - 1) * page_size)
        f.write(b"\xa5" * page_size)


def test_a_damaged_database_refuses_to_start(tmp_path, running):
    data = tmp_path / "data"
    finished_database(running, data)
    damage(data / "idopt.sqlite3", "cycles")
    before = (data / "idopt.sqlite3").read_bytes()
    done = serve_once(data)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    (line,) = error_lines(done)
    assert "is damaged (PRAGMA quick_check:" in line and "restore it from a backup" in line
    assert (data / "idopt.sqlite3").read_bytes() == before


def test_a_page_damaged_while_serving_is_a_503_and_not_ready(tmp_path, running):
    data = tmp_path / "data"
    run_id, _ = finished_database(running, data)
    server = running(data)  # starts: the damage comes after its check
    damage(data / "idopt.sqlite3", "cycles")
    with httpx.Client(base_url=server.url, timeout=30) as api:
        r = api.get(f"/api/runs/{run_id}/cycles")
        assert r.status_code == 503 and "malformed" in r.json()["detail"]
        ready = api.get("/readyz")
        assert ready.status_code == 503 and ready.json()["integrity"].startswith("damaged:")
        assert api.get("/healthz").status_code == 200  # alive, just not ready


def test_a_read_only_data_directory_is_one_clear_line(tmp_path):
    data = tmp_path / "data"
    with tmpfs(data, "4m"):
        remount(data, "ro")
        done = serve_once(data)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    (line,) = error_lines(done)
    assert line == f"idopt serve: cannot write to the data directory {data}: Read-only file system"


class Listener:
    """A websocket client on a thread of its own, keeping every message it receives."""

    def __init__(self, url: str) -> None:
        self.url, self.messages = url, []
        self.ready, self.stop = threading.Event(), threading.Event()
        self.thread = threading.Thread(target=self._listen, daemon=True)
        self.thread.start()
        assert self.ready.wait(30), f"no hello from {url}"

    def _listen(self) -> None:
        with contextlib.suppress(Exception), connect(self.url, max_size=None, open_timeout=30) as ws:
            while not self.stop.is_set():
                with contextlib.suppress(TimeoutError):
                    self.messages.append(json.loads(ws.recv(timeout=0.2)))
                    self.ready.set()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10)


def test_a_full_disk_holds_the_run_and_the_cycle_is_committed_when_space_returns(tmp_path, running):
    data = tmp_path / "data"
    text = QUICK_SUBSEA.format(cycles=40)
    with tmpfs(data, "16m"):
        server = running(data, IDOPT_STORAGE_RETRY_SECONDS="0.3")
        with httpx.Client(base_url=server.url, timeout=30) as api:
            upload(api, text)
            run = api.post(
                "/api/runs",
                json={"scenario": "subsea_faults", "algorithm": "ecm", "seed": 3, "pace": 10, "start": True},
            ).json()
            wait_for(lambda: api.get(f"/api/runs/{run['id']}").json()["cycles"] >= 4, 120, what="four cycles")
            run_stream = Listener(f"ws://127.0.0.1:{server.port}/ws/runs/{run['id']}")
            alarm_stream = Listener(f"ws://127.0.0.1:{server.port}/ws/alarms")
            filler = fill(data)
            held = wait_for(
                lambda: (r := api.get(f"/api/runs/{run['id']}").json())["status"] == "paused" and r,
                60,
                what="the run being held",
            )
            assert held["error"].startswith("storage: cycle ") and "database or disk is full" in held["error"]
            ready = api.get("/readyz")
            assert ready.status_code == 503 and "not writable" in ready.json()["storage"]
            assert "wait for storage" in ready.json()["runs"]
            stuck = held["cycles"]
            # The streams said so at once (storage cannot take the alarm yet: it is not numbered).
            wait_for(lambda: any(m.get("storage_fault") for m in run_stream.messages), 30, what="the run stream")
            wait_for(
                lambda: any(
                    m.get("alarm", {}).get("kind") == "storage_fault" and m.get("stored") is False
                    for m in alarm_stream.messages
                ),
                30,
                what="the alarm stream",
            )
            filler.unlink()  # space returns
            wait_for(
                lambda: api.get(f"/api/runs/{run['id']}").json()["status"] == "finished",
                240,
                what="the run finishing after the outage",
            )
            cycles = api.get(f"/api/runs/{run['id']}/cycles").json()
            alarms = [
                a for a in api.get("/api/alarms", params={"run_id": run["id"]}).json() if a["kind"] == "storage_fault"
            ]
            assert api.get("/readyz").status_code == 200
            run_stream.close()
            alarm_stream.close()
    assert [c["cycle"] for c in cycles] == list(range(1, 41))  # nothing lost, nothing twice
    uninterrupted = Run(parse_scenario(yaml.safe_load(text)), algorithm="ecm", seed=3).run()
    assert [strip(c) for c in cycles] == [strip(c.to_json()) for c in uninterrupted.cycles]
    (alarm,) = alarms
    assert alarm["raised_cycle"] == stuck + 1 and alarm["state"] == "rtn_unacknowledged"
    assert "database or disk is full" in alarm["message"] and "nothing lost" in alarm["message"]
