"""Trade-off curves (study/pareto.py): groups, censored medians, per-seed pairing with ECM, the
non-dominated front and the report's figures, on hand-made study rows."""

from __future__ import annotations

import csv
import math

import pytest

from idopt.study import pareto, statistics
from idopt.study.report import write_outputs

SEEDS = [1, 2, 3, 4]


def row(
    algorithm: str,
    seed: int,
    gap: float,
    frac: float,
    time: float | None = None,
    sweep: object = None,
    path: str = "jsdr.alpha",
) -> dict:
    group = algorithm if sweep is None else f"{algorithm} {path}={sweep}"
    metrics = {
        "mean_economic_gap": gap,
        "fraction_correct": frac,
        "time_to_identify_M1": math.nan if time is None else time,
    }
    trajectory = {
        "cycle": [1, 2],
        "identified": ["M1", "M1"],
        "belief": {"M1": [0.5, 0.9], "M2": [0.5, 0.1]},
        "saturation": [0.4, 0.2],
        "neighbour_kl": [0.5, 2.0],
    }
    return {
        "key": f"{group}-{seed}",
        "group": group,
        "algorithm": algorithm,
        "seed": seed,
        "sweep_value": sweep,
        "models": ["M1", "M2"],
        "metrics": metrics,
        "trajectory": trajectory,
    }


def study_rows() -> list[dict]:
    """ECM; two fixed alphas (0.05 explores: dearer, identifies more); the rule, cheaper than ECM on seed 4."""
    rows = [row("ecm", s, 0.10 + 0.01 * s, 0.70, 5) for s in SEEDS]
    rows += [row("jsdr", s, 0.30 + 0.01 * s, 0.90, 2, sweep=0.05) for s in SEEDS]
    rows += [row("jsdr", s, 0.10 + 0.01 * s, 0.70, 5, sweep=0.95) for s in SEEDS]
    rule = {"rule": "value_of_information", "horizon": 20}
    rows += [
        row("jsdr", s, 0.10 + 0.01 * s + (0.02 if s < 4 else -0.01), 0.75, None if s == 1 else 4, sweep=rule)
        for s in SEEDS
    ]
    return rows


def test_group_labels_name_the_alpha_the_rule_and_other_fields():
    assert pareto.group_label(row("ecm", 1, 0, 0)) == "ecm"
    assert pareto.group_label(row("jsdr", 1, 0, 0, sweep=0.05)) == "alpha=0.05"
    rule = row("jsdr", 1, 0, 0, sweep={"rule": "value_of_information", "horizon": 20})
    assert pareto.group_label(rule) == "value_of_information (horizon=20)"
    assert pareto.group_label(row("baseline", 1, 0, 0, sweep=0.5, path="filters.k_u")) == "baseline k_u=0.5"
    assert pareto.fixed_alpha([row("jsdr", 1, 0, 0, sweep=0.05)]) == 0.05
    assert pareto.fixed_alpha([row("baseline", 1, 0, 0, sweep=0.5, path="filters.k_u")]) is None


def test_the_median_counts_never_reached_runs_as_later_than_any():
    assert pareto.median_not_reached([1, 2, None]) == 2.0  # the censored run is the largest
    assert pareto.median_not_reached([5, math.nan, 1, 3, 2]) == 3.0  # ... above every event
    assert math.isnan(pareto.median_not_reached([1, None]))  # half never reach it: not reached
    assert math.isnan(pareto.median_not_reached([]))


def test_paired_against_ecm_is_the_studies_paired_comparison():
    """One definition of a paired comparison: each entry is statistics.compare (BCa interval,
    Wilcoxon p) over the seeds where both groups are defined."""
    a = [row("ecm", s, 1.0 * s, 0.5, time=s) for s in SEEDS]
    b = [row("jsdr", s, 1.0 * s + (1 if s % 2 else -1), 0.5, time=None if s == 4 else s, sweep=0.5) for s in SEEDS]
    entries = {e["metric"]: e for e in pareto.paired_against_reference(a + b)}
    gap = entries["mean_economic_gap"]
    assert gap == {
        "group": "jsdr jsdr.alpha=0.5",
        "label": "alpha=0.5",
        "metric": "mean_economic_gap",
        **statistics.compare(a, b, "mean_economic_gap").as_dict(),
    }
    assert gap["n"] == 4 and gap["mean_diff"] == 0.0 and (gap["b_higher"], gap["b_lower"], gap["ties"]) == (2, 2, 0)
    assert gap["boot_low"] < 0 < gap["boot_high"] and gap["p_wilcoxon"] > 0.5
    t = entries["time_to_identify_M1"]
    assert t["n"] == 3 and t["of"] == 4 and t["ties"] == 3 and t["boot_low"] == t["boot_high"] == 0.0
    assert t["p_wilcoxon"] == 1.0  # every difference zero


