"""The evidence pipeline: every study behind docs/results.md, stored under one folder.

``idopt evidence --out out/evidence`` runs (or resumes) the jobs below in order, most important
first; ``idopt results out/evidence`` then writes docs/results.md from what is stored. Each job's
folder holds the runs (``runs/``), ``metrics.csv``, ``summary.md``/``summary.json`` (studies) or
``ablation.md``/``ablation.csv`` (ablations), and ``timing.json`` (runs, wall-clock, processes).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from idopt.study.ablation import Ablation
from idopt.study.ablation_report import write_ablation
from idopt.study.report import write_outputs
from idopt.study.runner import Study, Sweep


@dataclass(frozen=True)
class Job:
    """One study (``kind`` "study") or ablation (``kind`` "ablate") of the pipeline.

    ``seeds`` names which seed count applies: "main", "headline" or "sensitivity".
    """

    name: str
    kind: str
    target: str  # scenario name (study) or case (ablate)
    title: str
    algorithms: tuple[str, ...] = ("baseline", "ecm", "jsdr")
    seeds: str = "main"
    sweep: str | None = None
    overrides: tuple[tuple[str, object], ...] = field(default_factory=tuple)


SENSITIVITY = (
    (
        "markov_p",
        "subsea_paper",
        "belief.transition.probability=0,0.005,0.02,0.1",
        "Markov transition probability p of the belief (paper method: 0.02)",
    ),
    (
        "covariance_exact",
        "subsea_paper",
        'covariance={"estimate": {"observations": 100}},{"exact": true}',
        "covariance: estimated from 100 observations vs the noise model's true one",
    ),
    (
        "covariance_samples",
        "subsea_paper",
        "covariance.estimate.observations=30,100,300,1000",
        "number of observations of the covariance estimate",
    ),
    ("k_u", "subsea_paper", "filters.k_u=0.25,0.5,1", "input filter gain K_u"),
    ("probe_step", "subsea_paper", "probe_step=0.02,0.05,0.1", "finite-difference step h"),
    (
        "cstr_covariance_exact",
        "cstr_paper",
        'covariance={"estimate": {"observations": 100}},{"exact": true}',
        "CSTR covariance: estimated from 100 observations vs the noise model's true one",
    ),
    (
        "cstr_covariance_samples",
        "cstr_paper",
        "covariance.estimate.observations=30,100,300,1000",
        "CSTR number of observations of the covariance estimate",
    ),
    ("cstr_k_u", "cstr_paper", "filters.k_u=0.25,0.5,1", "CSTR input filter gain K_u"),
    ("cstr_probe_step", "cstr_paper", "probe_step=0.25,0.75,1.5", "CSTR finite-difference step h [L/min]"),
)

JOBS: tuple[Job, ...] = (
    Job("ablation_subsea", "ablate", "subsea", "Subsea: as_coded -> paper, one decision point at a time"),
    Job("ablation_cstr", "ablate", "cstr", "CSTR: as_coded -> paper, one decision point at a time"),
    Job("cstr_code", "study", "cstr_paper", "CSTR, paper method, the code's model table"),
    Job(
        "cstr_table1",
        "study",
        "cstr_paper",
        "CSTR, paper method, the paper's Table 1",
        overrides=(("plant.model_table", "paper_table1"),),
    ),
    Job("subsea_headline", "study", "subsea_paper", "Subsea, paper method", seeds="headline"),
    *(
        Job(f"sensitivity_{key}", "study", scenario, title, algorithms=("ecm",), seeds="sensitivity", sweep=sweep)
        for key, scenario, sweep, title in SENSITIVITY
    ),
)


#: the seed counts issue 13 asks for (the full run): ablations and CSTR studies, the subsea headline, sweeps
FULL_SEEDS = {"main": 20, "headline": 50, "sensitivity": 10}
#: the command of the full run, as it ran on a 2-core machine (docs/results.md quotes it with its time)
FULL_COMMAND = (
    f"idopt evidence --seeds {FULL_SEEDS['main']} --headline-seeds {FULL_SEEDS['headline']} "
    f"--sensitivity-seeds {FULL_SEEDS['sensitivity']} --workers 2 --out out/evidence && "
    "idopt results out/evidence"
)


def seed_list(n: int) -> list[int]:
    """Seeds 1..n (0: none; an ablation then runs the recorded streams only)."""
    return list(range(1, n + 1))


def job_tasks(job: Job, n: int) -> int:
    """How many runs ``job`` has with ``n`` seeds (an ablation also has its recorded-stream runs)."""
    if job.kind == "ablate":
        return len(Ablation(job.target, list(job.algorithms), seed_list(n), Path("unused")).tasks())
    values = len(Sweep.parse(job.sweep).values) if job.sweep else 1
    return len(job.algorithms) * values * n


def run_job(
    job: Job,
    out: Path,
    seeds: dict[str, int],
    workers: int,
    scheduler=None,
    cycles: int | None = None,
    progress: Callable[[str, dict, bool], None] | None = None,
) -> dict:
    """Run (or resume) one job; write its outputs and timing.json; return the timing."""
    folder = out / job.name
    overrides = list(job.overrides)
    if cycles is not None:
        overrides.append(("cycles", cycles))
    n = seeds[job.seeds]
    command = _command(job, n, workers, cycles)
    tick = (lambda row, reused: progress(job.name, row, reused)) if progress else None
    started = time.perf_counter()
    reused: list[bool] = []

    def count(row: dict, was_stored: bool) -> None:
        reused.append(was_stored)
        if tick:
            tick(row, was_stored)

    if job.kind == "ablate":
        ablation = Ablation(job.target, list(job.algorithms), seed_list(n), folder, overrides=tuple(overrides))
        rows = ablation.run(workers=workers, scheduler=scheduler, progress=count)
        elapsed = time.perf_counter() - started
        write_ablation(folder, rows, ablation.describe(), command, elapsed)
    else:
        sweep = Sweep.parse(job.sweep) if job.sweep else None
        study = Study(job.target, list(job.algorithms), seed_list(n), folder, sweep=sweep, overrides=overrides)
        rows = study.run(workers=workers, scheduler=scheduler, progress=count)
        elapsed = time.perf_counter() - started
        write_outputs(folder, job.title, command, rows)
    timing = {
        "job": job.name,
        "command": command,
        "runs": len(rows),
        "run_now": reused.count(False),
        "seconds": round(elapsed, 1),
        "workers": workers if scheduler is None else "dask",
        "seeds": n,
    }
    previous = folder / "timing.json"
    if previous.is_file() and timing["run_now"] == 0:
        timing = json.loads(previous.read_text())  # all stored: keep the time of the run that made them
    else:
        previous.write_text(json.dumps(timing, indent=1))
    return timing


def _command(job: Job, n: int, workers: int, cycles: int | None) -> str:
    sets = [f"--set {f}={json.dumps(v) if not isinstance(v, str) else v}" for f, v in job.overrides]
    if cycles is not None:
        sets.append(f"--set cycles={cycles}")
    if job.kind == "ablate":
        return " ".join([f"idopt ablate {job.target} --seeds {n} --workers {workers}", *sets])
    parts = [f"idopt study {job.target} --algorithms {','.join(job.algorithms)} --seeds {n} --workers {workers}"]
    if job.sweep:
        parts.append(f"--sweep '{job.sweep}'")
    return " ".join(parts + sets)


def run_pipeline(
    out: str | Path,
    seeds: int = FULL_SEEDS["main"],
    headline_seeds: int = FULL_SEEDS["headline"],
    sensitivity_seeds: int = FULL_SEEDS["sensitivity"],
    workers: int = 2,
    scheduler=None,
    cycles: int | None = None,
    only: list[str] | None = None,
    progress: Callable[[str, dict, bool], None] | None = None,
) -> list[dict]:
    """Every job of :data:`JOBS` (or those named in ``only``), in order; returns their timings."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    counts = {"main": seeds, "headline": headline_seeds, "sensitivity": sensitivity_seeds}
    timings = []
    for job in JOBS:
        if only and job.name not in only:
            continue
        timings.append(run_job(job, out, counts, workers, scheduler, cycles, progress))
    (out / "pipeline.json").write_text(json.dumps({"jobs": [j.name for j in JOBS], "timings": timings}, indent=1))
    return timings
