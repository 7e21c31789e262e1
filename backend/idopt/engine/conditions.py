"""Which abnormal conditions hold at a cycle: the alarm rules of the engine.

The :class:`~idopt.engine.alarms.AlarmTracker` turns the conditions of successive cycles into
raise, update and clear events (with on- and off-delays and chattering suppression). The deadbands
are here: an active alarm's condition holds more easily than it starts (a constraint violation
until the margin is back within ``constraint_clear_sigmas``, a belief policy's degraded state
down to ``degraded_belief - degraded_belief_deadband``).
"""

from __future__ import annotations

import numpy as np

from idopt._lazy import casadi as ca
from idopt.arrays import FloatArray
from idopt.cases import CaseStudy
from idopt.controller.policies import POLICIES
from idopt.engine.alarms import AlarmKind, AlarmRules, Condition, Delays, Priority
from idopt.estimator import GaussianObservationModel
from idopt.model import SYMBOLIC_LOCK
from idopt.scenario.schema import AlarmSettings, ShutdownSettings


def identifies_by_belief(algorithm: str) -> bool:
    """Whether a policy's identified model is its belief's (ECM, JSDR), not the least total modifier
    (the baseline, whose details carry ``total_modifier``): that decides what its alarms and the
    page say about the identification."""
    spec = POLICIES.get(algorithm)
    return spec is None or "total_modifier" not in spec.details.model_fields


class AlarmConditions:
    """The conditions of one cycle from its figures.

    Args:
        case: the case study (degraded models and their priorities, constraints).
        observation_model: gives the noise of each output (for the constraint deadband) and the
            chi-square level of the outside-model-set test.
        settings: the scenario's ``alarms`` section.
        shutdown: the scenario's shutdown rule (for the message), or None.
        uses_belief: the policy decides by the belief (ECM, JSDR); the baseline identifies by the
            least total modifier, so its degraded-state alarm says that and is not gated by a belief.
    """

    def __init__(
        self,
        case: CaseStudy,
        observation_model: GaussianObservationModel,
        settings: AlarmSettings,
        shutdown: ShutdownSettings | None,
        uses_belief: bool = True,
    ):
        self.case = case
        self.uses_belief = uses_belief
        self.settings = settings
        self.shutdown = shutdown
        n_y = len(case.outputs)
        self.output_sigma = np.sqrt(np.diag(observation_model.covariance)[:n_y])
        self.outside_limit = observation_model.outlier_threshold(settings.outside_model_set_p_value)
        self._jacobian = self._constraint_jacobian()

    def _constraint_jacobian(self) -> ca.Function | None:
        if not self.case.constraints():
            return None
        with SYMBOLIC_LOCK:
            u = ca.SX.sym("u", len(self.case.inputs))
            y = ca.SX.sym("y", len(self.case.outputs))
            return ca.Function("dcdy", [u, y], [ca.jacobian(self.case.constraint_values(u, y), y)])

    def rules(self) -> AlarmRules:
        """The on/off-delays and chattering rule of the scenario's ``alarms`` section."""
        s = self.settings
        return AlarmRules(
            delays={k: Delays(on=d.on_delay, off=d.off_delay) for k, d in s.delays.items()},
            chatter_activations=s.chatter_activations,
            chatter_window=s.chatter_window,
            chatter_off_delay=s.chatter_off_delay,
        )

    def evaluate(
        self,
        *,
        solver_status: str | None,
        shut_down_at: int | None,
        identified: str | None,
        input_held: bool = True,
        belief: dict[str, float] | None,
        mahalanobis2: FloatArray | None,
        u: FloatArray | None,
        y: FloatArray | None,
        margins: dict[str, float],
        total_modifier: dict[str, float] | None = None,
        active: frozenset[tuple[str, str]] = frozenset(),
    ) -> list[Condition]:
        """The conditions that hold.

        Args:
            solver_status: the cycle's solver status (None: no decision was made, e.g. shut down).
            input_held: the failed solve left the input where it was (else IPOPT's point was applied).
            shut_down_at: the cycle the plant was shut down, or None while it runs.
            identified, belief: the identified model and the belief after the cycle (None while shut down).
            mahalanobis2: each model's r^T Sigma^-1 r, shape (M,), or None.
            u, y: applied input (n_u,) and measured outputs (n_y,), or None.
            margins: measured constraint margins by name.
            total_modifier: the baseline's total modifier of each model (how it identifies), or None.
            active: the keys of the alarms active before this cycle (for the deadbands).
        """
        out = []
        if solver_status is not None and solver_status != "ok":
            then = "input held at the previous value" if input_held else "the point IPOPT returned was applied"
            out.append(
                Condition(
                    AlarmKind.solver_failure,
                    Priority.medium,
                    f"solver failure ({solver_status}); {then}",
                    {"status": solver_status},
                )
            )
        if shut_down_at is not None:
            rule = self.shutdown  # a shutdown comes from the rule; a restored state may outlive it
            why = f": {rule.model} identified {rule.consecutive} cycles in a row" if rule is not None else ""
            out.append(
                Condition(
                    AlarmKind.shutdown,
                    Priority.critical,
                    f"plant shut down{why}",
                    {"shutdown_cycle": shut_down_at},
                )
            )
        severity = self.case.model_alarm_priority().get(identified) if identified else None
        degraded_active = (AlarmKind.degraded_state.value, "") in active
        if severity is not None and identified is not None and not self.uses_belief:
            values: dict[str, float | str] = {"model": identified}
            if total_modifier and identified in total_modifier:
                values["total_modifier"] = float(total_modifier[identified])
            out.append(
                Condition(
                    AlarmKind.degraded_state,
                    Priority(severity),
                    f"degraded state {identified} identified (least total modifier)",
                    values,
                    source=identified,
                )
            )
        elif severity is not None and identified is not None and belief is not None:
            p = belief[identified]
            floor = self.settings.degraded_belief - (self.settings.degraded_belief_deadband if degraded_active else 0)
            if p >= floor:
                out.append(
                    Condition(
                        AlarmKind.degraded_state,
                        Priority(severity),
                        f"degraded state {identified} identified (belief {p:.2f})",
                        {"model": identified, "belief": p},
                        source=identified,
                    )
                )
        if mahalanobis2 is not None and np.all(mahalanobis2 > self.outside_limit):
            out.append(
                Condition(
                    AlarmKind.outside_model_set,
                    Priority.medium,
                    "no candidate model explains the observation",
                    {"min_mahalanobis2": float(np.min(mahalanobis2)), "limit": self.outside_limit},
                )
            )
        if margins and self._jacobian is not None and u is not None and y is not None:
            dcdy = np.asarray(self._jacobian(u, y))
            c_sigma = np.sqrt((dcdy**2) @ self.output_sigma**2)
            deadband = self.settings.constraint_deadband_sigmas
            clear = self.settings.constraint_clear_sigmas
            for (name, margin), s in zip(margins.items(), c_sigma, strict=True):
                held = (AlarmKind.constraint_violation.value, name) in active
                if margin < -(clear if held else deadband) * s:
                    c = next(c for c in self.case.constraints() if c.name == name)
                    out.append(
                        Condition(
                            AlarmKind.constraint_violation,
                            Priority.high,
                            f"{name} outside [{c.lower}, {c.upper}] {c.unit} by {-margin:.4g}",
                            {"margin": margin, "deadband": deadband * s},
                            source=name,
                        )
                    )
        return out
