"""Data files that scenarios name (recorded noise, covariance, alpha draws): where they resolve.

Pydantic validators resolve them with the validation context ``{"base_dir", "reference_dir"}``
that the scenario loader passes: ``reference:<rel>`` against the reference folder, other
relative paths against the scenario's own folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field, ValidationInfo

DataFile = Annotated[str | None, Field(description="a file: absolute, relative to the scenario, or 'reference:<path>'")]


def resolve_data_file(value: str | Path | None, info: ValidationInfo) -> str | None:
    """Resolve ``reference:<rel>`` against the reference folder and other relative paths against
    the scenario's folder; the file must exist."""
    if value is None:
        return None
    ctx = info.context or {}
    text = str(value)
    if text.startswith("reference:"):
        base = Path(ctx["reference_dir"])
        path = base / text.removeprefix("reference:")
        if not path.is_file():  # say what is needed: a deployment without the folder is not broken
            missing = f"no folder {base}" if not base.is_dir() else f"{path} not found"
            raise ValueError(f"needs the reference data (the original code's recorded runs): {missing}; mount "
                             f"the reference folder and point IDOPT_REFERENCE_DIR at it "
                             f"(Docker: -v .../shared/reference:/reference:ro)")
    else:
        path = Path(text)
        if not path.is_absolute():
            path = Path(ctx.get("base_dir", ".")) / path
        if not path.is_file():
            raise ValueError(f"file not found: {path}")
    return str(path.resolve())
