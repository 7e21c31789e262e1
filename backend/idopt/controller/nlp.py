"""A parametric NLP built once and solved many times (IPOPT through CasADi)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from idopt.model import IPOPT_OPTIONS, SYMBOLIC_LOCK

log = logging.getLogger(__name__)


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
    """

    w: np.ndarray
    value: float
    success: bool
    status: str
    seconds: float
    iterations: int


class ParametricNlp:
    """``min f(w, p) s.t. lbg <= g(w, p) <= ubg, lbw <= w <= ubw``, built once.

    Args:
        name: solver name (for logs).
        w, p: CasADi symbols of the decision vector and the parameters.
        f, g: objective and constraint expressions.
        lbw, ubw, lbg, ubg: numeric bounds.
        rebuild: build a new solver at every solve (only to measure what building once saves).
    """

    def __init__(self, name: str, w: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, lbw, ubw, lbg, ubg,
                 rebuild: bool = False):
        self.name = name
        self._problem = {"x": w, "p": p, "f": f, "g": g}
        self.bounds = {"lbx": np.asarray(lbw, float), "ubx": np.asarray(ubw, float),
                       "lbg": np.asarray(lbg, float), "ubg": np.asarray(ubg, float)}
        self.rebuild = rebuild
        self._solver = None if rebuild else self._build()

    def _build(self) -> ca.Function:
        with SYMBOLIC_LOCK:
            return ca.nlpsol(self.name, "ipopt", self._problem, IPOPT_OPTIONS)

    def solve(self, w0: np.ndarray, p: np.ndarray, bounds: dict[str, np.ndarray] | None = None) -> NlpResult:
        """Solve from w0 at parameters p; ``bounds`` replaces some of lbx, ubx, lbg, ubg for this solve."""
        solver = self._build() if self.rebuild else self._solver
        limits = self.bounds if bounds is None else {**self.bounds, **bounds}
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
        success = bool(stats["success"]) and np.all(np.isfinite(w)) and np.isfinite(value)
        if not success:
            log.info("NLP %s: %s", self.name, stats["return_status"])
        return NlpResult(w, value, success, str(stats["return_status"]), seconds, int(stats.get("iter_count", 0)))
