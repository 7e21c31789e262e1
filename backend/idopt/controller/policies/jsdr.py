"""Jensen-Shannon divergence regularization (Eq. 15-17): the joint NLP at each of a set of weights
alpha, one of them applied; the identified model is the most probable (Eq. 17)."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from idopt.controller.jsdr_nlp import Divergence, JsdrInputs, JsdrProblem, JsdrSolution
from idopt.controller.policies.base import Build, CycleContext, Decision, OnFailure, PolicySpec, Settings
from idopt.data import Number, Record
from idopt.files import DataFile, resolve_data_file
from idopt.simulator.noise import STREAM_ALGORITHM, stream


class AlphaRule(StrEnum):
    """How the applied alpha is picked among the candidates."""

    #: alpha minimizing the optimal value V*(alpha) (Eq. 16 read as min over alpha of the regularized cost)
    min_value = "min_value"
    #: alpha maximizing the optimal value (the original CSTR code's rule)
    max_value = "max_value"


def read_alpha_draws(path: str) -> np.ndarray:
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
        raise ValueError(f"{path}: expected {{\"draws\": [[U_1, ..., U_n] per cycle]}} of finite numbers")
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
    draws: DataFile = Field(default=None, description="JSON {'draws': [[U_1..U_strata] per cycle]}: the "
                                                      "strata's uniform draws instead of the seeded stream")

    @field_validator("draws", mode="after")
    @classmethod
    def _draws_file(cls, value, info: ValidationInfo):
        path = resolve_data_file(value, info)
        if path is not None:
            n = read_alpha_draws(path).shape[1]
            strata = info.data.get("strata")
            if strata is not None and n != strata:
                raise ValueError(f"{path}: {n} draws per cycle, but strata is {strata}")
        return path

    @model_validator(mode="after")
    def _some_candidate(self) -> AlphaSettings:
        if not self.values and not self.strata:
            raise ValueError("give candidate 'values' or 'strata' > 0")
        return self


class JsdrSettings(Settings):
    """The scenario section ``jsdr``: the joint NLP (``idopt.controller.jsdr_nlp``) and the alphas."""

    divergence: Divergence
    divergence_weight: float = Field(gt=0, le=1e6, description="w in alpha E[phi] / cost_scale - w (1 - alpha) D")
    cost_scale: Annotated[float, Field(gt=0, le=1e12)] | Literal["case"] = Field(
        description="phi scale; 'case' = the case's nominal |phi|")
    modifier_sign: Literal[1, -1]
    sensitivity_sign: Literal[1, -1]
    output_bounds: bool
    constraint_belief: float = Field(ge=0, le=1, description="a model's constraints hold while its belief is at "
                                                             "least this (0: every model)")
    inputs: JsdrInputs = Field(default=JsdrInputs.shared,
                               description="one input shared by the models, or a copy per model tied by "
                                           "equality constraints (as coded: the same optima, another IPOPT path)")
    alpha: AlphaSettings


class AlphaSolve(Record):
    """One solve of the joint JSDR NLP at a weight alpha."""

    alpha: float
    u: list[float] = Field(description="optimal input, before the input filter (case order)")
    value: Number = Field(description="optimal value V*(alpha)")
    status: str = Field(description="IPOPT's return status")
    iterations: int = Field(default=0, description="IPOPT iterations")
    candidate: bool = Field(description="eligible for the choice (else solved only for the band)")


class JsdrDetails(Record):
    """JSDR: the joint NLP at each alpha and the applied alpha."""

    kind: Literal["jsdr"] = "jsdr"
    alphas: list[AlphaSolve]
    alpha: Number = Field(default=None, description="the applied alpha (null: no eligible solve succeeded)")


class Jsdr:
    """One joint NLP per alpha; identification = argmax belief."""

    name = "jsdr"

    def __init__(self, build: Build):
        s: JsdrSettings = build.settings
        case = build.case
        cost_scale = case.objective_scale if s.cost_scale == "case" else float(s.cost_scale)
        self.problem = JsdrProblem(case, build.models, build.observation_model.cholesky, s, cost_scale,
                                   build.rebuild)
        self.alpha = s.alpha
        self.draws = read_alpha_draws(s.alpha.draws) if s.alpha.draws else None
        if self.draws is not None and len(self.draws) < build.horizon:
            raise ValueError(f"alpha draws {s.alpha.draws} hold {len(self.draws)} cycles; "
                             f"the run needs {build.horizon}")
        self.seed = build.seed
        # the original JSDR code stopped the run when any alpha's solve failed
        self.stop_on_failure = build.on_failure is not OnFailure.hold

    def alphas(self, cycle: int) -> tuple[list[float], list[float]]:
        """(candidate alphas for the choice, alphas solved only for the band)."""
        candidates = list(self.alpha.values)
        n = self.alpha.strata
        if n:
            draws = (self.draws[cycle - 1] if self.draws is not None
                     else stream(self.seed, STREAM_ALGORITHM, cycle).uniform(size=n))
            candidates += [(i + draws[i]) / n for i in range(n)]
        return candidates, list(self.alpha.band_only)

    def decide(self, ctx: CycleContext) -> Decision:
        identified = ctx.belief.map_estimate()
        candidates, band_only = self.alphas(ctx.cycle)
        mods = ctx.modifiers
        solved: list[tuple[JsdrSolution, bool]] = []
        for a, is_candidate in [(a, True) for a in candidates] + [(a, False) for a in band_only]:
            sol = self.problem.solve(a, ctx.belief.probabilities, ctx.u_k, ctx.thetas, mods.epsilon,
                                     mods.lam, ctx.predictions, ctx.start_states)
            solved.append((sol, is_candidate))
        seconds = sum(s.result.seconds for s, _ in solved)
        alphas = [AlphaSolve(alpha=s.alpha, u=s.u.tolist(), value=s.value, status=s.result.status,
                             iterations=s.result.iterations, candidate=c) for s, c in solved]
        ok = [s for s, c in solved if c and s.result.success]
        failed = next((s.result.status for s, _ in solved if not s.result.success), None)
        if not ok or (failed is not None and self.stop_on_failure):
            return Decision(None, identified, failed or "no_candidate", seconds, JsdrDetails(alphas=alphas),
                            stop=failed is not None and self.stop_on_failure)
        pick = min if self.alpha.rule is AlphaRule.min_value else max
        best = pick(ok, key=lambda s: s.value)
        good = np.array([s.u for s, _ in solved if s.result.success])
        return Decision(best.u, identified, "ok", seconds, JsdrDetails(alphas=alphas, alpha=best.alpha),
                        target_band=(good.min(axis=0), good.max(axis=0)))


SPEC = PolicySpec("jsdr", Jsdr, JsdrDetails, JsdrSettings,
                  "expected cost against the Jensen-Shannon divergence of the predictions, over weights alpha")
