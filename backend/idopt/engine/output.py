"""Writing run results as JSON: finite numbers only, optional removal of wall-clock timings."""

from __future__ import annotations

import json
import math
from pathlib import Path

#: keys whose values are wall-clock measurements (the only non-deterministic part of a result)
TIMING_KEYS = frozenset({"seconds"})


def sanitize(value, drop_timings: bool = False):
    """NaN/inf -> None, numpy scalars -> Python, and timings -> None when ``drop_timings``."""
    if isinstance(value, dict):
        return {k: (None if drop_timings and k in TIMING_KEYS else sanitize(v, drop_timings))
                for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [sanitize(v, drop_timings) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "item"):  # numpy scalar
        return sanitize(value.item(), drop_timings)
    return value


def dumps(result: dict, drop_timings: bool = False) -> str:
    return json.dumps(sanitize(result, drop_timings), indent=1, allow_nan=False) + "\n"


def write_result(path: str | Path, result: dict, drop_timings: bool = False) -> None:
    Path(path).write_text(dumps(result, drop_timings))
