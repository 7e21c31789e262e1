"""How the package evaluates and solves its NLPs: one of two profiles, chosen by the environment.

* ``fast`` (the default): IPOPT started with a small barrier parameter (chosen by measurement,
  ``benchmarks/solver_options.py``), the NLP functions compiled to C and cached on disk
  (:mod:`idopt.model.compiled`), and built solvers, steady states and plant optima shared by
  the runs of a process (:mod:`idopt.model.shared`).
* ``reference``: the original implementation (IPOPT's default start, interpreted functions,
  every run builds its own), kept selectable so that tests show ``fast`` follows the same
  trajectories (``tests/test_numerics.py``, ``benchmarks/equivalence.py``).

Environment:

==================  =====================================================================
IDOPT_NUMERICS      ``fast`` (default) or ``reference``
IDOPT_COMPILE       ``background`` (default: solve interpreted until the compiled library is
                    ready, then switch), ``wait`` (compile before the first solve) or ``off``
IDOPT_CACHE_DIR     compiled libraries; default ``$XDG_CACHE_HOME/idopt`` or ``~/.cache/idopt``
==================  =====================================================================

Compiled and interpreted functions give bitwise the same numbers (the C code performs the
same floating-point operations in the same order; ``-ffp-contract=off``), so a switch in the
middle of a run does not change its trajectory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import TypeVar

from idopt.errors import InvalidInput

#: IPOPT options of every solver in both profiles: quiet, exact Hessian, IPOPT's tolerances.
BASE_IPOPT_OPTIONS: dict = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-8,
    "ipopt.max_iter": 3000,
    "print_time": False,
    # IPOPT backtracks from NaN trial points by itself; CasADi's warning about them is noise.
    "show_eval_warnings": False,
}

#: What the fast profile changes for the optimization NLPs (the JSDR, MA and plant-optimum
#: problems). Every one starts at a point that satisfies its model equations (the models' steady
#: states at u_k), so IPOPT's default first barrier parameter 0.1 only pulls the iterate away
#: from it; 1e-6 halves the iterations on both cases (benchmarks/solver_options.py).
FAST_IPOPT_OPTIONS: dict = {"ipopt.mu_init": 1e-6}


E = TypeVar("E", bound=StrEnum)


class Profile(StrEnum):
    fast = "fast"
    reference = "reference"


class CompileMode(StrEnum):
    background = "background"
    wait = "wait"
    off = "off"


class NumericsError(InvalidInput):
    """A bad IDOPT_NUMERICS / IDOPT_COMPILE value."""


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "idopt"


@dataclass(frozen=True)
class Numerics:
    """One profile's choices.

    Attributes:
        profile: its name.
        ipopt: options of the optimization NLPs (JSDR, MA, plant optimum).
        compile: whether and when those NLPs' functions are compiled to C.
        share: reuse built solvers, steady states and plant optima across the runs of a process.
        cache_dir: folder of the compiled libraries.
    """

    profile: Profile
    ipopt: dict = field(default_factory=dict)
    compile: CompileMode = CompileMode.off
    share: bool = False
    cache_dir: Path = field(default_factory=default_cache_dir)

    def describe(self) -> dict:
        """JSON-ready, for the run file: the profile and every IPOPT option it sets. Not whether
        functions were compiled: that changes no number of the run."""
        return {
            "profile": self.profile.value,
            "ipopt": {k.removeprefix("ipopt."): v for k, v in self.ipopt.items() if k.startswith("ipopt.")},
        }


def _choice(variable: str, kind: type[E], default: E) -> E:
    raw = os.environ.get(variable, "").strip().lower()
    if not raw:
        return default
    try:
        return kind(raw)
    except ValueError:
        raise NumericsError(f"{variable}={raw!r}: expected one of {[m.value for m in kind]}") from None


def current() -> Numerics:
    """The profile the environment selects (read at every call, so tests can switch it)."""
    profile = _choice("IDOPT_NUMERICS", Profile, Profile.fast)
    cache_dir = Path(os.environ["IDOPT_CACHE_DIR"]) if os.environ.get("IDOPT_CACHE_DIR") else default_cache_dir()
    if profile is Profile.reference:
        return Numerics(profile, dict(BASE_IPOPT_OPTIONS), CompileMode.off, share=False, cache_dir=cache_dir)
    return Numerics(
        profile,
        {**BASE_IPOPT_OPTIONS, **FAST_IPOPT_OPTIONS},
        _choice("IDOPT_COMPILE", CompileMode, CompileMode.background),
        share=True,
        cache_dir=cache_dir,
    )
