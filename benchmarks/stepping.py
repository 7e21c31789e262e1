"""Time one run: its set-up (building models and solvers) and its stepping, in one process.

    python benchmarks/stepping.py cstr_paper jsdr [--cycles 50] [--seed 1]

Prints one line: import, set-up and stepping seconds (wall), cycles, and the stepping's CPU
seconds. It uses only the public API, so the same file times any checkout: an A/B of two
checkouts runs it with each one's Python in turn, many times, and compares the medians of the
two stepping figures (whole-process times, start-up included, come from the timing tool).
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario")
    ap.add_argument("algorithm")
    ap.add_argument("--cycles", type=int, default=None, help="default: the scenario's")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    start = time.perf_counter()
    from idopt import Run, load_scenario

    imported = time.perf_counter()
    run = Run(load_scenario(args.scenario), algorithm=args.algorithm, seed=args.seed, cycles=args.cycles)
    built, cpu = time.perf_counter(), time.process_time()
    run.run()
    done, cpu = time.perf_counter(), time.process_time() - cpu
    n = len(run.records)
    print(
        f"import {imported - start:.3f} setup {built - imported:.3f} stepping {done - built:.3f} cycles {n} "
        f"s/cycle {(done - built) / n:.5f} stepping_cpu {cpu:.3f}",
        flush=True,
    )


if __name__ == "__main__":
    main()
