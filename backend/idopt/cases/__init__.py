"""Case studies: plants, candidate models and economic problems as data and equations."""

from idopt.cases._base import CaseStudy, Constraint, ModelParameterEstimator, Variable
from idopt.cases.cstr import CstrCase
from idopt.cases.subsea import SubseaCase


def get_case_class(name: str) -> type[CaseStudy]:
    """The case study class registered under ``name``."""
    cases = {CstrCase.name: CstrCase, SubseaCase.name: SubseaCase}
    if name not in cases:
        raise KeyError(f"unknown case {name!r}; known: {sorted(cases)}")
    return cases[name]


__all__ = ["CaseStudy", "Constraint", "CstrCase", "ModelParameterEstimator", "SubseaCase", "Variable", "get_case_class"]
