"""A parametric NLP built once and solved many times (IPOPT through CasADi).

How it is evaluated and solved follows :mod:`idopt.model.numerics`: in the fast profile the
solver is shared by every problem of the process with the same symbolic content (a study
worker builds it once for all its runs), its functions are compiled to C once per machine
(:mod:`idopt.model.compiled`), and IPOPT starts with a small barrier parameter.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from idopt._lazy import casadi as ca
from idopt.arrays import FloatArray
from idopt.model import SYMBOLIC_LOCK, compiled, numerics
from idopt.model.shared import Pool, Registry, content_key

log = logging.getLogger(__name__)

#: the evaluation kinds of IPOPT's statistics, in the order of a profile's columns
EVALUATIONS = ("f", "g", "grad_f", "jac_g", "hess_l")


@dataclass(frozen=True)
class SolveTimings:
    """Where the time of one solve went, from CasADi's and IPOPT's statistics.

    Attributes:
        total: wall-clock seconds inside the solver call.
        evaluations: wall-clock seconds in function and derivative evaluations, by kind
            (``f``, ``g``, ``grad_f``, ``jac_g``, ``hess_l``).
        calls: number of evaluations by kind.
        compiled: the functions were compiled C (else CasADi's interpreter).
    """

    total: float
    evaluations: dict[str, float] = field(default_factory=dict)
    calls: dict[str, int] = field(default_factory=dict)
    compiled: bool = False

    @property
    def ipopt(self) -> float:
        """Seconds in IPOPT itself (linear algebra, line search, bookkeeping) and CasADi's call."""
        return max(self.total - sum(self.evaluations.values()), 0.0)

    @classmethod
    def from_stats(cls, stats: dict[str, Any], seconds: float, is_compiled: bool) -> SolveTimings:
        return cls(
            total=float(stats.get("t_wall_total", seconds)),
            evaluations={k: float(stats.get(f"t_wall_nlp_{k}", 0.0)) for k in EVALUATIONS},
            calls={k: int(stats.get(f"n_call_nlp_{k}", 0)) for k in EVALUATIONS},
            compiled=is_compiled,
        )


@dataclass(frozen=True)
class NlpResult:
    """Outcome of one NLP solve.

    Attributes:
        w: decision vector at the end of the solve, shape (n_w,).
        value: objective value there.
        success: IPOPT reported success (solved, or solved to an acceptable level).
        status: IPOPT return status.
        seconds: wall-clock time of the solve.
        iterations: IPOPT iterations.
        timings: where the time went (None when the solver raised).
    """

    w: FloatArray
    value: float
    success: bool
    status: str
    seconds: float
    iterations: int
    timings: SolveTimings | None = None


class SharedSolver:
    """The IPOPT solvers of one problem: a pool of instances, interpreted until a compiled
    library of the problem's functions is ready, then built from that library."""

    def __init__(
        self, name: str, problem: dict[str, ca.SX], options: dict[str, Any], key: str, settings: numerics.Numerics
    ):
        self.name, self._problem, self._options, self.key = name, problem, options, key
        self.pool: Pool[ca.Function] = Pool(self._interpreted)
        self.compiled = False
        self.library: compiled.Library | None = None
        if settings.compile is not numerics.CompileMode.off:
            self.library = compiled.library(
                key, self._functions, settings.cache_dir, wait=settings.compile is numerics.CompileMode.wait
            )
            self.switch_if_ready()
        if not self.compiled:
            self.pool.prime(self._interpreted())  # built now: a run's set-up, not its first cycle, pays

    def _interpreted(self) -> ca.Function:
        with SYMBOLIC_LOCK:
            return ca.nlpsol(self.name, "ipopt", self._problem, self._options)

    def _from_library(self) -> ca.Function:
        assert self.library is not None  # only called once the library is ready
        with SYMBOLIC_LOCK:
            return ca.nlpsol(self.name, "ipopt", str(self.library.path), self._options)

    def _functions(self) -> list[ca.Function]:
        with self.pool.lend() as solver:
            return [solver.oracle()] + [solver.get_function(n) for n in solver.get_function()]

    def switch_if_ready(self) -> None:
        """Use the compiled library from now on, once it is ready (the numbers do not change)."""
        if self.compiled or self.library is None or not self.library.ready:
            return
        try:
            instance = self._from_library()
        except RuntimeError as exc:  # e.g. a library of another CasADi build: stay interpreted
            log.warning(
                "NLP %s: compiled library %s unusable (%s); staying interpreted", self.name, self.library.path, exc
            )
            self.library = None
            return
        self.pool.rebuild_with(self._from_library)
        self.pool.prime(instance)
        self.compiled = True


#: solvers shared by the problems of this process (fast profile), by content key
SOLVERS: Registry[SharedSolver] = Registry(capacity=64)


class ParametricNlp:
    """``min f(w, p) s.t. lbg <= g(w, p) <= ubg, lbw <= w <= ubw``, built once.

    Args:
        name: solver name (for logs).
        w, p: CasADi symbols of the decision vector and the parameters.
        f, g: objective and constraint expressions.
        lbw, ubw, lbg, ubg: numeric bounds.
        rebuild: build a new solver at every solve (only to measure what building once saves).
        fast_start: use the fast profile's IPOPT start options (False: IPOPT's defaults in every
            profile, for a problem whose local optimum depends on IPOPT's path).
    """

    def __init__(
        self,
        name: str,
        w: ca.SX,
        p: ca.SX,
        f: ca.SX,
        g: ca.SX,
        lbw: ArrayLike,
        ubw: ArrayLike,
        lbg: ArrayLike,
        ubg: ArrayLike,
        rebuild: bool = False,
        fast_start: bool = True,
    ):
        self.name = name
        self._problem = {"x": w, "p": p, "f": f, "g": g}
        self.bounds = {
            "lbx": np.asarray(lbw, float),
            "ubx": np.asarray(ubw, float),
            "lbg": np.asarray(lbg, float),
            "ubg": np.asarray(ubg, float),
        }
        self.rebuild = rebuild
        self.numerics = numerics.current()
        ipopt = self.numerics.ipopt if fast_start else numerics.BASE_IPOPT_OPTIONS
        self.options = {**ipopt, "record_time": True}
        #: content hash of the problem and its options (None where nothing is shared)
        self.key: str | None = None
        self._solver: SharedSolver | None = None
        if rebuild:
            return
        if self.numerics.share:
            with SYMBOLIC_LOCK:
                key = self.key = content_key(ca.Function("nlp", [w, p], [f, g]), sorted(self.options.items()))
            self._solver = SOLVERS.get_or_create(
                key, lambda: SharedSolver(name, self._problem, self.options, key, self.numerics)
            )
        else:
            self._solver = SharedSolver(name, self._problem, self.options, "", self.numerics)

    @property
    def compiled(self) -> bool:
        return self._solver is not None and self._solver.compiled

    def solve(self, w0: FloatArray, p: FloatArray, bounds: dict[str, FloatArray] | None = None) -> NlpResult:
        """Solve from w0 at parameters p; ``bounds`` replaces some of lbx, ubx, lbg, ubg for this solve."""
        limits = self.bounds if bounds is None else {**self.bounds, **bounds}
        if self.rebuild:
            with SYMBOLIC_LOCK:
                solver = ca.nlpsol(self.name, "ipopt", self._problem, self.options)
            return self._solve_with(solver, w0, p, False, limits)
        shared = self._solver
        assert shared is not None  # built in __init__ unless rebuild
        shared.switch_if_ready()
        is_compiled = shared.compiled
        with shared.pool.lend() as solver:  # stats() belong to this instance's last call
            return self._solve_with(solver, w0, p, is_compiled, limits)

    def _solve_with(
        self, solver: ca.Function, w0: FloatArray, p: FloatArray, is_compiled: bool, limits: dict[str, FloatArray]
    ) -> NlpResult:
        start = time.perf_counter()
        try:
            sol = solver(x0=np.clip(w0, limits["lbx"], limits["ubx"]), p=p, **limits)
        except RuntimeError as exc:  # IPOPT aborted (e.g. an evaluation error it could not recover)
            seconds = time.perf_counter() - start
            log.warning("NLP %s raised: %s", self.name, exc)
            return NlpResult(np.asarray(w0, float), float("nan"), False, "solver_error", seconds, 0)
        seconds = time.perf_counter() - start
        stats = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        value = float(sol["f"])
        success = bool(stats["success"]) and bool(np.all(np.isfinite(w))) and bool(np.isfinite(value))
        if not success:
            log.info("NLP %s: %s", self.name, stats["return_status"])
        return NlpResult(
            w,
            value,
            success,
            str(stats["return_status"]),
            seconds,
            int(stats.get("iter_count", 0)),
            SolveTimings.from_stats(stats, seconds, is_compiled),
        )
