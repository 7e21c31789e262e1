"""The idopt command (cli.py)."""

import json

import pytest

from idopt.cli import main

from .conftest import SCENARIOS, json_strings

SMALL = ["--cycles", "4", "--quiet"]


def test_run_writes_the_documented_json(tmp_path):
    out = tmp_path / "run.json"
    assert (
        main(
            ["run", str(SCENARIOS / "cstr_paper.yaml"), "--algorithm", "ecm", "--seed", "3", "--out", str(out), *SMALL]
        )
        == 0
    )
    data = json.loads(out.read_text())
    assert {"scenario", "algorithm", "method", "seed", "models", "cycles", "shutdown_cycle"} <= set(data)
    assert (data["scenario"], data["algorithm"], data["method"], data["seed"]) == ("cstr_paper", "ecm", "paper", 3)
    c = data["cycles"][0]
    assert {"cycle", "u_applied", "y_measured", "belief", "identified", "u_next", "phi", "solver", "alarms"} <= set(c)
    assert set(c["solver"]) >= {"status", "seconds"} and c["solver"]["seconds"] > 0
    assert set(c["belief"]) == set(data["models"]) and len(data["cycles"]) == 4


def test_same_seed_gives_a_byte_identical_file(tmp_path):
    files = []
    for i in range(2):
        files.append(tmp_path / f"{i}.json")
        assert (
            main(
                [
                    "run",
                    "cstr_paper",
                    "--algorithm",
                    "jsdr",
                    "--seed",
                    "7",
                    "--no-timings",
                    "--out",
                    str(files[-1]),
                    *SMALL,
                ]
            )
            == 0
        )
    assert files[0].read_bytes() == files[1].read_bytes()


