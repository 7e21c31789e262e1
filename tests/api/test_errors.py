"""Errors over HTTP: only idopt's user-facing kinds are 4xx; anything else, a ValueError from deep
inside the numerics included, is a 500 that carries a request id, which the log line has too."""

import json
import logging

import pytest

from idopt.api import logs
from idopt.api.services.runs import RunService
from idopt.cases import CstrCase
from idopt.engine import RunError
from idopt.errors import BadScenario, Conflict, IdoptError, InvalidInput, NotFound, SolverFailure
from idopt.scenario import ScenarioError, ScenarioProblem
from idopt.simulator.plant import PlantFailure


def raising(exc: Exception):
    def fail(*args, **kwargs):
        raise exc

    return fail


def test_a_value_error_deep_inside_a_route_is_a_logged_500_with_a_request_id(client, monkeypatch, caplog):
    run = client.post("/api/runs", json={"scenario": "cstr_paper"}).json()
    # The case study's construction, which reading the run's scenario back reaches (route ->
    # service -> scenario loader -> case checks -> case study), now has a bug:
    monkeypatch.setattr(CstrCase, "from_parameters", classmethod(raising(ValueError("a bug deep in the numerics"))))
    with caplog.at_level(logging.ERROR, logger="idopt.api"):
        r = client.get(f"/api/runs/{run['id']}/summary")
    assert r.status_code == 500  # not a 422: the caller did nothing wrong
    request_id = r.headers["x-request-id"]
    assert r.json()["request_id"] == request_id and "numerics" not in r.text  # no internals in the body
    (record,) = [rec for rec in caplog.records if getattr(rec, "request_id", None) == request_id]
    assert record.exc_info[0] is ValueError and "GET /api/runs/" in record.getMessage()
    logs.RunContext().filter(record)
    line = json.loads(logs.formatter(json_logs=True).format(record))
    assert line["request_id"] == request_id and line["level"] == "ERROR"
    assert "a bug deep in the numerics" in line["exc_info"] and "scenario/loader.py" in line["exc_info"]


@pytest.mark.parametrize(
    ("exc", "status", "detail"),
    [
        (BadScenario("noise file unreadable"), 422, "noise file unreadable"),
        (
            ScenarioError("s", [ScenarioProblem("noise.sigma", "must be > 0")]),
            422,
            [{"loc": ["noise", "sigma"], "msg": "must be > 0", "type": "value_error"}],
        ),
        (
            InvalidInput(problems=[(("body", "u", "F1"), "missing")]),
            422,
            [{"loc": ["body", "u", "F1"], "msg": "missing", "type": "value_error"}],
        ),
        (RunError("the run is finished"), 422, "the run is finished"),
        (NotFound("run 9 not found"), 404, "run 9 not found"),
        (Conflict("cannot pause run 1: it is created"), 409, "cannot pause run 1: it is created"),
        (SolverFailure("no steady state"), 422, "no steady state"),
        (PlantFailure("plant steady state not found"), 422, "plant steady state not found"),
    ],
)
def test_each_user_facing_kind_has_its_status(client, monkeypatch, exc, status, detail):
    monkeypatch.setattr(RunService, "find", raising(exc))
    r = client.get("/api/runs")
    assert (r.status_code, r.json()["detail"]) == (status, detail)


@pytest.mark.parametrize("exc", [IdoptError("not a user-facing kind"), KeyError("x"), RuntimeError("y")])
def test_anything_else_is_a_500(client, monkeypatch, exc):
    monkeypatch.setattr(RunService, "find", raising(exc))
    r = client.get("/api/runs")
    assert r.status_code == 500 and r.json()["request_id"] == r.headers["x-request-id"]


def test_every_response_has_a_request_id(client):
    ok, missing = client.get("/api/runs"), client.get("/api/runs/999")
    assert ok.status_code == 200 and missing.status_code == 404
    assert len({ok.headers["x-request-id"], missing.headers["x-request-id"]}) == 2
    assert client.get("/healthz", headers={"x-request-id": "proxy-42"}).headers["x-request-id"] == "proxy-42"
    odd = client.get("/healthz", headers={"x-request-id": 'x" level=ERROR'}).headers["x-request-id"]
    assert odd != 'x" level=ERROR' and len(odd) == 32  # replaced: a caller cannot write into the logs
