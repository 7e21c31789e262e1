"""Does the fast numerics profile follow the reference implementation's trajectories? Whole
runs of each scenario, algorithm and seed under both profiles, compared cycle by cycle.

    python benchmarks/equivalence.py                                   # 2 scenarios x 3 algorithms, seeds 1-3
    python benchmarks/equivalence.py --scenarios subsea_paper --algorithms jsdr --seeds 1,2,3,4,5

Per row: the largest difference of the applied inputs over all cycles, the cycles whose
identified model differs, and both shutdown cycles. The reference profile is the original
implementation (IPOPT's default barrier start, interpreted functions, nothing shared); the fast
one is what runs by default (its compiled functions give bitwise the interpreted numbers).
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from idopt import Run, load_scenario
from idopt.model import shared


def trajectory(name: str, algorithm: str, seed: int, profile: str):
    os.environ["IDOPT_NUMERICS"] = profile
    shared.clear_all()
    result = Run(load_scenario(name), algorithm=algorithm, seed=seed).run()
    u = np.array([list(c.u_applied.values()) for c in result.cycles])
    return u, [c.identified for c in result.cycles], result.shutdown_cycle, result.summary.solver_failures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default="cstr_paper,subsea_paper")
    ap.add_argument("--algorithms", default="baseline,ecm,jsdr")
    ap.add_argument("--seeds", default="1,2,3")
    args = ap.parse_args()
    print(
        "| scenario | algorithm | seed | cycles | max abs(u_fast - u_reference) | identified differs | "
        "shutdown (fast / reference) | solver failures (fast / reference) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    worst = 0.0
    for name in args.scenarios.split(","):
        for algorithm in args.algorithms.split(","):
            for seed in (int(s) for s in args.seeds.split(",")):
                u_ref, id_ref, stop_ref, fail_ref = trajectory(name, algorithm, seed, "reference")
                u_fast, id_fast, stop_fast, fail_fast = trajectory(name, algorithm, seed, "fast")
                n = min(len(u_ref), len(u_fast))
                du = float(np.max(np.abs(u_fast[:n] - u_ref[:n]))) if len(u_ref) == len(u_fast) else float("inf")
                worst = max(worst, du)
                differs = sum(a != b for a, b in zip(id_fast, id_ref, strict=False))
                print(
                    f"| {name} | {algorithm} | {seed} | {len(u_fast)} | {du:.1e} | {differs} | {stop_fast} / "
                    f"{stop_ref} | {fail_fast} / {fail_ref} |",
                    flush=True,
                )
    print(f"\nlargest input difference: {worst:.1e}")


if __name__ == "__main__":
    main()
