"""Paired comparisons and Kaplan-Meier survival (study/statistics.py) against cases worked by hand."""

import math

import numpy as np
import pytest
from scipy import stats

from idopt.study.statistics import comparison_pairs, fmt_median, kaplan_meier, paired_difference, paired_ranks


def test_paired_difference_matches_the_t_interval_and_the_exact_wilcoxon_p():
    a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    b = [1.5, 2.4, 3.9, 4.1, 5.8, 6.2]
    d = np.array(b) - np.array(a)  # 0.5 0.4 0.9 0.1 0.8 0.2: all positive
    c = paired_difference(a, b)
    assert c.n == 6 and c.mean_diff == pytest.approx(d.mean())
    half = stats.t.ppf(0.975, 5) * d.std(ddof=1) / math.sqrt(6)
    assert (c.t_low, c.t_high) == (pytest.approx(d.mean() - half), pytest.approx(d.mean() + half))
    # Exact signed-rank test, all 6 ranks positive: P = 2 / 2^6.
    assert c.p_wilcoxon == pytest.approx(2 / 64)
    assert c.b_higher == 6 and c.b_lower == 0 and c.ties == 0
    assert c.boot_low < d.mean() < c.boot_high and c.boot_low > 0


def test_pairing_sees_an_effect_that_unpaired_intervals_hide():
    rng = np.random.default_rng(3)
    seed_effect = rng.normal(0, 1.0, 20)  # large between-seed spread, shared by both groups
    a = seed_effect
    b = seed_effect - 0.2 + rng.normal(0, 0.05, 20)
    c = paired_difference(a.tolist(), b.tolist())
    assert c.p_wilcoxon < 1e-3 and c.t_high < 0
    # The unpaired 95 % intervals of the two means overlap.
    half = stats.t.ppf(0.975, 19) * a.std(ddof=1) / math.sqrt(20)
    assert abs(a.mean() - b.mean()) < 2 * half


def test_missing_values_drop_their_pair_and_equal_samples_give_p_one():
    c = paired_difference([1.0, None, 3.0, math.nan], [1.0, 2.0, 3.0, 4.0])
    assert c.n == 2 and c.of == 4 and c.p_wilcoxon == 1.0 and c.ties == 2 and c.mean_diff == 0.0
    assert c.boot_low == c.boot_high == 0.0
    with pytest.raises(ValueError, match="equal length"):
        paired_difference([1.0], [1.0, 2.0])
    assert paired_difference([None], [1.0]).n == 0


def test_paired_ranks_put_censored_times_after_every_observed_one():
    # b identifies sooner at seeds 1-4 and never (censored) where a did at seed 5: still 4 of 5 better.
    a = [10.0, 12.0, 9.0, 30.0, 20.0]
    b = [5.0, 6.0, 4.0, 50.0, 50.0]
    cb = [False, False, False, True, True]
    ca = [False, False, False, True, False]
    c = paired_ranks(a, b, ca, cb)
    assert c.n == 5 and c.b_lower == 3 and c.b_higher == 1 and c.ties == 1  # both censored at seed 4: a tie
    assert c.mean_diff == pytest.approx(np.mean([-5, -6, -5]))  # observed pairs only


def test_kaplan_meier_matches_the_product_limit_by_hand():
    # 3, 5, 5+, 8, 10, 10+, 12+: S = 6/7, 6/7*5/6, then 4 at risk at 8: *3/4, 2 at risk at 10... *2/3.
    s = kaplan_meier([3, 5, 5, 8, 10, 10, 12], [True, True, False, True, True, False, False])
    expected = {3.0: 6 / 7, 5.0: 5 / 7, 8.0: 5 / 7 * 3 / 4, 10.0: 5 / 7 * 3 / 4 * 2 / 3}
    got = dict(zip(s.times, s.survival, strict=True))
    for t, v in expected.items():
        assert got[t] == pytest.approx(v)
    assert s.events == 4 and s.n == 7 and s.median == 10.0
    assert all(lo <= v <= hi for lo, v, hi in zip(s.low, s.survival, s.high, strict=True))
    assert s.median_low <= s.median and math.isnan(s.median_high)  # the upper edge never reaches 0.5
    assert "10 [" in fmt_median(s) and "not reached" in fmt_median(s)


def test_kaplan_meier_with_most_runs_censored_has_no_median():
    s = kaplan_meier([4, 50, 50, 50], [True, False, False, False])
    assert s.survival[0] == pytest.approx(0.75) and math.isnan(s.median)
    assert fmt_median(s).startswith("not reached (1/4")
    assert kaplan_meier([50, 50], [False, False]).events == 0


def test_kaplan_meier_without_censoring_is_the_empirical_survival():
    s = kaplan_meier([1, 2, 3, 4], [True] * 4)
    assert s.survival == pytest.approx([0.75, 0.5, 0.25, 0.0]) and s.median == 2.0


def test_a_sweep_compares_the_values_within_an_algorithm_and_the_algorithms_at_each_value():
    rows = [
        {"group": f"{alg} s={v}", "algorithm": alg, "sweep_value": v, "seed": seed}
        for alg in ("ecm", "jsdr")
        for v in (0.005, 0.2)
        for seed in (1, 2)
    ]
    assert comparison_pairs(rows) == [
        ("ecm s=0.005", "ecm s=0.2"),
        ("jsdr s=0.005", "jsdr s=0.2"),
        ("ecm s=0.005", "jsdr s=0.005"),
        ("ecm s=0.2", "jsdr s=0.2"),
    ]
    unswept = [{**r, "sweep_value": None, "group": r["algorithm"]} for r in rows if r["sweep_value"] == 0.2]
    assert comparison_pairs(unswept) == [("ecm", "jsdr")]
