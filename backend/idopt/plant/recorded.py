"""A recorded plant: observations read from a CSV file (advisory use on real plant data), one row
per SS cycle.

CSV columns: ``cycle``, ``u:<input>``, ``y:<output>``, ``dydu:<output>:<input>``, ``d:<disturbance>``
for each known disturbance of the case, and optionally ``label`` (the true model, used only to
score identification).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from idopt.errors import InvalidInput
from idopt.plant.observation import Observation, Reading


class ReplayError(InvalidInput):
    pass


class Signature(Protocol):
    """The names a plant's data are keyed by (a case study has them)."""

    @property
    def input_names(self) -> list[str]: ...
    @property
    def output_names(self) -> list[str]: ...
    @property
    def disturbance_names(self) -> list[str]: ...
    @property
    def model_names(self) -> tuple[str, ...]: ...
    @property
    def name(self) -> str: ...


def observation_columns(case: Signature) -> list[str]:
    """Required columns, in a canonical order."""
    cols = ["cycle"] + [f"u:{n}" for n in case.input_names] + [f"y:{n}" for n in case.output_names]
    cols += [f"dydu:{o}:{i}" for o in case.output_names for i in case.input_names]
    cols += [f"d:{d}" for d in case.disturbance_names]
    return cols


@dataclass(frozen=True)
class RecordedCycle:
    observation: Observation
    label: str | None


def observation_from_values(case: Signature, cycle: int, values: dict[str, float]) -> Observation:
    """Build an observation from ``{column: value}`` (columns of :func:`observation_columns`).

    Raises ReplayError naming every missing or non-finite field.
    """
    problems = []
    for col in observation_columns(case)[1:]:
        if col not in values:
            problems.append(f"{col}: missing")
        elif not isinstance(values[col], int | float) or not math.isfinite(values[col]):
            problems.append(f"{col}: must be a finite number, got {values[col]!r}")
    if problems:
        raise ReplayError("; ".join(problems))
    ins, outs = case.input_names, case.output_names
    return Observation(
        cycle=cycle,
        u=np.array([values[f"u:{n}"] for n in ins], dtype=float),
        y=np.array([values[f"y:{n}"] for n in outs], dtype=float),
        dydu=np.array([[values[f"dydu:{o}:{i}"] for i in ins] for o in outs], dtype=float),
        disturbance=np.array([values[f"d:{d}"] for d in case.disturbance_names], dtype=float),
    )


def read_observations(path: str | Path, case: Signature) -> list[RecordedCycle]:
    """Read and validate a replay CSV; cycles must run 1, 2, 3, ... without gaps."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            missing = [c for c in observation_columns(case) if c not in header]
            if missing:
                raise ReplayError(f"{path}: missing columns {', '.join(missing)}")
            rows = list(reader)
    except OSError as exc:
        raise ReplayError(f"{path}: {exc}") from exc
    recorded: list[RecordedCycle] = []
    for line, row in enumerate(rows, start=2):
        values = {}
        for col in observation_columns(case):
            try:
                values[col] = float(row[col])
            except (TypeError, ValueError):
                raise ReplayError(f"{path}:{line}: column {col}: not a number: {row[col]!r}") from None
        if values["cycle"] != len(recorded) + 1:
            raise ReplayError(f"{path}:{line}: cycle {row['cycle']} out of order; expected {len(recorded) + 1}")
        try:
            obs = observation_from_values(case, len(recorded) + 1, values)
        except ReplayError as exc:
            raise ReplayError(f"{path}:{line}: {exc}") from None
        label = (row.get("label") or "").strip() or None
        if label is not None and not all(part in case.model_names for part in label.split("->")):
            raise ReplayError(
                f"{path}:{line}: label {label!r} is not a model of {case.name} (or a blend 'A->B' of two)"
            )
        recorded.append(RecordedCycle(obs, label))
    if not recorded:
        raise ReplayError(f"{path}: no observations")
    return recorded


def write_observations(path: str | Path, case: Signature, cycles: list[RecordedCycle]) -> None:
    """Write observations in the replay format (used to export simulated runs)."""
    cols = [*observation_columns(case), "label"]
    with Path(path).open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(cols)
        for rec in cycles:
            o = rec.observation
            row = [o.cycle, *o.u, *o.y, *o.dydu.ravel(), *o.disturbance, rec.label or ""]
            writer.writerow([repr(float(v)) if not isinstance(v, str) else v for v in row[:-1]] + [row[-1]])


class RecordedPlant:
    """Observations recorded beforehand, one per cycle; the engine only advises."""

    applies_inputs = False
    simulated = False

    def __init__(self, cycles: list[RecordedCycle]):
        self.cycles = cycles

    def observe(self, cycle: int, u: np.ndarray, plant_cycle: int) -> Reading:
        rec = self.cycles[cycle - 1]
        return Reading(rec.observation, None, rec.label)

    def known_disturbance(self, cycle: int) -> np.ndarray | None:
        return self.cycles[cycle - 1].observation.disturbance if cycle <= len(self.cycles) else None

    def state(self) -> dict:
        return {}

    def restore(self, state: dict) -> None:
        pass