def test_paired_against_ecm_covers_every_other_group():
    entries = pareto.paired_against_reference(study_rows())
    labels = {e["label"] for e in entries}
    assert labels == {"alpha=0.05", "alpha=0.95", "value_of_information (horizon=20)"}
    explore = next(e for e in entries if e["label"] == "alpha=0.05" and e["metric"] == "mean_economic_gap")
    assert explore["mean_diff"] == pytest.approx(0.2) and explore["b_higher"] == 4
    same = next(e for e in entries if e["label"] == "alpha=0.95" and e["metric"] == "fraction_correct")
    assert same["ties"] == 4 and same["mean_diff"] == 0.0
    assert pareto.paired_against_reference([r for r in study_rows() if r["algorithm"] != "ecm"]) == []
    table = pareto.paired_markdown(entries)
    assert table.count("\n") == len(entries) + 2 and "| alpha=0.05 | mean_economic_gap | 0.2 | [0.2, 0.2] |" in table
    assert "| Wilcoxon p |" in table.splitlines()[0] and "| 4 / 0 / 0 (n=4) |" in table


def test_the_front_keeps_only_the_non_dominated_points():
    pts = [(0.1, 0.7), (0.3, 0.9), (0.1, 0.7), (0.2, 0.6), (math.nan, 1.0)]
    assert pareto.front(pts, larger_better=True) == [0, 1, 2]  # (0.2, 0.6) loses to (0.1, 0.7); NaN dropped
    assert pareto.front([(0.1, 5.0), (0.2, 2.0), (0.3, 3.0)], larger_better=False) == [0, 1]


def test_pareto_points_give_means_and_censored_medians():
    points = {p["label"]: p for p in pareto.pareto_points(study_rows())}
    assert points["alpha=0.05"]["alpha"] == 0.05 and points["ecm"]["alpha"] is None
    gap, half = points["ecm"]["mean_economic_gap"]
    assert gap == pytest.approx(0.125) and half > 0
    assert points["value_of_information (horizon=20)"]["time_to_identify_M1"] == (4.0, 3)  # 3 of 4 held
    assert points["alpha=0.05"]["fraction_correct"][0] == pytest.approx(0.9)


def test_the_report_draws_the_trade_off_and_writes_the_pairing(tmp_path):
    rows = study_rows()
    figs = pareto.trade_off_figures(rows)
    titles = [f.layout.title.text for f in figs]
    assert len(figs) == 3 and "Paired with ECM over 4 seeds" in titles[1] and "Saturation" in titles[2]
    alpha_line = next(t for t in figs[0].data if t.name == "fixed alpha")
    assert list(alpha_line.text) == ["0.05", "0.95"]  # joined in alpha order
    write_outputs(tmp_path, "t", "idopt study", rows)
    assert "alpha=0.05" in (tmp_path / "paired.md").read_text()
    csv_lines = (tmp_path / "pareto.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and csv_lines[0].startswith("group,label,alpha,mean_economic_gap")
    assert "Each group minus ECM" in (tmp_path / "report.html").read_text()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_documented_trade_off_pipeline_runs_end_to_end(tmp_path):
    """docs/scripts/tradeoff.py, the command behind docs/exploration.md, on one seed and a few cycles."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs" / "scripts" / "tradeoff.py"
    spec = importlib.util.spec_from_file_location("tradeoff", path)
    tradeoff = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tradeoff)
    argv = ["--seeds", "1", "--alphas", "0.5", "--noise", "0.05", "--set", "cycles=3", "--out", str(tmp_path)]
    assert tradeoff.main(argv) == 0
    studies = [f"{case}_tradeoff{suffix}" for case in ("cstr", "subsea") for suffix in ("", "_sigma0.05")]
    for folder in (tmp_path / name for name in studies):
        with (folder / "pareto.csv").open() as fh:
            labels = [r["label"] for r in csv.DictReader(fh)]
        assert sorted(labels) == sorted(
            ["baseline", "ecm", "alpha=0.5", "min_value", "value_of_information", "value_of_information (horizon=200)"]
        )
        assert "| alpha=0.5 |" in (folder / "paired.md").read_text()
        report = (folder / "report.html").read_text()
        assert "Identification against economic loss" in report
        assert ("noise.sigma=0.05" in report) == folder.name.endswith("_sigma0.05")
        assert 'src="../plotly.min.js"></script>' in report and len(report) < 1_000_000  # one shared plotly.js
    assert (tmp_path / "plotly.min.js").stat().st_size > 1_000_000
    summary = (tmp_path / "exploring.md").read_text()
    assert summary.count("### ") == 4 and "### CSTR, noise σ = 0.05, 1 seeds" in summary
