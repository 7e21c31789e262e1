"""The latency the OPC UA path adds to a steady-state cycle.

    python benchmarks/opcua_latency.py [--cycles 40] [--algorithm baseline]

Two runs of the same scenario and seed step in turn, cycle by cycle: one with its simulated plant
in-process, one whose plant is idopt's plant server (asyncua, in this process, on loopback) in
closed loop: write the setpoint, the server settles at once (settle 0) and publishes the cycle,
the subscription delivers it, the run reads it. Their numerics are the same (the trajectories are
equal), so the per-cycle difference of ``Run.step()`` wall-clock time is what the OPC UA path
adds. Cycle 1 (no write: the server publishes it at start) is left out. Printed per configuration:
the subscription's publishing interval, with or without Basic256Sha256 SignAndEncrypt and a user
token.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from idopt import Run, load_scenario
from idopt.cases import get_case_class
from idopt.plant.opcua import OpcUaConnection, OpcUaPlant, PlantServer, PlantServerThread, ServerSecurity
from idopt.plant.opcua.certificates import make_certificate


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure(scenario, algorithm: str, seed: int, cycles: int, publishing: float, secure: bool) -> np.ndarray:
    """Per-cycle added seconds (cycles 2..n): OPC UA step minus in-process step."""
    ep = f"opc.tcp://127.0.0.1:{free_port()}/idopt/"
    security, client_security = None, None
    with tempfile.TemporaryDirectory() as tmp:
        if secure:
            folder = Path(tmp)
            server_cert, server_key = make_certificate(folder / "server", "server", "urn:idopt:plant-server", True)
            client_cert, client_key = make_certificate(folder / "client", "client", "urn:idopt:client", False)
            trusted = folder / "trusted"
            trusted.mkdir()
            (trusted / "client.der").write_bytes(client_cert.read_bytes())
            security = ServerSecurity(server_cert, server_key, (trusted,), {"rto": "bench"})
            os.environ["IDOPT_BENCH_OPCUA_PASSWORD"] = "bench"
            client_security = {
                "certificate": str(client_cert),
                "private_key": str(client_key),
                "server_certificate": str(server_cert),
                "username": "rto",
                "password_env": "IDOPT_BENCH_OPCUA_PASSWORD",
            }
        server = PlantServerThread(
            PlantServer.from_scenario(scenario, seed=seed, endpoint=ep, settle=0.0, security=security)
        ).start()
        try:
            case = get_case_class(scenario.case).from_parameters(scenario.plant)
            conn = OpcUaConnection.model_validate(
                {"endpoint": ep, "security": client_security, "timing": {"publishing_interval": publishing}}
            )
            plant = OpcUaPlant(conn, case, applies_inputs=True)
            try:
                remote = Run(scenario, algorithm=algorithm, seed=seed, cycles=cycles, plant=plant)
                local = Run(scenario, algorithm=algorithm, seed=seed, cycles=cycles)
                added = []
                for _ in range(cycles):
                    t0 = time.perf_counter()
                    local.step()
                    t1 = time.perf_counter()
                    rec = remote.step()
                    t2 = time.perf_counter()
                    if rec.cycle > 1:
                        added.append((t2 - t1) - (t1 - t0))
                same = all(a.u_next == b.u_next for a, b in zip(local.records, remote.records, strict=True))
                assert same, "the runs left the same trajectory: the comparison would be meaningless"
            finally:
                plant.close()
        finally:
            server.stop()
    return np.array(added)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="cstr_paper")
    p.add_argument("--algorithm", default="baseline")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--cycles", type=int, default=40)
    args = p.parse_args()
    scenario = load_scenario(args.scenario)
    print(
        f"{args.scenario} {args.algorithm}, {args.cycles} cycles; added wall-clock seconds per cycle "
        "(OPC UA closed loop minus in-process, paired by cycle)"
    )
    print("| publishing interval | security | median | p95 | mean |")
    print("|---|---|---|---|---|")
    for publishing, secure in ((0.05, False), (0.01, False), (0.01, True)):
        added = measure(scenario, args.algorithm, args.seed, args.cycles, publishing, secure)
        ms = added * 1000
        print(
            f"| {publishing * 1000:g} ms | {'Basic256Sha256 SignAndEncrypt' if secure else 'none'} | "
            f"{statistics.median(ms):.1f} ms | {np.percentile(ms, 95):.1f} ms | {ms.mean():.1f} ms |"
        )


if __name__ == "__main__":
    main()
