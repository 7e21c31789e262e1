"""What a setpoint write may do: the range (the case's input bounds and the configured limits) and
the rate of change (the largest move of one write)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from idopt.cases._base import Variable
from idopt.plant.opcua.config import SetpointLimit


@dataclass(frozen=True)
class LimitedSetpoints:
    """The values that may be written, shape (n_u,), and why each differs from its target."""

    values: np.ndarray
    limited: dict[str, str] = field(default_factory=dict)


def setpoint_range(variable: Variable, limit: SetpointLimit | None) -> tuple[float, float]:
    """The tighter of the case's bounds and the configured ones."""
    lower, upper = variable.lower, variable.upper
    if limit is not None and limit.lower is not None:
        lower = max(lower, limit.lower)
    if limit is not None and limit.upper is not None:
        upper = min(upper, limit.upper)
    return lower, upper


def limit_setpoints(
    inputs: Sequence[Variable], limits: dict[str, SetpointLimit], current: np.ndarray, target: np.ndarray
) -> LimitedSetpoints:
    """``target`` (n_u,) brought into range, then within ``max_step`` of ``current`` (n_u,).

    A setpoint that is itself out of range moves towards the range by at most ``max_step``.
    """
    values = np.array(target, dtype=float)
    reasons: dict[str, str] = {}
    for j, var in enumerate(inputs):
        limit = limits.get(var.name)
        lower, upper = setpoint_range(var, limit)
        if values[j] < lower:
            values[j], reasons[var.name] = lower, f"lower limit {lower:g}"
        elif values[j] > upper:
            values[j], reasons[var.name] = upper, f"upper limit {upper:g}"
        step = limit.max_step if limit is not None else None
        if step is not None and math.isfinite(current[j]) and abs(values[j] - current[j]) > step:
            values[j] = current[j] + math.copysign(step, values[j] - current[j])
            reasons[var.name] = f"rate limit {step:g} per write"
    return LimitedSetpoints(values, reasons)


__all__ = ["LimitedSetpoints", "limit_setpoints", "setpoint_range"]
