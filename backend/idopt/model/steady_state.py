"""Steady-state models defined by residual equations f(x, u, theta) = 0.

A :class:`SteadyStateModel` holds the CasADi residual of one candidate model (or of the
plant) and solves it for the steady state x(u) and its exact sensitivity dx/du given by the
implicit function theorem, dx/du = -(df/dx)^-1 df/du.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np

from idopt._lazy import casadi as ca
from idopt.model import numerics
from idopt.model.numerics import BASE_IPOPT_OPTIONS
from idopt.model.shared import Pool, Registry, content_key
from idopt.model.symbolic import SYMBOLIC_LOCK

log = logging.getLogger(__name__)

#: Options of the feasibility fallback (the same in both numerics profiles).
IPOPT_OPTIONS: dict = BASE_IPOPT_OPTIONS


#: largest residual (in each equation's own unit) of a converged Newton solve
RESIDUAL_TOLERANCE = 1e-6


@dataclass(frozen=True)
class SteadyState:
    """A solved steady state.

    Attributes:
        x: states, shape (n_x,).
        y: outputs H x, shape (n_y,).
        dxdu: state sensitivity, shape (n_x, n_u).
        dydu: output sensitivity H dx/du, shape (n_y, n_u).
        success: whether the root solve converged inside the state bounds.
        status: solver status text.
    """

    x: np.ndarray
    y: np.ndarray
    dxdu: np.ndarray
    dydu: np.ndarray
    success: bool
    status: str

    def copy(self) -> SteadyState:
        return dataclasses.replace(self, x=self.x.copy(), y=self.y.copy(), dxdu=self.dxdu.copy(), dydu=self.dydu.copy())


class ModelFunctions:
    """The built functions of one residual: Newton root finder, Jacobians and the feasibility
    fallback. The root finder and the fallback report success through ``stats()``, so their
    instances are lent to one caller at a time."""

    def __init__(self, name: str, residual: ca.Function):
        self.name = name
        self.residual = residual
        n_x, n_u, n_th = residual.size1_in(0), residual.size1_in(1), residual.size1_in(2)
        self.n_x, self.n_u = n_x, n_u
        with SYMBOLIC_LOCK:
            x, u, theta = ca.SX.sym("x", n_x), ca.SX.sym("u", n_u), ca.SX.sym("theta", n_th)
            f = residual(x, u, theta)
            self.residual_of_x = ca.Function("g", [x, ca.vertcat(u, theta)], [f])
            self.jacobians = ca.Function(f"{name}_jac", [x, u, theta], [ca.jacobian(f, x), ca.jacobian(f, u)])
        self.rootfinder: Pool[ca.Function] = Pool(self._rootfinder)
        self.rootfinder.prime(self._rootfinder())
        self._feasibility: Pool[ca.Function] | None = None

    def _rootfinder(self) -> ca.Function:
        with SYMBOLIC_LOCK:
            return ca.rootfinder(
                f"{self.name}_root",
                "newton",
                self.residual_of_x,
                {"error_on_fail": False, "max_iter": 100, "show_eval_warnings": False},
            )

    def _feasibility_solver(self) -> ca.Function:
        with SYMBOLIC_LOCK:
            x = ca.SX.sym("x", self.n_x)
            p = ca.SX.sym("p", self.residual_of_x.size1_in(1))
            f = self.residual(x, p[: self.n_u], p[self.n_u :])
            return ca.nlpsol(f"{self.name}_feasibility", "ipopt", {"x": x, "p": p, "f": 0, "g": f}, IPOPT_OPTIONS)

    @property
    def feasibility(self) -> Pool[ca.Function]:
        """Built on first need (most runs never need it)."""
        with SYMBOLIC_LOCK:
            if self._feasibility is None:
                self._feasibility = Pool(self._feasibility_solver)
        return self._feasibility


#: functions shared by equal residuals (fast profile), by content key
MODEL_FUNCTIONS: Registry[ModelFunctions] = Registry(capacity=512)
#: solved steady states by (model, u, theta, guess): a solve is a pure function of these, and
#: e.g. the covariance estimate of every run solves the plant at u0 a hundred times
STEADY_STATES: Registry[SteadyState] = Registry(capacity=4096)


@dataclass(eq=False)
class SteadyStateModel:
    """Residual equations of one steady-state map.

    Args:
        name: model name (e.g. ``"M13"`` or ``"plant"``).
        residual: CasADi function ``(x[n_x], u[n_u], theta[n_theta]) -> f[n_x]``.
        output_matrix: selection of measured outputs, shape (n_y, n_x).
        x_lb, x_ub: state bounds, shape (n_x,); a steady state outside them is a failed solve.
        nominal_guess: a second starting point, tried when the given guess fails (e.g. a state
            that is infeasible after a disturbance step), shape (n_x,).
    """

    name: str
    residual: ca.Function
    output_matrix: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    nominal_guess: np.ndarray | None = None
    _functions: ModelFunctions = field(init=False, repr=False)
    _memo_key: str | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        if not numerics.current().share:
            self._functions = ModelFunctions(self.name, self.residual)
            return
        with SYMBOLIC_LOCK:
            key = content_key(self.residual)
        self._functions = MODEL_FUNCTIONS.get_or_create(key, lambda: ModelFunctions(self.name, self.residual))
        extra = [np.asarray(a, float).tobytes() for a in (self.output_matrix, self.x_lb, self.x_ub)]
        guess = None if self.nominal_guess is None else np.asarray(self.nominal_guess, float).tobytes()
        self._memo_key = content_key(key, *extra, guess)

    @property
    def n_x(self) -> int:
        return self.residual.size1_in(0)

    @property
    def n_u(self) -> int:
        return self.residual.size1_in(1)

    @property
    def n_theta(self) -> int:
        return self.residual.size1_in(2)

    def solve(self, u: np.ndarray, theta: np.ndarray, x_guess: np.ndarray) -> SteadyState:
        """Solve f(x, u, theta) = 0: Newton from ``x_guess``, then from ``nominal_guess``, then
        IPOPT with the state bounds from each."""
        u = np.asarray(u, dtype=float).reshape(self.n_u)
        theta = np.asarray(theta, dtype=float).reshape(self.n_theta)
        x_guess = np.asarray(x_guess, dtype=float)
        if self._memo_key is None:
            return self._solve(u, theta, x_guess)
        key = (self._memo_key, u.tobytes(), theta.tobytes(), x_guess.tobytes())
        known = STEADY_STATES.get(key)
        if known is not None:
            return known.copy()
        result = self._solve(u, theta, x_guess)
        STEADY_STATES.put(key, result.copy())
        return result

    def _solve(self, u: np.ndarray, theta: np.ndarray, x_guess: np.ndarray) -> SteadyState:
        guesses = [x_guess]
        if self.nominal_guess is not None:
            guesses.append(np.asarray(self.nominal_guess, dtype=float))
        p = np.concatenate([u, theta])
        for guess in guesses:
            with self._functions.rootfinder.lend() as rootfinder:
                x = np.asarray(rootfinder(guess, p)).ravel()
                converged = rootfinder.stats()["success"]
            if converged and self._converged(x, p):
                return self.at(x, u, theta, success=True, status="newton")
        for guess in guesses:
            x, ok, status = self._solve_feasibility(u, theta, guess)
            if ok:
                break
        return self.at(x, u, theta, success=ok, status=status)

    def _converged(self, x: np.ndarray, p: np.ndarray) -> bool:
        # Newton can report success with the guess unchanged where the residual is NaN.
        if not self._inside_bounds(x):
            return False
        f = np.asarray(self._functions.residual_of_x(x, p)).ravel()
        return bool(np.all(np.isfinite(f)) and np.max(np.abs(f)) < RESIDUAL_TOLERANCE)

    def at(
        self, x: np.ndarray, u: np.ndarray, theta: np.ndarray, success: bool = True, status: str = "given"
    ) -> SteadyState:
        """Outputs and sensitivities at a known steady state ``x``."""
        jx, ju = (np.asarray(j) for j in self._functions.jacobians(x, u, theta))
        try:
            dxdu = -np.linalg.solve(jx, ju)
        except np.linalg.LinAlgError:
            dxdu = np.full((self.n_x, self.n_u), np.nan)
            success, status = False, "singular_jacobian"
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(dxdu)):
            success, status = False, "non_finite"
        h = self.output_matrix
        return SteadyState(x=x, y=h @ x, dxdu=dxdu, dydu=h @ dxdu, success=success, status=status)

    def _inside_bounds(self, x: np.ndarray) -> bool:
        return bool(np.all(np.isfinite(x)) and np.all(x >= self.x_lb) and np.all(x <= self.x_ub))

    def _solve_feasibility(self, u, theta, x_guess) -> tuple[np.ndarray, bool, str]:
        guess = np.clip(np.asarray(x_guess, dtype=float), self.x_lb, self.x_ub)
        with self._functions.feasibility.lend() as solver:
            try:
                sol = solver(x0=guess, p=np.concatenate([u, theta]), lbx=self.x_lb, ubx=self.x_ub, lbg=0, ubg=0)
            except RuntimeError as exc:  # evaluation errors inside IPOPT (NaN in residual)
                log.warning("steady-state solve of %s failed: %s", self.name, exc)
                return np.full(self.n_x, np.nan), False, "evaluation_error"
            stats = solver.stats()
        return np.asarray(sol["x"]).ravel(), bool(stats["success"]), str(stats["return_status"])
