"""Immutable, JSON-ready data records: the base of every record type the package writes."""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict

#: a named vector, e.g. inputs ``{"F1": 8.0}`` or beliefs ``{"M11": 0.1, ...}``
Named = dict[str, float]
#: JSON has no NaN: an undefined number is written as null
Number = float | None


def finite(value: Any) -> Any:
    """NaN and infinities become None, numpy scalars Python numbers, recursively (JSON has neither)."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "item"):  # numpy scalar
        return finite(value.item())
    return value


class Record(BaseModel):
    """Base of every record: immutable, no unknown fields, undefined numbers as JSON null."""

    model_config = ConfigDict(frozen=True, extra="forbid", ser_json_inf_nan="null")

    def to_json(self, **options: Any) -> dict:
        """JSON-ready data (finite numbers or None); ``options`` as pydantic's ``model_dump`` (exclude=...)."""
        return finite(self.model_dump(mode="json", **options))
