"""One stepper per run on a shared PostgreSQL database (IDOPT_TEST_POSTGRES_URL, which CI provides):
the advisory lock of :mod:`idopt.api.services.run_locks` between separate holders (engines,
connections, processes) and between two services; the lock goes with its holder's end, a killed
process or a connection that died."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from sqlalchemy import create_engine, text

from idopt.api import create_app
from idopt.api.services.run_locks import NAMESPACE, RunBusy, RunLocks

from .conftest import LocalClient, make_settings, upload, wait_for
from .test_postgres import URL, clean


@pytest.fixture
def postgres_url():
    if not URL:
        reason = "IDOPT_TEST_POSTGRES_URL is not set (a PostgreSQL database for this test)"
        if os.environ.get("IDOPT_REQUIRE_POSTGRES") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    clean(URL)
    return URL


@pytest.fixture
def observer(postgres_url):
    """A connection of its own that sees (and can end) every holder's lock."""
    engine = create_engine(postgres_url)
    yield engine
    engine.dispose()


def holders(observer, run_id: int) -> list[int]:
    """The backend pids holding the run's lock in this database."""
    with observer.connect() as conn:
        return list(
            conn.execute(
                text(
                    "SELECT pid FROM pg_locks WHERE locktype = 'advisory' AND granted AND classid = :ns "
                    "AND objid = :run AND objsubid = 1 AND database = "
                    "(SELECT oid FROM pg_database WHERE datname = current_database())"
                ),
                {"ns": NAMESPACE, "run": run_id},
            ).scalars()
        )


def kill_connection(observer, pid: int) -> None:
    with observer.connect() as conn:
        assert conn.execute(text("SELECT pg_terminate_backend(:pid)"), {"pid": pid}).scalar()


def can_acquire(locks: RunLocks, run_id: int) -> bool:
    try:
        locks.acquire(run_id)
    except RunBusy:
        return False
    return True


def test_two_holders_cannot_hold_one_run(postgres_url, observer):
    a, b = RunLocks(postgres_url), RunLocks(postgres_url)  # two engines: two servers' worth
    try:
        a.acquire(7)
        a.acquire(7)  # again: already held, nothing new
        with pytest.raises(RunBusy, match="run 7 is being stepped by another server on this database"):
            b.acquire(7)
        assert b.held_elsewhere(7) and not a.held_elsewhere(7)
        assert len(holders(observer, 7)) == 1
        b.acquire(8)  # one lock per run: another run is free
        with pytest.raises(RunBusy):
            a.acquire(8)
        a.release(7)
        assert holders(observer, 7) == []
        b.acquire(7)  # released: the other holder takes it
        with pytest.raises(RunBusy):
            a.acquire(7)
        b.close()  # the holder ends: every lock it held is free
        assert holders(observer, 7) == holders(observer, 8) == []
        a.acquire(7)
        a.acquire(8)
    finally:
        a.close()
        b.close()


def test_a_dead_connection_frees_the_lock_and_its_holder_learns_it(postgres_url, observer):
    a, b = RunLocks(postgres_url), RunLocks(postgres_url)
    try:
        a.acquire(3)
        assert a.ensure(3) is False  # held all along
        (pid,) = holders(observer, 3)
        kill_connection(observer, pid)  # a network fault, PostgreSQL's restart, an administrator
        wait_for(lambda: can_acquire(b, 3), 30, what="the lock of the dead connection to be free")
        with pytest.raises(RunBusy, match="run 3 is being stepped by another server"):
            a.ensure(3)  # before its next commit: the run is the other server's now
        a.release(3)  # not held any more: nothing to do, no error
        b.release(3)
        a.acquire(3)
        (pid,) = holders(observer, 3)
        kill_connection(observer, pid)
        wait_for(lambda: holders(observer, 3) == [], 30, what="the lock of the dead connection to be free")
        assert a.ensure(3) is True  # lost, nobody took it: taken again on a new connection
        assert holders(observer, 3) not in ([], [pid])
        with pytest.raises(RunBusy):
            b.acquire(3)
    finally:
        a.close()
        b.close()


