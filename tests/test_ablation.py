"""The ablation walk (study/ablation.py), the options it and the sensitivity tables rely on, and
the plant-judged metrics."""

import math

import numpy as np
import pytest

from idopt.cases.cstr import MODEL_TABLES, CstrParameters
from idopt.engine import Run
from idopt.scenario import load_scenario, parse_scenario
from idopt.study.ablation import STEPS, Ablation, endpoints, recorded_streams, unwalked_fields, walk
from idopt.study.ablation_report import ablation_markdown, confound_markdown, write_ablation
from idopt.study.metrics import run_metrics

from .conftest import json_strings


@pytest.mark.parametrize("case", ["cstr", "subsea"])
def test_the_walk_ends_at_the_paper_scenario(case, reference):
    assert unwalked_fields(case) == []  # every field of the paper scenario, no more, no less
    steps = walk(case)
    start, _ = endpoints(case)
    assert steps[0][1] == start and len(steps) == len(STEPS[case]) + 1
    for i, (step, data) in enumerate(steps[1:], start=1):
        parse_scenario(data, f"step {step.key}", ".")  # every intermediate scenario is valid
        changed = [k for k in data if data[k] != steps[i - 1][1][k]]
        top = {f.split(".")[0] for f in step.fields}
        assert set(changed) <= top, f"step {step.key} changed {changed}"


def test_the_ablation_runs_each_step_for_the_algorithms_it_can_change(reference, tmp_path):
    tasks = Ablation("subsea", ["baseline", "ecm", "jsdr"], [1, 2], tmp_path).tasks()
    groups = {t.group for t in tasks}
    assert "baseline | total_modifier" in groups and "ecm | total_modifier" not in groups
    assert "baseline | belief" not in groups and "jsdr | alpha" in groups
    # the confound: each algorithm under the settings of the paper's ECM run and on both streams
    for alg in ("baseline", "ecm", "jsdr"):
        assert f"{alg} | ecm_run_settings | recorded subsea_recorded" in groups
        assert f"{alg} | ecm_run_settings | recorded subsea_jsdr_recorded" in groups
    # under the JSDR runs' settings (= the as-coded start) only the streams the walk does not run
    assert {
        "baseline | jsdr_run_settings | recorded subsea_jsdr_recorded",
        "ecm | jsdr_run_settings | recorded subsea_jsdr_recorded",
        "jsdr | jsdr_run_settings | recorded subsea_recorded",
    } == {g for g in groups if "jsdr_run_settings" in g}
    ecm_run = next(t for t in tasks if t.group == "ecm | ecm_run_settings | recorded subsea_recorded")
    assert ecm_run.scenario["noise"]["sigma"] == 0.005 and ecm_run.scenario["filters"]["k_eps"] == 1.0
    # seeded tasks carry no recorded stream; the as-coded JSDR is the recorded alpha = 0.95 run
    seeded = [t for t in tasks if t.sweep_value["stream"] == "seeds"]
    assert all(t.scenario["noise"]["recorded"] is None for t in seeded)
    jsdr0 = next(t for t in tasks if t.group == "jsdr | as_coded | recorded")
    assert jsdr0.scenario["jsdr"]["alpha"]["values"] == [0.95] and jsdr0.scenario["noise"]["recorded"].endswith(
        "subsea_jsdr_recorded.json"
    )
    assert next(t for t in tasks if t.group == "jsdr | alpha").scenario["jsdr"]["alpha"]["values"] == [0.05, 0.95]


def test_cstr_model_table_option():
    assert CstrParameters().model_table == "code" and CstrParameters().models["M12"].k2 == 1.5
    t1 = CstrParameters(model_table="paper_table1")
    assert t1.models["M12"].k2 == 1.2 and t1.models["M21"].k3 == 0.25 and t1.models["M31"].k1 == 0.13
    assert set(MODEL_TABLES["code"]) == set(MODEL_TABLES["paper_table1"])
    explicit = CstrParameters(model_table="paper_table1", models={"M13": {"family": 1, "k1": 0.75, "k2": 1.5}})
    assert list(explicit.models) == ["M13"]  # an explicit model set wins
    sc = load_scenario("cstr_paper", [("plant.model_table", "paper_table1")])
    assert sc.plant.models["M22"].k4 == 0.2


@pytest.mark.slow
def test_exact_covariance_is_the_noise_models_own():
    sc = load_scenario("cstr_paper", [("covariance", {"exact": True}), ("cycles", 1)])
    run = Run(sc, algorithm="ecm", seed=1)
    cov = run.observation_model.covariance
    sigma, h = 0.02, 0.75
    # additive noise: var y = sigma^2, var dy/du = 2 sigma^2 / (2h)^2, independent draws: diagonal
    assert np.allclose(np.diag(cov), [sigma**2] * 3 + [2 * sigma**2 / (2 * h) ** 2] * 3)
    assert np.allclose(cov - np.diag(np.diag(cov)), 0)
    est = Run(load_scenario("cstr_paper", [("cycles", 1)]), algorithm="ecm", seed=1)
    # 100 samples: the estimate's variances within sampling error (chi-square, 99 dof: +-40 %)
    assert np.allclose(np.diag(est.observation_model.covariance), np.diag(cov), rtol=0.4)


