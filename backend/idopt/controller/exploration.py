"""When exploring pays: the value-of-information rule of JSDR, and the information figures of a cycle.

Notation (docs/method.md, "When is exploring worth it?"): the belief rho, shape (M,); each model's
predicted observation at an input, whitened by the Cholesky factor L of Sigma (z_m = L^-1 f_m(u)),
so that KL(N_m || N_n) = 1/2 |z_m - z_n|^2 in nats; phi_m(u) the cost of model m's modified
prediction at u, in the units of phi.

The rule prices a nat. Acting on the belief instead of on the true model costs, per cycle,

    U(rho) = sum_m rho_m [phi_m(u_rho) - min_k phi_m(u_k)]  +  beta (1 - max_m rho_m)

(the regret of ECM's input u_rho over the MA optima u_k of the candidates, plus beta per cycle of
misidentification, the paper's Eq. 9 reward). A measurement that is expected to remove I nats of
the H(rho) nats of uncertainty removes, to first order, the fraction I / H(rho) of U for the T
cycles the plant runs on what is learned, so one nat is worth

    lambda(rho) = T U(rho) / H(rho)        (units of phi per nat)

and the exploring input v_e is applied instead of ECM's v_0 iff

    I(v_e) - I(v_0) > min_gain   and   lambda (I(v_e) - I(v_0)) > max(E[phi](v_e) - E[phi](v_0), 0).

Both sides are in the units of phi: adding a constant to phi cancels in every difference, and
scaling phi (with beta) scales both sides. The exploring input itself is the joint NLP's optimum
at the alpha whose exchange rate between cost and divergence is lambda (:func:`alpha_for_price`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from idopt.arrays import FloatArray

#: models with a belief below this are left out of the figures (their weight is below rounding)
NEGLIGIBLE_BELIEF = 1e-9


def entropy(rho: FloatArray) -> float:
    """H(rho) in nats, rho shape (M,); 0 log 0 = 0."""
    p = np.asarray(rho, dtype=float)
    p = p[p > 0]
    return float(-np.sum(p * np.log(p)))


def pairwise_kl(z: FloatArray) -> FloatArray:
    """KL(N_m || N_n) = 1/2 |z_m - z_n|^2 of whitened predictions z, shape (M, d) -> (M, M)."""
    z = np.asarray(z, dtype=float)
    diff = z[:, None, :] - z[None, :, :]
    kl: FloatArray = 0.5 * np.sum(diff * diff, axis=-1)
    return kl


def js_variational(rho: FloatArray, kl: FloatArray) -> float:
    """The belief-weighted Jensen-Shannon divergence of Eq. (13) with the Gaussian-to-mixture KL
    replaced by its variational approximation (Hershey & Olsen 2007, Eq. 2), as in the joint NLP:

        JS = -sum_m rho_m log sum_n rho_n exp(-KL(N_m || N_n)),   0 <= JS <= H(rho).

    Args:
        rho: belief, shape (M,).  kl: pairwise KL, shape (M, M), zero diagonal.
    """
    rho = np.asarray(rho, dtype=float)
    keep = rho > 0
    p, k = rho[keep], np.asarray(kl, dtype=float)[np.ix_(keep, keep)]
    inner = logsumexp(np.log(p)[None, :] - k, axis=1)  # log sum_n rho_n exp(-KL_mn), in log space
    return float(max(0.0, -np.sum(p * inner)))


@dataclass(frozen=True)
class Price:
    """What a nat of expected information is worth at a belief.

    Attributes:
        regret: expected regret of ECM's input, sum_m rho_m [phi_m(u_rho) - min_k phi_m(u_k)] (phi units).
        misidentification: beta (1 - max rho), the identification part of the uncertainty cost.
        cost: U = regret + misidentification, per cycle (phi units).
        entropy: H(rho) in nats.
        price: lambda = T U / H, phi units per nat (0 when H is 0).
    """

    regret: float
    misidentification: float
    cost: float
    entropy: float
    price: float


def regret(rho: FloatArray, costs: FloatArray, chosen: int) -> float:
    """Expected regret of candidate ``chosen`` under the belief.

    Args:
        rho: belief, shape (M,).
        costs: phi_m at each candidate input, shape (K, M) (row k: candidate k's input, column m:
            model m's modified cost there); NaN where not evaluated (a failed solve, a negligible model).
        chosen: the row applied (ECM's candidate).

    Returns:
        sum_m rho_m [costs[chosen, m] - min_k costs[k, m]] over the models with a finite cost, >= 0.
    """
    rho = np.asarray(rho, dtype=float)
    costs = np.asarray(costs, dtype=float)
    total = 0.0
    for m in range(costs.shape[1]):
        column = costs[:, m]
        if rho[m] < NEGLIGIBLE_BELIEF or not np.isfinite(column[chosen]):
            continue
        total += rho[m] * (column[chosen] - np.nanmin(column))
    return float(max(total, 0.0))


def price_of_information(
    rho: FloatArray, costs: FloatArray, chosen: int, horizon: float, identification_value: float = 0.0
) -> Price:
    """lambda = T U(rho) / H(rho) (see the module docstring).

    Args:
        rho, costs, chosen: as :func:`regret`.
        horizon: T, the cycles the plant runs on what is learned now (>= 0).
        identification_value: beta, what a cycle with the right model identified is worth (phi units).
    """
    r = regret(rho, costs, chosen)
    miss = identification_value * (1.0 - float(np.max(rho)))
    u = r + miss
    h = entropy(rho)
    price = horizon * u / h if h > 0 and u > 0 else 0.0
    return Price(regret=r, misidentification=miss, cost=u, entropy=h, price=price)


def alpha_for_price(price: float, cost_scale: float, divergence_weight: float) -> float:
    """The alpha at which the joint NLP's objective alpha E[phi] / s - w (1 - alpha) D is
    proportional to E[phi] - price D: alpha = w s / (w s + price). Its optimum is the input that
    buys information at the rule's price. price 0 gives 1 (pure expected cost)."""
    ws = divergence_weight * cost_scale
    return ws / (ws + price) if price > 0 else 1.0


@dataclass(frozen=True)
class Terms:
    """An input as the rule sees it: E_rho[phi] there (phi units) and the expected information JS (nats)."""

    expected_cost: float
    information: float


@dataclass(frozen=True)
class Choice:
    """The rule's verdict on one exploring input against the exploiting one.

    Attributes:
        explore: apply the exploring input.
        loss: E[phi](exploring) - E[phi](exploiting), phi units (negative: the models expect it cheaper).
        gain: JS(exploring) - JS(exploiting), nats.
        value: price * gain, phi units.
        margin: value - max(loss, 0).
    """

    explore: bool
    loss: float
    gain: float
    value: float
    margin: float


def choose(exploit: Terms, explore: Terms, price: float, min_gain: float) -> Choice:
    """Explore iff the extra information exceeds ``min_gain`` nats and is worth more than the
    extra expected cost. A cost the models expect to *save* is not credited: leaving ECM's input
    for economics alone is not exploring (and the filter exists because those savings are not trusted).
    """
    loss = explore.expected_cost - exploit.expected_cost
    gain = explore.information - exploit.information
    value = price * gain
    margin = value - max(loss, 0.0)
    ok = math.isfinite(margin) and gain > min_gain and margin > 0
    return Choice(explore=bool(ok), loss=loss, gain=gain, value=value, margin=margin)


def paper_values(
    alphas: FloatArray, expected_costs: FloatArray, divergences: FloatArray, cost_scale: float, divergence_weight: float
) -> FloatArray:
    """V(alpha) = alpha E[phi] / s - w (1 - alpha) D of each (alpha, its optimum's E[phi] and D):
    the optimal values the paper's rule (Eq. 16, ``min_value``) compares. Shapes (K,)."""
    a = np.asarray(alphas, dtype=np.float64)
    costs = np.asarray(expected_costs, dtype=np.float64)
    return a * costs / cost_scale - divergence_weight * (1 - a) * np.asarray(divergences, dtype=np.float64)


def paper_choice(
    alphas: FloatArray, expected_costs: FloatArray, divergences: FloatArray, cost_scale: float, divergence_weight: float
) -> int:
    """Index of the alpha with the least V(alpha) (:func:`paper_values`): the paper's rule. It compares
    the level of E[phi] with nats, so adding a constant to phi moves its choice."""
    return int(np.argmin(paper_values(alphas, expected_costs, divergences, cost_scale, divergence_weight)))


@dataclass(frozen=True)
class MeasurementInformation:
    """What one measurement at an input tells about the models.

    Attributes:
        entropy_prior: H of the belief the measurement updates (after the Markov prediction), nats.
        js: expected information of the measurement, JS at that belief and input (nats, <= entropy_prior).
        kl: pairwise KL of the models' predictions at the input, shape (M, M).
    """

    entropy_prior: float
    js: float
    kl: FloatArray

    @property
    def saturation(self) -> float:
        """JS / H(rho): 1 when the measurement is expected to settle the belief whatever the input."""
        return self.js / self.entropy_prior if self.entropy_prior > 0 else math.nan


def measurement_information(rho_prior: FloatArray, z: FloatArray) -> MeasurementInformation:
    """JS and pairwise KL of whitened predictions z (M, d) under the prior belief (M,)."""
    kl = pairwise_kl(z)
    return MeasurementInformation(entropy_prior=entropy(rho_prior), js=js_variational(rho_prior, kl), kl=kl)
