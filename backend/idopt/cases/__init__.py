"""Case studies: plants, candidate models and economic problems as data and equations.

The registry ``CASES`` maps a scenario's ``case`` to its class; a new case study is one module
plus one line here (the scenario schema and the service pick it up from this registry).
"""

from idopt.cases._base import CaseStudy, Constraint, ModelParameterEstimator, Variable
from idopt.cases.cstr import CstrCase
from idopt.cases.subsea import SubseaCase

CASES: dict[str, type[CaseStudy]] = {case.name: case for case in (CstrCase, SubseaCase)}


def get_case_class(name: str) -> type[CaseStudy]:
    """The case study class registered under ``name``."""
    if name not in CASES:
        raise KeyError(f"unknown case {name!r}; known: {sorted(CASES)}")
    return CASES[name]


__all__ = [
    "CASES",
    "CaseStudy",
    "Constraint",
    "CstrCase",
    "ModelParameterEstimator",
    "SubseaCase",
    "Variable",
    "get_case_class",
]
