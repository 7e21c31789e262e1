"""Turning one cycle's objects (reading, belief, decision) into its :class:`CycleRecord`."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from idopt.arrays import FloatArray
from idopt.cases import CaseStudy
from idopt.controller.economic import PlantOptimum
from idopt.controller.policies import Decision
from idopt.engine.record import (
    AlarmEvent,
    CycleRecord,
    InformationRecord,
    InputBand,
    OptimumRecord,
    PlantState,
    SolverOutcome,
    TruthRecord,
)
from idopt.plant import Reading


def named(names: list[str], values: ArrayLike) -> dict[str, float]:
    """``{name: value}`` of a vector in the order of ``names``."""
    return {n: float(v) for n, v in zip(names, np.ravel(values), strict=True)}


class Recorder:
    """Records of one run's cycles.

    Args:
        case: the case study (names, economics).
        models: the candidate model names, in belief order.
        optimum: the true plant optimum (simulated plants), or None.
        k_u: the input filter gain (the JSDR band is drawn at the filtered inputs).
        belief_monitor_only: the policy does not identify by the belief (``PolicySpec.identifies_by_belief``).
    """

    def __init__(
        self,
        case: CaseStudy,
        models: list[str],
        optimum: PlantOptimum | None,
        k_u: float,
        belief_monitor_only: bool = False,
    ):
        self.case, self.models, self.optimum, self.k_u = case, models, optimum, k_u
        self.belief_monitor_only = belief_monitor_only
        self.inputs, self.outputs = case.input_names, case.output_names

    def operating(
        self,
        cycle: int,
        plant_cycle: int,
        reading: Reading,
        belief: dict[str, float],
        belief_skipped: bool,
        decision: Decision,
        u_next: FloatArray,
        mahalanobis2: FloatArray,
        alarms: list[dict[str, Any]],
        information: InformationRecord | None = None,
    ) -> CycleRecord:
        case, ins, outs = self.case, self.inputs, self.outputs
        obs, truth = reading.observation, reading.truth
        fields: dict[str, Any] = {}
        if truth is not None:
            fields["truth"] = TruthRecord(
                state=truth.label,
                health=truth.health,
                y=named(outs, truth.y),
                phi=case.phi(obs.u, truth.y),
                constraint_margins=case.constraint_margins(obs.u, truth.y),
                production=case.production(obs.u, truth.y),
            )
            optimum = self._optimum(plant_cycle, obs.disturbance)
            if optimum is not None:
                fields["optimum"] = optimum
                fields["economic_gap"] = fields["truth"].phi - optimum.phi
        return CycleRecord(
            cycle=cycle,
            plant_cycle=plant_cycle,
            plant_state=PlantState.running,
            true_state=reading.label,
            disturbance=named(case.disturbance_names, obs.disturbance),
            u_applied=named(ins, obs.u),
            y_measured=named(outs, obs.y),
            dydu_measured={o: named(ins, obs.dydu[i]) for i, o in enumerate(outs)},
            belief=belief,
            belief_skipped=belief_skipped,
            belief_monitor_only=self.belief_monitor_only,
            identified=decision.identified,
            u_target=None if decision.u_target is None else named(ins, decision.u_target),
            u_next=named(ins, u_next),
            mahalanobis2=named(self.models, mahalanobis2),
            phi=case.phi(obs.u, obs.y),
            constraint_margins=case.constraint_margins(obs.u, obs.y),
            production=case.production(obs.u, obs.y),
            solver=SolverOutcome(status=decision.status, seconds=decision.seconds),
            u_band=self._band(decision, obs.u),
            policy=decision.details,
            alarms=[AlarmEvent(**a) for a in alarms],
            information=information,
            **fields,
        )

    def _optimum(self, plant_cycle: int, disturbance: FloatArray) -> OptimumRecord | None:
        """The true plant optimum at the plant's age and the cycle's disturbance (None if unsolved)."""
        if self.optimum is None:
            return None
        opt = self.optimum.solve(self.case.plant_theta(plant_cycle, disturbance))
        if opt is None or not opt.result.success:
            return None
        y = self.optimum.model.output_matrix @ np.asarray(opt.x).ravel()
        return OptimumRecord(u=named(self.inputs, opt.u), phi=opt.phi, production=self.case.production(opt.u, y))

    def _band(self, decision: Decision, u_k: FloatArray) -> InputBand | None:
        """The policy's range of targets at the inputs the filter makes of them."""
        if decision.target_band is None:
            return None
        lower, upper = (named(self.inputs, u_k + self.k_u * (np.asarray(b) - u_k)) for b in decision.target_band)
        return InputBand(lower=lower, upper=upper)

    def failed_plant(
        self,
        cycle: int,
        plant_cycle: int,
        u: FloatArray,
        belief: dict[str, float],
        identified: str,
        message: str,
        alarms: list[dict[str, Any]],
    ) -> CycleRecord:
        u_named = named(self.inputs, u)
        return CycleRecord(
            cycle=cycle,
            plant_cycle=plant_cycle,
            plant_state=PlantState.running,
            u_applied=u_named,
            u_next=u_named,
            belief=belief,
            belief_monitor_only=self.belief_monitor_only,
            identified=identified,
            solver=SolverOutcome(status="plant_solve_failed", seconds=0.0, message=message),
            alarms=[AlarmEvent(**a) for a in alarms],
        )

    def shut_down(self, cycle: int, plant_cycle: int, alarms: list[dict[str, Any]]) -> CycleRecord:
        """A cycle of a shut-down plant. With a simulated plant it records the optimum it forgoes: the economic
        gap is 0 - phi* (a stopped plant produces nothing, so its cost is 0)."""
        zero = named(self.inputs, np.zeros(len(self.inputs)))
        fields: dict[str, Any] = {}
        optimum = self._optimum(plant_cycle, self.case.disturbance_at(cycle))
        if optimum is not None:
            fields.update(optimum=optimum, economic_gap=0.0 - optimum.phi)
        return CycleRecord(
            cycle=cycle,
            plant_cycle=plant_cycle,
            plant_state=PlantState.shutdown,
            u_applied=zero,
            u_next=zero,
            production=0.0 if self.case.production_unit else None,
            belief_monitor_only=self.belief_monitor_only,
            **fields,
            solver=SolverOutcome(status="plant_shut_down", seconds=0.0),
            alarms=[AlarmEvent(**a) for a in alarms],
        )
