"""Steady-state models: residual equations, root solves and exact sensitivities."""

from idopt.model.steady_state import IPOPT_OPTIONS, SteadyState, SteadyStateModel

__all__ = ["IPOPT_OPTIONS", "SteadyState", "SteadyStateModel"]
