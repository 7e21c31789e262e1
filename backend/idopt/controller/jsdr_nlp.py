"""The joint JSDR NLP (Eq. 15): all models at one common input, belief-weighted cost minus
a weighted divergence between the models' predicted observations.

Decision vector w = (u[n_u], then per model m: x_m[n_x], vec(S_m)[n_x n_u]) with S_m the
steady-state sensitivity dx_m/du, constrained by the implicit-function equations
(df_m/dx) S_m + df_m/du = 0. The predicted observation of model m is z_m = (H x_m, vec(H S_m)),
the unmodified prediction that the belief update scores; each is Gaussian with covariance Sigma.

With ``inputs: per_model`` (the original code) every model has its own input copy,
w = (per model m: x_m, u_m, vec(S_m)), tied by the equality constraints u_1 - u_m = 0. The
feasible set and the optima are the same, but IPOPT's path is not (M log-barriers on the input
bounds instead of one, multipliers of the coupling rows), and the joint NLP is non-convex: the
two forms can end in different local optima (subsea as-coded JSDR, cycle 18 of the recorded
alpha = 0.95 run: v_ch = 0.678 with copies, as recorded, and 1.0 with one shared input).

Divergences (``divergence`` option):

* ``js_variational`` - the Jensen-Shannon divergence of Eq. (13),
  JS = sum_m rho_m KL(N_m || sum_n rho_n N_n), with the Gaussian-to-mixture KL replaced by its
  variational approximation (Hershey & Olsen 2007, Eq. 2 for a one-component first argument):
  KL(N_m || sum_n rho_n N_n) ~= -log sum_n rho_n exp(-KL(N_m || N_n)). With a shared covariance
  KL(N_m || N_n) = 1/2 (z_m - z_n)^T Sigma^-1 (z_m - z_n). Like the true JS it lies in [0, H(rho)].
* ``pairwise_kl`` - the original code's sum_m sum_n rho_m rho_n KL(N_m || N_n), an upper bound
  of the JS term by convexity of KL in its second argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Literal, Protocol

import numpy as np

from idopt._lazy import casadi as ca
from idopt.arrays import FloatArray
from idopt.cases import CaseStudy
from idopt.controller.economic import constraint_rows, modified_outputs
from idopt.controller.nlp import NlpResult, ParametricNlp
from idopt.model import SteadyState, SteadyStateModel

#: bound on every sensitivity variable (as in the original code; never active in either case)
SENSITIVITY_BOUND = 100.0


class Divergence(StrEnum):
    js_variational = "js_variational"
    pairwise_kl = "pairwise_kl"


class JsdrInputs(StrEnum):
    #: one input vector shared by every model (Eq. 15 as written)
    shared = "shared"
    #: one input copy per model, tied by u_1 - u_m = 0 (the original code)
    per_model = "per_model"


@dataclass(frozen=True)
class JsdrSolution:
    alpha: float
    u: FloatArray
    value: float
    result: NlpResult


def _relaxable(rows: list[ca.SX], lower: list[float], upper: list[float], active: ca.SX) -> ca.SX:
    """The rows while ``active`` is 1; a feasible constant while it is 0 (a parameter, so the NLP
    is built once for every pattern of enforced models)."""
    r = ca.vertcat(*rows)
    inside = [
        lo + 1.0 if math.isinf(hi) else hi - 1.0 if math.isinf(lo) else 0.5 * (lo + hi)
        for lo, hi in zip(lower, upper, strict=True)
    ]
    return active * r + (1 - active) * ca.DM(inside)


class JsdrOptions(Protocol):
    """The options the joint NLP is built with (the scenario's ``jsdr`` section has them)."""

    divergence: Divergence
    divergence_weight: float  # w in  alpha E[phi] / cost_scale - w (1 - alpha) D
    modifier_sign: Literal[1, -1]  # -1 reproduces the CSTR code's sign error in the economic term
    sensitivity_sign: Literal[1, -1]  # -1 reproduces the CSTR code's constraint (df/dx) S - df/du = 0
    output_bounds: bool  # the case's bounds on modified outputs hold for every model
    constraint_belief: float  # a model's constraints hold while its belief is at least this
    inputs: JsdrInputs


class JsdrProblem:
    """Parameters p = (rho[M], alpha, u_k[n_u], active[M], per model: eps[n_y], vec(lam)[n_y n_u], theta,
    then the nonzeros of L^-1 (lower triangular, by column)); ``active`` tells which models'
    constraints hold. L^-1 whitens the predicted observations (Sigma = L L^T); as a parameter it
    lets runs with different covariance estimates (another seed) share one solver."""

    def __init__(
        self,
        case: CaseStudy,
        models: list[SteadyStateModel],
        cholesky: FloatArray,
        settings: JsdrOptions,
        cost_scale: float,
        rebuild: bool = False,
    ):
        self.case, self.models, self.settings = case, models, settings
        m0 = models[0]
        n_x, n_u, n_y, n_th = m0.n_x, m0.n_u, m0.output_matrix.shape[0], m0.n_theta
        self.n_x, self.n_u, self.n_y, self.n_th, self.n_m = n_x, n_u, n_y, n_th, len(models)
        self.per_model = JsdrInputs(settings.inputs) is JsdrInputs.per_model
        u_shared = ca.SX.sym("u", n_u)
        rho, alpha, u_k = ca.SX.sym("rho", self.n_m), ca.SX.sym("alpha"), ca.SX.sym("u_k", n_u)
        active = ca.SX.sym("active", self.n_m)
        w_parts, p_parts, g_rows, lbg, ubg, lbw, ubw = [], [rho, alpha, u_k, active], [], [], [], [], []
        if not self.per_model:
            w_parts.append(u_shared)
            lbw += list(case.u_lb)
            ubw += list(case.u_ub)
        n_z = cholesky.shape[0]
        l_inv = ca.SX.sym("l_inv", ca.Sparsity.lower(n_z))
        # The inverse of a triangular matrix is triangular; LAPACK's leaves rounding noise above the
        # diagonal, dropped here. Its lower nonzeros by column (CasADi's order):
        self._l_inv = np.linalg.inv(cholesky).T[np.triu_indices(n_z)]
        costs, whitened, copies = [], [], []
        for i, model in enumerate(models):
            x = ca.SX.sym(f"x{i}", n_x)
            s = ca.SX.sym(f"s{i}", n_x, n_u)
            eps, lam, theta = ca.SX.sym(f"eps{i}", n_y), ca.SX.sym(f"lam{i}", n_y, n_u), ca.SX.sym(f"th{i}", n_th)
            u = ca.SX.sym(f"u{i}", n_u) if self.per_model else u_shared
            copies.append(u)
            w_parts += [x, u, ca.vec(s)] if self.per_model else [x, ca.vec(s)]
            p_parts += [eps, ca.vec(lam), theta]
            u_bounds = (list(case.u_lb), list(case.u_ub)) if self.per_model else ([], [])
            lbw += list(model.x_lb) + u_bounds[0] + [-SENSITIVITY_BOUND] * (n_x * n_u)
            ubw += list(model.x_ub) + u_bounds[1] + [SENSITIVITY_BOUND] * (n_x * n_u)
            f = model.residual(x, u, theta)
            sens = ca.mtimes(ca.jacobian(f, x), s) + settings.sensitivity_sign * ca.jacobian(f, u)
            g_rows += [f, ca.vec(sens)]
            lbg += [0.0] * (n_x + n_x * n_u)
            ubg += [0.0] * (n_x + n_x * n_u)
            y_ad = modified_outputs(model.output_matrix, x, u, u_k, eps, lam, settings.modifier_sign)
            rows, lo, hi = constraint_rows(case, u, y_ad, settings.output_bounds)
            if rows:
                g_rows.append(_relaxable(rows, lo, hi, active[i]))
                lbg += lo
                ubg += hi
            costs.append(case.objective(u, y_ad))
            h = ca.DM(model.output_matrix)
            z = ca.vertcat(ca.mtimes(h, x), ca.vec(ca.mtimes(h, s)))
            whitened.append(ca.mtimes(l_inv, z))
        if self.per_model:  # u_1 - u_m = 0, m = 2..M
            g_rows += [copies[0] - copies[i] for i in range(1, self.n_m)]
            lbg += [0.0] * (n_u * (self.n_m - 1))
            ubg += [0.0] * (n_u * (self.n_m - 1))
        expected_cost = sum(rho[i] * costs[i] for i in range(self.n_m))
        divergence = self._divergence(rho, whitened)
        objective = alpha * expected_cost / cost_scale - settings.divergence_weight * (1 - alpha) * divergence
        w, p = ca.vertcat(*w_parts), ca.vertcat(*p_parts, l_inv.nz[:])
        # With an input copy per model, where IPOPT's path decides between local optima (item 15 of
        # docs/method.md), IPOPT keeps its default start, as the original code's.
        self.nlp = ParametricNlp(
            "jsdr",
            w,
            p,
            objective,
            ca.vertcat(*g_rows),
            lbw,
            ubw,
            lbg,
            ubg,
            rebuild=rebuild,
            fast_start=not self.per_model,
        )
        self.terms = ca.Function("jsdr_terms", [w, p], [expected_cost, divergence])

    def _divergence(self, rho: ca.SX, whitened: list[ca.SX]) -> ca.SX:
        n = self.n_m
        kl = [[0.5 * ca.sumsqr(whitened[i] - whitened[j]) for j in range(n)] for i in range(n)]
        if self.settings.divergence is Divergence.pairwise_kl:
            return ca.SX(sum(rho[i] * rho[j] * kl[i][j] for i in range(n) for j in range(n) if i != j))
        # The tiny constant keeps log finite for a model with zero belief (its term has weight 0).
        return ca.SX(
            sum(
                -rho[i] * ca.log(rho[i] + sum(rho[j] * ca.exp(-kl[i][j]) for j in range(n) if j != i) + 1e-300)
                for i in range(n)
            )
        )

    def solve(
        self,
        alpha: float,
        rho: FloatArray,
        u_k: FloatArray,
        thetas: FloatArray,
        eps: FloatArray,
        lam: FloatArray,
        start: list[SteadyState],
        x_start: FloatArray | None = None,
        u_bounds: tuple[FloatArray, FloatArray] | None = None,
    ) -> JsdrSolution:
        """Solve at one alpha from u_k and the models' steady states at u_k.

        Args:
            thetas: (M, n_theta).  eps: (M, n_y).  lam: (M, n_y, n_u).
            start: each model's steady state at u_k (its dx/du starts S, and its x starts x_m).
            x_start: (M, n_x) states to start x_m from instead (the as-coded plant state).
            u_bounds: (lower, upper) of the input for this solve, each (n_u,), inside the case's
                bounds (e.g. the inputs one filtered step can reach); None: the case's bounds.
        """
        # The constraints of the most probable model always hold.
        active = (rho >= self.settings.constraint_belief) | (np.arange(self.n_m) == np.argmax(rho))
        p = [rho, [alpha], u_k, active.astype(float)]
        w0 = [] if self.per_model else [u_k]
        for i in range(self.n_m):
            p += [eps[i], lam[i].ravel(order="F"), thetas[i]]
            x0 = start[i].x if x_start is None else x_start[i]
            # S starts at the true sensitivity (also with the as-coded flipped constraint, as coded).
            w0 += [x0, u_k] if self.per_model else [x0]
            w0.append(start[i].dxdu.ravel(order="F"))
        p.append(self._l_inv)
        w0v, pv = np.concatenate(w0), np.concatenate([np.ravel(v) for v in p])
        if u_bounds is None:
            res = self.nlp.solve(w0v, pv)
        else:
            lbx, ubx = self.nlp.bounds["lbx"].copy(), self.nlp.bounds["ubx"].copy()
            block = self.n_x + self.n_u + self.n_x * self.n_u  # per model: x_m, u_m, S_m
            for s0 in [i * block + self.n_x for i in range(self.n_m)] if self.per_model else [0]:
                lbx[s0 : s0 + self.n_u], ubx[s0 : s0 + self.n_u] = u_bounds
            res = self.nlp.solve(w0v, pv, {"lbx": lbx, "ubx": ubx})
        u = res.w[self.n_x : self.n_x + self.n_u] if self.per_model else res.w[: self.n_u]  # u_1, as coded
        return JsdrSolution(alpha=alpha, u=u, value=res.value, result=res)
