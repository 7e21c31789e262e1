"""idopt: joint production optimization and degradation identification by modifier adaptation
over a finite set of candidate models (Matias et al.), as plain Python.

    from idopt import load_scenario, Run
    result = Run(load_scenario("cstr_paper"), algorithm="jsdr", seed=3).run()
"""

import os

# The solvers' linear algebra is tiny (KKT systems of a few hundred rows): OpenBLAS's worker
# threads only spin, and on a busy 2-core machine they made a JSDR cycle three times slower
# (benchmarks/profile.py, issue 16). Read when OpenBLAS loads, so set before CasADi and NumPy
# are imported; a value the user sets wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from idopt.engine import Run, RunError
from idopt.scenario import Scenario, ScenarioError, load_scenario, parse_scenario

__version__ = "0.1.0"

__all__ = ["Run", "RunError", "Scenario", "ScenarioError", "__version__", "load_scenario", "parse_scenario"]
