"""The modifier-adaptation problem P_m (Eq. 6) of one model, and the plant optimum.

min_{x, u}  phi(u, y_ad(u))     y_ad(u) = H x + eps + lam (u - u_k)
s.t.        f_m(x, u, theta) = 0,  operating constraints on y_ad,  bounds on y_ad, x and u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from idopt._lazy import casadi as ca
from idopt.arrays import FloatArray
from idopt.cases import CaseStudy
from idopt.controller.nlp import NlpResult, ParametricNlp
from idopt.model import SteadyStateModel
from idopt.model.shared import Registry

#: plant optima shared by the runs of a process (fast profile): every run of a study meets the
#: same plant parameters, and the optimum is a pure function of them
PLANT_OPTIMA: Registry[EconomicSolution | None] = Registry(capacity=8192)


def modified_outputs(h: FloatArray, x: ca.SX, u: ca.SX, u_k: ca.SX, eps: ca.SX, lam: ca.SX, sign: float = 1.0) -> ca.SX:
    """y_ad = H x + sign (eps + lam (u - u_k)); ``sign = -1`` is the as-coded CSTR JSDR error."""
    return ca.mtimes(ca.DM(h), x) + sign * (eps + ca.mtimes(lam, u - u_k))


def constraint_rows(
    case: CaseStudy, u: ca.SX, y_ad: ca.SX, with_output_bounds: bool
) -> tuple[list[ca.SX], list[float], list[float]]:
    """Constraint expressions and bounds on the modified outputs of one model."""
    rows: list[ca.SX] = []
    lower: list[float] = []
    upper: list[float] = []
    cons = case.constraints()
    if cons:
        rows.append(case.constraint_values(u, y_ad))
        lower += [c.lower for c in cons]
        upper += [c.upper for c in cons]
    bounds = case.output_bounds() if with_output_bounds else None
    if bounds is not None:
        rows.append(y_ad)
        lower += list(bounds[0])
        upper += list(bounds[1])
    return rows, lower, upper


@dataclass(frozen=True)
class EconomicSolution:
    u: FloatArray
    x: FloatArray
    phi: float
    result: NlpResult


class EconomicProblem:
    """P_m for one model, with parameters p = (eps[n_y], vec(lam)[n_y n_u], u_k[n_u], theta)."""

    def __init__(self, case: CaseStudy, model: SteadyStateModel, output_bounds: bool = True, rebuild: bool = False):
        self.case, self.model = case, model
        n_x, n_u, n_y, n_th = model.n_x, model.n_u, model.output_matrix.shape[0], model.n_theta
        self.n_x, self.n_u, self.n_y = n_x, n_u, n_y
        x, u = ca.SX.sym("x", n_x), ca.SX.sym("u", n_u)
        eps, lam = ca.SX.sym("eps", n_y), ca.SX.sym("lam", n_y, n_u)
        u_k, theta = ca.SX.sym("u_k", n_u), ca.SX.sym("theta", n_th)
        y_ad = modified_outputs(model.output_matrix, x, u, u_k, eps, lam)
        rows, lower, upper = constraint_rows(case, u, y_ad, output_bounds)
        g = ca.vertcat(model.residual(x, u, theta), *rows)
        self.nlp = ParametricNlp(
            f"ma_{model.name}",
            ca.vertcat(x, u),
            ca.vertcat(eps, ca.vec(lam), u_k, theta),
            case.objective(u, y_ad),
            g,
            np.concatenate([model.x_lb, case.u_lb]),
            np.concatenate([model.x_ub, case.u_ub]),
            np.concatenate([np.zeros(n_x), lower]),
            np.concatenate([np.zeros(n_x), upper]),
            rebuild=rebuild,
        )

    def solve(
        self,
        u_k: FloatArray,
        theta: FloatArray,
        eps: FloatArray,
        lam: FloatArray,
        x_start: FloatArray,
        u_start: FloatArray | None = None,
    ) -> EconomicSolution:
        """Solve from (x_start, u_start or u_k).  eps: (n_y,), lam: (n_y, n_u)."""
        p = np.concatenate([eps, np.asarray(lam).ravel(order="F"), u_k, theta])
        w0 = np.concatenate([x_start, u_k if u_start is None else u_start])
        res = self.nlp.solve(w0, p)
        return EconomicSolution(u=res.w[self.n_x :], x=res.w[: self.n_x], phi=res.value, result=res)


class PlantOptimum:
    """The true plant optimum at given plant parameters (for benchmarking, never for control).

    A pure function of the plant parameters: fixed starting points, so the figure does not depend
    on the run's history (a restored run reports the same optimum to the last digit).
    """

    def __init__(self, case: CaseStudy):
        self.case = case
        self.model = case.plant_model()
        self.problem = EconomicProblem(case, self.model, output_bounds=False)
        self._cache: dict[tuple[float, ...], EconomicSolution | None] = {}

    def solve(self, plant_theta: FloatArray) -> EconomicSolution | None:
        """The best of several starts (the plant map can have local optima, spec subsea.md 15);
        the last failed solution if none succeeds, None if no start has a steady state."""
        key = tuple(np.asarray(plant_theta, dtype=float).tolist())
        if key not in self._cache:
            lb, ub = self.case.u_lb, self.case.u_ub
            starts = [(u0, self.case.initial_state_guess(u0)) for u0 in (0.5 * (lb + ub), lb, ub)]
            shared = None
            if self.problem.nlp.key is not None:
                shared = (
                    self.problem.nlp.key,
                    self.model._memo_key,
                    key,
                    *(b.tobytes() for b in self.problem.nlp.bounds.values()),
                    *(a.tobytes() for start in starts for a in start),
                )
            found = PLANT_OPTIMA.get(shared) if shared else None
            self._cache[key] = found if found is not None else self._best(plant_theta, starts)
            if shared:
                PLANT_OPTIMA.put(shared, self._cache[key])
        return self._cache[key]

    def _best(self, plant_theta: FloatArray, starts: list[tuple[FloatArray, FloatArray]]) -> EconomicSolution | None:
        n_y, n_u = self.problem.n_y, self.problem.n_u
        best = failed = None
        for u0, guess in starts:
            ss = self.model.solve(u0, plant_theta, guess)
            if not ss.success:
                continue
            sol = self.problem.solve(u0, plant_theta, np.zeros(n_y), np.zeros((n_y, n_u)), ss.x)
            if not sol.result.success:
                failed = sol
            elif best is None or sol.phi < best.phi - 1e-12:
                best = sol
        return best if best is not None else failed
