"""Expected cost minimization (Eq. 11-12): every model's MA optimum, scored by the belief-weighted
modified cost under every model; the identified model is the most probable (Eq. 17)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field

from idopt.arrays import BoolArray, FloatArray
from idopt.controller.economic import EconomicSolution
from idopt.controller.policies.base import (
    Build,
    CycleContext,
    Decision,
    NlpOutcome,
    OnFailure,
    PolicySpec,
    nlp_outcome,
)
from idopt.controller.policies.ma import MaSteps
from idopt.data import Named, Number, Record


class EcmDetails(Record):
    """ECM: every model's MA optimum, scored by the belief-weighted modified cost."""

    kind: Literal["ecm"] = "ecm"
    candidates: dict[str, Named] = Field(description="each model's MA optimum, before the input filter")
    expected_cost: dict[str, Number] = Field(description="V_i of each candidate (null: its solve failed)")
    applied_candidate: str | None = None
    nlp: dict[str, NlpOutcome] = Field(default_factory=dict, description="each model's MA solve")


@dataclass(frozen=True)
class EcmEvaluation:
    """ECM's figures at one cycle.

    Attributes:
        solutions: each model's MA optimum (the candidates), M of them.
        values: V of each candidate, shape (M,) (inf: its solve failed).
        costs: costs[i, j] = model j's modified cost at candidate i's input, shape (M, M) (NaN: not solved).
        chosen: the candidate with the least V (None: none finite).
    """

    solutions: list[EconomicSolution]
    values: FloatArray
    costs: FloatArray
    chosen: int | None


class Ecm:
    """ECM; identification = argmax belief."""

    name = "ecm"

    def __init__(self, build: Build):
        self.case, self.models = build.case, build.models
        self.names = [m.name for m in build.models]
        self.steps = MaSteps(build.case, build.models, build.rebuild)
        self.on_failure = build.on_failure

    def model_costs(self, ctx: CycleContext, u: FloatArray, also: BoolArray | None = None) -> tuple[float, FloatArray]:
        """V(u) = sum_m rho_m phi(u, y_ad,m(u)), and each model's phi(u, y_ad,m(u)), shape (M,).

        A model of zero belief is not solved (its cost is NaN) unless ``also`` (bool, (M,)) asks
        for it; V is inf if a solve of a model of nonzero belief fails.
        """
        rho = ctx.belief.probabilities
        mods = ctx.modifiers
        costs = np.full(len(self.models), np.nan)
        total = 0.0
        for j, model in enumerate(self.models):
            counted = rho[j] != 0.0  # exact: a zero term adds nothing
            if not counted and (also is None or not also[j]):
                continue
            ss = model.solve(u, ctx.thetas[j], ctx.start_state(j))
            if not ss.success:
                if counted:
                    return float("inf"), costs
                continue
            y_ad = ss.y + mods.epsilon[j] + mods.lam[j] @ (u - ctx.u_k)
            costs[j] = self.case.phi(u, y_ad)
            if counted:
                total += rho[j] * costs[j]
        return total, costs

    def expected_cost(self, ctx: CycleContext, u: FloatArray) -> float:
        """V(u) = sum_m rho_m phi(u, y_ad,m(u)), each model's modified prediction at u."""
        return self.model_costs(ctx, u)[0]

    def evaluate(self, ctx: CycleContext, also: BoolArray | None = None) -> EcmEvaluation:
        """Every model's MA optimum and the cost of each under every model (of nonzero belief, and
        those ``also`` names, bool (M,))."""
        sols = [self.steps.solve(ctx, i) for i in range(len(self.models))]
        costs = np.full((len(sols), len(self.models)), np.nan)
        values = np.full(len(sols), np.inf)
        # as the original CSTR code, a failed solve's returned point is scored like the others
        scored = [
            s.result.success or (self.on_failure is OnFailure.apply_returned and np.all(np.isfinite(s.u))) for s in sols
        ]
        for i, (s, ok) in enumerate(zip(sols, scored, strict=True)):
            if ok:
                values[i], costs[i] = self.model_costs(ctx, s.u, also)
        finite = np.any(np.isfinite(values))
        return EcmEvaluation(sols, values, costs, int(np.argmin(values)) if finite else None)

    def decide(self, ctx: CycleContext) -> Decision:
        return self.decision(ctx, self.evaluate(ctx))

    def decision(self, ctx: CycleContext, ev: EcmEvaluation) -> Decision:
        """ECM's decision from its evaluation."""
        identified = ctx.belief.map_estimate()
        sols, values, i = ev.solutions, ev.values, ev.chosen
        seconds = sum(s.result.seconds for s in sols)
        inputs = self.case.input_names
        details = EcmDetails(
            candidates={n: dict(zip(inputs, s.u.tolist(), strict=True)) for n, s in zip(self.names, sols, strict=True)},
            expected_cost={n: (float(v) if np.isfinite(v) else None) for n, v in zip(self.names, values, strict=True)},
            applied_candidate=None if i is None else self.names[i],
            nlp={n: nlp_outcome(s.result) for n, s in zip(self.names, sols, strict=True)},
        )
        failed = next((s.result.status for s in sols if not s.result.success), None)
        stop = failed is not None and self.on_failure is OnFailure.stop
        if i is None:
            return Decision(None, identified, failed or "no_finite_candidate", seconds, details, stop=stop)
        return Decision(sols[i].u, identified, "ok", seconds, details, stop=stop)


SPEC = PolicySpec("ecm", Ecm, EcmDetails, None, "expected cost minimization under the belief")
