"""idopt: joint production optimization and degradation identification by modifier adaptation
over a finite set of candidate models (Matias et al.), as plain Python.

    from idopt import load_scenario, Run
    result = Run(load_scenario("cstr_paper"), algorithm="jsdr", seed=3).run()
"""

from idopt.engine import Run, RunError
from idopt.scenario import Scenario, ScenarioError, load_scenario, parse_scenario

__version__ = "0.1.0"

__all__ = ["Run", "RunError", "Scenario", "ScenarioError", "__version__", "load_scenario", "parse_scenario"]
