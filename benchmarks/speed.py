"""Speed of the engine: cycles per second per algorithm, and what building each NLP once and
warm-starting it saves over rebuilding it at every solve (measured side by side, same runs).

    python benchmarks/speed.py            # CSTR (paper and as_coded) and a full subsea JSDR run
    python benchmarks/speed.py --quick    # CSTR only, 20 cycles
"""

from __future__ import annotations

import argparse
import platform
import time

from idopt import Run, load_scenario
from idopt.scenario import reference_dir


def timed_run(scenario, algorithm: str, cycles: int, rebuild: bool) -> tuple[float, int]:
    run = Run(scenario, algorithm=algorithm, seed=1, cycles=cycles, rebuild_nlps=rebuild)
    start = time.perf_counter()
    run.run()
    return time.perf_counter() - start, len(run.records)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    cycles = 20 if args.quick else 50
    names = ["cstr_paper"] + (["cstr_as_coded"] if (reference_dir() / "runs").is_dir() else [])
    print(f"python {platform.python_version()} on {platform.machine()}, {cycles} cycles per CSTR run")
    print(
        f"{'scenario':15s} {'algorithm':9s} {'s/cycle':>9s} {'cycles/s':>9s} {'rebuild s/cycle':>16s} {'speed-up':>9s}"
    )
    for name in names:
        scenario = load_scenario(name)
        for algorithm in ("baseline", "ecm", "jsdr"):
            once, n = timed_run(scenario, algorithm, cycles, rebuild=False)
            rebuilt, _ = timed_run(scenario, algorithm, cycles, rebuild=True)
            print(
                f"{name:15s} {algorithm:9s} {once / n:9.4f} {n / once:9.1f} {rebuilt / n:16.4f} {rebuilt / once:8.1f}x"
            )
    if not args.quick:
        scenario = load_scenario("subsea_paper")
        seconds, n = timed_run(scenario, "jsdr", scenario.cycles, rebuild=False)
        print(
            f"subsea_paper jsdr, full run: {n} cycles in {seconds:.1f} s ({seconds / n:.3f} s/cycle; "
            f"target: 220 cycles under 180 s)"
        )


if __name__ == "__main__":
    main()
