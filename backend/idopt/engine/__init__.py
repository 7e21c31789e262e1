"""Runs: the cycle loop over a plant and a policy, the typed cycle records, summaries, run files."""

from idopt.engine.assembly import RunError
from idopt.engine.record import CycleRecord, RunResult
from idopt.engine.run import Run

__all__ = ["CycleRecord", "Run", "RunError", "RunResult"]
