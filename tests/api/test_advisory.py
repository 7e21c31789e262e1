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
    (folder / "cov.json").write_text(
        json.dumps(
            {
                "order": observation_order(probe.outputs, probe.inputs),
                "matrix": probe.observation_model.covariance.tolist(),
            }
        )
    )
    scenario = {**base, "covariance": {"file": "cov.json"}}
    live = Run(parse_scenario(scenario, base_dir=folder), seed=4)
    records = live.run().cycles
    return scenario, live, records


def body(obs, label=None):
    return {
        "cycle": obs.cycle,
        "u": {"F1": float(obs.u[0])},
        "y": dict(zip(["Cb", "Cc", "Cd"], map(float, obs.y), strict=True)),
        "dydu": {o: {"F1": float(obs.dydu[i, 0])} for i, o in enumerate(["Cb", "Cc", "Cd"])},
        "d": {},
        "label": label,
    }


def test_advice_per_cycle_equals_the_replay(client, recorded, settings):
    scenario, live, _ = recorded
    upload(client, json.dumps(scenario), replace=False)
    run = client.post("/api/runs", json={"scenario": "cstr_advice", "advisory": True}).json()
    assert run["status"] == "advisory"
    replay = Run(
        parse_scenario(scenario, base_dir=settings.scenarios_dir),
        observations=[RecordedCycle(o, lab) for o, lab in live.observations_log],
    )
    expected = replay.run().cycles
    for (obs, label), exp in zip(live.observations_log, expected, strict=True):
        r = client.post(f"/api/runs/{run['id']}/observations", json=body(obs, label))
        assert r.status_code == 200, r.text
        advice = r.json()
        assert advice["u_next"]["F1"] == pytest.approx(exp.u_next["F1"], abs=1e-12)
        assert advice["identified"] == exp.identified and set(advice["belief"]) == set(live.names)
    assert client.get(f"/api/runs/{run['id']}").json()["status"] == "finished"


@pytest.mark.parametrize(
    ("change", "status", "field"),
    [
        (lambda b: b["y"].pop("Cc"), 422, '"loc":["body","y","Cc"],"msg":"missing"'),
        (lambda b: b["y"].update(Cc=float("nan")), 422, '"loc":["body","y","Cc"],"msg":"must be a finite number'),
        (lambda b: b["y"].update(Cx=0.1), 422, '"loc":["body","y","Cx"]'),
        (lambda b: b["dydu"]["Cb"].update(F2=0.0), 422, '"loc":["body","dydu","Cb","F2"]'),
        (lambda b: b.update(cycle=3), 409, "expected the observation of cycle 1"),
        (lambda b: b.update(label="M99"), 422, '"loc":["body","label"]'),
    ],
)
def test_bad_observations_change_nothing(client, recorded, change, status, field):
    scenario, live, _ = recorded
    upload(client, json.dumps(scenario))
    run = client.post("/api/runs", json={"scenario": "cstr_advice", "advisory": True}).json()
    bad = body(live.observations_log[0][0])
    change(bad)
    r = client.post(
        f"/api/runs/{run['id']}/observations",
        content=json.dumps(bad, allow_nan=True),
        headers={"content-type": "application/json"},
    )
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


def test_an_advisory_run_of_an_as_coded_start_is_refused_naming_the_field(client, recorded):
    scenario = {**recorded[0], "name": "cstr_plant_start", "nlp_start": "plant_state"}
    upload(client, json.dumps(scenario))
    r = client.post("/api/runs", json={"scenario": "cstr_plant_start", "advisory": True})
    assert r.status_code == 422 and '"nlp_start"' in r.text
    assert all(run["scenario"] != "cstr_plant_start" for run in client.get("/api/runs").json())


def advisory_run(client, scenario) -> int:
    upload(client, json.dumps(scenario))
    return client.post("/api/runs", json={"scenario": scenario["name"], "advisory": True}).json()["id"]


def alarms_of(client, run_id, kind="implausible_measurement"):
    return [a for a in client.get("/api/alarms", params={"run_id": run_id}).json() if a["kind"] == kind]


