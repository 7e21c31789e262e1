"""A run: a plant and a policy, stepped one steady-state (SS) cycle at a time.

The sequence of one cycle k (spec section 8, common to all algorithms):

1. observe the plant at u_k (centre and probes): y_k and the gradient estimate;
2. the models' per-cycle parameters theta (disturbance, impurity estimate);
3. every model's steady state and sensitivity at u_k;
4. belief update with the Gaussian likelihood of (y_k, gradient), then the filtered modifiers;
5. the policy's target u*; the input filter u_{k+1} = u_k + K_u (u* - u_k);
6. the shutdown rule, alarms, and the cycle record; then maintenance.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from idopt.arrays import FloatArray
from idopt.controller.exploration import MeasurementInformation, entropy, measurement_information
from idopt.controller.policies import CycleContext, Decision, NlpStart, Policy
from idopt.engine.alarms import AlarmTracker
from idopt.engine.assembly import RunError, assemble
from idopt.engine.conditions import AlarmConditions, identifies_by_belief
from idopt.engine.operation import After, Operation
from idopt.engine.record import ConstraintInfo, CycleRecord, InformationRecord, RunResult, SolverOutcome
from idopt.engine.recorder import Recorder
from idopt.engine.summary import summarize
from idopt.errors import SolverFailure
from idopt.model import numerics
from idopt.plant import ExternalPlant, Observation, Plant, PlantFailure, PlantUnavailable, Reading, RecordedCycle
from idopt.scenario.schema import AlgorithmName, Scenario

log = logging.getLogger(__name__)


class Run:
    """One run of a scenario.

    Args:
        scenario: a validated scenario.
        algorithm: policy name; default the scenario's.
        seed: default the scenario's.
        noise_file: recorded standard normals replacing the seeded noise.
        cycles: horizon; default the scenario's (a replay ends with its observations).
        observations: recorded observations (replay); None simulates the plant.
        external: the plant is outside (advisory input): ``step`` receives each observation.
        rebuild_nlps: rebuild every NLP at every solve (only for the speed benchmark).
        plant, policy: replace the scenario's plant or policy (anything implementing
            :class:`idopt.plant.Plant` or :class:`idopt.controller.policies.Policy`).
    """

    def __init__(
        self,
        scenario: Scenario,
        algorithm: str | None = None,
        seed: int | None = None,
        noise_file: str | None = None,
        cycles: int | None = None,
        observations: list[RecordedCycle] | None = None,
        external: bool = False,
        rebuild_nlps: bool = False,
        plant: Plant | None = None,
        policy: Policy | None = None,
    ):
        self.scenario = sc = scenario
        self.algorithm = AlgorithmName(algorithm or sc.algorithm)
        self.seed = sc.seed if seed is None else int(seed)
        parts = assemble(
            sc, self.algorithm, self.seed, noise_file, cycles, observations, external, rebuild_nlps, plant, policy
        )
        self.case, self.models, self.plant, self.policy = parts.case, parts.models, parts.plant, parts.policy
        self.names = [m.name for m in self.models]
        self.inputs, self.outputs = self.case.input_names, self.case.output_names
        self.u0, self.horizon, self.noise_source = parts.u0, parts.horizon, parts.noise_source
        self.observation_model = parts.observation_model
        self.belief, self.modifiers, self.estimator = parts.belief, parts.modifiers, parts.estimator
        self.operation = Operation(sc.shutdown, sc.maintenance, self.horizon, can_repair=self.plant.applies_inputs)
        self.conditions = AlarmConditions(
            self.case, self.observation_model, sc.alarms, sc.shutdown, uses_belief=identifies_by_belief(self.algorithm)
        )
        self.recorder = Recorder(
            self.case,
            self.names,
            parts.optimum,
            sc.filters.k_u,
            belief_monitor_only=not identifies_by_belief(self.algorithm),
        )
        self.alarms = AlarmTracker(self.conditions.rules())
        self.cycle = 0
        self.u = self.u0.copy()
        self._model_x = [self.case.initial_state_guess(self.u0) for _ in self.models]
        self.records: list[CycleRecord] = []
        self.observations_log: list[tuple[Observation, str | None]] = []
        self.finished = False

    @property
    def plant_cycle(self) -> int:
        return self.operation.plant_cycle(self.cycle)

    @property
    def shutdown_cycles(self) -> list[int]:
        return self.operation.shutdown_cycles

    # --- stepping -----------------------------------------------------------------------------
    def step(self, observation: Observation | None = None, label: str | None = None) -> CycleRecord:
        """Run cycle ``self.cycle + 1`` and return its record.

        ``observation`` (and its true-state ``label``, if known) is required for an external
        plant (advisory mode) and ignored otherwise. :class:`~idopt.plant.PlantUnavailable` (a
        plant that cannot be reached) leaves the run at its last cycle, so the step can be retried.
        """
        if self.finished:
            raise RunError("the run is finished")
        if isinstance(self.plant, ExternalPlant):
            if observation is None:
                raise RunError("an external plant needs an observation for every cycle")
            self.plant.put(observation, label)
        started = time.perf_counter()
        self.cycle += 1
        k = self.cycle
        if not self.operation.running and self.plant.applies_inputs:
            alarms = self._alarms(solver_status=None)
            record = self.recorder.shut_down(k, self.plant_cycle, alarms)
        else:
            try:
                record = self._operating_cycle(k)
            except PlantUnavailable:
                self.cycle -= 1  # the plant was not reached: nothing of cycle k happened
                raise
        record = record.model_copy(update={"seconds": time.perf_counter() - started})
        self.records.append(record)
        after = self.operation.after(k)
        if after is After.repair:
            self._renew()
        self.finished = after is After.end
        log.debug("cycle %d done", k, extra={"cycle": k})
        return record

    def withhold(self, u: FloatArray, reason: str) -> CycleRecord:
        """Cycle ``self.cycle + 1`` without its observation (one an engineer retracted): nothing is
        learnt, so the belief and the modifiers are held, and the advice is to hold ``u`` (the
        input the plant applied, shape (n_u,)). The record says why (``solver.status``
        ``observation_withheld``, ``solver.message`` the reason)."""
        if self.finished:
            raise RunError("the run is finished")
        self.cycle += 1
        k = self.cycle
        identified, belief = self.belief.map_estimate(), self.belief.as_dict()
        alarms = self._alarms(solver_status=None, identified=identified, belief=belief)
        record = self.recorder.failed_plant(
            k, self.plant_cycle, np.asarray(u, dtype=float), belief, identified, reason, alarms
        )
        record = record.model_copy(
            update={"solver": SolverOutcome(status="observation_withheld", seconds=0.0, message=reason)}
        )
        self.records.append(record)
        self.finished = self.operation.after(k) is After.end
        return record

    def _operating_cycle(self, k: int) -> CycleRecord:
        try:
            reading = self.plant.observe(k, self.u, self.plant_cycle)
        except PlantFailure as exc:
            log.warning("cycle %d: %s", k, exc, extra={"cycle": k})
            identified = self.belief.map_estimate()
            alarms = self._alarms(
                solver_status="plant_solve_failed", identified=identified, belief=self.belief.as_dict()
            )
            return self.recorder.failed_plant(
                k, self.plant_cycle, self.u, self.belief.as_dict(), identified, str(exc), alarms
            )
        obs = reading.observation
        self.observations_log.append((obs, reading.label))
        u_k = obs.u
        theta = self.estimator.update(obs, obs.disturbance, reading.truth)
        thetas = np.tile(theta, (len(self.models), 1))
        # as coded, every model solve and NLP starts from the noise-free plant state
        starts = (
            np.tile(reading.truth.x, (len(self.models), 1))
            if self.scenario.nlp_start == NlpStart.plant_state and reading.truth is not None
            else None
        )
        predictions = [
            m.solve(u_k, theta, x)
            for m, x in zip(self.models, self._model_x if starts is None else starts, strict=True)
        ]
        failed_models = [n for n, p in zip(self.names, predictions, strict=True) if not p.success]
        for i, p in enumerate(predictions):
            if p.success:
                self._model_x[i] = p.x

        residuals = np.array([np.concatenate([p.y, p.dydu.T.ravel()]) for p in predictions]) - obs.vector()
        mahalanobis2 = self.observation_model.mahalanobis2(residuals)
        information = None
        if failed_models:
            decision = Decision(None, self.belief.map_estimate(), f"model_solve_failed:{','.join(failed_models)}")
        else:
            log_lik = self.observation_model.log_density(residuals)
            skip = self.belief.skip
            scaled = self.observation_model.log_density(residuals, skip.scale) if skip else None
            expected = measurement_information(
                self.belief.predicted(), self.observation_model.whiten(residuals)
            )  # KL needs differences only
            self.belief.step(log_lik, scaled)
            information = self._information(expected)
            self.modifiers.update(
                obs.y, obs.dydu, np.array([p.y for p in predictions]), np.array([p.dydu for p in predictions])
            )
            ctx = CycleContext(
                k,
                obs,
                self._decision_thetas(k, theta, thetas),
                predictions,
                self.modifiers,
                self.belief,
                starts,
                input_gain=self._input_filter(k, obs),
            )
            decision = self.policy.decide(ctx)
            if decision.stop:  # on_solver_failure: stop, as the original code did
                raise SolverFailure(
                    f"cycle {k}: the {self.algorithm.value} solve failed ({decision.status}); "
                    f"the run stops (on_solver_failure: {self.scenario.on_solver_failure})"
                )

        k_u = self._input_filter(k, obs) if decision.input_gain is None else decision.input_gain
        # On a failure the input is held: no move without a solver behind it.
        u_next = u_k.copy() if decision.u_target is None else u_k + k_u * (decision.u_target - u_k)
        if self.plant.applies_inputs:
            self.u = u_next
        self.operation.identified(k, decision.identified)
        belief = self.belief.as_dict()
        margins = self.case.constraint_margins(obs.u, obs.y)
        alarms = self._alarms(
            solver_status=decision.status,
            identified=decision.identified,
            belief=belief,
            mahalanobis2=mahalanobis2,
            u=obs.u,
            y=obs.y,
            margins=margins,
            held=decision.u_target is None,
            total_modifier=getattr(decision.details, "total_modifier", None),
        )
        return self.recorder.operating(
            k,
            self.plant_cycle,
            reading,
            belief,
            self.belief.last_skipped,
            decision,
            u_next,
            mahalanobis2,
            alarms,
            information,
        )

    def _information(self, expected: MeasurementInformation) -> InformationRecord:
        """The cycle's information record: the expectation at u_k and the belief's realised change."""
        after = entropy(self.belief.probabilities)
        n = len(self.names)
        kl = {f"{self.names[i]}|{self.names[j]}": float(expected.kl[i, j]) for i in range(n) for j in range(i + 1, n)}
        return InformationRecord(
            entropy_prior=expected.entropy_prior,
            entropy=after,
            gain=expected.entropy_prior - after,
            js=expected.js,
            saturation=expected.saturation,
            pairwise_kl=kl,
        )

    def _alarms(
        self,
        solver_status: str | None,
        identified: str | None = None,
        belief: dict[str, float] | None = None,
        mahalanobis2: FloatArray | None = None,
        u: FloatArray | None = None,
        y: FloatArray | None = None,
        margins: dict[str, float] | None = None,
        held: bool = True,
        total_modifier: dict[str, float] | None = None,
    ) -> list[dict[str, Any]]:
        conditions = self.conditions.evaluate(
            solver_status=solver_status,
            input_held=held,
            shut_down_at=self.operation.state.shutdown_cycle,
            identified=identified,
            belief=belief,
            mahalanobis2=mahalanobis2,
            u=u,
            y=y,
            margins=margins or {},
            total_modifier=total_modifier,
            active=frozenset(self.alarms.active_keys()),
        )
        return self.alarms.evaluate(self.cycle, conditions)

    def _upcoming_disturbance(self, k: int) -> FloatArray:
        known = self.plant.known_disturbance(k + 1)
        return self.case.disturbance_at(k + 1) if known is None else known

    def _input_filter(self, k: int, obs: Observation) -> float:
        """K_u, except 1 (the whole move) when a fed-forward known disturbance changes at k+1: a
        scheduled step is not noise, and filtering it holds the plant off its constraints for cycles."""
        if (
            self.scenario.feedforward_disturbance
            and self.case.disturbances
            and not np.allclose(self._upcoming_disturbance(k), obs.disturbance)
        ):
            return 1.0
        return self.scenario.filters.k_u

    def _decision_thetas(self, k: int, theta: FloatArray, thetas: FloatArray) -> FloatArray:
        """Model parameters for computing u_{k+1}: with ``feedforward_disturbance`` the known
        disturbance of cycle k+1 replaces that of cycle k (the modifiers stay those of cycle k)."""
        if not self.scenario.feedforward_disturbance or not self.case.disturbances:
            return thetas
        upcoming = self._upcoming_disturbance(k)
        return np.tile(self.estimator.with_disturbance(theta, upcoming), (len(self.models), 1))

    def _renew(self) -> None:
        """After a repair: a healthy plant, a fresh belief and modifiers, the initial input."""
        self.belief.reset()
        self.modifiers.reset()
        self.u = self.u0.copy()

    # --- persistence ----------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """The engine state after the last cycle, JSON-ready; :meth:`restore` continues from it
        exactly (the noise and the random alphas are per-cycle streams, so no generator state)."""

        def finite(a: FloatArray) -> list[float | None]:
            return [None if not np.isfinite(v) else float(v) for v in np.ravel(a)]

        return {
            "cycle": self.cycle,
            "finished": self.finished,
            "u": self.u.tolist(),
            "plant": self.plant.state(),
            "model_x": [np.asarray(x).tolist() for x in self._model_x],
            "belief_log_p": finite(self.belief.log_p),
            "epsilon": self.modifiers.epsilon.tolist(),
            "lam": self.modifiers.lam.tolist(),
            "estimator": self.estimator.state(),
            "alarms": self.alarms.state(),
            "operation": self.operation.to_state(),
        }

    def restore(self, state: dict[str, Any], records: list[CycleRecord]) -> None:
        """Continue after the cycle of ``state``; ``records`` are the cycle records so far."""
        self.cycle = int(state["cycle"])
        self.finished = bool(state["finished"])
        self.u = np.array(state["u"], dtype=float)
        self.plant.restore(state["plant"])
        self._model_x = [np.array(x, dtype=float) for x in state["model_x"]]
        self.belief.log_p = np.array([-np.inf if v is None else v for v in state["belief_log_p"]])
        self.modifiers.epsilon = np.array(state["epsilon"], dtype=float)
        self.modifiers.lam = np.array(state["lam"], dtype=float)
        self.estimator.restore(state["estimator"])
        self.alarms.restore(state["alarms"])
        self.operation.restore(state["operation"])
        self.records = list(records)

    # --- whole runs ---------------------------------------------------------------------------
    def run(self, progress: Callable[[CycleRecord], object] | None = None) -> RunResult:
        """Step to the end; ``progress(record)`` is called after every cycle."""
        while not self.finished:
            rec = self.step()
            if progress is not None:
                progress(rec)
        return self.result()

    def result(self) -> RunResult:
        """The run so far (the ``--out`` file)."""
        return RunResult(
            scenario=self.scenario.name,
            case=self.case.name,
            algorithm=self.algorithm.value,
            method=self.scenario.method.value,
            seed=self.seed,
            noise=self.noise_source,
            models=self.names,
            inputs=self.inputs,
            outputs=self.outputs,
            constraints=[
                ConstraintInfo(name=c.name, unit=c.unit, lower=c.lower, upper=c.upper) for c in self.case.constraints()
            ],
            cycles=self.records,
            shutdown_cycle=self.shutdown_cycles[0] if self.shutdown_cycles else None,
            shutdown_cycles=list(self.shutdown_cycles),
            shutdown_model=self.scenario.shutdown.model if self.scenario.shutdown else None,
            summary=summarize(self.case, self.records, self.names),
            numerics=numerics.current().describe(),
        )


__all__ = ["Reading", "Run", "RunError"]
