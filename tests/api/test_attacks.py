"""Each attack of the audit (issue 18), replayed against the service in its default mode (no
tokens): every one is refused, with a 4xx that says why, and nothing changes. Attacks that need
a real server, real processes or files are in tests/faults/."""

from __future__ import annotations

import json
import time

import pytest
from starlette.websockets import WebSocketDisconnect

from idopt.api.security import PAGE_CSP

from .conftest import CSTR_SHORT, receive_json, upload

EVIL = {"origin": "http://evil.example"}
BASE = "name: b\ncase: cstr\nmethod: paper\n"
YAML = {"content-type": "application/yaml"}


def names(client) -> list[str]:
    return [s["name"] for s in client.get("/api/scenarios").json()]


@pytest.fixture
def run(client):
    return client.post("/api/runs", json={"scenario": "cstr_paper", "algorithm": "baseline"}).json()


# --- 1. a web page the operator visits drives the service -----------------------------------------
def test_a_foreign_page_cannot_upload_a_scenario(client):
    before = names(client)
    r = client.post("/api/scenarios", content=CSTR_SHORT, headers={**EVIL, "content-type": "text/plain"})
    assert r.status_code == 403 and "evil.example" in r.json()["detail"]
    assert names(client) == before


def test_a_foreign_page_cannot_start_or_stop_a_run(client, run):
    assert client.post(f"/api/runs/{run['id']}/start", headers=EVIL).status_code == 403
    stop = client.post(
        f"/api/runs/{run['id']}/stop",
        content="x=1",
        headers={**EVIL, "content-type": "application/x-www-form-urlencoded"},
    )
    assert stop.status_code == 403
    assert client.get(f"/api/runs/{run['id']}").json()["status"] == "created"


def test_state_changing_requests_must_be_json(client, run):
    """What a cross-site form or a no-cors fetch can send (text/plain, form, multipart) never
    reaches a route, with or without an Origin header."""
    for kind in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x"):
        r = client.post(f"/api/runs/{run['id']}/start", content="{}", headers={"content-type": kind})
        assert r.status_code == 415 and "application/json" in r.json()["detail"], kind
        r = client.post("/api/scenarios", content=CSTR_SHORT, headers={"content-type": kind})
        assert r.status_code == 415, kind
    own = {"origin": "http://127.0.0.1"}  # the page itself must say JSON even without a body
    assert client.post(f"/api/runs/{run['id']}/step", headers=own).status_code == 415
    assert client.get(f"/api/runs/{run['id']}").json()["status"] == "created"
    ok = client.post(f"/api/runs/{run['id']}/step", headers={**own, "content-type": "application/json"})
    assert ok.status_code == 200  # the page's own requests pass


def test_a_foreign_page_cannot_open_a_stream(client, run):
    for path in (f"/ws/runs/{run['id']}", "/ws/alarms"):
        with pytest.raises(WebSocketDisconnect) as refused, client.websocket_connect(path, headers=EVIL) as ws:
            receive_json(ws, "the refusal of a foreign Origin")  # refused before the handshake: no hello
        assert refused.value.code == 1008


def test_dns_rebinding_is_refused(client, run):
    """Without tokens only a loopback Host is answered: a rebound attacker.example is not."""
    r = client.get("/api/runs", headers={"host": "attacker.example"})
    assert r.status_code == 421 and "loopback" in r.json()["detail"]
    assert client.post(f"/api/runs/{run['id']}/start", headers={"host": "attacker.example:8000"}).status_code == 421
    with pytest.raises(WebSocketDisconnect), client.websocket_connect("ws://attacker.example/ws/alarms") as ws:
        receive_json(ws, "the refusal of a foreign Host")
    for host in ("localhost:8000", "127.0.0.1", "[::1]:8000", "idopt.localhost"):
        assert client.get("/healthz", headers={"host": host}).status_code == 200, host


def test_security_headers_on_every_response(client):
    for path in ("/", "/healthz", "/api/runs/999"):
        r = client.get(path)
        assert r.headers["content-security-policy"] == PAGE_CSP
        assert "frame-ancestors 'none'" in PAGE_CSP and "script-src 'self';" in PAGE_CSP
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["x-frame-options"] == "DENY"
        assert "server" not in r.headers


# --- 2. a YAML alias bomb ----------------------------------------------------------------------------
def test_a_yaml_alias_bomb_is_refused_at_once(client):
    row = "[" + ",".join(["1"] * 10_000) + "]"
    bomb = "a: &a " + row + "\nb: [" + ",".join(["*a"] * 1_000) + "]\n"
    started = time.monotonic()
    r = client.post("/api/scenarios/validate", content=bomb, headers=YAML)
    assert r.status_code == 422 and "aliases" in r.text
    assert time.monotonic() - started < 5  # no expansion: a linear scan of the text


