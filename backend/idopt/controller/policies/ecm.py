"""Expected cost minimization (Eq. 11-12): every model's MA optimum, scored by the belief-weighted
modified cost under every model; the identified model is the most probable (Eq. 17)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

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


class Ecm:
    """ECM; identification = argmax belief."""

    name = "ecm"

    def __init__(self, build: Build):
        self.case, self.models = build.case, build.models
        self.names = [m.name for m in build.models]
        self.steps = MaSteps(build.case, build.models, build.rebuild)
        self.on_failure = build.on_failure

    def expected_cost(self, ctx: CycleContext, u: np.ndarray) -> float:
        """V(u) = sum_m rho_m phi(u, y_ad,m(u)), each model's modified prediction at u."""
        rho = ctx.belief.probabilities
        mods = ctx.modifiers
        total = 0.0
        for j, model in enumerate(self.models):
            if rho[j] == 0.0:  # exact: the term is zero
                continue
            ss = model.solve(u, ctx.thetas[j], ctx.start_state(j))
            if not ss.success:
                return float("inf")
            y_ad = ss.y + mods.epsilon[j] + mods.lam[j] @ (u - ctx.u_k)
            total += rho[j] * self.case.phi(u, y_ad)
        return total

    def decide(self, ctx: CycleContext) -> Decision:
        identified = ctx.belief.map_estimate()
        sols = [self.steps.solve(ctx, i) for i in range(len(self.models))]
        seconds = sum(s.result.seconds for s in sols)
        # as the original CSTR code, a failed solve's returned point is scored like the others
        scored = [s.result.success or (self.on_failure is OnFailure.apply_returned and np.all(np.isfinite(s.u)))
                  for s in sols]
        values = np.array([self.expected_cost(ctx, s.u) if ok else np.inf for s, ok in zip(sols, scored, strict=True)])
        inputs = self.case.input_names
        finite = np.any(np.isfinite(values))
        i = int(np.argmin(values)) if finite else None
        details = EcmDetails(
            candidates={n: dict(zip(inputs, s.u.tolist(), strict=True)) for n, s in zip(self.names, sols, strict=True)},
            expected_cost={n: (float(v) if np.isfinite(v) else None) for n, v in zip(self.names, values, strict=True)},
            applied_candidate=None if i is None else self.names[i],
            nlp={n: nlp_outcome(s.result) for n, s in zip(self.names, sols, strict=True)})
        failed = next((s.result.status for s in sols if not s.result.success), None)
        stop = failed is not None and self.on_failure is OnFailure.stop
        if i is None:
            return Decision(None, identified, failed or "no_finite_candidate", seconds, details, stop=stop)
        return Decision(sols[i].u, identified, "ok", seconds, details, stop=stop)


SPEC = PolicySpec("ecm", Ecm, EcmDetails, None, "expected cost minimization under the belief")