HOLDER = """
import sys
from idopt.api.services.run_locks import RunLocks
locks = RunLocks(sys.argv[1])  # kept: the lock lives as long as its connection
locks.acquire(5)
print("held", flush=True)
sys.stdin.read()
"""


def test_a_killed_holder_process_frees_the_lock(postgres_url, observer):
    locks = RunLocks(postgres_url)
    with subprocess.Popen(
        [sys.executable, "-c", HOLDER, postgres_url], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    ) as proc:
        try:
            assert proc.stdout.readline() == "held\n"
            with pytest.raises(RunBusy):
                locks.acquire(5)
            proc.send_signal(signal.SIGKILL)  # no unlock, no goodbye: PostgreSQL ends its session
            proc.wait(30)
            wait_for(lambda: can_acquire(locks, 5), 30, what="the killed process's lock to be free")
        finally:
            if proc.poll() is None:
                proc.kill()
            locks.close()


#: long enough that no run here ends on its own
CSTR_LONG = "name: cstr_locks\ncase: cstr\nmethod: paper\ncycles: 200\ncovariance: {estimate: {observations: 30}}\n"


def run_of(client, run_id: int) -> dict:
    r = client.get(f"/api/runs/{run_id}")
    assert r.status_code == 200, r.text
    return r.json()


def refused(response, run_id: int) -> None:
    assert response.status_code == 409, response.text
    detail = response.json()["detail"]
    assert f"run {run_id} is being stepped by another server on this database" in detail, detail


