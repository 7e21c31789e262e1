"""The three policies: baseline (Alg. 1), ECM (Eq. 11-12) and JSDR (Eq. 15-17).

Each policy turns one cycle's :class:`CycleContext` (the observation, every model's prediction
at u_k, the filtered modifiers and the updated belief) into a :class:`Decision`: the target
input u* (before the input filter) and the identified model.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from idopt.cases import CaseStudy
from idopt.controller.economic import EconomicProblem
from idopt.controller.jsdr import JsdrProblem, JsdrSolution
from idopt.controller.modifiers import Modifiers
from idopt.controller.nlp import NlpResult
from idopt.estimator.belief import Belief
from idopt.model import SteadyState, SteadyStateModel
from idopt.plant import Observation
from idopt.simulator.noise import STREAM_ALGORITHM, stream


@dataclass
class CycleContext:
    """Everything a policy may use at cycle k (never the plant truth, except the as-coded start)."""

    cycle: int
    observation: Observation
    thetas: np.ndarray  # (M, n_theta) per-model parameters of this cycle
    predictions: list[SteadyState]  # each model's steady state at u_k
    modifiers: Modifiers
    belief: Belief
    #: the state x each model's NLP starts from, (M, n_x); None: the model's own steady state at u_k.
    #: The as-coded start (scenario field ``nlp_start: plant_state``) is the noise-free plant state.
    start_states: np.ndarray | None = None

    @property
    def u_k(self) -> np.ndarray:
        return self.observation.u

    def start_state(self, i: int) -> np.ndarray:
        """The state model i's NLPs and steady-state solves start from, shape (n_x,)."""
        return self.predictions[i].x if self.start_states is None else self.start_states[i]


@dataclass
class Decision:
    """Outcome of a policy at one cycle.

    Attributes:
        u_target: target input u* before the input filter, shape (n_u,); None if no solve succeeded.
        identified: the reported model.
        status: "ok", or the failed solver's status.
        seconds: wall-clock time spent in NLP solves.
        details: JSON-ready extras (total modifier, candidates, alpha band, ...).
    """

    u_target: np.ndarray | None
    identified: str
    status: str = "ok"
    seconds: float = 0.0
    details: dict = field(default_factory=dict)


class TotalModifier(StrEnum):
    #: psi = ||eps||_F + ||lam||_F of the raw residuals (Eq. 7)
    frobenius = "frobenius"
    #: psi = ||eps||^2 + ||lam||_F^2 (the original code)
    squared = "squared"


class NlpStart(StrEnum):
    """Where every model's steady-state solve and NLP (MA, ECM, JSDR) starts at cycle k."""

    #: each model's own steady state (and sensitivity) at u_k, a feasible point of its equations
    model_states = "model_states"
    #: x = the current noise-free plant state for every model, u = u_k, S = the model's
    #: sensitivity at u_k (the original code; needs a simulated plant)
    plant_state = "plant_state"


class AlphaRule(StrEnum):
    #: alpha minimizing the optimal value V*(alpha) (Eq. 16 read as min over alpha of the regularized cost)
    min_value = "min_value"
    #: alpha maximizing the optimal value (the original CSTR code's rule)
    max_value = "max_value"


@dataclass(frozen=True)
class AlphaSettings:
    """Which alpha values JSDR solves and how it picks one.

    Attributes:
        rule: how the applied alpha is picked among ``values`` (and the random strata).
        values: fixed candidate alphas.
        strata: if > 0, also one uniform random alpha in each of ``strata`` equal slices of [0, 1]
            per cycle (the original code's 10): alpha_i = (i + U_i) / strata, i = 0..strata-1,
            with U drawn from the run's algorithm stream, or given by ``draws``.
        band_only: alphas solved only to draw the band (the original code solved 0 and 1).
        draws: given uniform draws U, shape (cycles, strata); row k-1 is cycle k.
    """

    rule: AlphaRule = AlphaRule.min_value
    values: tuple[float, ...] = (0.05, 0.95)
    strata: int = 0
    band_only: tuple[float, ...] = ()
    draws: np.ndarray | None = field(default=None, compare=False)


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


def _outcome(result: NlpResult) -> dict:
    """IPOPT's outcome of one solve, for the cycle record."""
    return {"status": result.status, "iterations": result.iterations}


class Policy(ABC):
    name: str

    def __init__(self, case: CaseStudy, models: list[SteadyStateModel]):
        self.case = case
        self.models = models
        self.names = [m.name for m in models]

    @abstractmethod
    def decide(self, ctx: CycleContext) -> Decision: ...

    def raw_residuals(self, ctx: CycleContext) -> tuple[np.ndarray, np.ndarray]:
        """y_p - y_m (M, n_y) and dy_p/du - dy_m/du (M, n_y, n_u) at u_k, unfiltered."""
        y = np.array([p.y for p in ctx.predictions])
        g = np.array([p.dydu for p in ctx.predictions])
        return ctx.observation.y[None] - y, ctx.observation.dydu[None] - g


