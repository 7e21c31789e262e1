"""The modifier-adaptation steps of the policies that solve the per-model MA problems P_m (Eq. 6)."""

from __future__ import annotations

from idopt.cases import CaseStudy
from idopt.controller.economic import EconomicProblem, EconomicSolution
from idopt.controller.policies.base import CycleContext
from idopt.model import SteadyStateModel


class MaSteps:
    """P_m of every model, built once; :meth:`solve` takes the cycle's modifiers and start."""

    def __init__(self, case: CaseStudy, models: list[SteadyStateModel], rebuild: bool = False):
        self.problems = [EconomicProblem(case, m, rebuild=rebuild) for m in models]

    def solve(self, ctx: CycleContext, i: int) -> EconomicSolution:
        """Model i's MA optimum at cycle ``ctx.cycle``."""
        mods = ctx.modifiers
        return self.problems[i].solve(ctx.u_k, ctx.thetas[i], mods.epsilon[i], mods.lam[i], ctx.start_state(i))
