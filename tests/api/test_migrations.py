"""Alembic migrations: the first revision makes exactly the schema the service had before
migrations; a database written then (by main 58fcff7, ``legacy_db/``) is stamped, upgraded and
read back unchanged (its cycle records in the typed layout of revision 0002, every value where
it was); a database that is not idopt's is refused untouched."""

import json
import shutil
import sqlite3
from pathlib import Path

import pytest
import yaml
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from idopt import Run, parse_scenario
from idopt.api import create_app
from idopt.api.db import Base, Database
from idopt.api.migrate import (
    BASELINE,
    PRE_MIGRATION_SCHEMA,
    SchemaMismatch,
    current_revision,
    head_revision,
    upgrade,
)
from idopt.engine import CycleRecord

from .conftest import LocalClient, make_settings, receive_json, wait_for

LEGACY = Path(__file__).with_name("legacy_db")
LEGACY_DB = LEGACY / "idopt-58fcff7.sqlite3"
EXPECTED = json.loads((LEGACY / "expected-58fcff7.json").read_text())


def sqlite_schema(path: Path) -> set[tuple]:
    """Every table and index SQLite holds, with the DDL that made it (but Alembic's own table)."""
    with sqlite3.connect(path) as conn:
        rows = conn.execute("SELECT type, name, tbl_name, sql FROM sqlite_master").fetchall()
    return {r for r in rows if r[2] != "alembic_version"}


def revision_of(url: str) -> str | None:
    engine = create_engine(url)
    try:
        return current_revision(engine)
    finally:
        engine.dispose()


def migrate(url: str, revision: str = "head") -> None:
    engine = create_engine(url)
    try:
        upgrade(engine, revision)
    finally:
        engine.dispose()


#: the tables and columns the revisions after 0001 add (0003_opcua: a run's plant connection, approvals;
#: 0004: named tokens, advisory observations as received, the run audit, the readiness probe)
ADDED_TABLES = {"approvals", "setpoint_audit", "tokens", "observations", "run_audit", "probe"}
CHANGED_TABLES = {"runs"}


def legacy_copy(tmp_path: Path) -> Path:
    """A copy of the database of main 58fcff7 where the service of ``make_settings(tmp_path)`` has it."""
    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(LEGACY_DB, data / "idopt.sqlite3")
    return data / "idopt.sqlite3"


#: run fields added since 58fcff7, left out of a run that has them at their default
ADDED_RUN_FIELDS = {"plant": None}


def as_then(run: dict) -> dict:
    return {k: v for k, v in run.items() if k not in ADDED_RUN_FIELDS or v != ADDED_RUN_FIELDS[k]}


def read_back(client: LocalClient) -> dict:
    """What the service says about the database, in the shape of EXPECTED."""
    runs = [as_then(r) for r in client.get("/api/runs").json()]
    messages = {}
    for r in runs:
        with client.websocket_connect(f"/ws/runs/{r['id']}?resume_from=0") as ws:
            assert receive_json(ws, f"the hello of run {r['id']}")["type"] == "hello"
            messages[str(r["id"])] = [
                receive_json(ws, f"message {n} of run {r['id']}'s backlog") for n in range(1, r["last_seq"] + 1)
            ]
    return {
        "commit": EXPECTED["commit"],
        "runs": runs,
        "run": {str(r["id"]): as_then(client.get(f"/api/runs/{r['id']}").json()) for r in runs},
        "cycles": {str(r["id"]): client.get(f"/api/runs/{r['id']}/cycles").json() for r in runs},
        "messages": messages,
        "alarms": client.get("/api/alarms").json(),
        "audit": client.get("/api/alarms/audit").json(),
        "groups": [{**g, "runs": [as_then(r) for r in g["runs"]]} for g in client.get("/api/groups").json()],
        "scenario": client.get("/api/scenarios/cstr_fixture").json(),
    }


def flat(record: dict) -> dict:
    """A typed record (revision 0002) in the flat layout of 58fcff7: the policy's figures at the
    top, the truth as ``*_true``, the optimum as ``*_optimum`` (``kind`` and the new ``health`` dropped)."""
    out = {k: v for k, v in record.items() if k not in ("policy", "truth", "optimum")}
    out |= {k: v for k, v in (record.get("policy") or {}).items() if k != "kind"}
    truth = record.get("truth") or {}
    out |= {f"{k}_true" if k != "y" else "y_true": v for k, v in truth.items() if k not in ("state", "health")}
    if record.get("optimum"):
        out |= {"u_optimum": record["optimum"]["u"], "phi_optimum": record["optimum"]["phi"]}
    return out


#: what the typed record holds for a field that 58fcff7 did not write (its default)
DEFAULTS = (None, {}, [], 0)


