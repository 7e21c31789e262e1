"""An external plant's observation (advisory mode), from the request body to the engine's form."""

from __future__ import annotations

from idopt.api import schemas
from idopt.cases import CaseStudy
from idopt.errors import InvalidInput, Loc
from idopt.plant import Observation
from idopt.plant.recorded import ReplayError, observation_from_values


def engine_observation(case: CaseStudy, obs: schemas.Observation) -> Observation:
    """The observation of ``case``'s plant; :class:`InvalidInput` names every unknown, missing or
    non-finite field (and nothing is changed)."""
    problems: list[tuple[Loc, str]] = []
    for field, given, known in (("u", obs.u, case.input_names), ("y", obs.y, case.output_names),
                                ("dydu", obs.dydu, case.output_names),
                                ("d", obs.d, [d.name for d in case.disturbances])):
        problems += [(("body", field, k), f"unknown; expected one of {known}") for k in given if k not in known]
    for o, row in obs.dydu.items():
        problems += [(("body", "dydu", o, i), f"unknown input; expected one of {case.input_names}")
                     for i in row if i not in case.input_names]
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
    if problems or observation is None:
        raise InvalidInput(problems=problems)
    return observation
