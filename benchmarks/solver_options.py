"""Which IPOPT options and starting points for the joint JSDR NLP: the solves of a run are
recorded (start w0, parameters p, solution), then replayed with each variant, round-robin so
that a busy machine slows every variant alike. Per variant: CPU milliseconds per solve (median
of the rounds), IPOPT iterations, failed solves, and the largest difference of u* from the
recorded (reference) solution.

    python benchmarks/solver_options.py                  # cstr_paper, then subsea_paper
    python benchmarks/solver_options.py --scenarios subsea_paper --cycles 60 --rounds 3

Starting points: ``u_k`` is the engine's (the models' steady states and sensitivities at u_k,
a point that satisfies every model equation); ``previous optimum`` is the same alpha's solution
of the previous cycle as it stands; ``re-solved previous`` is its u with the models' steady
states re-solved there, and its multipliers (IPOPT's warm-start recipe). The NLPs are the run's
own (interpreted functions, so that only the options differ).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("IDOPT_NUMERICS", "reference")  # record the reference implementation's solves

from idopt import Run, load_scenario
from idopt._lazy import casadi as ca
from idopt.model.numerics import BASE_IPOPT_OPTIONS

WARM = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
}
VARIANTS = {
    "reference (mu_init 0.1)": ({}, "u_k"),
    "mu_init 1e-4": ({"ipopt.mu_init": 1e-4}, "u_k"),
    "mu_init 1e-6 (fast)": ({"ipopt.mu_init": 1e-6}, "u_k"),
    "mu_strategy adaptive": ({"ipopt.mu_strategy": "adaptive"}, "u_k"),
    "limited-memory Hessian, mu_init 1e-6": (
        {"ipopt.mu_init": 1e-6, "ipopt.hessian_approximation": "limited-memory"},
        "u_k",
    ),
    "SPRAL, mu_init 1e-6": ({"ipopt.mu_init": 1e-6, "ipopt.linear_solver": "spral"}, "u_k"),
    "previous optimum": ({}, "previous"),
    "previous optimum, warm start, mu_init 1e-5": ({**WARM, "ipopt.mu_init": 1e-5}, "previous"),
    "re-solved previous, warm start, mu_init 1e-7": ({**WARM, "ipopt.mu_init": 1e-7}, "resolved"),
}


def record(name: str, cycles: int):
    run = Run(load_scenario(name), algorithm="jsdr", seed=1, cycles=cycles)
    problem = run.policy.problem
    solves = []
    original = problem.nlp.solve

    def solve(w0, p):
        result = original(w0, p)
        solves.append((np.array(w0), np.array(p), result.w))
        return result

    problem.nlp.solve = solve
    run.run()
    return run, problem, solves


def resolved_start(run, problem, w0: np.ndarray, p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """u with every model's steady state and sensitivity re-solved there (theta from p)."""
    n_u, n_x, n_y, n_th, n_m = problem.n_u, problem.n_x, problem.n_y, problem.n_th, problem.n_m
    offset, block = 2 * n_m + 1 + n_u, n_y + n_y * n_u + n_th
    parts = [u]
    for i, model in enumerate(run.models):
        theta = p[offset + (i + 1) * block - n_th : offset + (i + 1) * block]
        x_guess = w0[n_u + i * (n_x + n_x * n_u) : n_u + i * (n_x + n_x * n_u) + n_x]
        ss = model.solve(u, theta, x_guess)
        if not ss.success:
            return w0
        parts += [ss.x, ss.dxdu.ravel(order="F")]
    return np.concatenate(parts)


def replay(run, problem, solves, solver, start: str) -> tuple[float, int, int, float]:
    bounds = problem.nlp.bounds
    n_u = problem.n_u
    previous: dict[int, tuple] = {}  # by alpha slot: (w, lam_x, lam_g)
    seconds, iterations, failures, du = 0.0, 0, 0, 0.0
    slots = len(run.policy.alphas(1)[0]) + len(run.policy.alphas(1)[1])
    for i, (w0, p, w_ref) in enumerate(solves):
        slot, warm = i % slots, {}
        x0 = w0
        if start != "u_k" and slot in previous:
            w_prev, lam_x, lam_g = previous[slot]
            x0 = w_prev if start == "previous" else resolved_start(run, problem, w0, p, w_prev[:n_u])
            warm = {"lam_x0": lam_x, "lam_g0": lam_g}  # used by IPOPT only with warm_start_init_point
        started = time.process_time()
        sol = solver(x0=np.clip(x0, bounds["lbx"], bounds["ubx"]), p=p, **bounds, **warm)
        seconds += time.process_time() - started
        stats = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        iterations += stats["iter_count"]
        failures += not stats["success"]
        du = max(du, float(np.max(np.abs(w[:n_u] - w_ref[:n_u]))))
        if stats["success"]:
            previous[slot] = (w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
    return seconds / len(solves), iterations / len(solves), failures, du


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default="cstr_paper,subsea_paper")
    ap.add_argument("--cycles", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    for name in args.scenarios.split(","):
        run, problem, solves = record(name, args.cycles)
        solvers = {
            # CasADi names: a letter, then letters, digits and single underscores
            label: ca.nlpsol(f"variant{i}", "ipopt", problem.nlp._problem, {**BASE_IPOPT_OPTIONS, **options})
            for i, (label, (options, _)) in enumerate(VARIANTS.items())
        }
        figures: dict[str, list] = {label: [] for label in VARIANTS}
        for _ in range(args.rounds):
            for label, (_, start) in VARIANTS.items():
                figures[label].append(replay(run, problem, solves, solvers[label], start))
        print(f"\n{name}: {len(solves)} JSDR solves of {args.cycles} cycles, {args.rounds} rounds\n")
        print("| variant | CPU ms/solve | iterations/solve | failed solves | max abs(u* - u*_ref) |")
        print("|---|---|---|---|---|")
        for label, rows in figures.items():
            ms = 1000 * float(np.median([r[0] for r in rows]))
            _, iterations, failures, du = rows[-1]
            print(f"| {label} | {ms:.2f} | {iterations:.1f} | {failures} | {du:.1e} |", flush=True)


if __name__ == "__main__":
    main()
