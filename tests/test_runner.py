"""Study tasks (study/runner.py): sweep values as YAML (lists and mappings), and which algorithms a
sweep changes (a field of JSDR's section leaves ECM and the baseline as one reference group)."""

from __future__ import annotations

import pytest

from idopt.study import Study, Sweep
from idopt.study.runner import split_top_level


def test_a_sweep_takes_numbers_lists_and_mappings():
    sweep = Sweep.parse("jsdr.alpha=0.05,{rule: value_of_information, horizon: 20},[0.05, 0.95]")
    assert sweep.path == "jsdr.alpha" and sweep.section == "jsdr"
    assert sweep.values == (0.05, {"rule": "value_of_information", "horizon": 20}, [0.05, 0.95])
    assert split_top_level("a,[b,c],{d: [e, f]},g") == ["a", "[b,c]", "{d: [e, f]}", "g"]


@pytest.mark.parametrize("text", ["jsdr.alpha", "=1,2", "jsdr.alpha=", "jsdr.alpha={rule: [}"])
def test_a_bad_sweep_is_a_clear_error(text):
    with pytest.raises(ValueError, match="sweep"):
        Sweep.parse(text)


def test_a_jsdr_sweep_runs_ecm_and_the_baseline_once_as_the_reference(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\ncase: cstr\ncycles: 4\n")
    sweep = Sweep.parse("jsdr.alpha=0,0.5,0.95")
    study = Study(scenario, ["baseline", "ecm", "jsdr"], [1, 2], tmp_path / "out", sweep=sweep)
    groups = [(t.group, t.seed, t.sweep_value) for t in study.tasks()]
    assert groups[:4] == [("baseline", 1, None), ("baseline", 2, None), ("ecm", 1, None), ("ecm", 2, None)]
    assert [g for g, _, _ in groups[4:]] == [f"jsdr jsdr.alpha={v}" for v in ("0", "0.5", "0.95") for _ in (1, 2)]
    assert study.swept("jsdr") and not study.swept("ecm")
    # A field outside the policies' sections changes every algorithm's runs.
    other = Study(scenario, ["ecm", "jsdr"], [1], tmp_path / "o", sweep=Sweep.parse("filters.k_u=0.25,0.5"))
    assert len(other.tasks()) == 4 and other.swept("ecm")


def test_a_bad_sweep_value_fails_before_any_run(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\ncase: cstr\ncycles: 4\n")
    study = Study(scenario, ["jsdr"], [1], tmp_path / "out", sweep=Sweep.parse("jsdr.alpha=2"))
    with pytest.raises(ValueError, match="alpha"):
        study.tasks()
    assert not (tmp_path / "out" / "runs").exists()
