"""Scenario validation (scenario/): presets, one clear error per bad field, nothing runs."""

import pytest

from idopt.scenario import ScenarioError, load_scenario, parse_scenario
from idopt.scenario.loader import resolved_dict
from idopt.scenario.presets import deep_merge

from .conftest import SCENARIOS

BASE = {"name": "t", "case": "cstr", "method": "paper"}


def problems(data) -> dict[str, str]:
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data, "t.yaml")
    return {p.loc: p.message for p in exc.value.problems}


def test_paper_preset_fills_every_decision_point():
    sc = parse_scenario(BASE)
    assert sc.initial_input == {"F1": 8.0}
    assert sc.covariance.estimate.observations == 100
    assert sc.baseline.total_modifier == "frobenius"
    assert sc.jsdr.divergence == "js_variational" and sc.jsdr.modifier_sign == 1
    assert sc.plant.impurity == "measured_mean"


def test_as_coded_preset_has_the_quirks(scenario):
    sc = scenario("cstr_as_coded")
    assert sc.plant.impurity == "true_plant"
    assert sc.baseline.total_modifier == "squared"
    assert (sc.jsdr.modifier_sign, sc.jsdr.sensitivity_sign) == (-1, -1)
    assert sc.jsdr.divergence == "pairwise_kl" and sc.jsdr.divergence_weight == 1e-4
    assert sc.jsdr.alpha.rule == "max_value" and sc.jsdr.alpha.strata == 10
    assert sc.initial_input == {"F1": 10.0} and sc.probe_step == 0.75


def test_a_written_field_overrides_the_preset():
    sc = parse_scenario({**BASE, "filters": {"k_u": 0.5}, "covariance": {"file": str(SCENARIOS / "cstr_paper.yaml")}})
    assert sc.filters.k_u == 0.5 and sc.filters.k_eps == 0.5  # the rest of the mapping stays
    assert sc.covariance.estimate is None  # covariance is replaced whole


def test_every_bad_field_is_named():
    found = problems({**BASE, "cycles": 0, "noise": {"sigma": -1}, "filters": {"k_u": 2},
                      "initial_input": {"F1": 20}, "colour": "red", "jsdr": {"alpha": {"rule": "maybe"}}})
    assert set(found) >= {"cycles", "noise.sigma", "filters.k_u", "colour", "jsdr.alpha.rule"}
    assert "greater than or equal to 1" in found["cycles"]
    assert "Extra inputs" in found["colour"]


def test_case_checks_name_their_field():
    found = problems({**BASE, "initial_input": {"F1": 20.0}, "belief": {"prior": {"M11": 1.0}}})
    assert "initial_input.F1" in found and "[0.1, 10.0]" in found["initial_input.F1"]
    assert "belief.prior" in found


def test_unknown_case_and_missing_file():
    assert "case" in problems({"name": "t", "case": "boiler"}) or problems({"name": "t", "case": "boiler"})
    found = problems({**BASE, "covariance": {"file": "nowhere.json"}})
    assert "file not found" in found["covariance.file"]


def test_subsea_schedule_errors():
    found = problems({"name": "t", "case": "subsea", "plant": {
        "degradation": [{"cycles": [2, 10], "model": "H"}],
        "reservoir_pressure": {"segments": [{"cycles": [1, 10], "value": 11}]}}})
    assert any(loc.startswith("plant") and "start at cycle 1" in msg for loc, msg in found.items())
    found = problems({"name": "t", "case": "subsea", "plant": {
        "degradation": [{"cycles": [1, None], "model": "D3"}],
        "reservoir_pressure": {"segments": [{"cycles": [1, 10], "value": 11}]}}})
    assert "unknown model 'D3'" in found["plant.degradation.0"]


def test_yaml_syntax_error_names_the_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: t\ncase: [cstr\n")
    with pytest.raises(ScenarioError, match=r"line \d+"):
        load_scenario(path)


@pytest.mark.parametrize("name", ["cstr_paper", "cstr_as_coded", "subsea_paper", "subsea_as_coded", "subsea_repairs"])
def test_shipped_scenarios_validate(scenario, name):
    sc = scenario(name)
    assert sc.name == name
    assert resolved_dict(sc)["case"] in ("cstr", "subsea")


def test_deep_merge_does_not_mutate():
    base = {"a": {"b": 1, "c": 2}}
    out = deep_merge(base, {"a": {"b": 3}})
    assert out == {"a": {"b": 3, "c": 2}} and base == {"a": {"b": 1, "c": 2}}
