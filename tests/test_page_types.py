"""The operator page's type check (issue 14): its JSDoc types come from the exported JSON Schemas
(``docs/schema/cycle.json`` of the cycle record, ``docs/schema/api.json`` of the service's payloads)
through json-schema-to-typescript, and ``tsc --noEmit`` checks every module of ``frontend/``.

The node tools come from the npm registry (``npm ci`` at the repository root, as CI does); without
them the two node checks skip with that reason, and fail where IDOPT_REQUIRE_TYPECHECK=1 (CI).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from idopt.api import page_schema

REPO = Path(__file__).resolve().parents[1]
BIN = REPO / "node_modules" / ".bin"
TYPES = {"cycle.json": "cycle.d.ts", "api.json": "api.d.ts"}


def node_tool(name: str) -> Path:
    tool = BIN / name
    if not tool.is_file() or shutil.which("node") is None:
        reason = f"{tool} (or node) not found: run `npm ci` at the repository root"
        if os.environ.get("IDOPT_REQUIRE_TYPECHECK") == "1":
            pytest.fail(f"{reason} (IDOPT_REQUIRE_TYPECHECK=1)")
        pytest.skip(reason)
    return tool


def test_the_page_schema_is_current():
    assert page_schema.main(["--check"]) == 0, "run: python -m idopt.api.page_schema"


def test_the_page_types_are_generated_from_the_schemas(tmp_path):
    json2ts = node_tool("json2ts")
    for schema, dts in TYPES.items():
        out = tmp_path / dts
        subprocess.run(
            [
                str(json2ts),
                "--no-additionalProperties",
                "--unreachableDefinitions",
                "-i",
                str(REPO / "docs" / "schema" / schema),
                "-o",
                str(out),
            ],
            check=True,
            cwd=REPO,
            timeout=120,
        )
        committed = REPO / "frontend" / "types" / dts
        assert committed.read_text() == out.read_text(), f"{committed} is not current: run `npm run types`"


def test_the_page_type_checks():
    tsc = node_tool("tsc")
    done = subprocess.run(
        [str(tsc), "-p", "frontend/tsconfig.json"], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stdout + done.stderr
    for js in (REPO / "frontend").glob("*.js"):
        assert js.read_text().startswith("// @ts-check"), f"{js.name} lacks // @ts-check"
