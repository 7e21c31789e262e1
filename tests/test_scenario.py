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


def test_the_methods_start_and_couple_the_jsdr_nlp_differently(scenario):
    paper, coded = parse_scenario(BASE), scenario("subsea_as_coded")
    assert (paper.nlp_start, paper.jsdr.inputs) == ("model_states", "shared")
    assert (coded.nlp_start, coded.jsdr.inputs) == ("plant_state", "per_model")


@pytest.mark.parametrize(("method", "band"), [("paper", []), ("as_coded", [0.0, 1.0])])
def test_a_number_for_the_alpha_set_is_a_fixed_alpha(method, band):
    sc = parse_scenario({**BASE, "method": method, "jsdr": {"alpha": 0.95}})
    a = sc.jsdr.alpha
    assert (a.values, a.strata, a.draws, a.band_only) == ([0.95], 0, None, band)
    assert a.rule == ("min_value" if method == "paper" else "max_value")  # the method's rule stays
    assert parse_scenario({**BASE, "jsdr": {"alpha": [0.05, 0.95]}}).jsdr.alpha.values == [0.05, 0.95]
    assert "less than or equal to 1" in problems({**BASE, "jsdr": {"alpha": 1.5}})["jsdr.alpha.values.0"]
    assert "jsdr.alpha" in problems({**BASE, "jsdr": {"alpha": "often"}})


def test_alpha_draws_file_is_checked(tmp_path):
    path = tmp_path / "draws.json"
    path.write_text('{"draws": [[0.1, 0.9], [0.5, 0.5]]}')
    sc = parse_scenario({**BASE, "jsdr": {"alpha": {"strata": 2, "draws": str(path)}}})
    assert sc.jsdr.alpha.draws == str(path.resolve())
    assert (
        "2 draws per cycle, but strata is 3"
        in problems({**BASE, "jsdr": {"alpha": {"strata": 3, "draws": str(path)}}})["jsdr.alpha.draws"]
    )
    path.write_text('{"draws": [[0.1, 1.5]]}')
    assert "[0, 1]" in problems({**BASE, "jsdr": {"alpha": {"strata": 2, "draws": str(path)}}})["jsdr.alpha.draws"]
    path.write_text('{"u": [0.1]}')
    assert "expected" in problems({**BASE, "jsdr": {"alpha": {"strata": 1, "draws": str(path)}}})["jsdr.alpha.draws"]


def test_overrides_are_validated_like_the_file(tmp_path):
    sc = load_scenario("cstr_paper", [("jsdr.alpha", 0.3), ("cycles", 7)])
    assert sc.jsdr.alpha.values == [0.3] and sc.cycles == 7
    with pytest.raises(ScenarioError) as exc:
        load_scenario("cstr_paper", [("cycles", "many"), ("filters.k_u", 3), ("name.first", 1)])
    assert "with --set cycles=" in exc.value.source
    assert {p.loc for p in exc.value.problems} == {"name.first"}  # a path through a value fails first
    with pytest.raises(ScenarioError) as exc:
        load_scenario("cstr_paper", [("cycles", "many"), ("filters.k_u", 3)])
    assert {p.loc for p in exc.value.problems} == {"cycles", "filters.k_u"}


def test_an_assignment_is_a_field_and_a_yaml_value(tmp_path, monkeypatch):
    from idopt.scenario.loader import parse_assignment

    assert parse_assignment("jsdr.alpha=0.95") == ("jsdr.alpha", 0.95)
    assert parse_assignment("jsdr.alpha.values=[0.05, 0.95]") == ("jsdr.alpha.values", [0.05, 0.95])
    assert parse_assignment("shutdown=null") == ("shutdown", None)
    assert parse_assignment("covariance.file=reference:c.json") == ("covariance.file", "reference:c.json")
    (tmp_path / "d.json").write_text("{}")
    monkeypatch.chdir(tmp_path)  # an existing relative file is taken from the current directory
    assert parse_assignment("jsdr.alpha.draws=d.json") == ("jsdr.alpha.draws", str(tmp_path / "d.json"))
    for bad in ("cycles", "=3", "cycles="):
        with pytest.raises(ScenarioError, match="expected FIELD=VALUE"):
            parse_assignment(bad)


def test_a_written_field_overrides_the_preset():
    sc = parse_scenario({**BASE, "filters": {"k_u": 0.5}, "covariance": {"file": str(SCENARIOS / "cstr_paper.yaml")}})
    assert sc.filters.k_u == 0.5 and sc.filters.k_eps == 0.5  # the rest of the mapping stays
    assert sc.covariance.estimate is None  # covariance is replaced whole


def test_every_bad_field_is_named():
    found = problems(
        {
            **BASE,
            "cycles": 0,
            "noise": {"sigma": -1},
            "filters": {"k_u": 2},
            "initial_input": {"F1": 20},
            "colour": "red",
            "jsdr": {"alpha": {"rule": "maybe"}},
        }
    )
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
    found = problems(
        {
            "name": "t",
            "case": "subsea",
            "plant": {
                "degradation": [{"cycles": [2, 10], "model": "H"}],
                "reservoir_pressure": {"segments": [{"cycles": [1, 10], "value": 11}]},
            },
        }
    )
    assert any(loc.startswith("plant") and "start at cycle 1" in msg for loc, msg in found.items())
    found = problems(
        {
            "name": "t",
            "case": "subsea",
            "plant": {
                "degradation": [{"cycles": [1, None], "model": "D3"}],
                "reservoir_pressure": {"segments": [{"cycles": [1, 10], "value": 11}]},
            },
        }
    )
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


def test_confined_data_files_lie_in_the_scenario_scenarios_or_reference_folder(tmp_path):
    """The service's scenarios come from its users: a file they name must lie in the scenario's
    folder, the scenarios folder or the reference folder. A script's own scenario may name any."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    draws = elsewhere / "draws.json"
    draws.write_text('{"draws": [[0.1, 0.9], [0.5, 0.5]]}')
    data = {**BASE, "jsdr": {"alpha": {"strata": 2, "draws": str(draws)}}}
    assert parse_scenario(data).jsdr.alpha.draws == str(draws.resolve())
    with pytest.raises(ScenarioError) as refused:
        parse_scenario(data, base_dir=tmp_path / "scenario", confine=True)
    (problem,) = refused.value.problems
    assert problem.loc == "jsdr.alpha.draws" and "outside them" in problem.message
    assert parse_scenario(data, base_dir=elsewhere, confine=True).jsdr.alpha.draws == str(draws.resolve())
