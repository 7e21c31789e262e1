"""Jensen-Shannon divergence regularization (Eq. 15-17): the joint NLP at each of a set of weights
alpha, one of them applied; the identified model is the most probable (Eq. 17)."""

from __future__ import annotations

import json
import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from idopt.arrays import FloatArray
from idopt.controller import exploration
from idopt.controller.jsdr_nlp import Divergence, JsdrInputs, JsdrProblem, JsdrSolution
from idopt.controller.policies.base import Build, CycleContext, Decision, OnFailure, PolicySpec, Settings
from idopt.controller.policies.ecm import Ecm, EcmEvaluation
from idopt.data import Named, Number, Record
from idopt.files import DataFile, resolve_data_file
from idopt.simulator.noise import STREAM_ALGORITHM, stream


class AlphaRule(StrEnum):
    """How the applied alpha is picked among the candidates."""

    #: alpha minimizing the optimal value V*(alpha) (Eq. 16 read as min over alpha of the regularized cost)
    min_value = "min_value"
    #: alpha maximizing the optimal value (the original CSTR code's rule)
    max_value = "max_value"
    #: ECM's input, or the joint NLP's optimum at the price of a nat when the information is worth
    #: its expected cost (idopt.controller.exploration; docs/method.md "When is exploring worth it?")
    value_of_information = "value_of_information"


class InputFilter(StrEnum):
    """How a JSDR target reaches the plant."""

    #: the engine filters every target, u_{k+1} = u_k + K_u (u* - u_k) (the paper's code)
    outside = "outside"
    #: the NLP optimises the input the plant will see: its input is bounded to what one filtered
    #: step reaches, u_k + K_u ([lb, ub] - u_k), and its optimum is applied as it is
    decision = "decision"
    #: a target that departs from ECM's input (beyond ``exploration_tolerance``) is applied whole;
    #: every other target is filtered as usual
    skip_exploring = "skip_exploring"