def test_deep_nesting_is_refused_not_a_500(client):
    deep = "[" * 10_000 + "]" * 10_000
    r = client.post("/api/runs", content=deep, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "nested deeper" in r.text
    r = client.post("/api/scenarios/validate", content=f"a: {deep}\n", headers=YAML)
    assert r.status_code == 422 and "nesting depth" in r.text  # libyaml's own limit, before ours


def test_duplicate_keys_are_refused_and_named(client, run):
    r = client.patch(
        f"/api/runs/{run['id']}", content='{"pace": 5, "pace": 1e-300}', headers={"content-type": "application/json"}
    )
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body"] and "'pace'" in r.json()["detail"][0]["msg"]
    nested = '{"scenario": "cstr_paper", "x": {"a": 1, "a": 2}}'
    r = client.post("/api/runs", content=nested, headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "x"]
    r = client.post("/api/scenarios/validate", content=CSTR_SHORT + "cycles: 30\n", headers=YAML)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "cycles"]
    assert "duplicate key 'cycles'" in r.json()["detail"][0]["msg"]


def test_json_bodies_are_bounded(client):
    big = json.dumps({"scenario": "cstr_paper", "pad": "x" * (2 * 1024 * 1024)})
    r = client.post("/api/runs", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and "at most" in r.json()["detail"]
    assert client.get("/api/runs").json() == []


# --- 3, 4 and the low ones: numeric fields with physical ranges ----------------------------------------
@pytest.mark.parametrize(
    ("change", "loc"),
    [
        ("covariance: {estimate: {observations: 30000}}", ["body", "covariance", "estimate", "observations"]),
        ("probe_step: 1000", ["body", "probe_step"]),
        ("cycles: 1000000", ["body", "cycles"]),
        ("noise: {sigma: .inf}", ["body", "noise", "sigma"]),
        ("jsdr: {divergence_weight: 1e300}", ["body", "jsdr", "divergence_weight"]),
    ],
)
def test_unbounded_work_is_refused(client, change, loc):
    r = client.post("/api/scenarios/validate", content=BASE + change + "\n", headers=YAML)
    assert r.status_code == 422, r.text
    assert loc in [p["loc"] for p in r.json()["detail"]], r.text


def test_a_vanishing_pace_is_refused(client, run):
    r = client.post("/api/runs", json={"scenario": "cstr_paper", "pace": 1e-300})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "pace"]
    assert client.patch(f"/api/runs/{run['id']}", json={"pace": 1e-300}).status_code == 422
    assert client.get(f"/api/runs/{run['id']}").json()["pace"] == run["pace"]
    assert len(client.get("/api/runs").json()) == 1


def test_data_files_outside_the_folders_are_refused_without_saying_whether_they_exist(client):
    answers = []
    for path in ("/etc/passwd", "/etc/no-such-file", "../../../../etc/passwd"):
        r = client.post("/api/scenarios/validate", headers=YAML, content=BASE + f"covariance: {{file: {path}}}\n")
        assert r.status_code == 422
        (problem,) = [p for p in r.json()["detail"] if p["loc"] == ["body", "covariance", "file"]]
        answers.append(problem["msg"])
    assert len(set(answers)) == 1 and "outside" in answers[0] and "/etc" not in answers[0]


def test_a_nul_in_a_comment_is_refused(client, run):
    r = client.post("/api/alarms/1/acknowledge", json={"comment": "ok\x00"})
    assert r.status_code == 422 and "NUL" in r.text


def test_huge_ids_and_seqs_are_refused_cleanly(client, run):
    assert client.get(f"/api/runs/{2**70}").status_code == 422
    with pytest.raises(WebSocketDisconnect) as closed, client.websocket_connect(f"/ws/runs/{2**70}") as ws:
        receive_json(ws, "the hello of an unknown run")
        receive_json(ws, "the 4404 close of an unknown run")
    assert closed.value.code == 4404
    with (
        pytest.raises(WebSocketDisconnect) as closed,
        client.websocket_connect(f"/ws/runs/{run['id']}?resume_from={10**30}") as ws,
    ):
        receive_json(ws, "the policy close of a resume_from out of range")
    assert closed.value.code == 1008  # the query does not validate: a policy close, not a crash


def test_cycles_come_in_pages(client):
    upload(client, CSTR_SHORT)
    run = client.post(
        "/api/runs",
        json={"scenario": "cstr_short", "algorithm": "baseline", "as_fast_as_possible": True, "start": True},
    ).json()
    from .conftest import wait_for

    wait_for(lambda: client.get(f"/api/runs/{run['id']}").json()["status"] == "finished")
    first = client.get(f"/api/runs/{run['id']}/cycles", params={"limit": 5})
    assert [c["cycle"] for c in first.json()] == [1, 2, 3, 4, 5]
    link = first.headers["link"]
    assert link.endswith('rel="next"') and "first=6" in link
    following = client.get(link[1 : link.index(">")])
    assert [c["cycle"] for c in following.json()] == [6, 7, 8, 9, 10]
    last = client.get(f"/api/runs/{run['id']}/cycles", params={"first": 11, "limit": 5})
    assert [c["cycle"] for c in last.json()] == [11, 12] and "link" not in last.headers
    assert client.get(f"/api/runs/{run['id']}/cycles", params={"limit": 10**6}).status_code == 422
