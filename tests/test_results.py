"""docs/results.md's verdict rules and its account of the run (study/results.py), on hand-made rows."""

from idopt.study.ablation import Ablation
from idopt.study.evidence import FULL_COMMAND, FULL_SEEDS, JOBS, job_tasks
from idopt.study.results import Job, _run_section, better, descriptive_metrics
from idopt.study.runner import Study, Sweep
from idopt.study.statistics import paired_difference

from .conftest import json_strings


def test_a_claim_on_too_few_seeds_is_undecided_not_refuted():
    five = paired_difference([1, 2, 3, 4, 5], [0, 1, 2, 3, 4])  # b lower at every seed, exact p = 2/32
    assert five.p_wilcoxon > 0.05
    assert better(five, lower_is_better=True).startswith("undecided (5 non-zero")
    six = paired_difference([1, 2, 3, 4, 5, 6], [0, 1, 2, 3, 4, 5])  # p = 2/64
    assert better(six, lower_is_better=True) == "holds"
    assert better(six, lower_is_better=False) == "does not hold (the opposite is significant)"
    same = paired_difference([1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6])  # e.g. JSDR that never explores = ECM
    assert better(same, lower_is_better=True) == "does not hold (identical at every seed)"
    mixed = paired_difference(list(range(8)), [x + (-1) ** x * 0.5 for x in range(8)])
    assert better(mixed, lower_is_better=True) == "does not hold (no significant paired difference over 8 seeds)"


def test_job_tasks_counts_the_runs_the_job_makes(reference, tmp_path):
    by_name = {j.name: j for j in JOBS}
    sweep = by_name["sensitivity_markov_p"]
    study = Study(sweep.target, list(sweep.algorithms), [1, 2, 3], tmp_path, sweep=Sweep.parse(sweep.sweep))
    assert job_tasks(sweep, 3) == len(study.tasks()) == 12
    ablation = by_name["ablation_cstr"]
    assert job_tasks(ablation, 2) == len(Ablation("cstr", list(ablation.algorithms), [1, 2], tmp_path).tasks())
    assert job_tasks(by_name["subsea_headline"], FULL_SEEDS["headline"]) == 150


def test_the_run_section_extrapolates_the_full_run_from_the_measured_seconds_per_run(reference, tmp_path):
    headline = next(j for j in JOBS if j.name == "subsea_headline")
    timing = {"seeds": 4, "runs": 12, "run_now": 10, "seconds": 200.0}  # 2 of 12 were stored: 20 s a run
    text = _run_section({"subsea_headline": Job("subsea_headline", tmp_path, [], timing)})
    assert FULL_COMMAND in text
    full = job_tasks(headline, FULL_SEEDS["headline"])
    assert f"| subsea_headline | 4 | 12 | 50 | {full} | 20.0 | {20 * full} |" in text
    assert f"about **{20 * full / 3600:.1f} h**" in text
    assert "| cstr_code | not run |" in text and "no time to extrapolate from): ablation_subsea" in text
    assert "not the full run's" in text and "are that full run" not in text


def test_the_run_section_says_so_when_every_job_ran_its_full_seed_count(tmp_path):
    def job(spec, seeds):
        timing = {"seeds": seeds, "runs": 4, "run_now": 4, "seconds": 8.0, "workers": 2}
        return Job(spec.name, tmp_path, [], timing)

    full = {spec.name: job(spec, FULL_SEEDS[spec.seeds]) for spec in JOBS}
    assert "**These outputs are that full run**" in _run_section(full)
    short = dict(full, subsea_headline=job(next(j for j in JOBS if j.name == "subsea_headline"), 20))
    text = _run_section(short)
    assert "are that full run" not in text and "not the full run's" in text


def test_the_descriptive_table_keeps_the_key_metrics_in_their_order():
    summary = {"ecm": {m: {} for m in ("seconds_per_cycle", "time_to_identify_D1", "fraction_correct", "saturation")}}
    assert descriptive_metrics(summary) == ["time_to_identify_D1", "fraction_correct"]


def test_the_committed_outputs_name_no_absolute_path():
    """docs/ is read on other machines: no JSON output there names a file by an absolute path."""
    import json
    from pathlib import Path

    from idopt.settings import REPO_ROOT

    # per-run files (a study's runs/) are never committed
    files = sorted(f for f in (REPO_ROOT / "docs").rglob("*.json") if "runs" not in f.parts)
    assert any(f.name == "walk.json" for f in files)
    absolute = [
        (f.relative_to(REPO_ROOT), s)
        for f in files
        for s in json_strings(json.loads(f.read_text()))
        if Path(s).is_absolute()
    ]
    assert absolute == []
