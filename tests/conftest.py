"""Shared fixtures. Reproduction tests read the original code's recorded runs in place, from
IDOPT_REFERENCE_DIR (default ../shared/reference beside the repository), and skip with the
reason when the folder is absent; CI always has it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

# The tests' runs use interpreted NLP functions unless a test asks for compiled ones
# (tests/test_numerics.py shows both give bitwise the same runs): a fresh CI machine would
# otherwise compile a library for every problem the suite meets, beside the tests.
os.environ.setdefault("IDOPT_COMPILE", "off")

from idopt.scenario import load_scenario, reference_dir

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"


def json_strings(node) -> list[str]:
    """Every string of a JSON document (keys and values), depth first."""
    if isinstance(node, dict):
        return [s for k, v in node.items() for s in (k, *json_strings(v))]
    if isinstance(node, list):
        return [s for v in node for s in json_strings(v)]
    return [node] if isinstance(node, str) else []


def require_reference() -> Path:
    """The reference folder; skip (fail where IDOPT_REQUIRE_REFERENCE=1, as in CI) when absent."""
    path = reference_dir()
    if not (path / "runs").is_dir():
        reason = (
            f"reference runs not found at {path}: set IDOPT_REFERENCE_DIR to the folder "
            f"holding runs/, noise/ and covariance_*.json"
        )
        if os.environ.get("IDOPT_REQUIRE_REFERENCE") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    return path


@pytest.fixture(scope="session")
def reference() -> Path:
    return require_reference()


@pytest.fixture(scope="session")
def reference_run(reference):
    def load(name: str) -> dict:
        return json.loads((reference / "runs" / f"{name}.json").read_text())

    return load


@pytest.fixture(scope="session")
def scenario():
    """Load a shipped scenario by name (as_coded ones need the reference folder)."""

    def load(name: str):
        if "as_coded" in name:
            require_reference()
        return load_scenario(SCENARIOS / f"{name}.yaml")

    return load
