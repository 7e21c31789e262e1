"""Throughput of Monte Carlo studies: runs per second with 1 and 2 local worker processes and
on a Dask LocalCluster (2 worker processes), and how a study's time grows with its seeds.

    python benchmarks/study_throughput.py                          # cstr_paper, 3 algorithms
    python benchmarks/study_throughput.py --scenario subsea_paper --seeds 2 --growth 1,2,4
    python benchmarks/study_throughput.py --only growth --growth 1,2,4,8,16
    python benchmarks/study_throughput.py --scenario subsea_paper --only throughput --seeds 50 --on dask

Every study starts in an empty folder (nothing resumed) and is timed whole: its worker
processes' start-up, every run, and the stored results. The growth fit is time = a + b * runs
by least squares: ``a`` is the constant start-up, ``b`` the seconds per run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from idopt.study import Study


def timed_study(
    scenario: str, algorithms: list[str], seeds: int, workers: int = 1, dask: bool = False
) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as out:
        study = Study(scenario, algorithms, range(1, seeds + 1), out)
        start = time.perf_counter()
        if dask:
            from distributed import Client, LocalCluster

            with (
                LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
                Client(cluster) as client,
            ):
                rows = study.run(scheduler=client)
        else:
            rows = study.run(workers=workers)
        return time.perf_counter() - start, len(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="cstr_paper")
    ap.add_argument("--algorithms", default="baseline,ecm,jsdr")
    ap.add_argument("--seeds", type=int, default=4, help="seeds of the throughput studies")
    ap.add_argument("--growth", default="1,2,4,8", help="seeds of the growth studies (2 worker processes)")
    ap.add_argument("--only", choices=("throughput", "growth"), default=None)
    ap.add_argument(
        "--on", default="1,2,dask", help="the throughput studies' schedulers: 1 or 2 local processes, dask (2)"
    )
    args = ap.parse_args()
    algorithms = args.algorithms.split(",")
    print(
        f"{args.scenario}, algorithms {args.algorithms}, numerics {os.environ.get('IDOPT_NUMERICS', 'fast')}, "
        f"{os.cpu_count()} CPUs"
    )
    if args.only != "growth":
        print("\n| workers | runs | seconds | runs/s |\n|---|---|---|---|")
        schedulers = {
            "1": ("1 process", {"workers": 1}),
            "2": ("2 processes", {"workers": 2}),
            "dask": ("Dask LocalCluster, 2 processes", {"dask": True}),
        }
        for label, kwargs in (schedulers[name] for name in args.on.split(",")):
            seconds, runs = timed_study(args.scenario, algorithms, args.seeds, **kwargs)
            print(f"| {label} | {runs} | {seconds:.1f} | {runs / seconds:.2f} |", flush=True)
    if args.only != "throughput":
        print("\n| seeds | runs | seconds (2 processes) |\n|---|---|---|")
        points = []
        for seeds in (int(v) for v in args.growth.split(",")):
            seconds, runs = timed_study(args.scenario, algorithms, seeds, workers=2)
            points.append((runs, seconds))
            print(f"| {seeds} | {runs} | {seconds:.1f} |", flush=True)
        runs, seconds = np.array(points, dtype=float).T
        b, a = np.polyfit(runs, seconds, 1)
        print(
            f"\nfit: seconds = {a:.1f} + {b:.2f} * runs (residuals up to "
            f"{np.max(np.abs(seconds - (a + b * runs))):.1f} s)"
        )


if __name__ == "__main__":
    main()
