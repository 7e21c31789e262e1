"""An external plant's observation (advisory mode), from the request body to the engine's form,
refused when it cannot be a measurement of this plant.

Plausible means: every input within its bounds (the plant cannot apply another), every output
within the case's physical range widened by four noise standard deviations (noise can take a
small concentration below zero, not to -0.5 mol/L), every disturbance within its range, every
gradient finite and at most 1e6 in magnitude, and everything inside the scenario's own
``measurement_ranges``. An implausible observation is a 422 that names each field and its
range; nothing is stored from it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from idopt.api import schemas
from idopt.cases import CaseStudy
from idopt.errors import InvalidInput, Loc
from idopt.plant import Observation
from idopt.plant.recorded import ReplayError, observation_from_values

#: the largest plausible magnitude of a measured gradient dy/du (any case's scaled units)
MAX_GRADIENT = 1e6
#: noise standard deviations by which a measured output may leave the case's physical range
NOISE_SIGMAS = 4.0


def _range(lo: float, hi: float) -> str:
    return f"[{lo:.6g}, {hi:.6g}]"


def plausibility(
    case: CaseStudy,
    obs: schemas.Observation,
    output_sigma: Sequence[float] | None = None,
    configured: Mapping[str, tuple[float, float]] | None = None,
) -> list[tuple[Loc, str]]:
    """The implausible fields of ``obs`` (known, finite ones only: the others are named apart)."""
    problems: list[tuple[Loc, str]] = []
    sigma = dict(zip(case.output_names, output_sigma, strict=True)) if output_sigma is not None else {}
    configured = configured or {}

    def check(loc: Loc, name: str, value: float, lo: float, hi: float, unit: str, why: str) -> None:
        if not math.isfinite(value):
            return
        if not lo <= value <= hi:
            problems.append((loc, f"{value!r} {unit} is outside {why} {_range(lo, hi)}"))
            return
        if name in configured:
            clo, chi = configured[name]
            if not clo <= value <= chi:
                problems.append(
                    (loc, f"{value!r} {unit} is outside the scenario's measurement range {_range(clo, chi)}")
                )

    for v in case.inputs:
        if v.name in obs.u:
            span = v.upper - v.lower
            tol = 1e-9 * span if math.isfinite(span) else 0.0
            check(
                ("body", "u", v.name), v.name, obs.u[v.name], v.lower - tol, v.upper + tol, v.unit, "the input's bounds"
            )
    ranges = case.measured_ranges
    for v in case.outputs:
        if v.name in obs.y:
            lo, hi = ranges.get(v.name, (-math.inf, math.inf))
            widen = NOISE_SIGMAS * sigma.get(v.name, 0.0)
            check(
                ("body", "y", v.name),
                v.name,
                obs.y[v.name],
                lo - widen,
                hi + widen,
                v.unit,
                "the physically possible range (with noise)",
            )
    for v in case.disturbances:
        if v.name in obs.d:
            lo, hi = ranges.get(v.name, (v.lower, v.upper))
            check(("body", "d", v.name), v.name, obs.d[v.name], lo, hi, v.unit, "the physically possible range")
    for o, row in obs.dydu.items():
        for i, g in row.items():
            if math.isfinite(g) and abs(g) > MAX_GRADIENT:
                problems.append(
                    (("body", "dydu", o, i), f"{g!r} is no plausible gradient (|dy/du| <= {MAX_GRADIENT:g})")
                )
    return problems


def engine_observation(
    case: CaseStudy,
    obs: schemas.Observation,
    configured: Mapping[str, tuple[float, float]] | None = None,
    output_sigma: Sequence[float] | np.ndarray | None = None,
) -> Observation:
    """The observation of ``case``'s plant; :class:`InvalidInput` names every unknown, missing,
    non-finite or implausible field (and nothing is changed)."""
    problems: list[tuple[Loc, str]] = []
    for field, given, known in (
        ("u", obs.u, case.input_names),
        ("y", obs.y, case.output_names),
        ("dydu", obs.dydu, case.output_names),
        ("d", obs.d, [d.name for d in case.disturbances]),
    ):
        problems += [(("body", field, k), f"unknown; expected one of {known}") for k in given if k not in known]
    for o, row in obs.dydu.items():
        problems += [
            (("body", "dydu", o, i), f"unknown input; expected one of {case.input_names}")
            for i in row
            if i not in case.input_names
        ]
    if obs.label is not None and not all(p in case.model_names for p in obs.label.split("->")):
        problems.append((("body", "label"), f"not a model of {case.name} or a blend 'A->B'"))
    values = {f"u:{k}": v for k, v in obs.u.items()} | {f"y:{k}": v for k, v in obs.y.items()}
    values |= {f"dydu:{o}:{i}": v for o, r in obs.dydu.items() for i, v in r.items()}
    values |= {f"d:{k}": v for k, v in obs.d.items()}
    observation = None
    try:
        observation = observation_from_values(case, obs.cycle, values)
    except ReplayError as exc:
        for part in str(exc).split("; "):
            col, _, msg = part.partition(": ")
            kind, *names = col.split(":")
            problems.append((("body", kind, *names), msg))
    sigma = None if output_sigma is None else [float(x) for x in output_sigma]
    problems += plausibility(case, obs, sigma, configured)
    if problems or observation is None:
        raise InvalidInput(problems=problems)
    return observation