def pytest_close(expected, rel: float = 1e-12):
    """``expected`` with every float wrapped in ``pytest.approx(rel=rel)``, at every depth, so that
    ``==`` compares the structure and every other value exactly and the floats to ``rel``."""
    if isinstance(expected, dict):
        return {k: pytest_close(v, rel) for k, v in expected.items()}
    if isinstance(expected, list):
        return [pytest_close(v, rel) for v in expected]
    if isinstance(expected, float):
        return pytest.approx(expected, rel=rel, abs=1e-300)
    return expected


def same(new, old, added_ok: bool = False) -> bool:
    """Equal, but for fields added since 58fcff7 at their defaults (with ``added_ok``: at any value)."""

    def drop(n, o):
        if isinstance(n, dict) and isinstance(o, dict):
            return {k: drop(v, o.get(k)) for k, v in n.items() if k in o or not (added_ok or v in DEFAULTS)}
        if isinstance(n, list) and isinstance(o, list) and len(n) == len(o):
            return [drop(x, y) for x, y in zip(n, o, strict=True)]
        return n

    return drop(new, old) == old


def closed_at_start(alarms: list[dict], audit: list[dict], expected: dict) -> None:
    """The alarms and audit trail of 58fcff7 as the service has them after its first start: the
    active alarms of ended runs returned to normal (issue 17), by id, each change audited."""
    ended = {r["id"] for r in expected["runs"] if r["status"] in ("finished", "stopped", "failed")}
    closing = [a for a in audit[len(expected["audit"]) :] if a["action"] == "return_to_normal"]
    assert audit[: len(expected["audit"])] == expected["audit"]
    assert len(closing) == len(audit) - len(expected["audit"])
    assert {a["alarm_id"] for a in closing} == {
        a["id"] for a in expected["alarms"] if a["active"] and a["run_id"] in ended
    }
    changed = {a["alarm_id"]: a["to_state"] for a in closing}
    unchanged = ("active", "state", "cleared_cycle", "updated_at")
    for old, new in zip(
        sorted(expected["alarms"], key=lambda a: a["id"]), sorted(alarms, key=lambda a: a["id"]), strict=True
    ):
        assert {k: v for k, v in new.items() if k not in unchanged} == {
            k: v for k, v in old.items() if k not in unchanged
        }
        if old["id"] in changed:
            assert not new["active"] and new["state"] == changed[old["id"]]
        else:
            assert new == old


def assert_read_back(got: dict, normalize=lambda value: value) -> None:
    """The service's answers equal those of 58fcff7, with every record in the typed layout;
    ``normalize`` is applied to both first (e.g. times as instants)."""
    got, expected = normalize(got), normalize(EXPECTED)
    closed_at_start(got["alarms"], got["audit"], expected)  # but for the alarms ended runs had left active
    skip = ("cycles", "messages", "scenario", "alarms", "audit")
    assert {k: v for k, v in got.items() if k not in skip} == {k: v for k, v in expected.items() if k not in skip}
    # the resolved scenario is computed when read: fields added since 58fcff7 appear, the old ones are unchanged
    assert {k: v for k, v in got["scenario"].items() if k != "resolved"} == {
        k: v for k, v in expected["scenario"].items() if k != "resolved"
    }
    assert same(got["scenario"]["resolved"], expected["scenario"]["resolved"], added_ok=True)
    assert got["cycles"].keys() == expected["cycles"].keys()
    for run_id, records in got["cycles"].items():
        for record in records:
            CycleRecord.model_validate(record)  # what the engine and the page read
        assert len(records) == len(expected["cycles"][run_id])
        assert all(same(flat(r), old) for r, old in zip(records, expected["cycles"][run_id], strict=True))
    assert got["messages"].keys() == expected["messages"].keys()
    for run_id, messages in got["messages"].items():
        old = expected["messages"][run_id]
        assert [m["seq"] for m in messages] == [m["seq"] for m in old]
        for new, before in zip(messages, old, strict=True):
            if before["type"] == "cycle":
                assert same({**new, "data": flat(new["data"])}, before)
            else:
                assert new == before


def test_the_first_revision_makes_the_schema_of_main(tmp_path):
    legacy = sqlite_schema(legacy_copy(tmp_path))  # the file is never opened in place (WAL files)
    assert "alembic_version" not in {r[1] for r in legacy}  # made by create_all
    fresh = tmp_path / "fresh.sqlite3"
    migrate(f"sqlite:///{fresh}", BASELINE)
    assert sqlite_schema(fresh) == legacy  # the same DDL, constraint by constraint
    engine = create_engine(f"sqlite:///{fresh}")
    with engine.connect() as conn:
        columns = {t: frozenset(c["name"] for c in inspect(conn).get_columns(t)) for t in PRE_MIGRATION_SCHEMA}
    engine.dispose()
    assert columns == PRE_MIGRATION_SCHEMA
    migrate(f"sqlite:///{fresh}")
    engine = create_engine(f"sqlite:///{fresh}")
    with engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []  # models = migrations
    engine.dispose()
    assert revision_of(f"sqlite:///{fresh}") == head_revision()


