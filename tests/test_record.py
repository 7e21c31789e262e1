"""The typed cycle record (engine/record.py): run files round-trip, and the exported JSON Schema
that the page and users rely on is the one the code defines."""

from idopt import Run, parse_scenario
from idopt.controller.policies.jsdr import JsdrDetails
from idopt.engine import schema
from idopt.engine.output import read_result, write_result
from idopt.engine.record import PlantState


def test_a_run_file_reads_back_into_the_same_run(tmp_path):
    sc = parse_scenario(
        {
            "name": "t",
            "case": "subsea",
            "method": "paper",
            "cycles": 3,
            "covariance": {"estimate": {"observations": 40}},
        }
    )
    result = Run(sc, algorithm="jsdr", seed=2).run()
    path = tmp_path / "run.json"
    write_result(path, result)
    back = read_result(path)
    assert back.to_json() == result.to_json()  # NaN and infinite numbers are null in JSON
    first = back.cycles[0]
    assert first.plant_state is PlantState.running and isinstance(first.policy, JsdrDetails)
    assert first.truth is not None and set(first.truth.health) == {"H", "D1", "D2"}
    # infinite constraint bounds are written as null and read back as such
    assert {c.name: c.upper for c in back.constraints}["P_co_min"] is None


def test_the_exported_schemas_are_current():
    """CI fails here when a record field changes without `python -m idopt.engine.schema`."""
    for name, text in schema.schemas().items():
        assert (schema.SCHEMA_DIR / name).read_text() == text, f"run: python -m idopt.engine.schema ({name})"
