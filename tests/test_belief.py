"""Properties of the belief filter (estimator/belief.py)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from idopt.estimator import belief
from idopt.estimator.belief import Belief, SkipRule

sizes = st.integers(min_value=1, max_value=12)
# log-likelihoods from ordinary to far below exp underflow (-745), and -inf
log_liks = st.one_of(st.floats(-1e6, 50.0), st.just(-np.inf))


@st.composite
def priors_and_likelihoods(draw):
    n = draw(sizes)
    prior = draw(arrays(float, n, elements=st.floats(1e-12, 1.0)))
    ll = draw(arrays(float, n, elements=log_liks))
    return prior / prior.sum(), ll


@given(priors_and_likelihoods())
def test_posterior_sums_to_one_and_is_never_nan(data):
    prior, ll = data
    post = np.exp(belief.update(np.log(prior), ll))
    assert not np.any(np.isnan(post))
    assert post.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(post >= 0)


@given(priors_and_likelihoods(), st.randoms())
def test_posterior_is_invariant_to_model_order(data, rnd):
    prior, ll = data
    perm = list(range(len(prior)))
    rnd.shuffle(perm)
    post = belief.update(np.log(prior), ll)
    post_perm = belief.update(np.log(prior[perm]), ll[perm])
    np.testing.assert_allclose(np.exp(post_perm), np.exp(post)[perm], atol=1e-12)


@given(sizes, st.floats(-1e300, -1e4))
def test_total_underflow_keeps_the_relative_evidence(n, offset):
    # Every density underflows in linear space (exp(-1e4) == 0.0); log space still ranks them.
    ll = offset + np.arange(n, dtype=float)
    post = np.exp(belief.update(np.log(np.full(n, 1 / n)), ll))
    assert not np.any(np.isnan(post))
    assert post.sum() == pytest.approx(1.0)
    if n > 1 and offset > -1e15:  # ll differences of 1 survive the addition
        assert np.argmax(post) == n - 1


def test_all_minus_inf_keeps_the_prior():
    prior = np.array([0.2, 0.3, 0.5])
    np.testing.assert_allclose(np.exp(belief.update(np.log(prior), np.full(3, -np.inf))), prior)


def test_bayes_rule_matches_linear_space():
    prior = np.array([0.5, 0.3, 0.2])
    lik = np.array([0.1, 0.4, 0.2])
    expected = prior * lik / np.sum(prior * lik)
    np.testing.assert_allclose(np.exp(belief.update(np.log(prior), np.log(lik))), expected)


def test_floor_and_renormalization():
    b = Belief(["a", "b", "c"], np.full(3, 1 / 3), floor=0.001)
    b.step(np.array([0.0, -100.0, -100.0]))
    p = b.probabilities
    assert p.sum() == pytest.approx(1.0)
    assert p[1] == pytest.approx(0.001 / (1 + 0.001 * 2 - 0.0), rel=1e-3)


def test_left_to_right_transition_moves_mass_forward():
    t = np.array([[0.9, 0.1, 0], [0, 0.9, 0.1], [0, 0, 1]])
    with np.errstate(divide="ignore"):
        log_p = np.log(np.array([1.0, 0.0, 0.0]))
    p = np.exp(belief.predict(log_p, t))
    np.testing.assert_allclose(p, [0.9, 0.1, 0.0])


def test_skip_rule_leaves_the_belief_unchanged():
    b = Belief(["a", "b"], np.array([0.5, 0.5]), skip=SkipRule(threshold=1e-7, scale=50))
    b.step(np.array([0.0, -5.0]), log_density_scaled=np.array([np.log(1e-8), np.log(1e-9)]))
    assert b.last_skipped
    np.testing.assert_allclose(b.probabilities, [0.5, 0.5])
    b.step(np.array([0.0, -5.0]), log_density_scaled=np.array([0.0, 0.0]))
    assert not b.last_skipped
    assert b.map_estimate() == "a"
