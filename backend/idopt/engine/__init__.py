"""Runs: the cycle loop, alarm records and run summaries."""

from idopt.engine.run import Run, RunError

__all__ = ["Run", "RunError"]
