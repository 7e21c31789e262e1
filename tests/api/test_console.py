"""What the operator console needs from the service: its constants, strict query parameters, a
consistent pace, acknowledging what the operator sees, compressed and revalidated static files and
API docs served from local files."""

from __future__ import annotations

import re

from idopt.api.services.lifecycle import TRANSITIONS
from idopt.api.states import AlarmState, Priority, RunStatus

from .conftest import CSTR_SHORT, LocalClient, upload, wait_for


def test_console_constants_come_from_the_enums(client):
    c = client.get("/api/console").json()
    assert [p["value"] for p in sorted(c["priorities"], key=lambda p: p["rank"])] == [
        "critical",
        "high",
        "medium",
        "low",
    ]
    assert {s["value"] for s in c["alarm_states"]} == {s.value for s in AlarmState}
    assert {s["value"] for s in c["run_statuses"]} == {s.value for s in RunStatus}
    assert all(s["text"] and "_" not in s["text"] for s in c["alarm_states"] + c["alarm_kinds"])
    statuses = {s["value"]: s for s in c["run_statuses"]}
    for action, (allowed, _) in TRANSITIONS.items():
        for status in RunStatus:
            if status is not RunStatus.advisory:
                assert (action.value in statuses[status.value]["actions"]) == (status in allowed), (action, status)
    assert statuses["finished"]["actions"] == [] and statuses["finished"]["ended"]
    assert {a["value"]: a["uses_belief"] for a in c["algorithms"]} == {"baseline": False, "ecm": True, "jsdr": True}
    assert {p.value for p in Priority} == {p["value"] for p in c["priorities"]}


def test_unknown_query_parameters_are_refused_with_their_name(client):
    r = client.get("/api/alarms", params={"run": 9})
    assert r.status_code == 422
    (problem,) = r.json()["detail"]
    assert problem["loc"] == ["query", "run"] and "run_id" in problem["msg"]
    assert client.get("/api/alarms", params={"run_id": 9}).status_code == 200
    assert client.get("/api/runs", params={"status": "running", "colour": "red"}).status_code == 422
    assert client.get("/?run=3").status_code == 200  # the page's own address keeps its parameters


def test_pace_null_is_as_fast_as_possible_and_left_out_is_the_default(tmp_path):
    from idopt.api import create_app
    from idopt.api.config import ServiceSettings

    settings = ServiceSettings(data_dir=tmp_path / "data", log_json=False, default_pace=2.0)
    with LocalClient(create_app(settings)) as client:
        upload(client, CSTR_SHORT)
        assert client.post("/api/runs", json={"scenario": "cstr_short"}).json()["pace"] == 2.0
        assert client.post("/api/runs", json={"scenario": "cstr_short", "pace": None}).json()["pace"] is None
        assert client.post("/api/runs", json={"scenario": "cstr_short", "pace": 5}).json()["pace"] == 5
        group = client.post("/api/groups", json={"scenario": "cstr_short", "pace": None}).json()
        assert [r["pace"] for r in group["runs"]] == [None, None, None]
        run = client.post("/api/runs", json={"scenario": "cstr_short"}).json()
        assert run["status"] == "created"  # start defaults to false: created, waiting
        r = client.patch(f"/api/runs/{run['id']}", json={})
        assert r.status_code == 422 and "pace" in r.text
        assert client.patch(f"/api/runs/{run['id']}", json={"pace": None}).json()["pace"] is None
        assert client.patch(f"/api/runs/{run['id']}", json={"pace": 3}).json()["pace"] == 3
    schema = create_app(settings).openapi()["components"]["schemas"]["RunCreate"]["properties"]
    assert "start" in schema["start"]["description"] and "null" in schema["pace"]["description"]


def test_acknowledge_visible_alarms_with_an_optional_comment(client):
    upload(
        client,
        CSTR_SHORT.replace("name: cstr_short", "name: cstr_fail").replace(
            "cycles: 12",
            "cycles: 6\nalarms: {outside_model_set_p_value: 0.999, delays: {outside_model_set: {on_delay: 1}}}",
        ),
    )
    run = client.post("/api/runs", json={"scenario": "cstr_fail", "start": True}).json()
    wait_for(lambda: client.get(f"/api/runs/{run['id']}").json()["status"] == "finished")
    alarms = client.get("/api/alarms", params={"run_id": run["id"]}).json()
    assert alarms, "the strict outside-model-set level raises an alarm"
    assert len({(a["kind"], a["source"]) for a in alarms}) == len(alarms)  # one alarm per condition and run
    assert all(not a["active"] for a in alarms)  # the run finished: every condition returned to normal
    ids = [a["id"] for a in alarms]
    r = client.post("/api/alarms/acknowledge", json={"operator": "A. Operator", "ids": [*ids, 999999]})
    assert r.status_code == 200 and sorted(a["id"] for a in r.json()) == sorted(
        a["id"] for a in alarms if a["state"] in ("unacknowledged", "rtn_unacknowledged")
    )
    after = client.get("/api/alarms", params={"run_id": run["id"]}).json()
    assert all(a["state"] == "normal" and a["acked_by"] == "A. Operator" for a in after)
    assert client.post("/api/alarms/acknowledge", json={"operator": "A. Operator", "ids": ids}).json() == []
    assert client.post("/api/alarms/acknowledge", json={"operator": "A. Operator", "ids": []}).status_code == 422


def test_static_files_are_compressed_and_revalidated(client):
    for path, encoding in (("/vendor/plotly.min.js", "gzip"), ("/static/app.js", "gzip"), ("/", "gzip")):
        r = client.get(path, headers={"Accept-Encoding": "gzip"})
        assert r.status_code == 200 and r.headers["content-encoding"] == encoding, path
        raw = client.get(path, headers={"Accept-Encoding": "identity"})
        assert "content-encoding" not in raw.headers and raw.content == r.content
        assert int(r.headers["content-length"]) < len(raw.content) / 2
        again = client.get(path, headers={"If-None-Match": r.headers["etag"], "Accept-Encoding": "gzip"})
        assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == r.headers["etag"]
    br = client.get("/vendor/plotly.min.js", headers={"Accept-Encoding": "br"})
    assert br.headers["content-encoding"] == "br" and int(br.headers["content-length"]) < 1_500_000
    assert client.get("/static/../pyproject.toml").status_code == 404
    assert client.get("/vendor/nothing.js").status_code == 404


def test_api_docs_load_nothing_from_outside(client):
    for path in ("/docs", "/redoc"):
        html = client.get(path).text
        urls = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html) + re.findall(r"url: ?'([^']+)'", html)
        assert urls and all(u.startswith("/") for u in urls), (path, urls)
        assert "googleapis" not in html and "cdn" not in html.lower()
    for url in ("/vendor/swagger-ui-bundle.js", "/vendor/swagger-ui.css", "/vendor/redoc.standalone.js"):
        assert client.get(url).status_code == 200
    assert b"cdn.redoc.ly" not in client.get("/vendor/redoc.standalone.js").content
