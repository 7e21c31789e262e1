"""The claims suite (study/claims.py, study/claims_run.py): verdict logic, statistics, and the
whole suite on 2 seeds writing its document."""

import math

import pytest

from idopt.study.claims import (
    CLAIMS,
    Evidence,
    Outcome,
    cstr_jsdr_first_input_explores,
    paired,
    premature_shutdown,
    switches,
    verdict,
    wilcoxon_p,
)
from idopt.study.claims_run import markdown


def outcomes(recorded=None, seeded=None, paper=None):
    out = {}
    for key, holds in (("as_coded_recorded", recorded), ("as_coded_seeded", seeded), ("paper", paper)):
        if holds is not ...:
            out[key] = Outcome("t", holds)
    return out


@pytest.mark.parametrize(
    ("recorded", "seeded", "paper", "expected"),
    [
        (True, True, True, "holds"),
        (False, True, True, "holds"),
        (True, False, True, "holds only under the paper method"),
        (True, True, False, "holds only under as_coded (the original code)"),
        (True, False, False, "holds only on the recorded realisation (as_coded)"),
        (False, False, False, "does not hold"),
        (None, None, None, "not checked (no runs)"),
    ],
)
def test_verdict(recorded, seeded, paper, expected):
    assert verdict(outcomes(recorded, seeded, paper)) == expected


def test_wilcoxon_p():
    assert wilcoxon_p([1.0, 2.0], [1.0, 2.0]) == 1.0
    assert math.isnan(wilcoxon_p([math.nan], [1.0]))
    # six seeds all better by different amounts: the exact two-sided p is 2/2^6
    assert wilcoxon_p([1, 2, 3, 4, 5, 6], [2, 4, 6, 8, 10, 12]) == pytest.approx(2 / 64)
    assert wilcoxon_p([1, 2, 3, 4, 5, math.nan], [2, 4, 6, 8, 10, 0.0]) == pytest.approx(2 / 32)


def row(seed, **trajectory):
    return {"seed": seed, "metrics": trajectory.pop("metrics", {}), "trajectory": trajectory}


def evidence(case, source, alg, rows):
    return Evidence({case: {source: {alg: rows}}})


def test_a_per_run_claim_holds_in_80_percent_of_the_seeds():
    explore = [row(s, alpha=[0.05, 0.95]) for s in range(1, 5)] + [row(5, alpha=[0.95, 0.95])]
    got = cstr_jsdr_first_input_explores(evidence("cstr", "paper", "jsdr", explore))["paper"]
    assert got.holds and got.text.startswith("4/5 seeds")
    fewer = [*explore[:3], row(4, alpha=[0.95]), row(5, alpha=[0.95])]
    assert not cstr_jsdr_first_input_explores(evidence("cstr", "paper", "jsdr", fewer))["paper"].holds
    recorded = cstr_jsdr_first_input_explores(evidence("cstr", "as_coded_recorded", "jsdr", [row(0, alpha=[0.3])]))
    assert recorded["as_coded_recorded"].holds and recorded["as_coded_recorded"].text == "0.3"


def test_paired_comparisons_need_the_sign_and_significance():
    def ev(diffs):
        a = [row(s, metrics={"x": d}) for s, d in enumerate(diffs, 1)]
        b = [row(s, metrics={"x": 0.0}) for s in range(1, len(diffs) + 1)]
        return Evidence({"cstr": {"paper": {"a": a, "b": b}}})

    def stat(r):
        return r["metrics"]["x"]

    better = paired(ev([1, 2, 3, 4, 5, 6]), "cstr", "a", "b", stat, 1)["paper"]
    assert better.holds and better.p == pytest.approx(2 / 64)
    assert not paired(ev([1, 2, 3, 4, 5, 6]), "cstr", "a", "b", stat, -1)["paper"].holds  # wrong sign
    assert not paired(ev([1, -2, 3, -4, 5, -6]), "cstr", "a", "b", stat, 1)["paper"].holds  # not significant
    same = paired(ev([0.1, -0.2, 0.1, -0.1]), "cstr", "a", "b", stat, 0, tolerance=0.5)["paper"]
    assert same.holds
    assert not paired(ev([0.1, -0.2, 0.1, -0.1]), "cstr", "a", "b", stat, 0, tolerance=0.01)["paper"].holds
    # equivalence is practical: a consistent negligible difference is significant and still "the same"
    tiny = paired(ev([1e-9, 2e-9, 3e-9, 4e-9, 5e-9, 6e-9]), "cstr", "a", "b", stat, 0, tolerance=1e-6)["paper"]
    assert tiny.holds and tiny.p < 0.05


def test_premature_shutdown_is_judged_by_the_plants_d2_weight():
    def run(shutdown, weights):
        return row(1, cycle=[1, 2, 3], health={"D2": weights}, metrics={"shutdown_cycle": shutdown})

    assert premature_shutdown(run(2, [0.0, 0.3, 0.6])) == 1.0
    assert premature_shutdown(run(3, [0.0, 0.3, 0.6])) == 0.0
    assert premature_shutdown(run(math.nan, [0.0, 0.3, 0.6])) == 0.0


def test_switches_count_changes_of_the_identified_model():
    assert switches(["M11", "M11", "M12", None, "M11"]) == 2


def test_every_claim_of_the_issue_has_a_check_and_the_document_lists_it():
    assert len(CLAIMS) == 24 and len({c.key for c in CLAIMS}) == 24
    empty = Evidence()
    findings = [
        type("F", (), {"claim": c, "outcomes": c.check(empty), "verdict": verdict(c.check(empty))})() for c in CLAIMS
    ]
    assert all(f.verdict == "not checked (no runs)" for f in findings)
    text = markdown(findings, "idopt claims --seeds 2", 60.0, [1, 2])
    assert text.count("| **cstr-") == 13 and text.count("| **subsea-") == 11
    assert "`idopt claims --seeds 2` in 1.0 min" in text and "seeds 1-2 (2)" in text
    assert all(c.how for c in CLAIMS)  # every check says how it is computed


@pytest.mark.slow
@pytest.mark.reference
@pytest.mark.timeout(3600)
def test_the_suite_runs_on_two_seeds_and_writes_the_document(tmp_path, reference):
    from idopt.cli import main

    doc = tmp_path / "claims.md"
    assert main(["claims", "--seeds", "2", "--workers", "2", "--out", str(tmp_path / "runs"), "--doc", str(doc)]) == 0
    text = doc.read_text()
    assert text.startswith("# The paper's claims, checked")
    assert "`idopt claims --seeds 2 --workers 2 --out " in text  # the command as given, not pytest's argv
    for claim in CLAIMS:
        line = next(ln for ln in text.splitlines() if ln.startswith(f"| **{claim.key}**"))
        cells = [c.strip() for c in line.split(" | ")]
        assert cells[-1].strip("* |") in {
            "holds",
            "does not hold",
            "holds only under the paper method",
            "holds only under as_coded (the original code)",
            "holds only on the recorded realisation (as_coded)",
        }
        assert all(c != "-" for c in cells[2:5]), line  # every source gave a result
