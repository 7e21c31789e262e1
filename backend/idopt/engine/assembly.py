"""Construction of a run's parts from a scenario: case, models, plant, likelihood, belief,
modifiers, policy. Everything symbolic (CasADi) is built here, under the process-wide lock."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from idopt.arrays import FloatArray
from idopt.cases import CaseStudy, ModelParameterEstimator, get_case_class
from idopt.controller.economic import PlantOptimum
from idopt.controller.modifiers import Modifiers
from idopt.controller.policies import POLICIES, Build, NlpStart, Policy
from idopt.errors import InvalidInput
from idopt.estimator.belief import Belief, SkipRule
from idopt.estimator.likelihood import (
    GaussianObservationModel,
    load_covariance,
    observation_order,
    sample_covariance,
)
from idopt.model import SYMBOLIC_LOCK, SteadyStateModel
from idopt.plant import ExternalPlant, Plant, RecordedCycle, RecordedPlant
from idopt.scenario.schema import AlgorithmName, Scenario, TransitionKind, TransitionSettings
from idopt.simulator.noise import STREAM_COVARIANCE, RecordedNoise, SeededNoise
from idopt.simulator.plant import SimulatedPlant


class RunError(InvalidInput):
    """A run that cannot be set up from its scenario and options."""


def transition_matrix(settings: TransitionSettings | None, n: int) -> FloatArray | None:
    """The belief's Markov matrix T (n, n), T[i, j] = P(j at k | i at k-1), or None."""
    if settings is None:
        return None
    if settings.kind is TransitionKind.matrix:
        if settings.matrix is None:
            raise RunError("belief.transition: kind 'matrix' needs 'matrix'")
        return np.asarray(settings.matrix, dtype=np.float64)
    p = settings.probability
    if p is None:
        raise RunError(f"belief.transition: kind '{settings.kind}' needs 'probability'")
    if settings.kind is TransitionKind.sticky:
        if n == 1:  # no other model to move to
            return np.ones((1, 1))
        t = np.full((n, n), p / (n - 1))
        np.fill_diagonal(t, 1 - p)
        return t
    t = np.eye(n) * (1 - p) + np.eye(n, k=1) * p
    t[-1, -1] = 1.0  # the last state is absorbing until a repair
    return t


def estimate_covariance(
    case: CaseStudy, scenario: Scenario, n: int, u0: FloatArray, step: FloatArray, seed: int
) -> FloatArray:
    """Sigma from ``n`` independent plant observations at u0 (each: centre and probes), own noise stream."""
    plant = SimulatedPlant(
        case, SeededNoise(seed, STREAM_COVARIANCE), scenario.noise.sigma, step, u0, relative=scenario.noise.relative
    )
    d0 = case.disturbance_at(1)
    samples = [plant.observe(i + 1, u0, plant_cycle=1, disturbance=d0).observation.vector() for i in range(n)]
    return sample_covariance(np.array(samples))


def exact_covariance(case: CaseStudy, scenario: Scenario, u0: FloatArray, step: FloatArray) -> FloatArray:
    """The noise model's Sigma of f = (y, dy/du) at u0, shape (n_y (1 + n_u),) squared.

    Every output of every evaluation (centre, u0 +- h e_j) gets its own draw, so Sigma is
    diagonal: var y_i = s_i(u0)^2 and var dy_i/du_j = (s_i(u0 + h e_j)^2 + s_i(u0 - h e_j)^2) / (2 h_j)^2,
    with s = sigma, or sigma |y| for relative noise.
    """
    model = case.plant_model()
    d0 = case.disturbance_at(1)
    theta = case.plant_theta(1, d0)
    centre = model.solve(u0, theta, case.initial_state_guess(u0))
    if not centre.success:
        raise RunError(f"covariance.exact: plant steady state not found at u0 = {u0}")
    sigma, relative = scenario.noise.sigma, scenario.noise.relative

    def sd(y: FloatArray) -> FloatArray:
        return sigma * np.abs(y) if relative else np.full_like(y, sigma)

    variances = [sd(centre.y) ** 2]
    for j in range(len(u0)):
        sides = []
        for sign in (+1.0, -1.0):
            u = np.array(u0, dtype=float)
            u[j] += sign * step[j]
            probe = model.solve(u, theta, centre.x)
            if not probe.success:
                raise RunError(f"covariance.exact: plant steady state not found at probe u = {u}")
            sides.append(sd(probe.y) ** 2)
        variances.append((sides[0] + sides[1]) / (2 * step[j]) ** 2)
    return np.diag(np.concatenate(variances))


@dataclass
class RunParts:
    """Everything a run steps with; see :func:`assemble`."""

    case: CaseStudy
    models: list[SteadyStateModel]
    u0: FloatArray  # initial input, shape (n_u,)
    step: FloatArray  # finite-difference probe step per input, shape (n_u,)
    horizon: int
    plant: Plant
    noise_source: str | None
    observation_model: GaussianObservationModel
    belief: Belief
    modifiers: Modifiers
    estimator: ModelParameterEstimator
    policy: Policy
    optimum: PlantOptimum | None


def initial_input(case: CaseStudy, sc: Scenario) -> FloatArray:
    """u0 of the scenario, shape (n_u,), in the case's input order."""
    return np.array([sc.initial_input[n] for n in case.input_names], dtype=float)


