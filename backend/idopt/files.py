"""Data files that scenarios name (recorded noise, covariance, alpha draws): where they resolve.

Pydantic validators resolve them with the validation context ``{"base_dir", "reference_dir",
"roots", "confine"}`` that the scenario loader passes: ``reference:<rel>`` against the reference
folder, other relative paths against the scenario's own folder. With ``confine`` (the service's
scenarios), a file must lie in the scenario's folder, one of the ``roots`` (the scenarios
folder) or the reference folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationInfo

DataFile = Annotated[str | None, Field(description="a file: absolute, relative to the scenario, or 'reference:<path>'")]

#: the largest data file (recorded noise, covariance, alpha draws) a scenario may name
MAX_DATA_FILE_BYTES = 16 * 1024 * 1024


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def resolve_data_file(value: str | Path | None, info: ValidationInfo) -> str | None:
    """Resolve ``reference:<rel>`` against the reference folder and other relative paths against
    the scenario's folder. Confined, the file must lie inside the scenario's folder, the
    scenarios folder or the reference folder (after symbolic links are followed; nothing is said
    about files elsewhere, not even whether they exist). It must exist and be at most
    ``MAX_DATA_FILE_BYTES``."""
    if value is None:
        return None
    ctx = info.context or {}
    text = str(value)
    base = Path(ctx["reference_dir"])
    reference = base.resolve()
    if text.startswith("reference:"):
        path = base / text.removeprefix("reference:")
    else:
        path = Path(text)
        if not path.is_absolute():
            path = Path(ctx.get("base_dir", ".")) / path
    roots = [reference, *(Path(p).resolve() for p in (ctx.get("base_dir", "."), *ctx.get("roots", ())))]
    resolved = path.resolve()
    if ctx.get("confine") and not any(_inside(resolved, root) for root in roots):
        raise ValueError(
            "a data file must lie in the scenario's folder, the scenarios folder or the reference "
            "folder ('reference:<path>'); this one is outside them"
        )
    if not resolved.is_file():
        if text.startswith("reference:"):  # say what is needed: a deployment without the folder is not broken
            missing = f"no folder {base}" if not base.is_dir() else f"{path} not found"
            raise ValueError(
                f"needs the reference data (the original code's recorded runs): {missing}; mount "
                f"the reference folder and point IDOPT_REFERENCE_DIR at it "
                f"(Docker: -v .../shared/reference:/reference:ro)"
            )
        raise ValueError(f"file not found: {path}")
    if resolved.stat().st_size > MAX_DATA_FILE_BYTES:
        raise ValueError(f"{path} is larger than {MAX_DATA_FILE_BYTES // (1024 * 1024)} MB")
    return str(resolved)


def reference_name(path: str | Path, reference_dir: str | Path) -> str | None:
    """``reference:<path>`` for an absolute path of a file inside the reference folder (the
    scenarios' own notation, valid wherever ``IDOPT_REFERENCE_DIR`` points); None for any other."""
    if not Path(path).is_absolute():
        return None
    file, reference = Path(path).resolve(), Path(reference_dir).resolve()
    return "reference:" + file.relative_to(reference).as_posix() if _inside(file, reference) else None


def in_reference_notation(data: Any, reference_dir: str | Path) -> Any:
    """``data`` (JSON-ready: dicts, lists, strings) with every absolute path of a file inside the
    reference folder written as :func:`reference_name` names it: a stored run or scenario then names
    its files wherever ``IDOPT_REFERENCE_DIR`` points, not by this machine's paths. Other strings
    are returned as they are."""
    if isinstance(data, dict):
        return {k: in_reference_notation(v, reference_dir) for k, v in data.items()}
    if isinstance(data, list):
        return [in_reference_notation(v, reference_dir) for v in data]
    if isinstance(data, str):
        return reference_name(data, reference_dir) or data
    return data
