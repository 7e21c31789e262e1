"""The value-of-information exploration rule (controller/exploration.py): its properties, and the
paper's alpha rule failing the invariance the rule has."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from idopt.controller import exploration as ex

M = 3
finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
beliefs = st.lists(st.floats(0.01, 1.0), min_size=M, max_size=M).map(lambda v: np.array(v) / np.sum(v))
costs = st.lists(finite, min_size=M * M, max_size=M * M).map(lambda v: np.array(v).reshape(M, M))
affine = st.tuples(st.floats(0.01, 100.0), st.floats(-1e3, 1e3))  # phi -> a phi + b


def decision(rho, cost_matrix, exploit, explore, horizon, beta, min_gain=1e-3):
    chosen = int(np.argmin(cost_matrix @ rho))
    price = ex.price_of_information(rho, cost_matrix, chosen, horizon, beta)
    return price, ex.choose(exploit, explore, price.price, min_gain)


@settings(max_examples=300, deadline=None)
@given(
    rho=beliefs,
    cost_matrix=costs,
    e0=finite,
    e1=finite,
    i0=st.floats(0, 1),
    i1=st.floats(0, 1),
    horizon=st.floats(0, 100),
    beta=st.floats(0, 5),
    ab=affine,
)
def test_the_choice_is_invariant_to_an_affine_change_of_phi(rho, cost_matrix, e0, e1, i0, i1, horizon, beta, ab):
    """phi -> a phi + b (a > 0), with beta -> a beta (it has phi's unit): the same choice, the price
    scaled by a. Information is in nats and does not change."""
    a, b = ab
    price, choice = decision(rho, cost_matrix, ex.Terms(e0, i0), ex.Terms(e1, i1), horizon, beta)
    assume(abs(choice.margin) > 1e-6 * (1 + abs(e0) + abs(e1) + price.price))  # not on the boundary
    price2, choice2 = decision(
        rho, a * cost_matrix + b, ex.Terms(a * e0 + b, i0), ex.Terms(a * e1 + b, i1), horizon, a * beta
    )
    assert choice2.explore == choice.explore
    assert price2.price == pytest.approx(a * price.price, rel=1e-6, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(price=st.floats(1e-6, 1e6), scale=st.floats(1e-3, 1e3), weight=st.floats(1e-4, 1e2))
def test_the_alpha_of_a_price_makes_the_nlp_objective_the_rule_objective(price, scale, weight):
    """alpha E/s - w (1 - alpha) D is proportional (factor alpha/s > 0) to E - price D."""
    alpha = ex.alpha_for_price(price, scale, weight)
    assert 0 < alpha < 1
    # 1 - alpha cancels when the price is small against w s: allow that rounding, no more
    rounding = 4 * np.finfo(float).eps * (1 + weight * scale / price)
    assert weight * scale * (1 - alpha) / alpha == pytest.approx(price, rel=1e-9 + rounding)
    assert ex.alpha_for_price(0.0, scale, weight) == 1.0


def whitened(*offsets: float) -> np.ndarray:
    """Whitened predictions of M models along one observation direction (units of sigma)."""
    return np.array([[o, 0.0] for o in offsets])


def test_it_explores_where_the_models_disagree_much_more_at_a_nearby_input_at_small_loss():
    rho = np.array([0.5, 0.5, 1e-12])
    # Models 0 and 1 have different optima: acting on the wrong one costs 0.2 per cycle.
    cost_matrix = np.array([[-1.0, -0.8, 0.0], [-0.8, -1.0, 0.0], [0.0, 0.0, 0.0]])
    near = ex.js_variational(rho, ex.pairwise_kl(whitened(0.0, 0.1, 5.0)))  # the models agree here
    far = ex.js_variational(rho, ex.pairwise_kl(whitened(0.0, 4.0, 5.0)))  # 8 nats apart
    assert near < 0.01 and far > 0.6
    exploit, explore = ex.Terms(-0.9, near), ex.Terms(-0.9 + 0.01, far)  # 1 % of |phi| more
    price, choice = decision(rho, cost_matrix, exploit, explore, horizon=20, beta=0.0)
    assert price.regret == pytest.approx(0.1)
    assert choice.explore and choice.loss == pytest.approx(0.01)
    # ... and not when the loss outweighs what the information is worth over the horizon
    _, dear = decision(rho, cost_matrix, exploit, ex.Terms(-0.9 + 3.0, far), horizon=20, beta=0.0)
    assert not dear.explore


@settings(max_examples=200, deadline=None)
@given(
    rho=beliefs,
    column=st.lists(finite, min_size=M, max_size=M),
    e0=finite,
    e1=finite,
    i0=st.floats(0, 2),
    i1=st.floats(0, 2),
    horizon=st.floats(0, 1e4),
)
def test_it_never_explores_when_the_models_agree(rho, column, e0, e1, i0, i1, horizon):
    """Every model has the same costs (identical columns): acting on any of them is as good as
    knowing the truth, the regret is 0 and, with no identification value, a nat is worth nothing."""
    cost_matrix = np.tile(np.array(column)[:, None], (1, M))
    price, choice = decision(rho, cost_matrix, ex.Terms(e0, i0), ex.Terms(e1, i1), horizon, beta=0.0)
    assert price.regret == 0 and price.price == 0 and not choice.explore


@settings(max_examples=200, deadline=None)
@given(
    cost_matrix=costs,
    e0=finite,
    e1=finite,
    horizon=st.floats(0, 1e4),
    beta=st.floats(0, 100),
    eps=st.floats(1e-12, 1e-5),
    kl0=st.floats(0, 50),
    kl1=st.floats(0, 50),
)
def test_it_never_explores_when_the_belief_is_nearly_certain(cost_matrix, e0, e1, horizon, beta, eps, kl0, kl1):
    """JS <= H(rho): near certainty no input can add the least information worth leaving ECM for."""
    rho = np.array([1 - 2 * eps, eps, eps])
    i0 = ex.js_variational(rho, ex.pairwise_kl(whitened(0.0, math.sqrt(2 * kl0), 0.0)))
    i1 = ex.js_variational(rho, ex.pairwise_kl(whitened(0.0, math.sqrt(2 * kl1), -math.sqrt(2 * kl1))))
    assert i1 <= ex.entropy(rho) + 1e-12
    _, choice = decision(rho, cost_matrix, ex.Terms(e0, i0), ex.Terms(e1, i1), horizon, beta)
    assert not choice.explore


def test_it_never_explores_where_the_models_are_far_apart_everywhere():
    """Saturated divergence (the subsea case at the paper's noise): JS = H(rho) at every input,
    so exploring buys nothing exploiting does not."""
    rho = np.array([0.6, 0.3, 0.1])
    i0 = ex.js_variational(rho, ex.pairwise_kl(whitened(0.0, 40.0, 80.0)))
    i1 = ex.js_variational(rho, ex.pairwise_kl(whitened(0.0, 60.0, 120.0)))
    assert i0 == pytest.approx(ex.entropy(rho)) and i1 == pytest.approx(ex.entropy(rho))
    cost_matrix = np.array([[-1.0, -0.5, -0.2], [-0.5, -1.0, -0.2], [-0.2, -0.2, -1.0]])
    _, choice = decision(rho, cost_matrix, ex.Terms(-0.9, i0), ex.Terms(-0.9, i1), horizon=1e6, beta=10.0)
    assert not choice.explore


def test_savings_the_models_expect_are_not_a_reason_to_explore():
    rho = np.array([0.5, 0.5, 0.0])
    cost_matrix = np.array([[-1.0, -0.8, 0.0], [-0.8, -1.0, 0.0], [0.0, 0.0, 0.0]])
    _, choice = decision(rho, cost_matrix, ex.Terms(-0.5, 0.3), ex.Terms(-0.9, 0.3), horizon=20, beta=0.0)
    assert choice.loss < 0 and not choice.explore  # cheaper, but no information gained


def test_js_variational_lies_between_zero_and_the_entropy():
    rng = np.random.default_rng(0)
    for _ in range(200):
        rho = rng.dirichlet(np.ones(5))
        z = rng.normal(scale=rng.uniform(0.01, 30), size=(5, 4))
        js = ex.js_variational(rho, ex.pairwise_kl(z))
        assert -1e-12 <= js <= ex.entropy(rho) + 1e-12
    assert ex.js_variational(np.array([1.0, 0.0]), ex.pairwise_kl(whitened(0.0, 9.0))) == 0.0


# --- the paper's rule --------------------------------------------------------------------------


def test_the_papers_rule_fails_the_invariance():
    """V*(alpha) = alpha E[phi] / |phi*| - w (1 - alpha) JS compares the *level* of E[phi] with nats:
    the same two candidates (E[phi] and JS of each optimum) change places when a constant is added
    to phi. The CSTR numbers: E[phi] about -0.5 mol/L, |phi*| = 0.554, JS at most 0.23 nats."""
    alphas = np.array([0.05, 0.95])
    e_phi = np.array([-0.45, -0.50])  # the exploring optimum costs 0.05 mol/L more
    js = np.array([0.20, 0.02])
    assert ex.paper_choice(alphas, e_phi, js, 0.554, 1.0) == 1  # exploits
    assert ex.paper_choice(alphas, e_phi + 0.554, js, 0.554, 1.0) == 0  # the same plant, phi + |phi*|: explores
    # The value-of-information rule compares differences, which the constant leaves alone.
    rho = np.array([0.5, 0.5, 0.0])
    cost_matrix = np.array([[-0.50, -0.49, 0.0], [-0.49, -0.50, 0.0], [0.0, 0.0, 0.0]])
    for shift in (0.0, 0.554):
        _, choice = decision(
            rho,
            cost_matrix + shift,
            ex.Terms(e_phi[1] + shift, js[1]),
            ex.Terms(e_phi[0] + shift, js[0]),
            horizon=20,
            beta=0.0,
        )
        assert not choice.explore
