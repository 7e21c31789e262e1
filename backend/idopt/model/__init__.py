"""Steady-state models: residual equations, root solve, exact sensitivities; and how the
package's NLPs are evaluated (``numerics``, ``compiled``, ``shared``)."""

from idopt.model.steady_state import IPOPT_OPTIONS, SteadyState, SteadyStateModel
from idopt.model.symbolic import SYMBOLIC_LOCK

__all__ = ["IPOPT_OPTIONS", "SYMBOLIC_LOCK", "SteadyState", "SteadyStateModel"]