@pytest.mark.slow
def test_premature_shutdown_is_judged_by_the_plant(reference):
    # The recorded as-coded baseline shuts down at 160, when the as-run plant is far beyond D2 (weight 2.3).
    result = Run(load_scenario("subsea_as_coded"), algorithm="baseline").run()
    m = run_metrics(result)
    assert m["shutdown_cycle"] == 160
    assert m["shutdown_plant_weight"] == pytest.approx(2.033333 + (3.666667 - 2.033333) * 9 / 49, rel=1e-4)
    assert m["premature_shutdown"] == 0.0 and m["label_false_shutdown"] == 1.0  # the label-based one says false
    assert m["last_operating_cycle"] == 160 and m["followup_D2"] == 160 - 151
    assert not math.isnan(m["label_delay_D2"])


def _recorded(alg: str, group: str, setting: str, stream: str, shutdown: float) -> dict:
    return {
        "group": group,
        "algorithm": alg,
        "seed": 1,
        "sweep_value": {"key": group.split(" | ")[1], "setting": setting, "stream": stream},
        "metrics": {"shutdown_cycle": shutdown, "label_delay_D1": 20.0, "label_delay_D2": 50.0},
    }


def _recorded_only_walk() -> dict:
    return {
        "case": "subsea",
        "seeds": [],
        "steps": [
            {"index": 0, "key": "as_coded", "decision": "-", "label": "as_coded"},
            {"index": 1, "key": "noise", "decision": "13", "label": "noise"},
        ],
        "settings": [
            {"key": "jsdr_run_settings", "label": "JSDR runs' settings"},
            {"key": "ecm_run_settings", "label": "ECM run's settings"},
        ],
        "streams": {"ecm": "/x/subsea_recorded.json"},
    }


def _recorded_only_rows() -> list[dict]:
    return [
        _recorded("ecm", "ecm | as_coded | recorded", "walk", "recorded", 160.0),
        _recorded("ecm", "ecm | noise | recorded", "walk", "recorded", 188.0),
        _recorded(
            "ecm",
            "ecm | jsdr_run_settings | recorded subsea_jsdr_recorded",
            "jsdr_run_settings",
            "recorded subsea_jsdr_recorded",
            211.0,
        ),
        _recorded(
            "ecm",
            "ecm | ecm_run_settings | recorded subsea_recorded",
            "ecm_run_settings",
            "recorded subsea_recorded",
            160.0,
        ),
    ]


def test_an_ablation_on_the_recorded_streams_only_has_no_seeded_columns():
    walk, rows = _recorded_only_walk(), _recorded_only_rows()
    table = ablation_markdown(rows, walk)
    assert table.splitlines()[0] == "| algorithm | step (method.md #) | recorded stream |"
    assert "| ecm | noise (13): noise | shutdown 188, D1 +20, D2 +50 |" in table
    confound = confound_markdown(rows, walk)
    assert "seeds 1-" not in confound
    assert "| JSDR runs' settings | recorded stream subsea_jsdr_recorded | shutdown 211, D1 +20, D2 +50 |" in confound
    assert "| JSDR runs' settings | recorded stream subsea_recorded | shutdown 160," in confound  # the walk's start


def test_the_written_walk_names_no_absolute_path(tmp_path):
    """walk.json is committed (docs/results/): a recorded stream is named as in a scenario
    (``reference:<path>``, wherever the reference folder is), any other file relative to the output."""
    import json
    from pathlib import Path

    from idopt.scenario.loader import reference_dir

    other = tmp_path / "noise" / "my_stream.json"
    walk = {**_recorded_only_walk(), "streams": {**recorded_streams("subsea"), "baseline": str(other)}}
    out = tmp_path / "results" / "ablation_subsea"
    write_ablation(out, _recorded_only_rows(), walk, "idopt ablate subsea")
    written = json.loads((out / "walk.json").read_text())
    assert not [s for s in json_strings(written) if Path(s).is_absolute() or str(tmp_path) in s]
    assert written["streams"]["ecm"] == "reference:noise/subsea_recorded.json"
    assert written["streams"]["jsdr"] == "reference:noise/subsea_jsdr_recorded.json"
    assert Path(reference_dir()).resolve() / "noise/subsea_recorded.json" == Path(recorded_streams("subsea")["ecm"])
    assert written["streams"]["baseline"] == "../../noise/my_stream.json"
    assert (out / written["streams"]["baseline"]).resolve() == other.resolve()
    assert walk["streams"]["ecm"].startswith("/")  # the caller's walk (the runs' own paths) is left as it was
