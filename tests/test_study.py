"""Monte Carlo studies (study/): metrics, determinism, resume, Dask, report."""

import json
import math
import re

import pytest

from idopt.engine.record import CycleRecord, RunResult, RunSummary
from idopt.study import Study, Sweep
from idopt.study.metrics import TIMING_METRICS, mean_ci, run_metrics, state_changes

from .conftest import SCENARIOS

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]  # multi-seed studies
ALGS = ["baseline", "ecm", "jsdr"]


def deterministic(rows):
    return [(r["key"], {k: v for k, v in r["metrics"].items() if k not in TIMING_METRICS}) for r in rows]


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("sc") / "short.yaml"
    path.write_text("name: short\ncase: cstr\ncycles: 12\n")
    return path


def test_cstr_study_report_has_every_metric_and_repeats(tmp_path):
    first = Study(SCENARIOS / "cstr_paper.yaml", ALGS, [1, 2, 3], tmp_path / "a")
    rows = first.run(workers=2)
    assert len(rows) == 9 and [r["seed"] for r in rows[:3]] == [1, 2, 3]
    expected = {
        "fraction_correct",
        "fraction_correct_after_settle",
        "label_false_identifications",
        "held_from_cycle",
        "mean_economic_gap",
        "solver_failures",
        "seconds_per_cycle",
    }
    assert all(expected <= set(r["metrics"]) for r in rows)
    again = Study(SCENARIOS / "cstr_paper.yaml", ALGS, [1, 2, 3], tmp_path / "b").run(workers=2)
    assert deterministic(again) == deterministic(rows)

    from idopt.study import write_outputs

    summary = write_outputs(tmp_path / "a", "t", "idopt study cstr_paper", rows)
    assert set(summary) == set(ALGS)
    html = (tmp_path / "a" / "report.html").read_text()
    assert "<script" in html and not re.search(r"<script[^>]*\ssrc=", html)  # self-contained: no fetched scripts
    for metric in expected:
        assert metric in html
    csv_lines = (tmp_path / "a" / "metrics.csv").read_text().splitlines()
    assert len(csv_lines) == 10 and csv_lines[0].startswith("group,algorithm,seed,sweep_value")
    # Paired comparisons of every pair of algorithms, and held_from_cycle as a Kaplan-Meier median.
    md = (tmp_path / "a" / "summary.md").read_text()
    assert "## Paired comparisons (b − a per seed)" in md and "## Time to an event (Kaplan-Meier)" in md
    assert "| held_from_cycle | baseline | ecm |" in md and "| fraction_correct | ecm | jsdr |" in md
    assert "Paired comparisons" in html and "Kaplan-Meier" in html
    stored = json.loads((tmp_path / "a" / "summary.json").read_text())
    held = stored["groups"]["ecm"]["held_from_cycle"]
    assert {"km_median", "events", "at_risk"} <= set(held) and held["at_risk"] == 3


def test_interrupted_study_resumes_without_redoing(short_scenario, tmp_path):
    out = tmp_path / "s"
    Study(short_scenario, ["baseline"], [1, 2], out).run()
    stored = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    calls = []
    rows = Study(short_scenario, ["baseline"], [1, 2, 3], out).run(progress=lambda r, reused: calls.append(reused))
    assert sorted(calls) == [False, True, True]
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir() if p.name in stored} == stored
    assert len(rows) == 3


def test_dask_cluster_gives_the_same_metrics(short_scenario, tmp_path):
    distributed = pytest.importorskip("distributed")
    local = Study(short_scenario, ALGS, [1, 2], tmp_path / "local").run(workers=2)
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl,
        distributed.Client(cl) as client,
    ):
        remote = Study(short_scenario, ALGS, [1, 2], tmp_path / "dask").run(scheduler=client)
    assert deterministic(remote) == deterministic(local)


def test_sweep_makes_one_group_per_value(short_scenario, tmp_path):
    sweep = Sweep.parse("jsdr.alpha.values=[0.05,0.95],[0.5,0.95]")
    assert sweep.values == ([0.05, 0.95], [0.5, 0.95])
    rows = Study(short_scenario, ["jsdr"], [1], tmp_path, sweep=sweep).run()
    assert [r["group"] for r in rows] == ["jsdr jsdr.alpha.values=[0.05, 0.95]", "jsdr jsdr.alpha.values=[0.5, 0.95]"]


def test_metrics_of_a_degrading_plant():
    cycles = [
        CycleRecord(
            cycle=k,
            plant_cycle=k,
            plant_state="running",
            true_state=t,
            identified=i,
            u_applied={},
            u_next={},
            solver={"status": "ok"},
        )
        for k, (t, i) in enumerate([("H", "H"), ("H->D1", "H"), ("H->D1", "D1"), ("D1", "D2"), ("D1", "D1")], start=1)
    ]
    summary = RunSummary(
        phases=[],
        cycles=5,
        operating_cycles=5,
        mean_economic_gap=None,
        total_economic_gap=None,
        objective_unit="-",
        total_production=None,
        production_unit=None,
        solver_failures=0,
        alarms_raised={},
    )
    result = RunResult(
        scenario="t",
        case="subsea",
        algorithm="ecm",
        method="paper",
        seed=1,
        models=["H", "D1", "D2"],
        inputs=[],
        outputs=[],
        cycles=cycles,
        shutdown_model="D2",
        summary=summary,
    )
    assert state_changes(cycles) == [("D1", 2)]
    m = run_metrics(result, settle=0)
    assert m["label_delay_D1"] == 1 and m["label_false_identifications"] == 1
    assert m["label_fraction_correct"] == pytest.approx(2 / 3) and m["held_from_cycle"] == 5
    assert m["label_false_shutdown"] == 0.0 and math.isnan(m["shutdown_cycle"])


def test_mean_ci_ignores_absent_events():
    s = mean_ci([1.0, 2.0, 3.0, math.nan])
    assert s["n"] == 3 and s["of"] == 4 and s["mean"] == 2.0
    assert s["ci95"] == pytest.approx(4.303 * 1 / math.sqrt(3), rel=1e-3)
    json.dumps(s)
