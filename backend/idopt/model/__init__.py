"""Steady-state models: residual equations, root solves and exact sensitivities."""

from idopt.model.steady_state import IPOPT_OPTIONS, SteadyState, SteadyStateModel
from idopt.model.symbolic import SYMBOLIC_LOCK

__all__ = ["IPOPT_OPTIONS", "SYMBOLIC_LOCK", "SteadyState", "SteadyStateModel"]
