"""The policies that choose the next input, and their registry.

``POLICIES`` maps a scenario's ``algorithm`` to its :class:`PolicySpec`. A new policy is one
module here (its settings, its details record, the policy) plus its line below; the scenario
schema (its section), the cycle record (its details), the service and the page pick it up.
"""

from idopt.controller.policies import baseline, ecm, jsdr
from idopt.controller.policies.base import (
    Build,
    CycleContext,
    Decision,
    NlpStart,
    OnFailure,
    Policy,
    PolicySpec,
    Settings,
)

POLICIES: dict[str, PolicySpec] = {spec.name: spec for spec in (baseline.SPEC, ecm.SPEC, jsdr.SPEC)}
#: the algorithm names, in the order the service and the page show them
ALGORITHMS: tuple[str, ...] = tuple(POLICIES)

__all__ = [
    "ALGORITHMS",
    "POLICIES",
    "Build",
    "CycleContext",
    "Decision",
    "NlpStart",
    "OnFailure",
    "Policy",
    "PolicySpec",
    "Settings",
]
