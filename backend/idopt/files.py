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


def in_reference_notation(data: Any, reference_dir: str | Path) -> Any:
    """``data`` (JSON-ready: dicts, lists, strings) with every absolute path of a file inside the
    reference folder written ``reference:<path>``, the scenarios' own notation: a stored run or
    scenario then names its files wherever ``IDOPT_REFERENCE_DIR`` points, not by this machine's
    paths. Other strings are returned as they are."""
    reference = Path(reference_dir).resolve()

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        if isinstance(node, str) and Path(node).is_absolute() and _inside(Path(node).resolve(), reference):
            return "reference:" + Path(node).resolve().relative_to(reference).as_posix()
        return node

    return walk(data)