@pytest.mark.parametrize(
    ("change", "loc", "words"),
    [
        (lambda b: b["y"].update(Cc=1e308), ["body", "y", "Cc"], "outside the physically possible range"),
        (lambda b: b["y"].update(Cb=-0.5), ["body", "y", "Cb"], "outside the physically possible range"),
        (lambda b: b["u"].update(F1=50.0), ["body", "u", "F1"], "outside the input's bounds [0.1, 10]"),
        (lambda b: b["dydu"]["Cb"].update(F1=-1e9), ["body", "dydu", "Cb", "F1"], "no plausible gradient"),
    ],
)
def test_impossible_measurements_are_refused_with_an_alarm(client, recorded, change, loc, words):
    scenario, live, _ = recorded
    run_id = advisory_run(client, scenario)
    bad = body(live.observations_log[0][0])
    change(bad)
    r = client.post(f"/api/runs/{run_id}/observations", json=bad)
    assert r.status_code == 422
    (problem,) = [p for p in r.json()["detail"] if p["loc"] == loc]
    assert words in problem["msg"]
    assert client.get(f"/api/runs/{run_id}").json()["cycles"] == 0  # nothing stored
    (alarm,) = alarms_of(client, run_id)
    assert alarm["state"] == "unacknowledged" and alarm["active"] and ".".join(loc[1:]) in alarm["message"]
    assert client.post(f"/api/runs/{run_id}/observations", json=body(live.observations_log[0][0])).status_code == 200
    (alarm,) = alarms_of(client, run_id)
    assert not alarm["active"] and alarm["state"] == "rtn_unacknowledged"  # cleared, waiting to be seen


def test_a_number_given_as_text_is_refused_not_converted(client, recorded):
    scenario, live, _ = recorded
    run_id = advisory_run(client, scenario)
    bad = body(live.observations_log[0][0])
    bad["u"]["F1"] = "8"
    r = client.post(f"/api/runs/{run_id}/observations", json=bad)
    assert r.status_code == 422 and ["body", "u", "F1"] in [p["loc"] for p in r.json()["detail"]]


def test_the_scenario_can_narrow_the_plausible_ranges(client, recorded):
    scenario, live, _ = recorded
    obs = body(live.observations_log[0][0])
    narrow = {**scenario, "name": "cstr_narrow", "measurement_ranges": {"Cc": [0.0, obs["y"]["Cc"] / 2]}}
    run_id = advisory_run(client, narrow)
    r = client.post(f"/api/runs/{run_id}/observations", json=obs)
    assert r.status_code == 422 and "the scenario's measurement range" in r.text
    wrong = {**scenario, "name": "cstr_wrong", "measurement_ranges": {"Cx": [0, 1]}}
    r = client.post("/api/scenarios", content=json.dumps(wrong), headers={"content-type": "application/json"})
    assert r.status_code == 422 and ["body", "measurement_ranges", "Cx"] in [p["loc"] for p in r.json()["detail"]]


def test_retracting_an_observation_reruns_the_estimate_from_that_cycle(client, recorded, settings):
    scenario, live, _ = recorded
    run_id = advisory_run(client, scenario)
    for obs, label in live.observations_log:
        assert client.post(f"/api/runs/{run_id}/observations", json=body(obs, label)).status_code == 200
    before = client.get(f"/api/runs/{run_id}/cycles").json()
    r = client.post(f"/api/runs/{run_id}/observations/3/retract", json={"comment": "analyser Cc recalibrating"})
    assert r.status_code == 200, r.text
    assert r.json()["rerun_cycles"] == [3, 6]
    after = client.get(f"/api/runs/{run_id}/cycles").json()

    # What the estimate is without cycle 3's observation: the same plant data, cycle 3 withheld.
    expected = Run(parse_scenario(scenario, base_dir=settings.scenarios_dir), external=True)
    records = [
        expected.withhold(obs.u, "x") if k == 3 else expected.step(obs, label)
        for k, (obs, label) in enumerate(live.observations_log, start=1)
    ]
    assert after[:2] == before[:2]  # the cycles before are untouched
    assert [c["cycle"] for c in after] == [1, 2, 3, 4, 5, 6]
    for got, want in zip(after, records, strict=True):
        assert got["belief"] == pytest.approx(want.belief, abs=1e-12)
        assert got["u_next"] == pytest.approx(want.u_next, abs=1e-12)
    assert after[2]["solver"]["status"] == "observation_withheld"
    assert after[2]["solver"]["message"] == "retracted by local: analyser Cc recalibrating"
    assert after[3]["belief"] != before[3]["belief"]  # the later estimate did change
    (entry,) = [e for e in client.get(f"/api/runs/{run_id}/audit").json() if e["action"] == "retract"]
    assert (entry["actor"], entry["cycle"], entry["comment"]) == ("local", 3, "analyser Cc recalibrating")
    again = client.post(f"/api/runs/{run_id}/observations/3/retract", json={"comment": "twice"})
    assert again.status_code == 409
    assert client.post(f"/api/runs/{run_id}/observations/9/retract", json={"comment": "x"}).status_code == 404
