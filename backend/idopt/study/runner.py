"""Monte Carlo studies: every algorithm on N seeds with common random numbers, in parallel.

A study is a list of independent tasks (scenario data, algorithm, seed). Each task runs in a
local worker process or on a Dask cluster and its result is written to ``<out>/runs/<key>.json``
as soon as it finishes, so an interrupted study resumes without redoing finished runs. The
measurement noise of a seed does not depend on the algorithm (its own random stream), so every
algorithm sees the same noise at a given seed.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import yaml

from idopt import __version__
from idopt.controller.policies import POLICIES
from idopt.engine import Run, RunResult
from idopt.engine.output import sanitize
from idopt.errors import SolverFailure
from idopt.model import numerics
from idopt.scenario import parse_scenario
from idopt.scenario.loader import (
    apply_overrides,
    override_source,
    read_scenario_text,
    resolve_scenario_path,
    set_path,
)
from idopt.study.metrics import neighbour_kl, run_metrics, with_common_window


@dataclass(frozen=True)
class Sweep:
    """One scenario field (dotted path into the scenario data) and the values it takes."""

    path: str
    values: tuple

    @classmethod
    def parse(cls, text: str) -> Sweep:
        """``path=v1,v2,...``; each value is YAML (``[0.1, 0.9]`` is a list, ``{rule: min_value}`` a
        mapping; commas inside brackets and braces stay)."""
        if "=" not in text:
            raise ValueError(f"sweep {text!r}: expected PATH=V1,V2,...")
        path, raw = text.split("=", 1)
        parts = [p for p in split_top_level(raw) if p.strip()]
        if not path.strip() or not parts:
            raise ValueError(f"sweep {text!r}: expected PATH=V1,V2,...")
        try:
            values = tuple(yaml.safe_load(p) for p in parts)
        except yaml.YAMLError as exc:
            raise ValueError(f"sweep {text!r}: a value is not YAML ({str(exc).splitlines()[0]})") from None
        return cls(path.strip(), values)

    @property
    def section(self) -> str:
        """The scenario section the swept field is in (``jsdr`` for ``jsdr.alpha``)."""
        return self.path.split(".", 1)[0]


def split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside brackets and braces."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def sweep_folder(path: str, value) -> str:
    """A folder name for one value of a sweep, e.g. ``jsdr.divergence_weight=10``."""
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", f"{path}={json.dumps(value)}").strip("_")


@dataclass(frozen=True)
class Task:
    scenario: dict
    base_dir: str
    algorithm: str
    seed: int
    group: str
    sweep_value: object
    settle: int

    @property
    def key(self) -> str:
        slug = re.sub(r"[^A-Za-z0-9_.=-]+", "_", self.group).strip("_")
        return f"{slug}__seed{self.seed}"

    @property
    def fingerprint(self) -> str:
        # The numerics profile too: a stored run solved with other IPOPT options is not reused.
        text = json.dumps([asdict(self), __version__, numerics.current().describe()], sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def compact_trajectory(result: RunResult) -> dict:
    """The per-cycle series the report draws (belief, identification, inputs, economics)."""
    cycles = result.cycles

    def band(side: str) -> dict:
        return {i: [getattr(c.u_band, side)[i] if c.u_band else None for c in cycles] for i in result.inputs}

    return {
        "cycle": [c.cycle for c in cycles],
        "running": [c.running for c in cycles],
        "true_state": [c.true_state for c in cycles],
        "identified": [c.identified for c in cycles],
        # the baseline's belief is a monitor, not its identification (CycleRecord.belief_monitor_only)
        "belief_monitor_only": any(c.belief_monitor_only for c in cycles),
        "belief": {m: [c.belief.get(m) if c.belief else None for c in cycles] for m in result.models},
        "u_applied": {i: [c.u_applied[i] for c in cycles] for i in result.inputs},
        "alpha": [c.alpha for c in cycles],
        "u_band_lower": band("lower"),
        "u_band_upper": band("upper"),
        "true_phi": [c.truth.phi if c.truth is not None else None for c in cycles],
        "health": {m: [c.truth.health.get(m) if c.truth is not None else None for c in cycles] for m in result.models},
        "true_margins": {
            k.name: [c.truth.constraint_margins.get(k.name) if c.truth is not None else None for c in cycles]
            for k in result.constraints
        },
        "optimum_u": {i: [c.optimum.u[i] if c.optimum is not None else None for c in cycles] for i in result.inputs},
        "economic_gap": [c.economic_gap for c in cycles],
        "production": [c.truth.production if c.truth is not None else c.production for c in cycles],
        # information: JS / H(rho) (saturation), the realised entropy drop, and the KL between the
        # plant's dominant model and its nearest rival at the applied input
        "saturation": [c.information.saturation if c.information is not None else None for c in cycles],
        "information_gain": [c.information.gain if c.information is not None else None for c in cycles],
        "neighbour_kl": [neighbour_kl(c, result.models) for c in cycles],
        "exploring": [getattr(c.policy, "exploring", None) for c in cycles],
    }


def execute(task: Task) -> dict:
    """Run one task (in a worker) and return its row: identity, metrics and trajectory
    (``stopped``: the solver failure that ended a run under ``on_solver_failure: stop``, else None).

    A worker process builds each problem's solvers once and reuses them, its steady states and
    its plant optima for every later run (:mod:`idopt.model.shared`)."""
    scenario = parse_scenario(task.scenario, f"study task {task.key}", task.base_dir)
    run = Run(scenario, algorithm=task.algorithm, seed=task.seed)
    stopped = None
    try:
        result = run.run()
    except SolverFailure as exc:  # on_solver_failure: stop (as coded) ends this run, not the study
        result, stopped = run.result(), str(exc)
    return sanitize(
        {
            "key": task.key,
            "fingerprint": task.fingerprint,
            "group": task.group,
            "algorithm": task.algorithm,
            "seed": task.seed,
            "sweep_value": task.sweep_value,
            "scenario": scenario.name,
            "stopped": stopped,
            "metrics": run_metrics(result, task.settle),
            "trajectory": compact_trajectory(result),
            "models": result.models,
        }
    )


class Study:
    """Tasks of a study and where their results go.

    Args:
        scenario: scenario file or name.
        algorithms: policies to compare.
        seeds: the seeds (common random numbers across algorithms).
        out_dir: results folder (``runs/`` per task, metrics CSV, summary, report).
        sweep: optional scenario field to vary; one group per (algorithm, value).
        settle: cycles excluded from the late identification fraction.
        overrides: (dotted field, value) set on the scenario first (``--set``).
    """

    def __init__(
        self,
        scenario: str | Path,
        algorithms: Iterable[str],
        seeds: Iterable[int],
        out_dir: str | Path,
        sweep: Sweep | None = None,
        settle: int = 20,
        overrides: Sequence[tuple[str, object]] = (),
    ):
        path = resolve_scenario_path(scenario)
        self.base_dir = str(path.parent.resolve())
        source = override_source(str(path), overrides)
        data = apply_overrides(read_scenario_text(path.read_text(), str(path)), overrides, source)
        self.name = parse_scenario(data, source, self.base_dir).name  # fail fast on a bad scenario
        assert isinstance(data, dict)  # a valid scenario is a mapping
        self.data: dict = data
        self.algorithms = list(algorithms)
        self.seeds = list(seeds)
        self.sweep = sweep
        self.settle = settle
        self.out_dir = Path(out_dir)

    def swept(self, algorithm: str) -> bool:
        """Whether the sweep changes this algorithm's runs: a field of another policy's own section
        (``jsdr.alpha`` for ECM) does not, so such an algorithm runs once, as the reference."""
        if self.sweep is None:
            return False
        section = self.sweep.section
        return not (section in POLICIES and section != algorithm)

    def tasks(self) -> list[Task]:
        out = []
        sweep = self.sweep
        for alg in self.algorithms:
            if sweep is None or not self.swept(alg):
                out += [Task(self.data, self.base_dir, alg, s, alg, None, self.settle) for s in self.seeds]
                continue
            for value in sweep.values:
                data = set_path(self.data, sweep.path, value)
                parse_scenario(data, f"sweep {sweep.path}={value}", self.base_dir)
                group = f"{alg} {sweep.path}={json.dumps(value)}"
                out += [Task(data, self.base_dir, alg, s, group, value, self.settle) for s in self.seeds]
        return out

    def _path(self, task: Task) -> Path:
        return self.out_dir / "runs" / f"{task.key}.json"

    def finished(self, task: Task) -> dict | None:
        path = self._path(task)
        if not path.is_file():
            return None
        try:
            row = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return None  # a torn file from an interruption: redo it
        return row if row.get("fingerprint") == task.fingerprint else None

    def _store(self, task: Task, row: dict) -> None:
        path = self._path(task)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(row))
        os.replace(tmp, path)  # atomic: a run is either fully stored or absent

    def stored_rows(self) -> list[dict]:
        """Every task's stored row, running nothing (re-scoring a finished study): each row keeps the
        metrics it was stored with, whatever code stored it (no fingerprint check); the common-window
        metrics across runs are recomputed. Raises ``FileNotFoundError`` naming the missing runs."""
        rows, missing = [], []
        for task in self.tasks():
            try:
                rows.append(json.loads(self._path(task).read_text()))
            except (OSError, json.JSONDecodeError):
                missing.append(task.key)
        if missing:
            more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
            raise FileNotFoundError(
                f"{len(missing)} of the study's runs are not stored in {self.out_dir / 'runs'}: "
                f"{', '.join(missing[:3])}{more}"
            )
        return with_common_window(rows)

    def run(
        self, workers: int = 1, scheduler: str | None = None, progress: Callable[[dict, bool], None] | None = None
    ) -> list[dict]:
        """Execute the missing tasks; return every row sorted by (group, seed), with the
        common-window metrics of the study's runs (:func:`~idopt.study.metrics.with_common_window`).

        ``progress(row, reused)`` is called once per task.
        """
        tasks = self.tasks()
        rows, todo = {}, []
        for task in tasks:
            row = self.finished(task)
            if row is None:
                todo.append(task)
            else:
                rows[task.key] = row
                if progress:
                    progress(row, True)

        def done(task: Task, row: dict) -> None:
            self._store(task, row)
            rows[task.key] = row
            if progress:
                progress(row, False)

        if scheduler:
            self._run_dask(todo, scheduler, done)
        elif workers <= 1:
            for task in todo:
                done(task, execute(task))
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = {pool.submit(execute, t): t for t in todo}
                for fut in as_completed(futures):
                    done(futures[fut], fut.result())
        order = {t.key: i for i, t in enumerate(tasks)}
        # the stored rows keep their own metrics; the cross-run comparison is of this study's runs
        return with_common_window(sorted(rows.values(), key=lambda r: order[r["key"]]))

    @staticmethod
    def _run_dask(todo: list[Task], scheduler, done) -> None:
        from distributed import Client
        from distributed import as_completed as dask_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futures = {client.submit(execute, t, key=f"idopt-{t.fingerprint}", pure=True): t for t in todo}
            for fut in dask_completed(list(futures)):
                done(futures[fut], fut.result())
        finally:
            if client is not scheduler:
                client.close()