def test_invalid_scenario_exits_2_and_names_the_field(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ncase: cstr\ncycles: -3\n")
    assert main(["validate", str(bad)]) == 2
    assert main(["run", str(bad), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "cycles" in err and "bad.yaml" in err
    assert not (tmp_path / "x.json").exists()  # nothing ran


def test_validate_shows_the_resolved_scenario(capsys):
    assert main(["validate", "cstr_paper", "--show"]) == 0
    out = capsys.readouterr().out
    assert "js_variational" in out and "OK cstr_paper" in out


def test_replay_round_trip(tmp_path, capsys):
    cov = tmp_path / "cov.json"
    obs = tmp_path / "obs.csv"
    run_json, replay_json = tmp_path / "run.json", tmp_path / "replay.json"
    from idopt import Run, load_scenario
    from idopt.estimator.likelihood import observation_order

    r = Run(load_scenario("cstr_paper"), seed=2)
    cov.write_text(
        json.dumps({"order": observation_order(r.outputs, r.inputs), "matrix": r.observation_model.covariance.tolist()})
    )
    scenario = tmp_path / "s.yaml"
    scenario.write_text(f"name: s\ncase: cstr\nalgorithm: baseline\ncovariance: {{file: {cov}}}\n")
    assert (
        main(["run", str(scenario), "--seed", "2", "--out", str(run_json), "--observations-out", str(obs), *SMALL]) == 0
    )
    assert obs.read_text().splitlines()[0].startswith("cycle,u:F1,y:Cb,y:Cc,y:Cd,dydu:Cb:F1")
    assert main(["replay", str(scenario), "--observations", str(obs), "--out", str(replay_json), "--quiet"]) == 0
    live, replay = (json.loads(p.read_text())["cycles"] for p in (run_json, replay_json))
    assert [c["u_next"]["F1"] for c in replay] == pytest.approx([c["u_next"]["F1"] for c in live])


def test_replay_rejects_a_bad_csv(tmp_path, capsys):
    csv = tmp_path / "obs.csv"
    csv.write_text("cycle,u:F1,y:Cb\n1,5,0.1\n")
    assert main(["replay", str(SCENARIOS / "cstr_paper.yaml"), "--observations", str(csv)]) == 2
    assert "missing columns" in capsys.readouterr().err


def test_study_sweep_writes_a_report_per_value(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\ncase: cstr\ncycles: 6\ncovariance: {estimate: {observations: 30}}\n")
    out = tmp_path / "study"
    assert (
        main(
            [
                "study",
                str(scenario),
                "--algorithms",
                "baseline",
                "--seeds",
                "2",
                "--workers",
                "1",
                "--sweep",
                "filters.k_u=0.25,0.5",
                "--out",
                str(out),
                "--metrics",
                "mean_economic_gap",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "baseline filters.k_u=0.25" in printed and "baseline filters.k_u=0.5" in printed
    for value in ("0.25", "0.5"):
        folder = out / f"filters.k_u={value}"
        assert (folder / "report.html").is_file() and len((folder / "metrics.csv").read_text().splitlines()) == 3
    assert len((out / "metrics.csv").read_text().splitlines()) == 5


@pytest.mark.parametrize(("scenario", "algorithm"), [("cstr_paper", "jsdr"), ("subsea_paper", "baseline")])
def test_score_of_a_run_file_equals_the_live_metrics(tmp_path, capsys, scenario, algorithm):
    """`idopt score` re-scores a stored run file to the metrics a study computes from the live run."""
    from idopt import Run, load_scenario
    from idopt.study.metrics import run_metrics
    from tests.conftest import assert_same_metrics

    out = tmp_path / "run.json"
    assert (
        main(["run", scenario, "--algorithm", algorithm, "--seed", "2", "--cycles", "6", "--quiet", "--out", str(out)])
        == 0
    )
    capsys.readouterr()
    assert main(["score", str(out), "--json"]) == 0
    scored = json.loads(capsys.readouterr().out)[0]["metrics"]
    live = run_metrics(Run(load_scenario(scenario), algorithm=algorithm, seed=2, cycles=6).run())
    assert_same_metrics(live, scored, "idopt score")


def test_every_run_file_a_test_writes_is_rescored_and_a_changed_file_is_caught(tmp_path, capsys):
    """The suite-wide check (tests/conftest._every_run_file_rescores) runs on each run file a test
    writes, and fails where the file does not give the live run's metrics."""
    from idopt.engine.output import read_result
    from tests.conftest import RESCORED, assert_rescores

    out = tmp_path / "run.json"
    assert main(["run", "cstr_paper", "--algorithm", "ecm", "--cycles", "4", "--quiet", "--out", str(out)]) == 0
    assert RESCORED[-1] == out  # the check ran on it, against the live run, and passed
    live = read_result(out)  # that run, as the check found it in the file
    data = json.loads(out.read_text())
    data["cycles"][2]["economic_gap"] += 1e-3  # the economics of one cycle, changed
    out.write_text(json.dumps(data))
    with pytest.raises(AssertionError, match="economic_gap"):
        assert_rescores(out, live)


def test_score_refuses_a_file_that_is_not_a_run(tmp_path, capsys):
    bad = tmp_path / "x.json"
    bad.write_text('{"cycles": 3}')
    assert main(["score", str(bad)]) == 2
    assert "not a run file" in capsys.readouterr().err


def test_set_changes_a_field_and_the_run_file_holds_the_resolved_scenario(tmp_path):
    first, second, resolved = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "resolved.json"
    assert (
        main(
            [
                "run",
                "cstr_paper",
                "--algorithm",
                "jsdr",
                "--seed",
                "4",
                "--set",
                "cycles=3",
                "--set",
                "jsdr.alpha=0.3",
                "--set",
                "filters.k_u=0.5",
                "--no-timings",
                "--out",
                str(first),
                "--quiet",
            ]
        )
        == 0
    )
    data = json.loads(first.read_text())
    sc = data["resolved_scenario"]
    assert len(data["cycles"]) == sc["cycles"] == 3 and (sc["algorithm"], sc["seed"]) == ("jsdr", 4)
    assert sc["jsdr"]["alpha"]["values"] == [0.3] and sc["jsdr"]["alpha"]["strata"] == 0
    assert sc["filters"]["k_u"] == 0.5 and sc["nlp_start"] == "model_states"
    assert all([a["alpha"] for a in c["policy"]["alphas"]] == [0.3] for c in data["cycles"])
    # the file says exactly what produced it: running its scenario gives the same file
    resolved.write_text(json.dumps(sc))
    assert main(["run", str(resolved), "--no-timings", "--out", str(second), "--quiet"]) == 0
    assert second.read_bytes() == first.read_bytes()


def test_the_run_file_names_reference_files_wherever_the_reference_folder_is(tmp_path, reference):
    """A run file is read on other machines: its scenario names the recorded noise and the
    covariance as ``reference:<path>``, never by this machine's absolute path, and still repeats."""
    first, second, resolved = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "resolved.json"
    args = ["run", "cstr_as_coded", "--set", "cycles=2", "--no-timings", "--quiet"]
    assert main([*args, "--out", str(first)]) == 0
    sc = json.loads(first.read_text())["resolved_scenario"]
    assert sc["noise"]["recorded"] == "reference:noise/cstr_recorded.json"
    assert sc["covariance"]["file"].startswith("reference:")
    assert [s for s in json_strings(sc) if s.startswith(str(reference.resolve()))] == []
    resolved.write_text(json.dumps(sc))
    assert main(["run", str(resolved), "--no-timings", "--out", str(second), "--quiet"]) == 0
    assert second.read_bytes() == first.read_bytes()


def test_a_bad_set_exits_2_and_names_the_field(tmp_path, capsys):
    out = tmp_path / "x.json"
    assert main(["run", "cstr_paper", "--set", "jsdr.alpha=1.5", "--set", "cycles=-1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "jsdr.alpha.values.0" in err and "cycles" in err and "--set" in err
    assert main(["run", "cstr_paper", "--set", "cycles", "--out", str(out)]) == 2
    assert "expected FIELD=VALUE" in capsys.readouterr().err
    assert not out.exists()


def test_study_takes_set_before_the_sweep(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\ncase: cstr\ncycles: 6\ncovariance: {estimate: {observations: 30}}\n")
    out = tmp_path / "study"
    assert (
        main(
            [
                "study",
                str(scenario),
                "--algorithms",
                "baseline",
                "--seeds",
                "1",
                "--workers",
                "1",
                "--set",
                "cycles=2",
                "--sweep",
                "filters.k_u=0.25,0.5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]
    assert len(rows) == 2 and all(r["trajectory"]["cycle"] == [1, 2] for r in rows)


def test_score_of_several_runs_gives_their_common_window_economics(tmp_path, capsys, monkeypatch):
    """`idopt score a.json b.json`: a seed's runs are compared over the cycles all of them operated
    (as a study does); a run of another seed is its own window."""
    files = {}
    for name, seed, cycles in (("a", 2, 3), ("b", 2, 5), ("c", 3, 4)):
        files[name] = tmp_path / f"{name}.json"
        args = ["run", "cstr_paper", "--algorithm", "ecm", "--seed", str(seed), "--cycles", str(cycles), "--quiet"]
        assert main([*args, "--out", str(files[name])]) == 0
    capsys.readouterr()
    assert main(["score", *(str(f) for f in files.values()), "--json"]) == 0
    scored = {r["file"]: r["metrics"] for r in json.loads(capsys.readouterr().out)}
    a, b, c = (scored[str(files[n])] for n in "abc")
    gaps_b = [cycle["economic_gap"] for cycle in json.loads(files["b"].read_text())["cycles"]]
    assert len(gaps_b) == 5 and a["common_window_cycles"] == b["common_window_cycles"] == 3
    assert b["common_window_economic_gap"] == pytest.approx(sum(gaps_b[:3]) / 3, rel=1e-12)
    assert b["common_window_economic_gap"] != pytest.approx(b["mean_economic_gap"], rel=1e-6)
    assert a["common_window_economic_gap"] == pytest.approx(a["mean_economic_gap"], rel=1e-12)
    assert c["common_window_cycles"] == 4
    assert c["common_window_economic_gap"] == pytest.approx(c["mean_economic_gap"], rel=1e-12)
    monkeypatch.setenv("COLUMNS", "200")  # the table: one row per metric, one column per file
    assert main(["score", str(files["a"]), str(files["b"])]) == 0
    table = capsys.readouterr().out
    assert "common_window_economic_gap" in table and f"{b['common_window_economic_gap']:.4g}" in table


def test_study_rescore_rewrites_the_outputs_from_the_stored_runs_only(tmp_path, capsys):
    """--rescore runs nothing: the outputs come from the stored rows (whatever code stored them);
    a missing run is a clear error."""
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: s\ncase: cstr\ncycles: 2\ncovariance: {estimate: {observations: 30}}\n")
    out = tmp_path / "study"
    study = ["study", str(scenario), "--algorithms", "baseline", "--seeds", "2", "--workers", "1", "--out", str(out)]
    assert main(study) == 0
    runs = sorted((out / "runs").glob("*.json"))
    assert len(runs) == 2
    row = json.loads(runs[0].read_text())
    row["fingerprint"] = "stored-by-older-code"
    row["metrics"]["fraction_correct"] = 0.123456
    runs[0].write_text(json.dumps(row))
    stamps = [p.stat().st_mtime_ns for p in runs]
    capsys.readouterr()
    assert main([*study, "--rescore"]) == 0
    assert "0 run now, 2 already stored" in capsys.readouterr().out
    assert [p.stat().st_mtime_ns for p in runs] == stamps
    assert "0.123456" in (out / "metrics.csv").read_text()
    assert "--rescore" in (out / "report.html").read_text()  # the report names the command that made it
    runs[1].unlink()
    assert main([*study, "--rescore"]) == 2
    assert "not stored" in capsys.readouterr().err and "0.123456" in (out / "metrics.csv").read_text()
