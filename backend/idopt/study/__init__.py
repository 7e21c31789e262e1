"""Monte Carlo studies of the algorithms: runner (local processes or Dask), metrics, report."""

from idopt.study.metrics import aggregate, mean_ci, run_metrics, with_common_window
from idopt.study.report import markdown_table, per_seed_table, write_outputs
from idopt.study.runner import Study, Sweep, Task, execute, sweep_folder

__all__ = [
    "Study",
    "Sweep",
    "Task",
    "aggregate",
    "execute",
    "markdown_table",
    "mean_ci",
    "per_seed_table",
    "run_metrics",
    "sweep_folder",
    "with_common_window",
    "write_outputs",
]
