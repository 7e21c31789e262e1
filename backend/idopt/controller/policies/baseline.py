"""Alg. 1 (the baseline): the model with the least total modifier (Eq. 7-8), then its MA step."""

from __future__ import annotations

from enum import StrEnum
from typing import Literal

import numpy as np
from pydantic import Field

from idopt.arrays import FloatArray
from idopt.controller.policies.base import (
    Build,
    CycleContext,
    Decision,
    NlpOutcome,
    OnFailure,
    PolicySpec,
    Settings,
    nlp_outcome,
)
from idopt.controller.policies.ma import MaSteps
from idopt.data import Named, Record


class TotalModifier(StrEnum):
    #: psi = ||eps||_F + ||lam||_F of the raw residuals (Eq. 7)
    frobenius = "frobenius"
    #: psi = ||eps||^2 + ||lam||_F^2 (the original code)
    squared = "squared"


class BaselineSettings(Settings):
    total_modifier: TotalModifier = Field(description="frobenius (Eq. 7) or squared (the original code)")


class BaselineDetails(Record):
    """Alg. 1: the total modifier of every model and the MA step of the least."""

    kind: Literal["baseline"] = "baseline"
    total_modifier: Named
    candidates: dict[str, Named] = Field(description="MA optimum of the selected model, before the input filter")
    applied_candidate: str
    nlp: dict[str, NlpOutcome] = Field(default_factory=dict, description="the MA solve of the selected model")


class Baseline:
    """Alg. 1: the model with the least total modifier, then its MA step."""

    name = "baseline"

    def __init__(self, build: Build):
        self.names = [m.name for m in build.models]
        self.inputs = build.case.input_names
        self.total_modifier = TotalModifier(build.settings.total_modifier)
        self.steps = MaSteps(build.case, build.models, build.rebuild)
        self.on_failure = build.on_failure

    def total_modifiers(self, ctx: CycleContext) -> FloatArray:
        r_y, r_g = ctx.raw_residuals()
        n_y: FloatArray = np.sqrt(np.sum(r_y**2, axis=1))
        n_g: FloatArray = np.sqrt(np.sum(r_g**2, axis=(1, 2)))
        if self.total_modifier is TotalModifier.squared:
            return n_y**2 + n_g**2
        return n_y + n_g

    def decide(self, ctx: CycleContext) -> Decision:
        psi = self.total_modifiers(ctx)
        i = int(np.argmin(psi))
        sol = self.steps.solve(ctx, i)
        name = self.names[i]
        details = BaselineDetails(
            total_modifier=dict(zip(self.names, psi.tolist(), strict=True)),
            candidates={name: dict(zip(self.inputs, sol.u.tolist(), strict=True))},
            applied_candidate=name,
            nlp={name: nlp_outcome(sol.result)},
        )
        if sol.result.success:
            return Decision(sol.u, name, "ok", sol.result.seconds, details)
        # as the original CSTR code: whatever IPOPT returned (its status stays in the record)
        returned = sol.u if self.on_failure is OnFailure.apply_returned and np.all(np.isfinite(sol.u)) else None
        return Decision(
            returned, name, sol.result.status, sol.result.seconds, details, stop=self.on_failure is OnFailure.stop
        )


SPEC = PolicySpec(
    "baseline",
    Baseline,
    BaselineDetails,
    BaselineSettings,
    "Alg. 1: the model with the least total modifier, then its MA step",
    identifies_by_belief=False,
)
