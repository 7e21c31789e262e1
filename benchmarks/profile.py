"""Where a cycle's time goes: IPOPT's own work (linear algebra, line search, bookkeeping),
function and derivative evaluations (the Hessian of the Lagrangian apart), steady-state root
solves, and the rest (Python: belief, modifiers, records, alarms), per algorithm and case.

The NLP figures come from CasADi's statistics of every solve (``t_wall_total``, ``t_wall_nlp_*``,
``n_call_nlp_*`` and IPOPT's iteration count); IPOPT's own time is the solve's total minus its
evaluations. One process, the numerics profile of the environment:

    IDOPT_NUMERICS=reference python benchmarks/profile.py     # the original implementation
    IDOPT_COMPILE=wait python benchmarks/profile.py           # the fast profile, compiled first
    python benchmarks/profile.py --scenarios cstr_paper --algorithms jsdr --cycles 20

It also runs against a checkout without per-solve timings (main before issue 16): it then reads
the solver's statistics itself.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections import defaultdict

from idopt import Run, load_scenario
from idopt.controller import nlp
from idopt.model import steady_state

EVALS = ("f", "g", "grad_f", "jac_g", "hess_l")


class Meter:
    """Wraps the two solve entry points for the duration of one run and adds up their figures."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = defaultdict(float)
        self._solve = nlp.ParametricNlp.solve
        self._steady = steady_state.SteadyStateModel.solve

    def __enter__(self) -> Meter:
        meter = self

        def solve(self, w0, p):
            result = meter._solve(self, w0, p)
            timings = getattr(result, "timings", None)
            if timings is not None:
                total, evals, compiled = timings.total, timings.evaluations, timings.compiled
            elif result.iterations or result.status != "solver_error":  # a checkout without timings
                stats = self._solver.stats()
                evals = {k: stats.get(f"t_wall_nlp_{k}", 0.0) for k in EVALS}
                total, compiled = result.seconds, False
            else:
                total, evals, compiled = result.seconds, {}, False
            meter.add(
                solves=1,
                iterations=result.iterations,
                solve_seconds=result.seconds,
                nlp_total=total,
                hess=evals.get("hess_l", 0.0),
                evals=sum(evals.values()),
                compiled=float(compiled),
            )
            return result

        def steady(self, *args, **kwargs):
            start = time.perf_counter()
            result = meter._steady(self, *args, **kwargs)
            meter.add(steady=1, steady_seconds=time.perf_counter() - start)
            return result

        nlp.ParametricNlp.solve = solve
        steady_state.SteadyStateModel.solve = steady
        return self

    def __exit__(self, *exc) -> None:
        nlp.ParametricNlp.solve = self._solve
        steady_state.SteadyStateModel.solve = self._steady

    def add(self, **values: float) -> None:
        for k, v in values.items():
            self.sums[k] += v


def profile(name: str, algorithm: str, cycles: int) -> dict:
    scenario = load_scenario(name)
    start = time.perf_counter()
    run = Run(scenario, algorithm=algorithm, seed=1, cycles=cycles)
    setup = time.perf_counter() - start
    with Meter() as meter:
        start = time.perf_counter()
        run.run()
        stepping = time.perf_counter() - start
    s, n = meter.sums, len(run.records)
    in_solves = s["solve_seconds"]
    return {
        "scenario": name,
        "algorithm": algorithm,
        "cycles": n,
        "setup": setup,
        "per_cycle": stepping / n,
        "solves": s["solves"] / n,
        "iterations": s["iterations"] / max(s["solves"], 1),
        "ipopt": (s["nlp_total"] - s["evals"]) / n,
        "hess": s["hess"] / n,
        "other_evals": (s["evals"] - s["hess"]) / n,
        "call": (in_solves - s["nlp_total"]) / n,
        "steady": s["steady_seconds"] / n,
        "steady_calls": s["steady"] / n,
        "rest": (stepping - in_solves - s["steady_seconds"]) / n,
        "compiled": s["compiled"] / max(s["solves"], 1),
    }


def ms(v: float) -> str:
    return f"{1000 * v:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default="cstr_paper,subsea_paper")
    ap.add_argument("--algorithms", default="baseline,ecm,jsdr")
    ap.add_argument("--cycles", type=int, default=None, help="default: 50 (CSTR), 100 (subsea)")
    args = ap.parse_args()
    profile_name = os.environ.get("IDOPT_NUMERICS", "fast")
    print(
        f"python {platform.python_version()}, numerics {profile_name}, IDOPT_COMPILE="
        f"{os.environ.get('IDOPT_COMPILE', 'background')}; milliseconds per cycle (seed 1)\n"
    )
    print(
        "| scenario | algorithm | cycles | ms/cycle | NLP solves/cycle | iterations/solve | IPOPT own | "
        "Hessian evals | other evals | CasADi call | steady-state solves | rest (Python) | compiled | set-up s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.scenarios.split(","):
        cycles = args.cycles or (50 if name.startswith("cstr") else 100)
        for algorithm in args.algorithms.split(","):
            r = profile(name, algorithm, cycles)
            print(
                f"| {name} | {algorithm} | {r['cycles']} | {ms(r['per_cycle'])} | {r['solves']:.2f} | "
                f"{r['iterations']:.1f} | {ms(r['ipopt'])} | {ms(r['hess'])} | {ms(r['other_evals'])} | "
                f"{ms(r['call'])} | {ms(r['steady'])} ({r['steady_calls']:.1f}) | {ms(r['rest'])} | "
                f"{r['compiled']:.0%} | {r['setup']:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
