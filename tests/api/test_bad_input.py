"""Every write endpoint refuses bad input with a 4xx naming the field, and nothing is changed."""

import pytest

from .conftest import CSTR_SHORT, upload

YAML = {"content-type": "application/yaml"}


def names(client) -> list[str]:
    return [s["name"] for s in client.get("/api/scenarios").json()]


@pytest.mark.parametrize(
    ("text", "status", "fragment"),
    [
        ("name: [unclosed\n", 422, "not valid YAML"),
        ("- a list\n", 422, "mapping"),
        ("name: bad one\ncase: cstr\n", 422, '"loc":["body","name"]'),
        ("name: b\ncase: cstr\ncycles: 0\nnoise: {sigma: -1}\ncolour: red\n", 422, '"loc":["body","noise","sigma"]'),
        ("name: b\ncase: boiler\n", 422, "case"),
        ("name: cstr_paper\ncase: cstr\n", 409, "built-in"),
    ],
)
def test_rejected_uploads_store_nothing(client, text, status, fragment):
    before = names(client)
    r = client.post("/api/scenarios", content=text, headers=YAML)
    assert r.status_code == status, r.text
    assert fragment in r.text
    assert names(client) == before


def test_every_bad_field_is_named(client):
    r = client.post(
        "/api/scenarios/validate",
        headers=YAML,
        content="name: b\ncase: cstr\ncycles: 0\nnoise: {sigma: -1}\ncolour: red\nfilters: {k_u: 3}\n",
    )
    assert r.status_code == 422
    locs = {tuple(p["loc"]) for p in r.json()["detail"]}
    assert {("body", "cycles"), ("body", "noise", "sigma"), ("body", "colour"), ("body", "filters", "k_u")} <= locs


def test_upload_size_limit_and_duplicates(client):
    big = CSTR_SHORT + "description: " + "x" * 300_000 + "\n"
    assert client.post("/api/scenarios", content=big, headers=YAML).status_code == 413
    upload(client, CSTR_SHORT)
    assert client.post("/api/scenarios", content=CSTR_SHORT, headers=YAML).status_code == 409
    assert (
        client.post(
            "/api/scenarios", content=CSTR_SHORT.replace("12", "13"), headers=YAML, params={"replace": True}
        ).status_code
        == 201
    )
    assert client.get("/api/scenarios/cstr_short").json()["cycles"] == 13
    assert client.post("/api/scenarios", content=b"\xff\xfe", headers=YAML).status_code == 422


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        ({"scenario": "nope"}, ["body", "scenario"]),
        ({}, ["body", "scenario"]),
        ({"scenario": "cstr_paper", "scenario_text": "name: x\ncase: cstr\n"}, ["body", "scenario"]),
        ({"scenario": "cstr_paper", "algorithm": "greedy"}, ["body", "algorithm"]),
        ({"scenario": "cstr_paper", "seed": -1}, ["body", "seed"]),
        ({"scenario": "cstr_paper", "pace": 0}, ["body", "pace"]),
        ({"scenario": "cstr_paper", "colour": "red"}, ["body", "colour"]),
        ({"scenario_text": "name: x\ncase: cstr\ncycles: -1\n"}, ["body", "scenario_text", "cycles"]),
    ],
)
def test_bad_run_requests(client, body, loc):
    r = client.post("/api/runs", json=body)
    assert r.status_code == 422, r.text
    assert loc in [p["loc"] for p in r.json()["detail"]]
    assert client.get("/api/runs").json() == []


def test_illegal_run_transitions_are_409(client):
    run = client.post("/api/runs", json={"scenario": "cstr_paper"}).json()
    for action in ("resume", "pause"):
        r = client.post(f"/api/runs/{run['id']}/{action}")
        assert r.status_code == 409 and "created" in r.json()["detail"]
    assert client.post(f"/api/runs/{run['id']}/explode").status_code == 422
    assert client.post("/api/runs/999/start").status_code == 404
    assert client.patch(f"/api/runs/{run['id']}", json={"pace": -2}).status_code == 422
    assert client.post(f"/api/runs/{run['id']}/stop").status_code == 200
    assert client.post(f"/api/runs/{run['id']}/start").status_code == 409
    assert client.patch(f"/api/runs/{run['id']}", json={"pace": 3}).status_code == 409
    assert client.get(f"/api/runs/{run['id']}").json()["status"] == "stopped"


def test_bad_group_requests(client):
    assert client.post("/api/groups", json={"scenario": "nope"}).status_code == 422
    assert client.post("/api/groups", json={"scenario": "cstr_paper", "extra": 1}).status_code == 422
    assert client.post("/api/groups/5/start").status_code == 404
    assert client.get("/api/groups/5").status_code == 404


def test_bad_alarm_actions(client):
    upload(
        client,
        "name: q\ncase: subsea\nmethod: paper\ncycles: 3\ncovariance: {estimate: {observations: 60}}\n"
        "plant:\n  degradation: [{cycles: [1, null], model: D1}]\n",
    )
    run = client.post(
        "/api/runs", json={"scenario": "q", "algorithm": "ecm", "as_fast_as_possible": True, "start": True}
    ).json()
    from .conftest import wait_for

    wait_for(lambda: client.get(f"/api/runs/{run['id']}").json()["status"] == "finished")
    alarm = client.get("/api/alarms", params={"run_id": run["id"]}).json()[0]
    aid = alarm["id"]
    # An acknowledgement's comment is optional (issue 17); shelving still needs a reason.
    assert client.post(f"/api/alarms/{aid}/shelve", json={"operator": "op", "minutes": 5}).status_code == 422
    assert client.post(f"/api/alarms/{aid}/acknowledge", json={"operator": "", "comment": "c"}).status_code == 422
    assert (
        client.post(f"/api/alarms/{aid}/shelve", json={"operator": "o", "comment": "c", "minutes": 0}).status_code
        == 422
    )
    assert client.post(f"/api/alarms/{aid}/unshelve", json={"operator": "o"}).status_code == 409
    assert client.post("/api/alarms/999/acknowledge", json={"operator": "o", "comment": "c"}).status_code == 404
    assert client.get(f"/api/alarms/{aid}").json()["state"] == alarm["state"]  # unchanged by the refusals
    assert client.get("/api/alarms", params={"state": "bogus"}).status_code == 422
