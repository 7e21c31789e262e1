"""Compile one generated C file into a cached library: ``python compile_job.py CC SOURCE TARGET``.

Run as a detached process by :mod:`idopt.model.compiled` (standard library only, so it starts
fast), it finishes even when the process that asked for it has ended: a compile happens once
per problem and machine. It holds ``TARGET.lock`` while it works (a second job for the same
library waits, then finds it done), writes the library atomically, removes SOURCE's folder,
and on failure leaves ``TARGET.failed`` with the reason (no later process tries again).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
from pathlib import Path

FLAGS = ("-O1", "-fPIC", "-shared", "-ffp-contract=off")
#: bound on one compile (the subsea JSDR NLP takes about 30 s on a loaded 2-core machine)
TIMEOUT_S = 900


def compile_library(cc: str, source: Path, target: Path) -> int:
    folder = source.parent
    try:
        with open(target.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if target.is_file():
                return 0
            partial = folder / "nlp.so"
            try:
                done = subprocess.run(
                    [cc, *FLAGS, str(source), "-o", str(partial)], capture_output=True, text=True, timeout=TIMEOUT_S
                )
                reason = f"{cc} exit {done.returncode}: {done.stderr.strip()[-1000:]}"
                ok = done.returncode == 0 and partial.is_file()
            except subprocess.TimeoutExpired:
                reason, ok = f"{cc} timed out after {TIMEOUT_S} s", False
            if ok:
                os.replace(partial, target)  # atomic: a library is complete or absent
                return 0
            target.with_suffix(".failed").write_text(reason + "\n")
            return 1
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(compile_library(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])))
