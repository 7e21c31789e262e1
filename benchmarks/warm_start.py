"""Which starting point for the NLPs built once per run: the models' own steady states and
sensitivities at u_k, which each cycle has just computed (a feasible point, the engine's
choice), or the previous cycle's optimum (the textbook warm start). Same runs side by side.

    python benchmarks/warm_start.py
"""

from __future__ import annotations

import time

from idopt import Run, load_scenario
from idopt.controller import nlp

FEASIBLE = nlp.ParametricNlp.solve


def from_previous_optimum(self, w0, p):
    result = FEASIBLE(self, getattr(self, "_previous", w0), p)
    if result.success:
        self._previous = result.w
    return result


def main() -> None:
    print(f"{'start':18s} {'scenario':13s} {'algorithm':9s} {'s/cycle':>8s} {'failed cycles':>14s}")
    for label, solve in (("feasible (u_k)", FEASIBLE), ("previous optimum", from_previous_optimum)):
        nlp.ParametricNlp.solve = solve
        for name, algorithm in (("cstr_paper", "ecm"), ("cstr_paper", "jsdr"), ("subsea_paper", "jsdr")):
            run = Run(load_scenario(name), algorithm=algorithm, seed=1, cycles=60)
            start = time.perf_counter()
            summary = run.run().summary
            seconds = (time.perf_counter() - start) / len(run.records)
            print(f"{label:18s} {name:13s} {algorithm:9s} {seconds:8.4f} {summary.solver_failures:14d}")
    nlp.ParametricNlp.solve = FEASIBLE


if __name__ == "__main__":
    main()
