"""The evidence pipeline end to end on two seeds: every study, then docs/results.md from what it stored."""

import os
import shutil
from pathlib import Path

import pytest

from idopt.study.evidence import JOBS, run_pipeline
from idopt.study.results import read_ablation_csv, read_metrics_csv, write_results

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3600)]


def _can_export_png() -> bool:
    try:
        import kaleido  # noqa: F401
    except ImportError:
        return False
    return shutil.which("chromium") is not None or Path("/usr/bin/chromium").exists()


def test_pipeline_on_two_seeds_writes_the_results_document(reference, tmp_path):
    png = _can_export_png()
    if not png and os.environ.get("IDOPT_REQUIRE_BROWSER") == "1":
        pytest.fail("kaleido and Chromium are needed for the PNG figures (IDOPT_REQUIRE_BROWSER=1)")
    out = tmp_path / "evidence"
    # Short runs (4 cycles): this checks the pipeline, not the science.
    timings = run_pipeline(out, seeds=2, headline_seeds=2, sensitivity_seeds=2, workers=2, cycles=4)
    assert [t["job"] for t in timings] == [j.name for j in JOBS]
    assert all(t["runs"] > 0 and t["seconds"] >= 0 for t in timings)
    abl = read_ablation_csv(out / "ablation_subsea" / "ablation.csv")
    groups = {r["group"] for r in abl}
    assert "ecm | jsdr_run_settings | recorded subsea_jsdr_recorded" in groups  # the confound row
    assert {r["seed"] for r in abl if r["sweep_value"]["stream"] == "seeds"} == {1, 2}
    rows = read_metrics_csv(out / "cstr_table1" / "metrics.csv")
    assert len(rows) == 6 and {r["algorithm"] for r in rows} == {"baseline", "ecm", "jsdr"}

    docs = tmp_path / "docs"
    for folder in (docs, tmp_path / "docs2"):  # what docs/scripts/tradeoff.py writes
        (folder / "studies").mkdir(parents=True)
        (folder / "studies" / "exploring.md").write_text("### CSTR, noise σ = 0.005, 1 seeds\n")
    path = write_results(out, docs, png=png)
    text = path.read_text()
    for heading in (
        "## The paper's claims",
        "## The subsea settings confound",
        "## Ablation: Subsea",
        "## Ablation: CSTR",
        "## CSTR, paper method, the paper's Table 1",
        "## Subsea, paper method",
        "## Sensitivity",
        "### Markov transition probability",
        "## When does exploring pay?\n\n### CSTR, noise σ = 0.005",
    ):
        assert heading in text, heading
    assert "Wilcoxon" in text and "Kaplan-Meier" in text and "| holds" not in text.split("## The paper")[0]
    figures = docs / "results"
    assert (figures / "ablation_subsea.html").is_file() and (figures / "km_cstr_code.html").is_file()
    if png:
        assert (figures / "ablation_subsea.png").stat().st_size > 10_000
        assert "results/ablation_subsea.png" in text
    for job in JOBS:
        copied = figures / job.name
        assert (copied / "timing.json").is_file()
        assert (copied / "metrics.csv").is_file() or (copied / "ablation.csv").is_file()
    # The document is a function of the stored outputs: regenerating it from the copies gives the same text.
    again = write_results(figures, tmp_path / "docs2", png=False)
    strip = [line for line in again.read_text().splitlines() if "results/" not in line]
    assert strip == [line for line in text.splitlines() if "results/" not in line]