def test_two_services_on_one_database_cannot_both_step_a_run(tmp_path, postgres_url, observer):
    """Two servers (each with its data directory) on one PostgreSQL database: the one stepping a
    run holds it; the other's start, resume, step, pause and stop are refused and change nothing,
    until the holder shuts down or its lock's connection dies."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    settings_a = make_settings(tmp_path / "a", database_url=postgres_url, workers="thread")
    settings_b = make_settings(tmp_path / "b", database_url=postgres_url, workers="thread")
    app_a = create_app(settings_a)
    with LocalClient(app_a) as a:
        upload(a, CSTR_LONG)
        # a cycle every 20 s: after its first, A's worker waits (nothing in flight) while B tries
        run_id = a.post("/api/runs", json={"scenario": "cstr_locks", "algorithm": "baseline", "pace": 0.05}).json()[
            "id"
        ]
        assert a.post(f"/api/runs/{run_id}/start").status_code == 200
        cycles = wait_for(lambda: run_of(a, run_id)["cycles"], what="server A's first cycle")
        with LocalClient(create_app(settings_b)) as b:
            # A steps it: B can neither pause nor stop it (A's worker would go on regardless)
            for action in ("pause", "stop"):
                refused(b.post(f"/api/runs/{run_id}/{action}"), run_id)
            refused(b.patch(f"/api/runs/{run_id}", json={"pace": 5.0}), run_id)
            assert run_of(b, run_id)["status"] == "running" and run_of(b, run_id)["pace"] == 0.05
            assert a.post(f"/api/runs/{run_id}/pause").status_code == 200
            # paused on A, which keeps the run (its worker, the lock): B cannot take it
            for action in ("resume", "start", "step", "stop"):
                refused(b.post(f"/api/runs/{run_id}/{action}"), run_id)
            assert run_of(b, run_id)["status"] == "paused" and run_of(b, run_id)["cycles"] == cycles
            (pid_a,) = holders(observer, run_id)
            # A's lock's connection dies: the run is free, B takes it and steps it
            kill_connection(observer, pid_a)
            wait_for(lambda: holders(observer, run_id) == [], 30, what="A's lock to go with its connection")
            for n in (1, 2):
                assert b.post(f"/api/runs/{run_id}/step").status_code == 200
                wait_for(lambda n=n: run_of(b, run_id)["cycles"] == cycles + n, what=f"B's step {n}")
            assert holders(observer, run_id) not in ([], [pid_a])
            # A's worker, which would step on from its own last cycle, is refused and stopped
            for action in ("resume", "step"):
                refused(a.post(f"/api/runs/{run_id}/{action}"), run_id)
            wait_for(lambda: run_id not in app_a.state.runs.workers, 30, what="A's stale worker to end")
            assert run_of(a, run_id)["cycles"] == cycles + 2
            before = a.get(f"/api/runs/{run_id}/cycles").json()
        # B shut down: its lock is released and A can step the run on from B's last cycle
        assert holders(observer, run_id) == []
        assert a.post(f"/api/runs/{run_id}/step").status_code == 200
        wait_for(lambda: run_of(a, run_id)["cycles"] == cycles + 3, what="A's step after B ended")
        after = a.get(f"/api/runs/{run_id}/cycles").json()
    assert [c["cycle"] for c in after] == list(range(1, cycles + 4))  # nothing twice, nothing lost
    assert after[: len(before)] == before


def test_a_stepping_server_takes_its_lost_lock_again_before_its_next_commit(tmp_path, postgres_url, observer):
    """The lock's connection dies while the run is stepped: the server holds the lock again (a new
    connection) before it commits the next cycle, so another server still cannot take the run."""
    settings = make_settings(tmp_path, database_url=postgres_url, workers="thread")
    other = RunLocks(postgres_url)
    try:
        with LocalClient(create_app(settings)) as api:
            upload(api, CSTR_LONG)
            run_id = api.post("/api/runs", json={"scenario": "cstr_locks", "algorithm": "baseline", "pace": 4}).json()[
                "id"
            ]
            assert api.post(f"/api/runs/{run_id}/start").status_code == 200
            wait_for(lambda: run_of(api, run_id)["cycles"] >= 1, what="the first cycle")
            (pid,) = holders(observer, run_id)
            cycles = run_of(api, run_id)["cycles"]
            kill_connection(observer, pid)
            wait_for(
                lambda: run_of(api, run_id)["cycles"] >= cycles + 2 and holders(observer, run_id) not in ([], [pid]),
                what="two more cycles, the lock held on a new connection",
            )
            assert other.held_elsewhere(run_id)
            with pytest.raises(RunBusy):
                other.acquire(run_id)
            assert api.post(f"/api/runs/{run_id}/stop").status_code == 200
            done = wait_for(lambda: (r := run_of(api, run_id))["status"] == "stopped" and r, what="the stop")
            assert done["error"] is None
            got = [c["cycle"] for c in api.get(f"/api/runs/{run_id}/cycles").json()]
        assert got == list(range(1, len(got) + 1))
    finally:
        other.close()


def test_a_run_paused_elsewhere_while_its_lock_was_lost_is_not_stepped_on(tmp_path, postgres_url, observer):
    """Server A's lock's connection dies between two cycles and B pauses the run (nobody holds its
    lock then): A's next cycle is not committed and its worker gives the run up; B can resume it."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    app_a = create_app(make_settings(tmp_path / "a", database_url=postgres_url, workers="thread"))
    with (
        LocalClient(app_a) as a,
        LocalClient(create_app(make_settings(tmp_path / "b", database_url=postgres_url, workers="thread"))) as b,
    ):
        upload(a, CSTR_LONG)
        # one cycle every 10 s: the pause lands between two of A's commits
        run_id = a.post("/api/runs", json={"scenario": "cstr_locks", "algorithm": "baseline", "pace": 0.1}).json()["id"]
        assert a.post(f"/api/runs/{run_id}/start").status_code == 200
        cycles = wait_for(lambda: run_of(a, run_id)["cycles"], what="A's first cycle")
        (pid,) = holders(observer, run_id)
        kill_connection(observer, pid)
        wait_for(lambda: holders(observer, run_id) == [], 30, what="A's lock to go with its connection")
        assert b.post(f"/api/runs/{run_id}/pause").status_code == 200  # nobody holds it: B's word stands
        wait_for(lambda: run_id not in app_a.state.runs.workers, 60, what="A's worker to give the run up")
        assert run_of(b, run_id)["status"] == "paused" and run_of(b, run_id)["cycles"] == cycles
        assert holders(observer, run_id) == []
        assert b.post(f"/api/runs/{run_id}/resume").status_code == 200
        refused(a.post(f"/api/runs/{run_id}/pause"), run_id)
        assert b.post(f"/api/runs/{run_id}/stop").status_code == 200
        got = [c["cycle"] for c in b.get(f"/api/runs/{run_id}/cycles").json()]
    assert got == list(range(1, len(got) + 1)) and len(got) >= cycles
