"""Websocket fan-out under load: N clients watch one running comparison group (each client opens
the three run streams, as the comparison page does). For every cycle message the fan-out latency
is the time from its commit to the moment the *last* client received it.

    python benchmarks/ws_fanout.py [--clients 50] [--pace 5] [--scenario cstr_paper]

Target: under 100 ms at the 95th percentile.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import httpx
import numpy as np
from websockets.asyncio.client import connect

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.api.server import Server


async def client(url: str, received: dict, ready: asyncio.Event, done: asyncio.Event) -> None:
    async with connect(url, max_size=None) as ws:
        await ws.recv()  # hello
        await ws.recv()  # snapshot
        ready.set()
        while not done.is_set():
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except TimeoutError:
                continue
            now = time.time()
            msg = json.loads(raw)
            if msg.get("type") == "cycle" and "committed_at" in msg:
                received[(msg["run_id"], msg["seq"])].append(now - msg["committed_at"])


async def main_async(args) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        server = Server(Path(tmp) / "data").start()
        try:
            async with httpx.AsyncClient(base_url=server.url, timeout=60) as api:
                group = (
                    await api.post("/api/groups", json={"scenario": args.scenario, "seed": 1, "pace": args.pace})
                ).json()
                run_ids = [r["id"] for r in group["runs"]]
                received: dict = defaultdict(list)
                done = asyncio.Event()
                readies, tasks = [], []
                for _ in range(args.clients):
                    for rid in run_ids:
                        ev = asyncio.Event()
                        readies.append(ev)
                        tasks.append(
                            asyncio.create_task(
                                client(f"ws://127.0.0.1:{server.port}/ws/runs/{rid}", received, ev, done)
                            )
                        )
                await asyncio.wait_for(asyncio.gather(*(e.wait() for e in readies)), timeout=120)
                started = time.perf_counter()
                await api.post(f"/api/groups/{group['id']}/start")
                while True:
                    runs = [(await api.get(f"/api/runs/{rid}")).json() for rid in run_ids]
                    if all(r["status"] in ("finished", "failed", "stopped") for r in runs):
                        break
                    await asyncio.sleep(0.5)
                await asyncio.sleep(2.0)  # let the last messages arrive
                done.set()
                await asyncio.gather(*tasks)
                elapsed = time.perf_counter() - started
        finally:
            server.stop()
    connections = args.clients * len(run_ids)
    complete = {k: v for k, v in received.items() if len(v) == args.clients}
    last = np.array([max(v) for v in complete.values()]) * 1000
    every = np.array([x for v in complete.values() for x in v]) * 1000
    print(
        f"{args.clients} clients x {len(run_ids)} runs = {connections} websockets; scenario {args.scenario}, "
        f"pace {args.pace} cycles/s per run; {elapsed:.1f} s"
    )
    print(f"cycle messages: {len(received)} ({len(complete)} received by all {args.clients} watching clients)")
    print(
        f"fan-out latency, commit to last client: p50 {np.percentile(last, 50):.1f} ms, "
        f"p95 {np.percentile(last, 95):.1f} ms, max {last.max():.1f} ms (target p95 < 100 ms)"
    )
    print(f"per delivery: p50 {np.percentile(every, 50):.1f} ms, p95 {np.percentile(every, 95):.1f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--pace", type=float, default=5.0, help="cycles per second per run")
    ap.add_argument("--scenario", default="cstr_paper")
    asyncio.run(main_async(ap.parse_args()))


if __name__ == "__main__":
    main()
