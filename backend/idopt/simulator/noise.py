"""Sources of standard-normal measurement noise: a seeded generator or a recorded file.

Noise on output i at evaluation e of cycle k is ``sigma_i * z[k][e][i]``. The evaluations of a
cycle are the operating point, then for each input j the probes ``u + h e_j`` and ``u - h e_j``.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

from idopt.errors import BadScenario

#: Stream identifiers mixed into the seed so that every consumer of randomness has its own,
#: independent stream: the measurement noise is the same whatever the algorithm draws.
STREAM_NOISE = 0
STREAM_ALGORITHM = 1
STREAM_COVARIANCE = 2


def evaluation_names(input_names: list[str]) -> list[str]:
    """Names of the plant evaluations of one cycle: centre, then +h/-h per input."""
    names = ["center"]
    for name in input_names:
        names += [f"+h:{name}", f"-h:{name}"]
    return names


def stream(seed: int, kind: int, cycle: int = 0) -> np.random.Generator:
    """An independent generator for (seed, consumer, cycle): random access, no shared state."""
    return np.random.default_rng([seed, kind, cycle])


class NoiseSource(ABC):
    @abstractmethod
    def standard_normals(self, cycle: int, n_evaluations: int, n_outputs: int) -> np.ndarray:
        """Standard normals for one cycle (1-based), shape (n_evaluations, n_outputs)."""


class SeededNoise(NoiseSource):
    """Noise from numpy's PCG64, one independent stream per cycle (so a resumed run sees the same)."""

    def __init__(self, seed: int, kind: int = STREAM_NOISE):
        self.seed = int(seed)
        self.kind = kind

    def standard_normals(self, cycle: int, n_evaluations: int, n_outputs: int) -> np.ndarray:
        return stream(self.seed, self.kind, cycle).standard_normal((n_evaluations, n_outputs))


class RecordedNoiseError(BadScenario):
    pass


class RecordedNoise(NoiseSource):
    """Standard normals read from a file in the format of ``reference/noise/*.json``."""

    def __init__(self, path: str | Path, input_names: list[str], output_names: list[str]):
        self.path = Path(path)
        try:
            data = json.loads(self.path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise RecordedNoiseError(f"{self.path}: cannot read recorded noise: {exc}") from exc
        expected = evaluation_names(input_names)
        if data.get("evaluations") != expected:
            raise RecordedNoiseError(
                f"{self.path}: evaluations {data.get('evaluations')} do not match the case's {expected}"
            )
        if data.get("outputs") != output_names:
            raise RecordedNoiseError(
                f"{self.path}: outputs {data.get('outputs')} do not match the case's {output_names}"
            )
        z = np.asarray(data.get("z"), dtype=float)
        if z.ndim != 3 or z.shape[1:] != (len(expected), len(output_names)) or not np.all(np.isfinite(z)):
            raise RecordedNoiseError(
                f"{self.path}: z must be finite, shape (cycles, {len(expected)}, {len(output_names)}); got {z.shape}"
            )
        self.z = z

    @property
    def cycles(self) -> int:
        return self.z.shape[0]

    def standard_normals(self, cycle: int, n_evaluations: int, n_outputs: int) -> np.ndarray:
        if not 1 <= cycle <= self.cycles:
            raise RecordedNoiseError(f"{self.path}: holds noise for cycles 1..{self.cycles}, not {cycle}")
        return self.z[cycle - 1]