def read_alpha_draws(path: str) -> FloatArray:
    """Uniform draws of the random alpha strata from a JSON file ``{"draws": [[U_1, ..., U_n], ...]}``
    (row k-1 holds cycle k's n draws, each in [0, 1]); shape (cycles, n). Raises ValueError."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read alpha draws: {exc}") from None
    raw = data.get("draws") if isinstance(data, dict) else None
    try:
        draws = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        draws = np.zeros(0)
    if draws.ndim != 2 or draws.size == 0 or not np.all(np.isfinite(draws)):
        raise ValueError(f'{path}: expected {{"draws": [[U_1, ..., U_n] per cycle]}} of finite numbers')
    if np.any((draws < 0) | (draws > 1)):
        raise ValueError(f"{path}: every draw must lie in [0, 1]")
    return draws


class AlphaSettings(Settings):
    """The alpha set of JSDR and the rule that picks one. A number (or list of numbers) in place
    of this mapping means those fixed candidates without strata (``jsdr.alpha: 0.95``).

    ``strata`` > 0 adds one uniform random alpha in each of ``strata`` equal slices of [0, 1] per
    cycle (the original code's 10): alpha_i = (i + U_i) / strata, with U from the run's own
    stream or the given ``draws``; ``band_only`` are solved for the band only (the code's 0 and 1).
    """

    rule: AlphaRule
    values: list[Annotated[float, Field(ge=0, le=1)]] = Field(default_factory=list, max_length=100)
    strata: int = Field(default=0, ge=0, le=100)
    band_only: list[Annotated[float, Field(ge=0, le=1)]] = Field(default_factory=list, max_length=100)
    draws: DataFile = Field(
        default=None,
        description="JSON {'draws': [[U_1..U_strata] per cycle]}: the "
        "strata's uniform draws instead of the seeded stream",
    )
    horizon: float = Field(
        default=20.0,
        ge=0,
        le=1e6,
        description="value_of_information: T, the cycles the plant runs on what is learned "
        "now; a nat is worth T U(rho) / H(rho)",
    )
    identification_value: float = Field(
        default=0.0,
        ge=0,
        description="value_of_information: beta, what a cycle with the right model identified "
        "is worth, in the units of phi (the paper's Eq. 9 reward); 0: information "
        "is worth only the regret it removes",
    )
    min_gain: float = Field(
        default=1e-3,
        ge=0,
        description="value_of_information: the least extra expected "
        "information (nats) that justifies leaving ECM's input",
    )

    @field_validator("draws", mode="after")
    @classmethod
    def _draws_file(cls, value: str | None, info: ValidationInfo) -> str | None:
        path = resolve_data_file(value, info)
        if path is not None:
            n = read_alpha_draws(path).shape[1]
            strata = info.data.get("strata")
            if strata is not None and n != strata:
                raise ValueError(f"{path}: {n} draws per cycle, but strata is {strata}")
        return path

    @model_validator(mode="after")
    def _some_candidate(self) -> AlphaSettings:
        if self.rule is AlphaRule.value_of_information:
            return self  # it derives its alpha (values, strata and band_only are not used)
        if not self.values and not self.strata:
            raise ValueError("give candidate 'values' or 'strata' > 0")
        return self


class JsdrSettings(Settings):
    """The scenario section ``jsdr``: the joint NLP (``idopt.controller.jsdr_nlp``) and the alphas."""

    divergence: Divergence
    divergence_weight: float = Field(gt=0, le=1e6, description="w in alpha E[phi] / cost_scale - w (1 - alpha) D")
    cost_scale: Annotated[float, Field(gt=0, le=1e12)] | Literal["case"] = Field(
        description="phi scale; 'case' = the case's nominal |phi|"
    )
    modifier_sign: Literal[1, -1]
    sensitivity_sign: Literal[1, -1]
    output_bounds: bool
    constraint_belief: float = Field(
        ge=0, le=1, description="a model's constraints hold while its belief is at least this (0: every model)"
    )
    inputs: JsdrInputs = Field(
        default=JsdrInputs.shared,
        description="one input shared by the models, or a copy per model tied by "
        "equality constraints (as coded: the same optima, another IPOPT path)",
    )
    alpha: AlphaSettings
    ecm_reference: bool = Field(
        default=True,
        description="also solve ECM's problem at every cycle: its input is recorded, the "
        "exploration metric and the value_of_information rule need it",
    )
    input_filter: InputFilter | None = Field(
        default=None,
        description="outside: the engine filters every target; decision: the NLP optimises the "
        "filtered input (bounded to one filtered step) and it is applied as is; "
        "skip_exploring: a target that departs from ECM's is applied whole. Default: "
        "decision for the value_of_information rule, outside otherwise",
    )
    exploration_tolerance: float = Field(
        default=0.01,
        gt=0,
        le=1,
        description="a target departs from ECM's when an input differs by more than this fraction of its range",
    )

    @model_validator(mode="after")
    def _resolve(self) -> JsdrSettings:
        voi = self.alpha.rule is AlphaRule.value_of_information
        if self.input_filter is None:
            self.input_filter = InputFilter.decision if voi else InputFilter.outside
        if (voi or self.input_filter is InputFilter.skip_exploring) and not self.ecm_reference:
            raise ValueError("the value_of_information rule and input_filter skip_exploring need ecm_reference")
        return self


class AlphaSolve(Record):
    """One solve of the joint JSDR NLP at a weight alpha."""

    alpha: float
    u: list[float] = Field(description="optimal input, before the input filter (case order)")
    value: Number = Field(description="optimal value V*(alpha)")
    status: str = Field(description="IPOPT's return status")
    iterations: int = Field(default=0, description="IPOPT iterations")
    candidate: bool = Field(description="eligible for the choice (else solved only for the band)")


class ValueOfInformation(Record):
    """The value-of-information rule at one cycle (phi units unless stated)."""

    regret: float = Field(description="expected regret of ECM's input under the belief")
    misidentification: float = Field(description="identification_value (1 - max rho)")
    uncertainty_cost: float = Field(description="U = regret + misidentification, per cycle")
    entropy: float = Field(description="H(rho), nats")
    price: float = Field(description="lambda = T U / H: the worth of a nat")
    alpha: Number = Field(default=None, description="the alpha of that price (null: price 0, nothing solved)")
    exploit_expected_cost: Number = Field(
        default=None,
        description="E_rho[phi] at the NLP's alpha = 1 optimum as applied (the exploiting input of the same set)",
    )
    explore_expected_cost: Number = Field(default=None, description="E_rho[phi] at the exploring input as applied")
    exploit_information: Number = Field(default=None, description="JS at the alpha = 1 optimum as applied, nats")
    explore_information: Number = Field(default=None, description="JS at the exploring input as applied, nats")
    margin: Number = Field(default=None, description="price (JS gain) - max(cost loss, 0); explores when > 0")
    explore: bool = Field(default=False, description="the rule chose the exploring input")


class JsdrDetails(Record):
    """JSDR: the joint NLP at each alpha, the applied alpha, and ECM's input at the same state."""

    kind: Literal["jsdr"] = "jsdr"
    alphas: list[AlphaSolve]
    alpha: Number = Field(
        default=None,
        description="the applied alpha (null: no eligible solve succeeded; "
        "value_of_information: 1 when ECM's input is applied)",
    )
    ecm_target: Named | None = Field(default=None, description="ECM's target at this state (null: not computed)")
    ecm_u_next: Named | None = Field(default=None, description="the input ECM would apply next at this state")
    departure: Number = Field(default=None, description="max over inputs of |u_next - ecm_u_next| / input range")
    exploring: bool = Field(default=False, description="the target departs from ECM's by more than the tolerance")
    filter_skipped: bool = Field(
        default=False,
        description="the engine applied the target whole (input_filter "
        "decision: the NLP's optimum is the filtered input; "
        "skip_exploring: an exploring target)",
    )
    value_of_information: ValueOfInformation | None = None


class Jsdr:
    """One joint NLP per alpha; identification = argmax belief. With ``ecm_reference`` it also
    solves ECM's problem at the same state, records ECM's input, and (``value_of_information``)
    leaves it only when the information is worth its expected cost."""

    name = "jsdr"

    def __init__(self, build: Build):
        s: JsdrSettings = build.settings
        case = build.case
        self.case, self.models = case, build.models
        self.cost_scale = case.objective_scale if s.cost_scale == "case" else float(s.cost_scale)
        self.problem = JsdrProblem(
            case, build.models, build.observation_model.cholesky, s, self.cost_scale, build.rebuild
        )
        self.settings = s
        self.alpha = s.alpha
        self.draws = read_alpha_draws(s.alpha.draws) if s.alpha.draws else None
        if self.draws is not None and len(self.draws) < build.horizon:
            raise ValueError(
                f"alpha draws {s.alpha.draws} hold {len(self.draws)} cycles; the run needs {build.horizon}"
            )
        self.seed = build.seed
        self.observation_model = build.observation_model
        self.ecm = Ecm(build) if s.ecm_reference else None
        self.filter = s.input_filter
        self.u_range = case.u_ub - case.u_lb
        # the original JSDR code stopped the run when any alpha's solve failed
        self.stop_on_failure = build.on_failure is not OnFailure.hold

    def alphas(self, cycle: int) -> tuple[list[float], list[float]]:
        """(candidate alphas for the choice, alphas solved only for the band)."""
        candidates = list(self.alpha.values)
        n = self.alpha.strata
        if n:
            draws = (
                self.draws[cycle - 1]
                if self.draws is not None
                else stream(self.seed, STREAM_ALGORITHM, cycle).uniform(size=n)
            )
            candidates += [(i + draws[i]) / n for i in range(n)]
        return candidates, list(self.alpha.band_only)

    def _solve(self, ctx: CycleContext, alpha: float, rho: FloatArray | None = None) -> JsdrSolution:
        """The joint NLP at one alpha (at the belief ``rho``, default the cycle's posterior)."""
        mods = ctx.modifiers
        rho = ctx.belief.probabilities if rho is None else rho
        u_bounds = None
        if self.filter is InputFilter.decision:  # the inputs one filtered step reaches
            g, u_k = ctx.input_gain, ctx.u_k
            u_bounds = (u_k + g * (self.case.u_lb - u_k), u_k + g * (self.case.u_ub - u_k))
        return self.problem.solve(
            alpha, rho, ctx.u_k, ctx.thetas, mods.epsilon, mods.lam, ctx.predictions, ctx.start_states, u_bounds
        )

    def _whole(self, exploring: bool) -> bool:
        """Whether an NLP optimum is applied as it is (not through the engine's filter)."""
        return self.filter is InputFilter.decision or (exploring and self.filter is InputFilter.skip_exploring)

    def _applied(self, ctx: CycleContext, target: FloatArray, whole: bool) -> FloatArray:
        """The input the plant will see for a target."""
        return target if whole else ctx.u_k + ctx.input_gain * (target - ctx.u_k)

    def decide(self, ctx: CycleContext) -> Decision:
        voi = self.alpha.rule is AlphaRule.value_of_information
        # the rule weighs the belief after the Markov prediction: its models need costs too
        also = ctx.belief.predicted() >= exploration.NEGLIGIBLE_BELIEF if voi else None
        ev = self.ecm.evaluate(ctx, also) if self.ecm is not None else None
        ecm_seconds = sum(sol.result.seconds for sol in ev.solutions) if ev is not None else 0.0
        if voi:
            assert ev is not None  # the settings require ecm_reference
            decision = self._value_of_information(ctx, ev)
        else:
            decision = self._over_alphas(ctx)
        decision.seconds += ecm_seconds
        return decision if ev is None else self._against_ecm(ctx, ev, decision)

    def _over_alphas(self, ctx: CycleContext) -> Decision:
        """The paper's and the code's rules: the NLP at each alpha, the least (or largest) V*(alpha)."""
        identified = ctx.belief.map_estimate()
        candidates, band_only = self.alphas(ctx.cycle)
        order = [(a, True) for a in candidates] + [(a, False) for a in band_only]
        solved = [(self._solve(ctx, a), c) for a, c in order]
        seconds = sum(s.result.seconds for s, _ in solved)
        alphas = [_alpha_solve(s, c) for s, c in solved]
        ok = [s for s, c in solved if c and s.result.success]
        failed = next((s.result.status for s, _ in solved if not s.result.success), None)
        if not ok or (failed is not None and self.stop_on_failure):
            return Decision(
                None,
                identified,
                failed or "no_candidate",
                seconds,
                JsdrDetails(alphas=alphas),
                stop=failed is not None and self.stop_on_failure,
            )
        pick = min if self.alpha.rule is AlphaRule.min_value else max
        best = pick(ok, key=lambda s: s.value)
        good = np.array([s.u for s, _ in solved if s.result.success])
        return Decision(
            best.u,
            identified,
            "ok",
            seconds,
            JsdrDetails(alphas=alphas, alpha=best.alpha),
            target_band=(good.min(axis=0), good.max(axis=0)),
        )

    def _value_of_information(self, ctx: CycleContext, ev: EcmEvaluation) -> Decision:
        """ECM's input, or the NLP's optimum at the price of a nat where the information it adds over
        the NLP's pure expected-cost optimum (alpha = 1, the same input set) is worth its extra cost."""
        identified = ctx.belief.map_estimate()
        if ev.chosen is None:
            failed = next((s.result.status for s in ev.solutions if not s.result.success), "no_finite_candidate")
            return Decision(None, identified, f"ecm_reference:{failed}", 0.0, JsdrDetails(alphas=[]))
        a = self.alpha
        # The next measurement updates the belief after the Markov prediction (a degrading plant
        # may have moved): that is the uncertainty it can remove.
        rho = ctx.belief.predicted()
        price = exploration.price_of_information(rho, ev.costs, ev.chosen, a.horizon, a.identification_value)
        u_ecm = ev.solutions[ev.chosen].u
        record: dict[str, Any] = dict(
            regret=price.regret,
            misidentification=price.misidentification,
            uncertainty_cost=price.cost,
            entropy=price.entropy,
            price=price.price,
        )
        if price.price <= 0:  # nothing to learn that is worth anything: ECM
            voi = ValueOfInformation(**record)
            return Decision(u_ecm, identified, "ok", 0.0, JsdrDetails(alphas=[], alpha=1.0, value_of_information=voi))
        alpha = exploration.alpha_for_price(price.price, self.cost_scale, self.settings.divergence_weight)
        sol_e, sol_1 = self._solve(ctx, alpha, rho), self._solve(ctx, 1.0, rho)
        seconds = sol_e.result.seconds + sol_1.result.seconds
        alphas = [_alpha_solve(sol_e, True), _alpha_solve(sol_1, True)]
        if not (sol_e.result.success and sol_1.result.success):
            voi = ValueOfInformation(**record, alpha=alpha)
            return Decision(
                u_ecm, identified, "ok", seconds, JsdrDetails(alphas=alphas, alpha=1.0, value_of_information=voi)
            )
        whole = self._whole(True)
        v_e, v_1 = self._applied(ctx, sol_e.u, whole), self._applied(ctx, sol_1.u, whole)
        t1, te = self.terms(ctx, v_1, rho), self.terms(ctx, v_e, rho)
        choice = exploration.choose(t1, te, price.price, a.min_gain)
        v0 = ctx.u_k + ctx.input_gain * (u_ecm - ctx.u_k)
        explore = choice.explore and self._departure(v_e, v0) > self.settings.exploration_tolerance
        voi = ValueOfInformation(
            **record,
            alpha=alpha,
            exploit_expected_cost=t1.expected_cost,
            explore_expected_cost=te.expected_cost,
            exploit_information=t1.information,
            explore_information=te.information,
            margin=choice.margin,
            explore=explore,
        )
        band = (np.minimum(u_ecm, sol_e.u), np.maximum(u_ecm, sol_e.u))
        return Decision(
            sol_e.u if explore else u_ecm,
            identified,
            "ok",
            seconds,
            JsdrDetails(alphas=alphas, alpha=alpha if explore else 1.0, value_of_information=voi),
            target_band=band,
        )

    def terms(self, ctx: CycleContext, u: FloatArray, rho: FloatArray) -> exploration.Terms:
        """E_rho[phi] (each model's modified prediction) and the JS of the predictions at input u,
        over the models of non-negligible belief; infinite cost if a model has no steady state there."""
        keep = [j for j in range(len(self.models)) if rho[j] >= exploration.NEGLIGIBLE_BELIEF]
        mods = ctx.modifiers
        costs, z = [], []
        for j in keep:
            ss = self.models[j].solve(u, ctx.thetas[j], ctx.start_state(j))
            if not ss.success:
                return exploration.Terms(math.inf, math.nan)
            costs.append(self.case.phi(u, ss.y + mods.epsilon[j] + mods.lam[j] @ (u - ctx.u_k)))
            z.append(np.concatenate([ss.y, ss.dydu.T.ravel()]))
        p = rho[keep] / rho[keep].sum()
        kl = exploration.pairwise_kl(self.observation_model.whiten(np.array(z)))
        return exploration.Terms(float(p @ np.array(costs)), exploration.js_variational(p, kl))

    def _departure(self, u: FloatArray, v: FloatArray) -> float:
        return float(np.max(np.abs(np.asarray(u) - np.asarray(v)) / self.u_range))

    def _against_ecm(self, ctx: CycleContext, ev: EcmEvaluation, decision: Decision) -> Decision:
        """Record ECM's input at this state and whether the target departs from it; set the gain
        the engine applies under ``input_filter``."""
        details = decision.details
        assert isinstance(details, JsdrDetails)
        if ev.chosen is None:
            return decision
        names = self.case.input_names
        u_ecm = ev.solutions[ev.chosen].u
        ecm_next = ctx.u_k + ctx.input_gain * (u_ecm - ctx.u_k)
        update: dict[str, object] = {"ecm_target": named(names, u_ecm), "ecm_u_next": named(names, ecm_next)}
        if decision.u_target is not None:
            if self.alpha.rule is AlphaRule.value_of_information:  # ECM's own target is filtered
                exploring = bool(details.value_of_information and details.value_of_information.explore)
                whole = exploring and self._whole(True)
            else:
                planned = self._applied(ctx, decision.u_target, self._whole(False))
                exploring = self._departure(planned, ecm_next) > self.settings.exploration_tolerance
                whole = self._whole(exploring)
            u_next = self._applied(ctx, decision.u_target, whole)
            whole = whole and ctx.input_gain != 1.0
            update |= {"departure": self._departure(u_next, ecm_next), "exploring": exploring, "filter_skipped": whole}
            decision.input_gain = 1.0 if whole else None
        decision.details = details.model_copy(update=update)
        return decision


def _alpha_solve(s: JsdrSolution, candidate: bool) -> AlphaSolve:
    return AlphaSolve(
        alpha=s.alpha,
        u=s.u.tolist(),
        value=s.value,
        status=s.result.status,
        iterations=s.result.iterations,
        candidate=candidate,
    )


def named(names: list[str], values: FloatArray) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, np.ravel(values), strict=True)}


SPEC = PolicySpec(
    "jsdr",
    Jsdr,
    JsdrDetails,
    JsdrSettings,
    "expected cost against the Jensen-Shannon divergence of the predictions, over weights alpha",
)
