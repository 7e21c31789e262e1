"""Identities: named tokens made and revoked with `idopt token`, stored hashed; the audit names
the identity that acted, never a name typed in the request; tokens never reach the logs."""

from __future__ import annotations

import hashlib
import logging
import sqlite3

import pytest

from idopt.api import create_app
from idopt.api.logs import RedactTokens
from idopt.cli import main as idopt

from .conftest import SUBSEA_QUICK, LocalClient, make_settings, upload, wait_for


@pytest.fixture
def data(tmp_path, monkeypatch):
    monkeypatch.setenv("IDOPT_DATA_DIR", str(tmp_path / "data"))
    return tmp_path / "data"


def token_of(capsys, *args) -> str:
    assert idopt(["token", "create", *args]) == 0
    return capsys.readouterr().out.strip()


def auth(token):
    return {"authorization": f"Bearer {token}"}


def test_tokens_are_named_hashed_at_rest_and_revocable(data, tmp_path, capsys):
    ann = token_of(capsys, "ann", "--role", "operator")
    bob = token_of(capsys, "bob", "--role", "viewer")
    assert len(ann) >= 40 and ann != bob
    assert idopt(["token", "create", "ann", "--role", "viewer"]) == 2  # a name is taken once
    with sqlite3.connect(data / "idopt.sqlite3") as conn:
        stored = dict(conn.execute("SELECT name, token_hash FROM tokens").fetchall())
    assert stored == {"ann": hashlib.sha256(ann.encode()).hexdigest(), "bob": hashlib.sha256(bob.encode()).hexdigest()}
    assert ann.encode() not in (data / "idopt.sqlite3").read_bytes()

    with LocalClient(create_app(make_settings(tmp_path))) as client:
        assert client.get("/api/runs").status_code == 401  # tokens exist: no more loopback mode
        assert client.get("/api/runs", headers=auth(bob)).status_code == 200
        run = client.post("/api/runs", json={"scenario": "cstr_paper"}, headers=auth(bob))
        assert run.status_code == 403 and "bob" in run.json()["detail"]
        assert idopt(["token", "revoke", "bob"]) == 0
        assert client.get("/api/runs", headers=auth(bob)).status_code == 401  # at once, from another program
        assert client.get("/api/runs", headers=auth(ann)).status_code == 200
    assert idopt(["token", "list"]) == 0
    listing = capsys.readouterr().out
    assert "ann" in listing and "bob" in listing and ann not in listing


def test_the_audit_names_the_identity_not_a_typed_name(data, tmp_path, capsys):
    ann = token_of(capsys, "ann", "--role", "operator")
    eve = token_of(capsys, "eve", "--role", "engineer")
    with LocalClient(create_app(make_settings(tmp_path))) as client:
        upload_headers = {**auth(eve), "content-type": "application/yaml"}
        assert client.post("/api/scenarios", content=SUBSEA_QUICK, headers=upload_headers).status_code == 201
        run = client.post(
            "/api/runs",
            json={"scenario": "subsea_quick", "algorithm": "baseline", "as_fast_as_possible": True, "start": True},
            headers=auth(ann),
        ).json()
        wait_for(lambda: client.get(f"/api/runs/{run['id']}", headers=auth(ann)).json()["status"] == "finished")
        alarm = client.get("/api/alarms", params={"run_id": run["id"]}, headers=auth(ann)).json()[0]
        r = client.post(
            f"/api/alarms/{alarm['id']}/acknowledge",
            headers=auth(ann),
            json={"operator": "the plant manager", "comment": "seen"},
        )
        assert r.status_code == 200 and r.json()["acked_by"] == "ann"
        trail = client.get("/api/alarms/audit", params={"alarm_id": alarm["id"]}, headers=auth(ann)).json()
        assert (trail[-1]["actor"], trail[-1]["role"]) == ("ann", "operator")
        runs_trail = client.get(f"/api/runs/{run['id']}/audit", headers=auth(ann)).json()
        assert [(e["actor"], e["action"]) for e in runs_trail] == [("ann", "create"), ("ann", "start")]


def test_without_tokens_the_typed_name_is_kept(client):
    upload(client, SUBSEA_QUICK)
    run = client.post(
        "/api/runs",
        json={"scenario": "subsea_quick", "algorithm": "baseline", "as_fast_as_possible": True, "start": True},
    ).json()
    wait_for(lambda: client.get(f"/api/runs/{run['id']}").json()["status"] == "finished")
    alarm = client.get("/api/alarms", params={"run_id": run["id"]}).json()[0]
    assert (
        client.post(f"/api/alarms/{alarm['id']}/acknowledge", json={"comment": "seen"}).json()["acked_by"] == "local"
    )  # nobody authenticates on loopback: 'local' unless a name is given


def test_tokens_in_urls_never_reach_a_log_line(caplog):
    log = logging.getLogger("uvicorn.error")
    log.addFilter(RedactTokens())
    try:
        with caplog.at_level(logging.INFO):
            log.info('%s - "WebSocket %s" [accepted]', "127.0.0.1:5", "/ws/alarms?resume_from=3&token=s3cret-abc")
    finally:
        log.filters.clear()
    assert "s3cret" not in caplog.text and "token=***" in caplog.text and "resume_from=3" in caplog.text
