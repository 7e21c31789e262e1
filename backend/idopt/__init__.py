"""idopt: joint production optimization and degradation identification by modifier adaptation
over a finite set of candidate models (Matias et al.), as plain Python.

    from idopt import load_scenario, Run
    result = Run(load_scenario("cstr_paper"), algorithm="jsdr", seed=3).run()

The names below are imported on first use, so ``import idopt`` (and ``idopt --help``) stays
light; the engine loads NumPy, SciPy and CasADi only when a run is built.
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING

# The solvers' linear algebra is tiny (KKT systems of a few hundred rows): OpenBLAS's worker
# threads only spin, and on a busy 2-core machine they made a JSDR cycle three times slower
# (benchmarks/profile.py, issue 16). Read when OpenBLAS loads, so set before CasADi and NumPy
# are imported; a value the user sets wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"

_EXPORTS = {
    "Run": "idopt.engine",
    "RunError": "idopt.engine",
    "Scenario": "idopt.scenario",
    "ScenarioError": "idopt.scenario",
    "load_scenario": "idopt.scenario",
    "parse_scenario": "idopt.scenario",
}

__all__ = ["Run", "RunError", "Scenario", "ScenarioError", "__version__", "load_scenario", "parse_scenario"]

if TYPE_CHECKING:
    from idopt.engine import Run, RunError
    from idopt.scenario import Scenario, ScenarioError, load_scenario, parse_scenario


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'idopt' has no attribute {name!r}")
