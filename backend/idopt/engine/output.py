"""Run files: a :class:`RunResult` as JSON (finite numbers only, timings optionally removed) and back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from idopt.data import finite
from idopt.engine.record import RunResult

#: keys whose values are wall-clock measurements (the only non-deterministic part of a result)
TIMING_KEYS = frozenset({"seconds"})


def sanitize(value: Any, drop_timings: bool = False) -> Any:
    """NaN/inf -> None, numpy scalars -> Python, and timings -> None when ``drop_timings``."""
    value = finite(value)
    if not drop_timings:
        return value

    def drop(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: (None if k in TIMING_KEYS else drop(x)) for k, x in v.items()}
        if isinstance(v, list):
            return [drop(x) for x in v]
        return v

    return drop(value)


def dumps(result: RunResult | dict[str, Any], drop_timings: bool = False) -> str:
    data = result.to_json() if isinstance(result, RunResult) else result
    return json.dumps(sanitize(data, drop_timings), indent=1, allow_nan=False) + "\n"


def write_result(path: str | Path, result: RunResult | dict[str, Any], drop_timings: bool = False) -> None:
    Path(path).write_text(dumps(result, drop_timings))


def read_result(path: str | Path) -> RunResult:
    """A run file written by :func:`write_result` (``idopt run --out``)."""
    return RunResult.model_validate_json(Path(path).read_text())
