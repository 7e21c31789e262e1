"""Runs in worker processes: total throughput of 10 runs against one, and the event loop's
responsiveness meanwhile, on a real ``idopt serve``.

    python benchmarks/process_workers.py [--workers process|thread] [--runs 10] [--clients 50]
                                         [--scenario cstr_paper] [--algorithm ecm] [--seconds 30]
                                         [--worker-niceness N]

Phase 1: one run alone, as fast as possible; its committed cycles per second over the window.
Phase 2: ``--runs`` runs at once (seeds 1..N) with ``--clients`` websocket clients spread over
them, each reading every message; the total committed cycles per second over the window, and
``/healthz`` timed every 50 ms twice: from a process of its own that does nothing else (the
service's latency: what the target is about) and from the benchmark's event loop beside the 50
clients (which adds the time that loop spends on their messages). Targets (issue 18): total >=
1.6 x one run's, ``/healthz`` p95 < 50 ms. For each window it also prints the CPU time the server and its
pool processes used (from /proc) per second of wall clock: the cores the service got, which on
a shared machine bounds what either phase can reach.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from websockets.asyncio.client import connect

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.api.server import Server

LONG = 100_000  # cycles: no run ends within the window


async def committed(api: httpx.AsyncClient, run_ids: list[int]) -> int:
    rows = [(await api.get(f"/api/runs/{rid}")).json() for rid in run_ids]
    failed = [r for r in rows if r["status"] == "failed"]
    if failed:
        raise RuntimeError(f"run {failed[0]['id']} failed: {failed[0]['error']}")
    return sum(r["cycles"] for r in rows)


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of ``pid`` and its live children (the pool), from /proc."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(entry.name) == pid or int(fields[1]) == pid:
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


async def throughput(
    api: httpx.AsyncClient, run_ids: list[int], seconds: float, pid: int, warm: int = 3
) -> tuple[float, float]:
    """Committed cycles per second over ``seconds``, from when every run has ``warm`` cycles, and
    the cores the service used meanwhile (CPU seconds per second)."""
    deadline = time.monotonic() + 600
    while True:
        rows = [(await api.get(f"/api/runs/{rid}")).json() for rid in run_ids]
        if all(r["cycles"] >= warm for r in rows):
            break
        if any(r["status"] == "failed" for r in rows) or time.monotonic() > deadline:
            raise RuntimeError(f"runs did not warm up: {[(r['id'], r['status'], r['error']) for r in rows]}")
        await asyncio.sleep(0.2)
    start_cycles, started, cpu = await committed(api, run_ids), time.monotonic(), cpu_seconds(pid)
    await asyncio.sleep(seconds)
    end_cycles, ended = await committed(api, run_ids), time.monotonic()
    return (end_cycles - start_cycles) / (ended - started), (cpu_seconds(pid) - cpu) / (ended - started)


async def create(api: httpx.AsyncClient, args, seed: int) -> int:
    r = await api.post(
        "/api/runs", json={"scenario": "bench", "algorithm": args.algorithm, "seed": seed, "as_fast_as_possible": True}
    )
    r.raise_for_status()
    return r.json()["id"]


async def watcher(url: str, counts: list[int], i: int, stop: asyncio.Event) -> None:
    async with connect(url, max_size=None) as ws:
        while not stop.is_set():
            try:
                await asyncio.wait_for(ws.recv(), timeout=0.5)
                counts[i] += 1
            except TimeoutError:
                continue


async def probe(url: str, stop: asyncio.Event, latencies: list[float]) -> None:
    async with httpx.AsyncClient(timeout=30) as http:
        while not stop.is_set():
            started = time.perf_counter()
            (await http.get(f"{url}/healthz")).raise_for_status()
            latencies.append(time.perf_counter() - started)
            await asyncio.sleep(0.05)


def probe_alone(url: str, stop, out) -> None:
    """``/healthz`` every 50 ms from a process that does nothing else, until ``stop`` is set; the
    latencies (s) go to the queue ``out``."""
    latencies: list[float] = []
    with httpx.Client(timeout=30) as http:
        while not stop.is_set():
            started = time.perf_counter()
            http.get(f"{url}/healthz").raise_for_status()
            latencies.append(time.perf_counter() - started)
            time.sleep(0.05)
    out.put(latencies)


def percentiles(name: str, seconds: list[float]) -> str:
    lat = np.array(seconds) * 1000
    return (
        f"/healthz {name} ({len(lat)} requests): p50 {np.percentile(lat, 50):.1f} ms, "
        f"p95 {np.percentile(lat, 95):.1f} ms, max {lat.max():.1f} ms"
    )


async def main_async(args) -> None:
    scenario_text = (Path(__file__).resolve().parents[1] / "scenarios" / f"{args.scenario}.yaml").read_text()
    scenario_text = "\n".join(
        line for line in scenario_text.splitlines() if not line.startswith(("name:", "cycles:", "maintenance:"))
    )
    scenario_text = f"name: bench\ncycles: {LONG}\n{scenario_text}\n"
    with tempfile.TemporaryDirectory() as tmp:
        env = {"IDOPT_WORKERS": args.workers, "IDOPT_LOG_JSON": "false"}
        if args.worker_niceness is not None:
            env["IDOPT_WORKER_NICENESS"] = str(args.worker_niceness)
        server = Server(Path(tmp) / "data", env=env).start()
        try:
            async with httpx.AsyncClient(base_url=server.url, timeout=60) as api:
                (
                    await api.post(
                        "/api/scenarios", content=scenario_text, headers={"content-type": "application/yaml"}
                    )
                ).raise_for_status()
                alone = await create(api, args, 1)
                await api.post(f"/api/runs/{alone}/start")
                one, one_cores = await throughput(api, [alone], args.seconds, server.proc.pid)
                await api.post(f"/api/runs/{alone}/stop")

                run_ids = [await create(api, args, seed) for seed in range(1, args.runs + 1)]
                stop = asyncio.Event()
                counts = [0] * args.clients
                watchers = [
                    asyncio.create_task(
                        watcher(f"ws://127.0.0.1:{server.port}/ws/runs/{run_ids[i % len(run_ids)]}", counts, i, stop)
                    )
                    for i in range(args.clients)
                ]
                for rid in run_ids:
                    await api.post(f"/api/runs/{rid}/start")
                latencies: list[float] = []
                prober = asyncio.create_task(probe(server.url, stop, latencies))
                spawn = multiprocessing.get_context("spawn")
                stop_alone, alone_out = spawn.Event(), spawn.Queue()
                prober_alone = spawn.Process(target=probe_alone, args=(server.url, stop_alone, alone_out))
                prober_alone.start()
                await asyncio.sleep(0.5)
                total, total_cores = await throughput(api, run_ids, args.seconds, server.proc.pid)
                stop.set()
                stop_alone.set()
                await asyncio.gather(prober, *watchers)
                latencies_alone = await asyncio.to_thread(alone_out.get, timeout=60)
                prober_alone.join(10)
                for rid in run_ids:
                    await api.post(f"/api/runs/{rid}/stop")
        finally:
            server.stop()
    print(f"workers: {args.workers}; scenario {args.scenario}, {args.algorithm}; window {args.seconds:g} s")
    print(f"one run alone:                 {one:.1f} cycles/s (the service used {one_cores:.2f} cores)")
    print(
        f"{args.runs} runs + {args.clients} websockets:   {total:.1f} cycles/s in total "
        f"({total / one:.2f}x one run's; target >= 1.6x; the service used {total_cores:.2f} cores)"
    )
    print(percentiles("from a process of its own", latencies_alone) + " (target p95 < 50 ms)")
    print(percentiles("from the clients' event loop", latencies))
    print(
        f"websocket messages received: {sum(counts)} (min per client {min(counts)}, "
        f"median {statistics.median(counts):.0f})"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", choices=("process", "thread"), default="process")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--clients", type=int, default=50)
    p.add_argument("--scenario", default="cstr_paper")
    p.add_argument("--algorithm", default="ecm")
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument(
        "--worker-niceness", type=int, default=None, help="IDOPT_WORKER_NICENESS of the service (default: its own)"
    )
    asyncio.run(main_async(p.parse_args()))


if __name__ == "__main__":
    main()
