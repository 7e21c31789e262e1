"""Modifier adaptation and the policies: filtered modifiers, the MA problem, the joint JSDR NLP,
and the registry of policies (``idopt.controller.policies``)."""

from idopt.controller.modifiers import Modifiers
from idopt.controller.policies import ALGORITHMS, POLICIES, CycleContext, Decision, Policy, PolicySpec

__all__ = ["ALGORITHMS", "POLICIES", "CycleContext", "Decision", "Modifiers", "Policy", "PolicySpec"]
