"""How closely the as_coded method replays the original code's recorded runs (reference/runs):
the largest deviations, which tests/test_reproduction.py bounds by the issue's tolerances.

    python docs/scripts/reproduction_report.py
"""

import json

import numpy as np

from idopt import Run, load_scenario
from idopt.scenario import reference_dir


def main() -> None:
    runs = reference_dir() / "runs"
    cstr = load_scenario("cstr_as_coded")
    for algorithm in ("baseline", "ecm"):
        ref = json.loads((runs / f"cstr_{algorithm}.json").read_text())
        cycles = Run(cstr, algorithm=algorithm).run().cycles
        du = max(abs(c.u_applied["F1"] - u["F1"]) for c, u in zip(cycles, ref["u_applied"], strict=True))
        same = sum(c.identified == r for c, r in zip(cycles, ref["identified"], strict=True))
        line = f"cstr {algorithm}: F1 within {du:.2g}, {same} of {len(cycles)} identifications match"
        if "belief" in ref:
            beliefs = np.array([[c.belief[m] for m in ref["models"]] for c in cycles])
            line += f", beliefs within {np.max(np.abs(beliefs - np.array(ref['belief']))):.2g}"
        print(line)
    ref = json.loads((runs / "subsea_baseline.json").read_text())
    result = Run(load_scenario("subsea_as_coded")).run()
    k = result.shutdown_cycle
    running = result.cycles[:k]
    du = max(abs(c.u_applied[i] - u[i]) for c, u in zip(running, ref["u_applied"], strict=False) for i in u)
    same = sum(c.identified == r for c, r in zip(running, ref["identified"], strict=False))
    print(f"subsea baseline: inputs within {du:.2g} to the shutdown at cycle {k}, {same} of {k} identifications match")
    subsea_jsdr(runs)


def subsea_jsdr(runs) -> None:
    """The fixed-alpha JSDR runs, as ``idopt run scenarios/subsea_as_coded.yaml --algorithm jsdr
    --set jsdr.alpha=A --noise <reference>/noise/subsea_jsdr_recorded.json``."""
    noise = str(reference_dir() / "noise" / "subsea_jsdr_recorded.json")
    ref = json.loads((runs / "subsea_jsdr_alpha095.json").read_text())
    for alpha in (0.95, 0.05):
        scenario = load_scenario("subsea_as_coded", [("jsdr.alpha", alpha)])
        result = Run(scenario, algorithm="jsdr", noise_file=noise).run()
        k = result.shutdown_cycle
        running = result.cycles[:k]
        iterations = [a.iterations for c in running for a in c.policy.alphas]
        failed = sum(a.status != "Solve_Succeeded" for c in running for a in c.policy.alphas)
        skipped = [c.belief_skipped for c in running]
        line = (
            f"subsea jsdr alpha={alpha}: shutdown at cycle {k}, {len(iterations)} NLPs "
            f"({failed} failed, {np.mean(iterations):.0f} IPOPT iterations each), "
            f"belief updates skipped {sum(skipped[:150])} of 150 in 1-150, "
            f"{sum(skipped[150:200])} of 50 in 151-200"
        )
        if alpha == ref["settings"]["alpha_fixed"]:
            n = min(k, ref["shutdown"]["tenth_consecutive_D2_at_cycle"])
            du = max(abs(c.u_applied[i] - u[i]) for c, u in zip(running[:n], ref["u_applied"], strict=False) for i in u)
            same = sum(c.identified == r for c, r in zip(running[:n], ref["identified"], strict=False))
            beliefs = np.array([[c.belief[m] for m in ref["models"]] for c in running[:n]])
            db = np.max(np.abs(beliefs - np.array(ref["belief"][:n])))
            line += (
                f"; against the recorded run (shutdown {ref['shutdown']['tenth_consecutive_D2_at_cycle']}): "
                f"inputs within {du:.2g}, {same} of {n} identifications match, beliefs within {db:.2g}"
            )
        print(line)


if __name__ == "__main__":
    main()