def probe_steps(case: CaseStudy, sc: Scenario) -> FloatArray:
    """The finite-difference probe step h of each input, shape (n_u,)."""
    return np.array(
        [sc.probe_step[n] if isinstance(sc.probe_step, dict) else sc.probe_step for n in case.input_names], dtype=float
    )


def simulated_plant(
    scenario: Scenario, seed: int | None = None, noise_file: str | None = None, horizon: int | None = None
) -> tuple[SimulatedPlant, str | None]:
    """The scenario's simulated plant, exactly as a run of it steps it (its noise and schedules),
    for serving it elsewhere (``idopt plant-server``); and the recorded-noise file it reads."""
    sc = scenario
    with SYMBOLIC_LOCK:
        case = get_case_class(sc.case).from_parameters(sc.plant)
        plant, noise_source = _plant(
            case,
            sc,
            initial_input(case, sc),
            probe_steps(case, sc),
            sc.seed if seed is None else int(seed),
            horizon or sc.cycles,
            noise_file,
            None,
            False,
        )
    assert isinstance(plant, SimulatedPlant)
    return plant, noise_source


def _plant(
    case: CaseStudy,
    sc: Scenario,
    u0: FloatArray,
    step: FloatArray,
    seed: int,
    horizon: int,
    noise_file: str | None,
    observations: list[RecordedCycle] | None,
    external: bool,
) -> tuple[Plant, str | None]:
    """The plant and the recorded-noise file it reads (None for seeded noise or no simulation)."""
    if observations is not None:
        return RecordedPlant(observations), None
    if external:
        return ExternalPlant(), None
    noise_path = noise_file or sc.noise.recorded
    inputs, outputs = case.input_names, case.output_names
    noise = RecordedNoise(noise_path, inputs, outputs) if noise_path else SeededNoise(seed)
    if isinstance(noise, RecordedNoise) and noise.cycles < horizon:
        raise RunError(f"recorded noise {noise_path} has {noise.cycles} cycles; the run needs {horizon}")
    return SimulatedPlant(case, noise, sc.noise.sigma, step, u0, sc.noise.relative), (
        str(noise_path) if noise_path else None
    )


def assemble(
    scenario: Scenario,
    algorithm: AlgorithmName,
    seed: int,
    noise_file: str | None = None,
    cycles: int | None = None,
    observations: list[RecordedCycle] | None = None,
    external: bool = False,
    rebuild_nlps: bool = False,
    plant: Plant | None = None,
    policy: Policy | None = None,
) -> RunParts:
    """The parts of a run of ``scenario``; ``plant`` and ``policy`` replace the scenario's own."""
    sc = scenario
    with SYMBOLIC_LOCK:  # the models, NLPs and plant are built here
        case = get_case_class(sc.case).from_parameters(sc.plant)
        models = list(case.candidate_models().values())
        inputs, outputs = case.input_names, case.output_names
        u0, step = initial_input(case, sc), probe_steps(case, sc)
        horizon = int(cycles or sc.cycles)
        if observations is not None:
            horizon = min(horizon, len(observations)) if cycles else len(observations)
        noise_source = None
        if sc.nlp_start == NlpStart.plant_state and (
            external or observations is not None or (plant is not None and not plant.simulated)
        ):
            raise RunError(
                "nlp_start 'plant_state' needs a simulated plant (the noise-free plant state); "
                "set nlp_start: model_states for a replay or an external plant"
            )
        if plant is None:
            plant, noise_source = _plant(case, sc, u0, step, seed, horizon, noise_file, observations, external)

        if sc.covariance.exact:
            if plant is None or not getattr(plant, "simulated", False):
                raise RunError("covariance.exact needs a simulated plant; give covariance.file for a replay")
            cov = exact_covariance(case, sc, u0, step)
        elif sc.covariance.file is not None:
            cov = load_covariance(sc.covariance.file, observation_order(outputs, inputs))
        elif sc.covariance.estimate is None:
            raise RunError("covariance: give exactly one of 'file', 'estimate' or 'exact: true'")
        elif not plant.simulated:
            raise RunError("covariance.estimate needs a simulated plant; give covariance.file for a replay")
        else:
            cov = estimate_covariance(case, sc, sc.covariance.estimate.observations, u0, step, seed)
        observation_model = GaussianObservationModel(cov)

        names = [m.name for m in models]
        b = sc.belief
        prior = np.full(len(names), 1 / len(names)) if b.prior == "uniform" else np.array([b.prior[n] for n in names])
        skip = SkipRule(b.skip.threshold, b.skip.scale) if b.skip else None
        belief = Belief(names, prior, b.floor, transition_matrix(b.transition, len(names)), skip)
        modifiers = Modifiers(len(models), len(outputs), len(inputs), sc.filters.k_eps, sc.filters.k_lambda)
        if policy is None:
            spec = POLICIES[algorithm.value]
            settings = getattr(sc, spec.name) if spec.settings is not None else None
            try:
                policy = spec.build(
                    Build(case, models, settings, observation_model, seed, horizon, rebuild_nlps, sc.on_solver_failure)
                )
            except ValueError as exc:  # settings the scenario allowed but this run cannot use
                raise RunError(str(exc)) from None
        return RunParts(
            case=case,
            models=models,
            u0=u0,
            step=step,
            horizon=horizon,
            plant=plant,
            noise_source=noise_source,
            observation_model=observation_model,
            belief=belief,
            modifiers=modifiers,
            estimator=case.parameter_estimator(),
            policy=policy,
            optimum=PlantOptimum(case) if plant.simulated else None,
        )
