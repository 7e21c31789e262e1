"""The same service on PostgreSQL (IDOPT_TEST_POSTGRES_URL, which CI provides): the operator
flow, and a restart that keeps every committed cycle and alarm."""

import os

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from idopt.api import create_app

from .conftest import SUBSEA_QUICK, make_settings, receive_json, upload, wait_for

URL = os.environ.get("IDOPT_TEST_POSTGRES_URL")


@pytest.fixture
def postgres_url():
    if not URL:
        reason = "IDOPT_TEST_POSTGRES_URL is not set (a PostgreSQL database for this test)"
        if os.environ.get("IDOPT_REQUIRE_POSTGRES") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    engine = create_engine(URL)
    with engine.begin() as conn:  # a clean schema for each test
        conn.execute(text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    engine.dispose()
    return URL


def test_operator_flow_and_restart_on_postgres(tmp_path, postgres_url):
    settings = make_settings(tmp_path, database_url=postgres_url)
    with TestClient(create_app(settings)) as client:
        upload(client, SUBSEA_QUICK)
        group = client.post("/api/groups", json={"scenario": "subsea_quick", "seed": 1, "as_fast_as_possible": True,
                                                 "start": True}).json()
        runs = wait_for(lambda: (rs := client.get("/api/runs", params={"group_id": group["id"]}).json())
                        and all(r["status"] == "finished" for r in rs) and rs, what="the group's three runs to finish")
        shutdown = next(a for a in client.get("/api/alarms", params={"run_id": runs[2]["id"]}).json()
                        if a["kind"] == "shutdown")
        acked = client.post(f"/api/alarms/{shutdown['id']}/acknowledge", json={"operator": "op", "comment": "ok"})
        assert acked.status_code == 200 and acked.json()["state"] == "acknowledged"
        with client.websocket_connect(f"/ws/runs/{runs[2]['id']}?resume_from=0") as ws:
            receive_json(ws, "the hello")
            seqs = [receive_json(ws, f"message {n} of the backlog")["seq"] for n in range(1, 6)]
        assert seqs == [1, 2, 3, 4, 5]
        before = {r["id"]: client.get(f"/api/runs/{r['id']}/cycles").json() for r in runs}
        alarms = client.get("/api/alarms").json()
    with TestClient(create_app(settings)) as client:  # a new process's view of the same database
        assert {r["id"]: client.get(f"/api/runs/{r['id']}/cycles").json() for r in runs} == before
        assert client.get("/api/alarms").json() == alarms
        trail = client.get("/api/alarms/audit", params={"alarm_id": shutdown["id"]}).json()
        assert [e["action"] for e in trail] == ["activate", "acknowledge"]
