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
    print(f"subsea baseline: inputs within {du:.2g} to the shutdown at cycle {k}, "
          f"{same} of {k} identifications match")


if __name__ == "__main__":
    main()
