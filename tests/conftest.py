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


def assert_same_metrics(live: dict, scored: dict, where: str) -> None:
    """Every metric of ``live`` (a run's, as a study computes them) is in ``scored`` to 1e-12, a NaN
    as NaN or None (JSON's spelling of it); timings are left out."""
    import math

    from idopt.study.metrics import TIMING_METRICS

    for name, value in live.items():
        if name in TIMING_METRICS:
            continue
        assert name in scored, f"{where}: {name} is missing"
        again = scored[name]
        same = (again is None or math.isnan(again)) if math.isnan(value) else again == pytest.approx(value, rel=1e-12)
        assert same, f"{where}: {name} is {value} live and {again} re-scored"


def assert_rescores(path: Path, result) -> None:
    """The run file at ``path`` re-scores (``idopt score``: metrics from the file alone) to the
    metrics of the live ``result`` it was written from."""
    from idopt.engine.output import read_result
    from idopt.engine.record import RunResult
    from idopt.study.metrics import run_metrics

    live = run_metrics(result if isinstance(result, RunResult) else RunResult.model_validate(result))
    assert_same_metrics(live, run_metrics(read_result(path)), str(path))


@pytest.fixture(autouse=True)
def _every_run_file_rescores(monkeypatch):
    """Issue 19: every run file a test writes (``idopt run --out``) is re-scored from the file as it
    is written, and must give the live run's metrics; the test that wrote it fails otherwise."""
    import idopt.cli
    from idopt.engine import output

    def write_and_rescore(path, result, drop_timings: bool = False) -> None:
        output.write_result(path, result, drop_timings)
        assert_rescores(Path(path), result)
        RESCORED.append(Path(path))

    monkeypatch.setattr(idopt.cli, "write_result", write_and_rescore)


#: run files re-scored by _every_run_file_rescores in this session (tests/test_cli.py reads it)
RESCORED: list[Path] = []
