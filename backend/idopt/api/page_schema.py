"""The JSON Schema of what the operator page receives from the service besides cycle records
(runs, alarms, audit entries, the console constants), exported for its type check.

    python -m idopt.api.page_schema            # write docs/schema/api.json
    python -m idopt.api.page_schema --check    # exit 1 if the committed file is not current

``frontend/types/api.d.ts`` is generated from it (and ``cycle.d.ts`` from ``cycle.json``) by
json-schema-to-typescript: ``npm run types``; ``tests/test_page_types.py`` checks both are current.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pydantic import BaseModel

from idopt.api import schemas
from idopt.engine.schema import SCHEMA_DIR


class PageTypes(BaseModel):
    """The REST and stream payloads the page reads (one root so that one file holds them all)."""

    run: schemas.RunOut
    group: schemas.GroupOut
    alarm: schemas.AlarmOut
    audit: schemas.AuditOut
    console: schemas.ConsoleOut
    scenario: schemas.ScenarioSummary
    case_info: schemas.CaseInfo


def schema_text() -> str:
    return json.dumps(PageTypes.model_json_schema(mode="serialization"), indent=1, sort_keys=True) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="compare with the committed file instead of writing")
    ap.add_argument("--dir", type=Path, default=SCHEMA_DIR)
    args = ap.parse_args(argv)
    path = args.dir / "api.json"
    if args.check:
        if not path.is_file() or path.read_text() != schema_text():
            print(f"out of date: {path}; run: python -m idopt.api.page_schema", file=sys.stderr)
            return 1
        return 0
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(schema_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