class MAPolicy(Policy):
    """A policy that solves the per-model MA problems P_m."""

    def __init__(self, case: CaseStudy, models: list[SteadyStateModel], rebuild: bool = False):
        super().__init__(case, models)
        self.problems = [EconomicProblem(case, m, rebuild=rebuild) for m in models]

    def ma_step(self, ctx: CycleContext, i: int):
        mods = ctx.modifiers
        return self.problems[i].solve(ctx.u_k, ctx.thetas[i], mods.epsilon[i], mods.lam[i],
                                      ctx.start_state(i))


class Baseline(MAPolicy):
    """Alg. 1: the model with the least total modifier, then its MA step."""

    name = "baseline"

    def __init__(self, case, models, total_modifier: TotalModifier = TotalModifier.frobenius, rebuild=False):
        super().__init__(case, models, rebuild)
        self.total_modifier = TotalModifier(total_modifier)

    def total_modifiers(self, ctx: CycleContext) -> np.ndarray:
        r_y, r_g = self.raw_residuals(ctx)
        n_y = np.sqrt(np.sum(r_y**2, axis=1))
        n_g = np.sqrt(np.sum(r_g**2, axis=(1, 2)))
        if self.total_modifier is TotalModifier.squared:
            return n_y**2 + n_g**2
        return n_y + n_g

    def decide(self, ctx: CycleContext) -> Decision:
        psi = self.total_modifiers(ctx)
        i = int(np.argmin(psi))
        sol = self.ma_step(ctx, i)
        details = {"total_modifier": dict(zip(self.names, psi.tolist(), strict=True)),
                   "candidates": {self.names[i]: sol.u.tolist()}, "applied_candidate": self.names[i],
                   "nlp": {self.names[i]: _outcome(sol.result)}}
        ok = sol.result.success
        return Decision(sol.u if ok else None, self.names[i], "ok" if ok else sol.result.status,
                        sol.result.seconds, details)


class Ecm(MAPolicy):
    """Expected cost minimization: every model's MA optimum, scored by the belief-weighted
    modified cost under every model; identification = argmax belief."""

    name = "ecm"

    def expected_cost(self, ctx: CycleContext, u: np.ndarray) -> float:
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
        sols = [self.ma_step(ctx, i) for i in range(len(self.models))]
        seconds = sum(s.result.seconds for s in sols)
        values = np.array([self.expected_cost(ctx, s.u) if s.result.success else np.inf for s in sols])
        details = {"candidates": {n: s.u.tolist() for n, s in zip(self.names, sols, strict=True)},
                   "nlp": {n: _outcome(s.result) for n, s in zip(self.names, sols, strict=True)},
                   "expected_cost": dict(zip(self.names, np.where(np.isfinite(values), values, None).tolist(),
                                             strict=True))}
        if not np.any(np.isfinite(values)):
            failed = next((s.result.status for s in sols if not s.result.success), "no_finite_candidate")
            return Decision(None, identified, failed, seconds, details)
        i = int(np.argmin(values))
        details["applied_candidate"] = self.names[i]
        return Decision(sols[i].u, identified, "ok", seconds, details)


class Jsdr(Policy):
    """Jensen-Shannon divergence regularization: one joint NLP per alpha; identification = argmax belief."""

    name = "jsdr"

    def __init__(self, case, models, problem: JsdrProblem, alpha: AlphaSettings, seed: int):
        super().__init__(case, models)
        self.problem = problem
        self.alpha = alpha
        self.seed = seed

    def alphas(self, cycle: int) -> tuple[list[float], list[float]]:
        """(candidate alphas for the choice, alphas solved only for the band)."""
        candidates = list(self.alpha.values)
        n = self.alpha.strata
        if n:
            draws = (self.alpha.draws[cycle - 1] if self.alpha.draws is not None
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
        # value: the optimal objective V*(alpha); status and iterations: IPOPT's
        details = {"alphas": [{"alpha": s.alpha, "u": s.u.tolist(), "value": s.value, "status": s.result.status,
                               "iterations": s.result.iterations, "candidate": c} for s, c in solved]}
        ok = [s for s, c in solved if c and s.result.success]
        if not ok:
            failed = next((s.result.status for s, _ in solved if not s.result.success), "no_candidate")
            return Decision(None, identified, failed, seconds, details)
        pick = min if self.alpha.rule is AlphaRule.min_value else max
        best = pick(ok, key=lambda s: s.value)
        good = [s.u for s, _ in solved if s.result.success]
        details["alpha"] = best.alpha
        details["band_targets"] = {"lower": np.min(good, axis=0).tolist(), "upper": np.max(good, axis=0).tolist()}
        return Decision(best.u, identified, "ok", seconds, details)
