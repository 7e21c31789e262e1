"""JSDR against ECM (controller/policies/jsdr.py): ECM's input at the same state, the
value-of-information rule, and the input filter as part of the decision."""

from __future__ import annotations

import numpy as np
import pytest

from idopt import Run, parse_scenario
from idopt.engine.output import dumps

CSTR = {
    "name": "t_cstr",
    "case": "cstr",
    "method": "paper",
    "cycles": 6,
    "covariance": {"estimate": {"observations": 40}},
}
K_U = 0.25  # the CSTR paper's input filter gain
BOUNDS = (np.array([0.1]), np.array([10.0]))  # F1's range (cstr.md)


def run(algorithm: str, jsdr: dict | None = None, seed: int = 3):
    data = {**CSTR, **({"jsdr": jsdr} if jsdr else {})}
    r = Run(parse_scenario(data), algorithm=algorithm, seed=seed)
    r.run()
    return r.result()


def vec(named: dict) -> np.ndarray:
    return np.array(list(named.values()), dtype=float)


def inputs(result) -> str:
    return dumps([(c.u_applied, c.identified, c.belief) for c in result.cycles], drop_timings=True)


def test_a_rule_that_prices_information_at_zero_is_ecm():
    """Horizon 0: a nat is worth nothing, so every cycle applies ECM's input, filtered as ECM's."""
    voi = run("jsdr", {"alpha": {"rule": "value_of_information", "horizon": 0}})
    assert inputs(voi) == inputs(run("ecm"))
    for c in voi.cycles:
        p = c.policy
        assert p.value_of_information.price == 0 and not p.exploring and p.departure == 0
        assert vec(c.u_next) == pytest.approx(vec(p.ecm_u_next), abs=1e-12)


def test_an_exploring_move_reaches_the_plant_whole_and_is_measured_against_ecm():
    """A long horizon makes information dear: the rule explores, and under input_filter decision
    the NLP's optimum (bounded to one filtered step) is the input applied."""
    res = run("jsdr", {"alpha": {"rule": "value_of_information", "horizon": 1e5}})
    exploring = [c for c in res.cycles if c.policy.exploring]
    assert exploring, "a horizon of 1e5 cycles should make some move worth its cost"
    for c in exploring:
        p = c.policy
        voi = p.value_of_information
        assert voi.explore and voi.margin > 0 and voi.explore_information > voi.exploit_information
        assert p.filter_skipped and vec(c.u_next) == pytest.approx(vec(c.u_target), abs=1e-12)
        assert p.departure > 0.01
        u_k, (lb, ub) = vec(c.u_applied), BOUNDS
        # within what one filtered step reaches: u_k + K_u ([lb, ub] - u_k)
        assert np.all(vec(c.u_next) >= u_k + K_U * (lb - u_k) - 1e-9)
        assert np.all(vec(c.u_next) <= u_k + K_U * (ub - u_k) + 1e-9)
    for c in res.cycles:
        if not c.policy.exploring:  # ECM's input, through the usual filter
            assert vec(c.u_next) == pytest.approx(vec(c.policy.ecm_u_next), abs=1e-12)


def test_skip_exploring_applies_a_departing_target_whole_and_filters_the_rest():
    res = run("jsdr", {"alpha": 0.3, "input_filter": "skip_exploring"})
    assert any(c.policy.exploring for c in res.cycles)
    for c in res.cycles:
        u_k, target, u_next = vec(c.u_applied), vec(c.u_target), vec(c.u_next)
        expected = target if c.policy.exploring else u_k + K_U * (target - u_k)
        assert u_next == pytest.approx(expected, abs=1e-12)
        assert c.policy.filter_skipped == c.policy.exploring


def test_the_paper_rule_keeps_the_filter_outside_and_still_records_ecm():
    res = run("jsdr")
    for c in res.cycles:
        u_k, target = vec(c.u_applied), vec(c.u_target)
        assert vec(c.u_next) == pytest.approx(u_k + K_U * (target - u_k), abs=1e-12)
        assert not c.policy.filter_skipped and c.policy.ecm_u_next is not None
        span = BOUNDS[1] - BOUNDS[0]
        departure = float(np.max(np.abs(vec(c.u_next) - vec(c.policy.ecm_u_next)) / span))
        assert c.policy.departure == pytest.approx(departure, rel=1e-9, abs=1e-15)
        assert c.policy.exploring == (departure > 0.01)


def test_the_filter_default_follows_the_rule_and_a_rule_without_ecm_is_refused():
    def resolved(jsdr: dict):
        return parse_scenario({**CSTR, "jsdr": jsdr}).jsdr.input_filter.value

    assert resolved({}) == "outside"  # the paper's rule: the engine filters, as the paper's code
    assert resolved({"alpha": {"rule": "value_of_information"}}) == "decision"
    assert resolved({"alpha": {"rule": "value_of_information"}, "input_filter": "skip_exploring"}) == "skip_exploring"
    with pytest.raises(ValueError, match="ecm_reference"):
        parse_scenario({**CSTR, "jsdr": {"alpha": {"rule": "value_of_information"}, "ecm_reference": False}})