def test_a_database_of_main_58fcff7_is_upgraded_and_read_back(tmp_path):
    path = legacy_copy(tmp_path)
    before = sqlite_schema(path)
    with LocalClient(create_app(make_settings(tmp_path))) as client:
        assert_read_back(read_back(client))
    assert revision_of(f"sqlite:///{path}") == head_revision()
    after = sqlite_schema(path)  # stamped and upgraded, not rebuilt: only the later revisions' changes
    assert {r[1] for r in before - after} <= CHANGED_TABLES
    assert {r[2] for r in after - before} == CHANGED_TABLES | ADDED_TABLES
    with LocalClient(create_app(make_settings(tmp_path))) as client:  # and a second start changes nothing
        assert_read_back(read_back(client))


def test_the_paused_run_of_main_resumes_on_its_trajectory(tmp_path, monkeypatch):
    # 58fcff7 solved with what is now the reference numerics profile; resumed with the fast one,
    # the run would continue within 1e-6 of its inputs (tests/test_numerics.py), not bitwise.
    monkeypatch.setenv("IDOPT_NUMERICS", "reference")
    legacy_copy(tmp_path)
    paused = EXPECTED["run"]["2"]
    assert (paused["status"], paused["cycles"]) == ("paused", 3)
    with LocalClient(create_app(make_settings(tmp_path))) as client:
        assert client.post("/api/runs/2/resume").status_code == 200
        wait_for(lambda: client.get("/api/runs/2").json()["status"] == "finished")
        cycles = client.get("/api/runs/2/cycles").json()
        created = client.post("/api/runs", json={"scenario": "cstr_fixture", "algorithm": "ecm"})
        assert created.status_code == 201 and created.json()["id"] == 7  # the old ids are kept
    assert all(same(flat(c), old) for c, old in zip(cycles[:3], EXPECTED["cycles"]["2"], strict=True))
    scenario = parse_scenario(yaml.safe_load(EXPECTED["scenario"]["text"]))
    uninterrupted = [c.to_json() for c in Run(scenario, algorithm="baseline", seed=5).run().cycles]

    def strip(record, leave=("seconds",)):
        """Without the wall-clock seconds (and the other fields ``leave`` names), at every depth."""
        if isinstance(record, dict):
            return {k: strip(v, leave) for k, v in record.items() if k not in leave}
        return [strip(v, leave) for v in record] if isinstance(record, list) else record

    assert len(cycles) == len(uninterrupted)
    # the cycles 58fcff7 stored hold what it wrote (no blend weights, IPOPT outcomes, information, no
    # monitor-only flag of the baseline's belief, no production at the optimum) ...
    # (alarm events aside: 58fcff7's alarm tracker had no delays; its stored state resumes into today's
    # rules, which an uninterrupted run applies from cycle 1)
    not_then = ("seconds", "health", "nlp", "iterations", "information", "alarms", "belief_monitor_only", "production")
    # Those cycles were computed on another machine: its floating-point kernels may differ from this
    # one's in the last bit (seen: 0.07429785943346968 against ...67), so floats agree to 1e-12.
    assert [strip(c, not_then) for c in cycles[:3]] == pytest_close([strip(u, not_then) for u in uninterrupted[:3]])
    # ... and the run went on as if uninterrupted
    assert [strip(c, ("seconds", "alarms")) for c in cycles[3:]] == pytest_close(
        [strip(c, ("seconds", "alarms")) for c in uninterrupted[3:]]
    )


def test_a_database_that_is_not_idopts_is_refused_untouched(tmp_path):
    path = tmp_path / "other.sqlite3"
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE runs (id INTEGER PRIMARY KEY, owner TEXT)")
        conn.execute("INSERT INTO runs VALUES (1, 'someone else')")
    before = sqlite_schema(path)
    with pytest.raises(SchemaMismatch, match="missing tables"):
        Database(f"sqlite:///{path}")
    assert sqlite_schema(path) == before
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT * FROM runs").fetchall() == [(1, "someone else")]


def test_a_database_missing_a_column_is_refused(tmp_path):
    path = legacy_copy(tmp_path)
    with sqlite3.connect(path) as conn:
        conn.execute("ALTER TABLE alarms DROP COLUMN ack_comment")
    with pytest.raises(SchemaMismatch, match="ack_comment"):
        migrate(f"sqlite:///{path}")
    assert "alembic_version" not in {r[1] for r in sqlite_schema(path)}
