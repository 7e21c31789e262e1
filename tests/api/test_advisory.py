"""Advisory mode: an external plant POSTs each cycle's observation and gets the advice back;
a bad observation gets a 4xx and changes nothing."""

import json
import shutil

import pytest

from idopt import Run, parse_scenario
from idopt.estimator.likelihood import observation_order
from idopt.plant import RecordedCycle

from ..conftest import SCENARIOS
from .conftest import make_settings, upload


@pytest.fixture
def settings(tmp_path):
    """The service's scenarios folder holds the built-in scenarios and the covariance file (a
    scenario may name data files only there or in the reference folder)."""
    shutil.copytree(SCENARIOS, tmp_path / "scenarios")
    return make_settings(tmp_path, scenarios_dir=tmp_path / "scenarios")


@pytest.fixture
def recorded(tmp_path, settings):
    """Observations of a simulated CSTR run, the covariance file and an advisory scenario."""
    base = {"name": "cstr_advice", "case": "cstr", "method": "paper", "cycles": 6, "algorithm": "ecm"}
    probe = Run(parse_scenario({**base, "covariance": {"estimate": {"observations": 30}}}), seed=4)
    folder = settings.scenarios_dir
    (folder / "cov.json").write_text(json.dumps({"order": observation_order(probe.outputs, probe.inputs),
                                                 "matrix": probe.observation_model.covariance.tolist()}))
    scenario = {**base, "covariance": {"file": "cov.json"}}
    live = Run(parse_scenario(scenario, base_dir=folder), seed=4)
    records = live.run().cycles
    return scenario, live, records


def body(obs, label=None):
    return {"cycle": obs.cycle, "u": {"F1": float(obs.u[0])},
            "y": dict(zip(["Cb", "Cc", "Cd"], map(float, obs.y), strict=True)),
            "dydu": {o: {"F1": float(obs.dydu[i, 0])} for i, o in enumerate(["Cb", "Cc", "Cd"])},
            "d": {}, "label": label}


def test_advice_per_cycle_equals_the_replay(client, recorded, settings):
    scenario, live, _ = recorded
    upload(client, json.dumps(scenario), replace=False)
    run = client.post("/api/runs", json={"scenario": "cstr_advice", "advisory": True}).json()
    assert run["status"] == "advisory"
    replay = Run(parse_scenario(scenario, base_dir=settings.scenarios_dir),
                 observations=[RecordedCycle(o, lab) for o, lab in live.observations_log])
    expected = replay.run().cycles
    for (obs, label), exp in zip(live.observations_log, expected, strict=True):
        r = client.post(f"/api/runs/{run['id']}/observations", json=body(obs, label))
        assert r.status_code == 200, r.text
        advice = r.json()
        assert advice["u_next"]["F1"] == pytest.approx(exp.u_next["F1"], abs=1e-12)
        assert advice["identified"] == exp.identified and set(advice["belief"]) == set(live.names)
    assert client.get(f"/api/runs/{run['id']}").json()["status"] == "finished"


@pytest.mark.parametrize(("change", "status", "field"), [
    (lambda b: b["y"].pop("Cc"), 422, '"loc":["body","y","Cc"],"msg":"missing"'),
    (lambda b: b["y"].update(Cc=float("nan")), 422, '"loc":["body","y","Cc"],"msg":"must be a finite number'),
    (lambda b: b["y"].update(Cx=0.1), 422, '"loc":["body","y","Cx"]'),
    (lambda b: b["dydu"]["Cb"].update(F2=0.0), 422, '"loc":["body","dydu","Cb","F2"]'),
    (lambda b: b.update(cycle=3), 409, "expected the observation of cycle 1"),
    (lambda b: b.update(label="M99"), 422, '"loc":["body","label"]'),
])
def test_bad_observations_change_nothing(client, recorded, change, status, field):
    scenario, live, _ = recorded
    upload(client, json.dumps(scenario))
    run = client.post("/api/runs", json={"scenario": "cstr_advice", "advisory": True}).json()
    bad = body(live.observations_log[0][0])
    change(bad)
    r = client.post(f"/api/runs/{run['id']}/observations", content=json.dumps(bad, allow_nan=True),
                    headers={"content-type": "application/json"})
    assert r.status_code == status, r.text
    assert field in r.text
    assert client.get(f"/api/runs/{run['id']}").json()["cycles"] == 0
    good = client.post(f"/api/runs/{run['id']}/observations", json=body(live.observations_log[0][0]))
    assert good.status_code == 200 and good.json()["cycle"] == 1


def test_simulated_runs_take_no_observations(client, recorded):
    upload(client, json.dumps(recorded[0]))
    run = client.post("/api/runs", json={"scenario": "cstr_advice"}).json()
    r = client.post(f"/api/runs/{run['id']}/observations", json=body(recorded[1].observations_log[0][0]))
    assert r.status_code == 409


def test_advisory_needs_a_covariance_file(client):
    r = client.post("/api/runs", json={"scenario": "cstr_paper", "advisory": True})
    assert r.status_code == 422 and "covariance" in r.text
