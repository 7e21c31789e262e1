"""Scenarios: validated YAML definitions of runs."""

from idopt.scenario.loader import (
    ScenarioError,
    ScenarioProblem,
    load_scenario,
    parse_scenario,
    reference_dir,
    scenarios_dir,
)
from idopt.scenario.schema import AlgorithmName, Method, Scenario

__all__ = [
    "AlgorithmName",
    "Method",
    "Scenario",
    "ScenarioError",
    "ScenarioProblem",
    "load_scenario",
    "parse_scenario",
    "reference_dir",
    "scenarios_dir",
]
