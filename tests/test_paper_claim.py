"""The paper's central claim on the CSTR (paper method): ECM and JSDR identify the plant's
model better than the baseline, at comparable economics. Ten seeds, common random numbers."""

import numpy as np
import pytest

from idopt.study import Study

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]  # a 10-seed study: minutes under load


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    study = Study("cstr_paper", ["baseline", "ecm", "jsdr"], range(1, 11), tmp_path_factory.mktemp("claim"))
    return study.run(workers=2)


def per_seed(rows, algorithm, metric):
    return np.array([r["metrics"][metric] for r in rows if r["algorithm"] == algorithm])


@pytest.mark.parametrize("algorithm", ["ecm", "jsdr"])
def test_identifies_better_than_the_baseline(rows, algorithm):
    late = per_seed(rows, algorithm, "fraction_correct_after_settle")
    base = per_seed(rows, "baseline", "fraction_correct_after_settle")
    assert late.mean() - base.mean() > 0.2
    assert np.sum(late > base) >= 6  # better at most seeds, not only on average


@pytest.mark.parametrize("algorithm", ["ecm", "jsdr"])
def test_at_comparable_economics(rows, algorithm):
    gap = per_seed(rows, algorithm, "mean_economic_gap")
    base = per_seed(rows, "baseline", "mean_economic_gap")
    assert 0.8 < gap.mean() / base.mean() < 1.25
