"""Does this checkout follow an older commit's trajectories? The same scenario, algorithm and seed
run on both, compared cycle by cycle (issue 16: "same trajectory to 1e-6 in the inputs").

    python benchmarks/equivalence_commit.py                                  # vs 58fcff7, JSDR, seed 1
    python benchmarks/equivalence_commit.py --commit 58fcff7 --scenarios cstr_paper \\
        --algorithms baseline,ecm,jsdr --seeds 1,2 --cycles 50

The old commit's ``backend/`` and ``scenarios/`` are unpacked with ``git archive`` into a
temporary folder and run in a fresh interpreter with that folder on ``PYTHONPATH`` (this
checkout's installed dependencies serve both), so neither version's modules can leak into the
other's run. Before the typed records of issue 14 a run's result was a dict; both shapes are read.

Per row: the largest difference of the applied inputs over all cycles, the cycles whose
identified model differs, and both shutdown cycles. Exit status 1 when an input differs by more
than ``--tolerance``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

# Run in a child interpreter; prints {"u": [[...], ...], "identified": [...], "shutdown": ...}.
CHILD = """
import json, sys
import idopt
from idopt import Run, load_scenario
name, algorithm, seed, cycles = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
run = Run(load_scenario(name), algorithm=algorithm, seed=seed, cycles=int(cycles) if cycles else None)
result = run.run()
if isinstance(result, dict):  # before issue 14: the run file's dict
    cycles_ = result["cycles"]
    u = [list(c["u_applied"].values()) for c in cycles_]
    identified = [c["identified"] for c in cycles_]
    shutdown = result["shutdown_cycle"]
else:
    u = [list(c.u_applied.values()) for c in result.cycles]
    identified = [c.identified for c in result.cycles]
    shutdown = result.shutdown_cycle
print(json.dumps({"u": u, "identified": identified, "shutdown": shutdown, "module": idopt.__file__}))
"""


def unpack(commit: str, into: Path) -> Path:
    """``backend/`` and ``scenarios/`` of ``commit`` under ``into``; returns that folder."""
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", commit, "backend", "scenarios"],
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into


def trajectory(root: Path, name: str, algorithm: str, seed: int, cycles: int | None) -> dict:
    env = {
        **os.environ,
        "PYTHONPATH": str(root / "backend"),
        "IDOPT_SCENARIOS_DIR": str(root / "scenarios"),
    }
    out = subprocess.run(
        [sys.executable, "-c", CHILD, name, algorithm, str(seed), str(cycles or "")],
        cwd=root,
        env=env,
        check=True,
        capture_output=True,
        text=True,
        timeout=1800,  # a subsea JSDR run at the old speed takes under a minute
    )
    row = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(row["module"]).resolve().is_relative_to(root.resolve()):
        raise RuntimeError(f"the run imported {row['module']}, not the checkout under {root}")
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--commit", default="58fcff7", help="the older commit to compare with")
    ap.add_argument("--scenarios", default="cstr_paper,subsea_paper")
    ap.add_argument("--algorithms", default="jsdr")
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--cycles", type=int, default=None, help="shorten every run to this horizon")
    ap.add_argument("--tolerance", type=float, default=1e-6, help="largest input difference accepted")
    args = ap.parse_args()
    print(f"this checkout vs {args.commit}\n")
    columns = (
        "scenario",
        "algorithm",
        "seed",
        "cycles",
        "max abs(u_now - u_old)",
        "at cycle",
        "relative to max abs(u_old)",
        "identified differs",
        "shutdown (now / old)",
    )
    print("| " + " | ".join(columns) + " |")
    print("|---|---|---|---|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        old_root = unpack(args.commit, Path(tmp))
        for name in args.scenarios.split(","):
            for algorithm in args.algorithms.split(","):
                for seed in (int(s) for s in args.seeds.split(",")):
                    old = trajectory(old_root, name, algorithm, seed, args.cycles)
                    now = trajectory(REPO, name, algorithm, seed, args.cycles)
                    u_old, u_now = np.array(old["u"]), np.array(now["u"])
                    same_length = u_old.shape == u_now.shape
                    gap = np.max(np.abs(u_now - u_old), axis=1) if same_length else None
                    du = float(gap.max()) if gap is not None else float("inf")
                    at = int(np.argmax(gap)) + 1 if gap is not None else None  # cycles count from 1
                    relative = du / float(np.max(np.abs(u_old))) if same_length else float("inf")
                    worst = max(worst, du)
                    differs = sum(a != b for a, b in zip(now["identified"], old["identified"], strict=False))
                    print(
                        f"| {name} | {algorithm} | {seed} | {len(u_now)} / {len(u_old)} | {du:.1e} | {at} "
                        f"| {relative:.1e} | {differs} | {now['shutdown']} / {old['shutdown']} |",
                        flush=True,
                    )
    print(f"\nlargest input difference: {worst:.1e} (tolerance {args.tolerance:g})")
    return 0 if worst <= args.tolerance else 1


if __name__ == "__main__":
    raise SystemExit(main())
