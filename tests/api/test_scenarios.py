"""The scenario list of a deployment without the reference data: the as_coded scenarios say what
they need and which setting points at it, instead of appearing broken."""

import pytest

from idopt.api import create_app

from .conftest import LocalClient, make_settings


def listed(client) -> dict[str, dict]:
    return {s["name"]: s for s in client.get("/api/scenarios").json()}


@pytest.fixture
def service(tmp_path):
    def make(reference):
        return LocalClient(create_app(make_settings(tmp_path, reference_dir=reference)))

    return make


def test_without_the_reference_data_as_coded_scenarios_say_what_they_need(service, tmp_path):
    absent = tmp_path / "reference"
    with service(absent) as client:
        scenarios = listed(client)
        assert scenarios["cstr_paper"]["valid"] and scenarios["subsea_paper"]["valid"]
        for name, case in (("cstr_as_coded", "cstr"), ("subsea_as_coded", "subsea")):
            s = scenarios[name]
            assert not s["valid"] and (s["case"], s["method"]) == (case, "as_coded") and s["description"], s
            (problem,) = s["problems"]  # one line for the two files it reads from that folder
            assert problem.startswith("noise.recorded, covariance.file: needs the reference data"), problem
            assert f"no folder {absent}" in problem and "IDOPT_REFERENCE_DIR" in problem and "/reference" in problem
        assert client.post("/api/runs", json={"scenario": "cstr_as_coded"}).status_code == 422


def test_with_the_reference_data_they_are_valid(service, reference):
    with service(reference) as client:
        scenarios = listed(client)
    assert scenarios["cstr_as_coded"]["valid"] and scenarios["subsea_as_coded"]["valid"]
    assert scenarios["cstr_as_coded"]["problems"] == []
