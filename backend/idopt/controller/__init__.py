"""Modifier adaptation and the three policies (baseline, ECM, JSDR)."""

from idopt.controller.algorithms import Baseline, CycleContext, Decision, Ecm, Jsdr
from idopt.controller.modifiers import Modifiers

__all__ = ["Baseline", "CycleContext", "Decision", "Ecm", "Jsdr", "Modifiers"]
