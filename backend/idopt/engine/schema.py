"""The JSON Schemas of the run file and of one cycle record, exported for the page and for users.

python -m idopt.engine.schema            # write docs/schema/{cycle,run}.json
python -m idopt.engine.schema --check    # exit 1 if the committed files are not current
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pydantic import BaseModel

from idopt.engine.record import CycleRecord, RunResult

SCHEMA_DIR = Path(__file__).resolve().parents[3] / "docs" / "schema"
MODELS: dict[str, type[BaseModel]] = {"cycle.json": CycleRecord, "run.json": RunResult}


def schemas() -> dict[str, str]:
    """File name -> JSON text of each schema (serialization mode: what the files and the API hold)."""
    return {
        name: json.dumps(model.model_json_schema(mode="serialization"), indent=1, sort_keys=True) + "\n"
        for name, model in MODELS.items()
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="compare with the committed files instead of writing")
    ap.add_argument("--dir", type=Path, default=SCHEMA_DIR)
    args = ap.parse_args(argv)
    stale = []
    for name, text in schemas().items():
        path = args.dir / name
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(str(path))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if stale:
        print(f"out of date: {', '.join(stale)}; run: python -m idopt.engine.schema", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
