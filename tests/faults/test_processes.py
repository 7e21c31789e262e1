"""Real processes: one writer per data directory, a worker process that dies, a server killed
mid-run, and the ten-run throughput seam (runs really step in several processes)."""

from __future__ import annotations

import os
import signal

import httpx
import pytest
import yaml

from idopt import Run, parse_scenario

from .conftest import QUICK_SUBSEA, error_lines, serve_once, strip, upload, wait_for, worker_pids

pytestmark = pytest.mark.slow


def run_status(api: httpx.Client, run_id: int) -> dict:
    return api.get(f"/api/runs/{run_id}").json()


def test_a_second_server_on_one_data_directory_refuses_to_start(tmp_path, running):
    first = running()
    done = serve_once(first.data_dir)
    assert done.returncode == 1
    (line,) = error_lines(done)
    assert line.startswith("idopt serve: another idopt server holds") and f"pid {first.proc.pid}" in line
    assert httpx.get(f"{first.url}/readyz", timeout=10).status_code == 200  # the first one is untouched
    first.kill()  # the kernel drops the lock with the process
    again = running(first.data_dir)
    assert httpx.get(f"{again.url}/readyz", timeout=10).status_code == 200


def test_a_dead_worker_process_fails_its_runs_with_an_alarm_and_the_service_goes_on(running):
    server = running(IDOPT_WORKER_PROCESSES="1")
    with httpx.Client(base_url=server.url, timeout=30) as api:
        upload(api, QUICK_SUBSEA.format(cycles=400))
        run = api.post(
            "/api/runs", json={"scenario": "subsea_faults", "algorithm": "ecm", "pace": 5, "start": True}
        ).json()
        wait_for(lambda: run_status(api, run["id"])["cycles"] >= 2, 120, what="two cycles")
        (worker,) = worker_pids(server)
        os.kill(worker, signal.SIGKILL)
        row = wait_for(
            lambda: (r := run_status(api, run["id"]))["status"] == "failed" and r, 30, what="the run failing"
        )
        assert f"the worker process (pid {worker}) died: it was killed by SIGKILL" in row["error"]
        assert f"while stepping cycle {row['cycles'] + 1}" in row["error"]
        (alarm,) = [
            a for a in api.get("/api/alarms", params={"run_id": run["id"]}).json() if a["kind"] == "worker_failed"
        ]
        # the run has ended, so its alarm has returned to normal, and it waits for an acknowledgement
        assert alarm["priority"] == "high" and alarm["state"] == "rtn_unacknowledged"
        assert str(worker) in alarm["message"]
        assert api.get("/readyz").status_code == 200
        # A new process takes the next run, which steps to its end.
        other = api.post(
            "/api/runs",
            json={"scenario": "subsea_faults", "algorithm": "baseline", "as_fast_as_possible": True, "start": True},
        ).json()
        wait_for(lambda: run_status(api, other["id"])["cycles"] >= 3, 120, what="the next run stepping")
        assert worker_pids(server) != [worker]


def test_a_run_interrupted_by_a_crash_says_so_and_resumes_on_its_trajectory(running):
    server = running()
    with httpx.Client(base_url=server.url, timeout=30) as api:
        upload(api, QUICK_SUBSEA.format(cycles=30))
        run = api.post(
            "/api/runs", json={"scenario": "subsea_faults", "algorithm": "ecm", "seed": 5, "pace": 8, "start": True}
        ).json()
        wait_for(lambda: run_status(api, run["id"])["cycles"] >= 6, 120, what="six cycles")
    crashed = server.proc.pid
    server.kill()
    again = running(server.data_dir)
    with httpx.Client(base_url=again.url, timeout=30) as api:
        row = run_status(api, run["id"])
        assert row["status"] == "paused"
        assert row["error"].startswith(f"interrupted at cycle {row['cycles']}: the server (pid {crashed}, started ")
        assert "ended without shutting down (killed, crashed or lost power)" in row["error"]
        (alarm,) = [
            a for a in api.get("/api/alarms", params={"run_id": run["id"]}).json() if a["kind"] == "run_interrupted"
        ]
        assert alarm["state"] == "rtn_unacknowledged" and alarm["message"].endswith(row["error"])
        assert (
            api.post(f"/api/runs/{run['id']}/resume", headers={"content-type": "application/json"}).status_code == 200
        )
        assert run_status(api, run["id"])["error"] is None  # resumed: the interruption is in the alarm now
        wait_for(lambda: run_status(api, run["id"])["status"] == "finished", 240, what="the run finishing")
        cycles = api.get(f"/api/runs/{run['id']}/cycles").json()
    uninterrupted = Run(parse_scenario(yaml.safe_load(QUICK_SUBSEA.format(cycles=30))), algorithm="ecm", seed=5)
    assert [strip(c) for c in cycles] == [strip(c.to_json()) for c in uninterrupted.run().cycles]


def test_a_clean_stop_is_not_called_a_crash(running):
    server = running()
    with httpx.Client(base_url=server.url, timeout=30) as api:
        upload(api, QUICK_SUBSEA.format(cycles=400))
        run = api.post(
            "/api/runs", json={"scenario": "subsea_faults", "algorithm": "baseline", "pace": 4, "start": True}
        ).json()
        wait_for(lambda: run_status(api, run["id"])["cycles"] >= 2, 120, what="two cycles")
    server.stop()  # SIGTERM: the service pauses its runs and records a clean shutdown
    again = running(server.data_dir)
    with httpx.Client(base_url=again.url, timeout=30) as api:
        row = run_status(api, run["id"])
        assert row["status"] == "paused" and row["error"] is None
        assert not [
            a for a in api.get("/api/alarms", params={"run_id": run["id"]}).json() if a["kind"] == "run_interrupted"
        ]


def test_runs_step_in_several_processes(running):
    server = running(IDOPT_WORKER_PROCESSES="2")
    with httpx.Client(base_url=server.url, timeout=30) as api:
        upload(api, QUICK_SUBSEA.format(cycles=400))
        ids = [
            api.post(
                "/api/runs",
                json={"scenario": "subsea_faults", "algorithm": "baseline", "seed": s, "pace": 4, "start": True},
            ).json()["id"]
            for s in (1, 2, 3)
        ]
        wait_for(lambda: all(run_status(api, i)["cycles"] >= 2 for i in ids), 180, what="three runs stepping")
        assert len(worker_pids(server)) == 2  # the pool's size: the third run shares a process


@pytest.mark.parametrize(("setting", "added"), [(None, 10), ("3", 3)])
def test_the_pool_steps_below_the_services_priority(running, setting, added):
    """The pool's processes run ``IDOPT_WORKER_NICENESS`` (default 10) nicer than the service, so
    with every core stepping runs the event loop still gets the CPU at once."""
    server = running(**({"IDOPT_WORKER_NICENESS": setting} if setting is not None else {}))
    with httpx.Client(base_url=server.url, timeout=30) as api:
        upload(api, QUICK_SUBSEA.format(cycles=400))
        run_id = api.post(
            "/api/runs", json={"scenario": "subsea_faults", "algorithm": "baseline", "pace": 4, "start": True}
        ).json()["id"]
        wait_for(lambda: run_status(api, run_id)["cycles"] >= 1, 180, what="the run's first cycle")
        (worker,) = worker_pids(server)
        service = os.getpriority(os.PRIO_PROCESS, server.proc.pid)
        assert os.getpriority(os.PRIO_PROCESS, worker) == min(service + added, 19)
