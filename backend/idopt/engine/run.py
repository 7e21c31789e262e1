"""A run: the plant (simulated, recorded or external) and a policy, stepped one SS cycle at a time.

The sequence of one cycle k (spec section 8, common to all algorithms):

1. observe the plant at u_k (centre and probes): y_k and the gradient estimate;
2. the models' per-cycle parameters theta (disturbance, impurity estimate);
3. every model's steady state and sensitivity at u_k;
4. belief update with the Gaussian likelihood of (y_k, gradient), then the filtered modifiers;
5. the policy's target u*; the input filter u_{k+1} = u_k + K_u (u* - u_k);
6. economics, shutdown rule, alarms, and the cycle record.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from idopt._lazy import casadi as ca
from idopt.cases import CaseStudy, get_case_class
from idopt.controller.algorithms import (
    AlphaSettings,
    Baseline,
    CycleContext,
    Decision,
    Ecm,
    Jsdr,
    Policy,
)
from idopt.controller.economic import PlantOptimum
from idopt.controller.jsdr import JsdrProblem, JsdrSettings
from idopt.controller.modifiers import Modifiers
from idopt.engine.alarms import AlarmKind, AlarmTracker, Condition, Priority
from idopt.estimator.belief import Belief, SkipRule
from idopt.estimator.likelihood import (
    GaussianObservationModel,
    load_covariance,
    observation_order,
    sample_covariance,
)
from idopt.model import SYMBOLIC_LOCK
from idopt.scenario.schema import AlgorithmName, TransitionKind
from idopt.simulator.noise import STREAM_COVARIANCE, RecordedNoise, SeededNoise
from idopt.simulator.plant import Observation, PlantFailure, PlantTruth, SimulatedPlant
from idopt.simulator.replay import RecordedCycle

log = logging.getLogger(__name__)


class RunError(ValueError):
    """A run that cannot be set up from its scenario and options."""


def _named(names: list[str], values) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, np.ravel(values), strict=True)}


def transition_matrix(settings, n: int) -> np.ndarray | None:
    if settings is None:
        return None
    if settings.kind is TransitionKind.matrix:
        return np.asarray(settings.matrix, dtype=float)
    p = settings.probability
    if settings.kind is TransitionKind.sticky:
        t = np.full((n, n), p / (n - 1))
        np.fill_diagonal(t, 1 - p)
        return t
    t = np.eye(n) * (1 - p) + np.eye(n, k=1) * p
    t[-1, -1] = 1.0  # the last state is absorbing until a repair
    return t


def estimate_covariance(case: CaseStudy, scenario, u0: np.ndarray, step: np.ndarray, seed: int) -> np.ndarray:
    """Sigma from N independent plant observations at u0 (each: centre and probes), own noise stream."""
    n = scenario.covariance.estimate.observations
    plant = SimulatedPlant(case, SeededNoise(seed, STREAM_COVARIANCE), scenario.noise.sigma, step, u0,
                           relative=scenario.noise.relative)
    d0 = case.disturbance_at(1)
    samples = [plant.observe(i + 1, u0, plant_cycle=1, disturbance=d0)[0].vector() for i in range(n)]
    return sample_covariance(np.array(samples))


@dataclass
class PlantStatus:
    """Shutdown and maintenance state of the plant."""

    consecutive: int = 0  # consecutive identifications of the shutdown model
    shutdown_cycle: int | None = None  # cycle of the N-th consecutive identification
    repaired_at: int = 0  # last repair (the plant's age counts from here)
    repairs: int = 0

    @property
    def running(self) -> bool:
        return self.shutdown_cycle is None


class Run:
    """One run of a scenario.

    Args:
        scenario: a validated scenario.
        algorithm: policy name; default the scenario's.
        seed: default the scenario's.
        noise_file: recorded standard normals replacing the seeded noise.
        cycles: horizon; default the scenario's (a replay ends with its observations).
        observations: recorded observations (replay); None simulates the plant.
        external: the plant is outside (advisory REST input): ``step`` receives each observation.
        rebuild_nlps: rebuild every NLP at every solve (only for the speed benchmark).
    """

    def __init__(self, scenario, algorithm: str | None = None, seed: int | None = None,
                 noise_file: str | None = None, cycles: int | None = None,
                 observations: list[RecordedCycle] | None = None, external: bool = False,
                 rebuild_nlps: bool = False):
        with SYMBOLIC_LOCK:  # the models, NLPs and plant are built here
            sc = self.scenario = scenario
            self.algorithm = AlgorithmName(algorithm or sc.algorithm)
            self.seed = sc.seed if seed is None else int(seed)
            self.case = case = get_case_class(sc.case).from_parameters(sc.plant)
            self.models = list(case.candidate_models().values())
            self.names = [m.name for m in self.models]
            self.inputs, self.outputs = case.input_names, case.output_names
            self.u0 = np.array([sc.initial_input[n] for n in self.inputs], dtype=float)
            self.step_h = np.array([sc.probe_step[n] if isinstance(sc.probe_step, dict) else sc.probe_step
                                    for n in self.inputs], dtype=float)
            self.recorded = observations
            self.external = external or observations is not None
            self.horizon = int(cycles or sc.cycles)
            if observations is not None:
                self.horizon = min(self.horizon, len(observations)) if cycles else len(observations)

            self.plant: SimulatedPlant | None = None
            noise_path = noise_file or sc.noise.recorded
            if not self.external:
                noise = (RecordedNoise(noise_path, self.inputs, self.outputs) if noise_path
                         else SeededNoise(self.seed))
                if isinstance(noise, RecordedNoise) and noise.cycles < self.horizon:
                    raise RunError(f"recorded noise {noise_path} has {noise.cycles} cycles; "
                                   f"the run needs {self.horizon}")
                self.plant = SimulatedPlant(case, noise, sc.noise.sigma, self.step_h, self.u0, sc.noise.relative)
            self.noise_source = str(noise_path) if noise_path and not self.external else None

            order = observation_order(self.outputs, self.inputs)
            if sc.covariance.file is not None:
                cov = load_covariance(sc.covariance.file, order)
            elif self.external:
                raise RunError("covariance.estimate needs a simulated plant; give covariance.file for a replay")
            else:
                cov = estimate_covariance(case, sc, self.u0, self.step_h, self.seed)
            self.observation_model = GaussianObservationModel(cov)
            self.observation_sigma = np.sqrt(np.diag(cov)[: len(self.outputs)])

            b = sc.belief
            prior = (np.full(len(self.names), 1 / len(self.names)) if b.prior == "uniform"
                     else np.array([b.prior[n] for n in self.names]))
            skip = SkipRule(b.skip.threshold, b.skip.scale) if b.skip else None
            self.belief = Belief(self.names, prior, b.floor, transition_matrix(b.transition, len(self.names)), skip)
            self.modifiers = Modifiers(len(self.models), len(self.outputs), len(self.inputs),
                                       sc.filters.k_eps, sc.filters.k_lambda)
            self.estimator = case.parameter_estimator()
            self.policy = self._build_policy(rebuild_nlps)
            self.optimum = PlantOptimum(case) if not self.external else None
            self.alarms = AlarmTracker()
            self.status = PlantStatus()
            self.shutdown_cycles: list[int] = []
            self.cycle = 0
            self.u = self.u0.copy()
            self._model_x = [case.initial_state_guess(self.u0) for _ in self.models]
            self.records: list[dict] = []
            self.observations_log: list[tuple[Observation, str | None]] = []
            self.finished = False
            self._constraint_jacobian = self._build_constraint_jacobian()

    # --- set-up -------------------------------------------------------------------------------
    def _build_policy(self, rebuild: bool) -> Policy:
        sc, case = self.scenario, self.case
        if self.algorithm is AlgorithmName.baseline:
            return Baseline(case, self.models, sc.baseline.total_modifier, rebuild)
        if self.algorithm is AlgorithmName.ecm:
            return Ecm(case, self.models, rebuild)
        j = sc.jsdr
        settings = JsdrSettings(
            divergence=j.divergence, divergence_weight=j.divergence_weight,
            cost_scale=case.objective_scale if j.cost_scale == "case" else float(j.cost_scale),
            modifier_sign=float(j.modifier_sign), sensitivity_sign=float(j.sensitivity_sign),
            output_bounds=j.output_bounds, constraint_belief=j.constraint_belief,
        )
        problem = JsdrProblem(case, self.models, self.observation_model.cholesky, settings, rebuild)
        alpha = AlphaSettings(rule=j.alpha.rule, values=tuple(j.alpha.values), strata=j.alpha.strata,
                              band_only=tuple(j.alpha.band_only))
        return Jsdr(case, self.models, problem, alpha, self.seed)

    def _build_constraint_jacobian(self) -> ca.Function | None:
        if not self.case.constraints():
            return None
        u = ca.SX.sym("u", len(self.inputs))
        y = ca.SX.sym("y", len(self.outputs))
        return ca.Function("dcdy", [u, y], [ca.jacobian(self.case.constraint_values(u, y), y)])

    # --- stepping -----------------------------------------------------------------------------
    @property
    def plant_cycle(self) -> int:
        return self.cycle - self.status.repaired_at

    def step(self, observation: Observation | None = None, label: str | None = None) -> dict:
        """Run cycle ``self.cycle + 1`` and return its record.

        ``observation`` is required for an external plant (advisory mode) and ignored otherwise.
        """
        if self.finished:
            raise RunError("the run is finished")
        started = time.perf_counter()
        self.cycle += 1
        k = self.cycle
        if not self.status.running and not self.external:
            record = self._shutdown_record(k)
        else:
            record = self._operating_cycle(k, observation, label)
        record["seconds"] = time.perf_counter() - started
        self._maintenance(k)
        self.records.append(record)
        log.debug("cycle %d done", k, extra={"cycle": k})
        return record

    def _observe(self, k: int, observation: Observation | None, label: str | None):
        if self.recorded is not None:
            rec = self.recorded[k - 1]
            return rec.observation, None, rec.label
        if self.external:
            if observation is None:
                raise RunError("an external plant needs an observation for every cycle")
            return observation, None, label
        obs, truth = self.plant.observe(k, self.u, self.plant_cycle)
        return obs, truth, truth.label

    def _operating_cycle(self, k: int, observation: Observation | None, label: str | None) -> dict:
        try:
            obs, truth, label = self._observe(k, observation, label)
        except PlantFailure as exc:
            return self._failed_plant_record(k, str(exc))
        self.observations_log.append((obs, label))
        u_k = obs.u
        theta = self.estimator.update(obs, obs.disturbance, truth)
        thetas = np.tile(theta, (len(self.models), 1))
        predictions = [m.solve(u_k, theta, x) for m, x in zip(self.models, self._model_x, strict=True)]
        failed_models = [p for p, ok in zip(self.names, predictions, strict=True) if not ok.success]
        for i, p in enumerate(predictions):
            if p.success:
                self._model_x[i] = p.x

        residuals = np.array([np.concatenate([p.y, p.dydu.T.ravel()]) for p in predictions]) - obs.vector()
        mahalanobis2 = self.observation_model.mahalanobis2(residuals)
        if failed_models:
            decision = Decision(None, self.belief.map_estimate(), f"model_solve_failed:{','.join(failed_models)}")
        else:
            log_lik = self.observation_model.log_density(residuals)
            skip = self.belief.skip
            scaled = self.observation_model.log_density(residuals, skip.scale) if skip else None
            self.belief.step(log_lik, scaled)
            self.modifiers.update(obs.y, obs.dydu, np.array([p.y for p in predictions]),
                                  np.array([p.dydu for p in predictions]))
            ctx = CycleContext(k, obs, self._decision_thetas(k, theta, thetas), predictions, self.modifiers,
                               self.belief)
            decision = self.policy.decide(ctx)

        k_u = self._input_filter(k, obs)
        # On a failure the input is held: no move without a solver behind it.
        u_next = u_k.copy() if decision.u_target is None else u_k + k_u * (decision.u_target - u_k)
        if not self.external:
            self.u = u_next
        return self._record(k, obs, truth, label, decision, u_next, mahalanobis2)

    def _upcoming_disturbance(self, k: int) -> np.ndarray:
        if self.recorded is not None and k < len(self.recorded):
            return self.recorded[k].observation.disturbance
        return self.case.disturbance_at(k + 1)

    def _input_filter(self, k: int, obs: Observation) -> float:
        """K_u, except 1 (the whole move) when a fed-forward known disturbance changes at k+1: a
        scheduled step is not noise, and filtering it holds the plant off its constraints for cycles."""
        if (self.scenario.feedforward_disturbance and self.case.disturbances
                and not np.allclose(self._upcoming_disturbance(k), obs.disturbance)):
            return 1.0
        return self.scenario.filters.k_u

    def _decision_thetas(self, k: int, theta: np.ndarray, thetas: np.ndarray) -> np.ndarray:
        """Model parameters for computing u_{k+1}: with ``feedforward_disturbance`` the known
        disturbance of cycle k+1 replaces that of cycle k (the modifiers stay those of cycle k)."""
        if not self.scenario.feedforward_disturbance or not self.case.disturbances:
            return thetas
        upcoming = self._upcoming_disturbance(k)
        return np.tile(self.estimator.with_disturbance(theta, upcoming), (len(self.models), 1))

    def _record(self, k, obs, truth: PlantTruth | None, label, decision: Decision, u_next, mahalanobis2) -> dict:
        case, ins, outs = self.case, self.inputs, self.outputs
        k_u = self.scenario.filters.k_u
        rec: dict = {
            "cycle": k, "plant_cycle": self.plant_cycle, "plant_state": "running", "true_state": label,
            "disturbance": _named([d.name for d in case.disturbances], obs.disturbance),
            "u_applied": _named(ins, obs.u), "y_measured": _named(outs, obs.y),
            "dydu_measured": {o: _named(ins, obs.dydu[i]) for i, o in enumerate(outs)},
            "belief": self.belief.as_dict(), "belief_skipped": self.belief.last_skipped,
            "identified": decision.identified,
            "u_target": None if decision.u_target is None else _named(ins, decision.u_target),
            "u_next": _named(ins, u_next),
            "mahalanobis2": _named(self.names, mahalanobis2),
            "phi": case.phi(obs.u, obs.y),
            "constraint_margins": case.constraint_margins(obs.u, obs.y),
            "production": case.production(obs.u, obs.y),
            "solver": {"status": decision.status, "seconds": decision.seconds},
        }
        details = dict(decision.details)
        if "band_targets" in details:
            band = details.pop("band_targets")
            rec["u_band"] = {side: _named(ins, obs.u + k_u * (np.array(band[side]) - obs.u))
                             for side in ("lower", "upper")}
        if "candidates" in details:
            details["candidates"] = {m: _named(ins, u) for m, u in details["candidates"].items()}
        rec.update(details)
        if truth is not None:
            rec["y_true"] = _named(outs, truth.y)
            rec["phi_true"] = case.phi(obs.u, truth.y)
            rec["constraint_margins_true"] = case.constraint_margins(obs.u, truth.y)
            rec["production_true"] = case.production(obs.u, truth.y)
            opt = self.optimum.solve(case.plant_theta(self.plant_cycle, obs.disturbance))
            if opt is not None and opt.result.success:
                rec["u_optimum"] = _named(ins, opt.u)
                rec["phi_optimum"] = opt.phi
                rec["economic_gap"] = rec["phi_true"] - opt.phi
        self._shutdown_rule(k, decision.identified)
        rec["alarms"] = self.alarms.evaluate(k, self._conditions(k, rec, decision, mahalanobis2))
        return rec

    def _failed_plant_record(self, k: int, message: str) -> dict:
        log.warning("cycle %d: %s", k, message, extra={"cycle": k})
        decision = Decision(None, self.belief.map_estimate(), "plant_solve_failed")
        rec = {"cycle": k, "plant_cycle": self.plant_cycle, "plant_state": "running",
               "u_applied": _named(self.inputs, self.u), "u_next": _named(self.inputs, self.u),
               "belief": self.belief.as_dict(), "identified": decision.identified,
               "solver": {"status": decision.status, "seconds": 0.0, "message": message}}
        rec["alarms"] = self.alarms.evaluate(k, self._conditions(k, rec, decision, None))
        return rec

    def _shutdown_record(self, k: int) -> dict:
        zero = _named(self.inputs, np.zeros(len(self.inputs)))
        rec = {"cycle": k, "plant_cycle": self.plant_cycle, "plant_state": "shutdown",
               "true_state": None, "u_applied": zero, "u_next": zero, "belief": None, "identified": None,
               "production": 0.0 if self.case.production_unit else None,
               "solver": {"status": "plant_shut_down", "seconds": 0.0}}
        rec["alarms"] = self.alarms.evaluate(k, self._conditions(k, rec, None, None))
        return rec

    # --- rules --------------------------------------------------------------------------------
    def _shutdown_rule(self, k: int, identified: str | None) -> None:
        rule = self.scenario.shutdown
        if rule is None or not self.status.running:
            return
        self.status.consecutive = self.status.consecutive + 1 if identified == rule.model else 0
        if self.status.consecutive >= rule.consecutive:
            self.status.shutdown_cycle = k
            self.shutdown_cycles.append(k)
            log.info("cycle %d: plant shut down after %d consecutive %s", k, rule.consecutive, rule.model,
                        extra={"cycle": k})

    def _maintenance(self, k: int) -> None:
        m = self.scenario.maintenance
        due = m.cycle is not None and self.plant_cycle >= m.cycle
        repair_after_shutdown = (m.after_shutdown is not None and not self.status.running
                                 and k - self.status.shutdown_cycle >= m.after_shutdown)
        if (due or repair_after_shutdown) and m.replace_and_continue and not self.external:
            self._repair(k)
        elif due:
            self.finished = True
        if self.cycle >= self.horizon:
            self.finished = True

    def _repair(self, k: int) -> None:
        """Replace the degraded unit: a healthy plant, a fresh belief and modifiers, the initial input."""
        log.info("cycle %d: maintenance, unit replaced", k, extra={"cycle": k})
        self.status = PlantStatus(repaired_at=k, repairs=self.status.repairs + 1)
        self.belief.reset()
        self.modifiers.reset()
        self.u = self.u0.copy()

    def _conditions(self, k: int, rec: dict, decision: Decision | None, mahalanobis2) -> list[Condition]:
        out = []
        if decision is not None and decision.status != "ok":
            out.append(Condition(AlarmKind.solver_failure, Priority.medium,
                                 f"solver failure ({decision.status}); input held at the previous value",
                                 {"status": decision.status}))
        if not self.status.running:
            out.append(Condition(AlarmKind.shutdown, Priority.critical,
                                 f"plant shut down: {self.scenario.shutdown.model} identified "
                                 f"{self.scenario.shutdown.consecutive} cycles in a row",
                                 {"shutdown_cycle": self.status.shutdown_cycle}))
        identified = rec.get("identified")
        severity = self.case.model_alarm_priority().get(identified) if identified else None
        if severity is not None and rec.get("plant_state") == "running":
            p = rec["belief"][identified]
            out.append(Condition(AlarmKind.degraded_state, Priority(severity),
                                 f"degraded state {identified} identified (belief {p:.2f})",
                                 {"model": identified, "belief": p}, source=identified))
        if mahalanobis2 is not None:
            limit = self.observation_model.outlier_threshold(self.scenario.alarms.outside_model_set_p_value)
            if np.all(mahalanobis2 > limit):
                out.append(Condition(AlarmKind.outside_model_set, Priority.medium,
                                     "no candidate model explains the observation",
                                     {"min_mahalanobis2": float(np.min(mahalanobis2)), "limit": limit}))
        margins = rec.get("constraint_margins") or {}
        if margins:
            u = np.array(list(rec["u_applied"].values()))
            y = np.array(list(rec["y_measured"].values()))
            dcdy = np.asarray(self._constraint_jacobian(u, y))
            c_sigma = np.sqrt((dcdy**2) @ self.observation_sigma**2)
            deadband = self.scenario.alarms.constraint_deadband_sigmas
            for (name, margin), s in zip(margins.items(), c_sigma, strict=True):
                if margin < -deadband * s:
                    c = next(c for c in self.case.constraints() if c.name == name)
                    out.append(Condition(AlarmKind.constraint_violation, Priority.high,
                                         f"{name} outside [{c.lower}, {c.upper}] {c.unit} by {-margin:.4g}",
                                         {"margin": margin, "deadband": deadband * s}, source=name))
        return out

    # --- persistence ----------------------------------------------------------------------------
    def state(self) -> dict:
        """The engine state after the last cycle, JSON-ready; :meth:`restore` continues from it
        exactly (the noise and the random alphas are per-cycle streams, so no generator state)."""

        def finite(a) -> list:
            return [None if not np.isfinite(v) else float(v) for v in np.ravel(a)]

        return {
            "cycle": self.cycle, "finished": self.finished, "u": self.u.tolist(),
            "plant_x": self.plant.x.tolist() if self.plant is not None else None,
            "model_x": [np.asarray(x).tolist() for x in self._model_x],
            "belief_log_p": finite(self.belief.log_p),
            "epsilon": self.modifiers.epsilon.tolist(), "lam": self.modifiers.lam.tolist(),
            "estimator": self.estimator.state(), "alarms": self.alarms.state(),
            "status": dataclasses.asdict(self.status), "shutdown_cycles": list(self.shutdown_cycles),
        }

    def restore(self, state: dict, records: list[dict]) -> None:
        """Continue after the cycle of ``state``; ``records`` are the cycle records so far."""
        self.cycle = int(state["cycle"])
        self.finished = bool(state["finished"])
        self.u = np.array(state["u"], dtype=float)
        if self.plant is not None and state["plant_x"] is not None:
            self.plant.x = np.array(state["plant_x"], dtype=float)
        self._model_x = [np.array(x, dtype=float) for x in state["model_x"]]
        self.belief.log_p = np.array([-np.inf if v is None else v for v in state["belief_log_p"]])
        self.modifiers.epsilon = np.array(state["epsilon"], dtype=float)
        self.modifiers.lam = np.array(state["lam"], dtype=float)
        self.estimator.restore(state["estimator"])
        self.alarms.restore(state["alarms"])
        self.status = PlantStatus(**state["status"])
        self.shutdown_cycles = list(state["shutdown_cycles"])
        self.records = list(records)

    # --- whole runs ---------------------------------------------------------------------------
    def run(self, progress=None) -> dict:
        """Step to the end; ``progress(record)`` is called after every cycle."""
        while not self.finished:
            rec = self.step()
            if progress is not None:
                progress(rec)
        return self.result()

    def result(self) -> dict:
        """The run as JSON-ready data (the ``--out`` file)."""
        from idopt.engine.metrics import summarize
        from idopt.model import numerics

        return {
            "scenario": self.scenario.name, "case": self.case.name, "algorithm": self.algorithm.value,
            "method": self.scenario.method.value, "seed": self.seed, "noise": self.noise_source,
            "models": self.names, "inputs": self.inputs, "outputs": self.outputs,
            "constraints": [{"name": c.name, "unit": c.unit, "lower": c.lower, "upper": c.upper}
                            for c in self.case.constraints()],
            "cycles": self.records, "shutdown_cycle": self.shutdown_cycles[0] if self.shutdown_cycles else None,
            "shutdown_cycles": self.shutdown_cycles,
            "shutdown_model": self.scenario.shutdown.model if self.scenario.shutdown else None,
            "summary": summarize(self.case, self.records, self.names),
            "numerics": numerics.current().describe(),  # how the NLPs were solved (IPOPT options)
        }
