"""The same service on PostgreSQL (IDOPT_TEST_POSTGRES_URL, which CI provides): the operator
flow, a restart that keeps every committed cycle and alarm, and the migrations."""

import os
import re
from datetime import UTC, datetime

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import MetaData, Table, UniqueConstraint, create_engine, insert, inspect, select, text

from idopt.api import create_app
from idopt.api.db import Base
from idopt.api.migrate import PRE_MIGRATION_SCHEMA, current_revision, head_revision, upgrade

from .conftest import SUBSEA_QUICK, LocalClient, make_settings, receive_json, upload, wait_for
from .test_migrations import assert_read_back, legacy_copy, read_back, revision_of

URL = os.environ.get("IDOPT_TEST_POSTGRES_URL")
ISO_TIME = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?(Z|[+-]\d\d:\d\d)")


@pytest.fixture
def postgres_url():
    if not URL:
        reason = "IDOPT_TEST_POSTGRES_URL is not set (a PostgreSQL database for this test)"
        if os.environ.get("IDOPT_REQUIRE_POSTGRES") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    clean(URL)  # a clean schema for each test
    return URL


def test_operator_flow_and_restart_on_postgres(tmp_path, postgres_url):
    settings = make_settings(tmp_path, database_url=postgres_url)
    with LocalClient(create_app(settings)) as client:
        upload(client, SUBSEA_QUICK)
        group = client.post(
            "/api/groups", json={"scenario": "subsea_quick", "seed": 1, "as_fast_as_possible": True, "start": True}
        ).json()
        runs = wait_for(
            lambda: (
                (rs := client.get("/api/runs", params={"group_id": group["id"]}).json())
                and all(r["status"] == "finished" for r in rs)
                and rs
            ),
            what="the group's three runs to finish",
        )
        shutdown = next(
            a for a in client.get("/api/alarms", params={"run_id": runs[2]["id"]}).json() if a["kind"] == "shutdown"
        )
        acked = client.post(f"/api/alarms/{shutdown['id']}/acknowledge", json={"operator": "op", "comment": "ok"})
        # the run finished, so its shutdown had returned to normal: acknowledged, it is closed
        assert acked.status_code == 200 and acked.json()["state"] == "normal"
        with client.websocket_connect(f"/ws/runs/{runs[2]['id']}?resume_from=0") as ws:
            receive_json(ws, "the hello")
            seqs = [receive_json(ws, f"message {n} of the backlog")["seq"] for n in range(1, 6)]
        assert seqs == [1, 2, 3, 4, 5]
        before = {r["id"]: client.get(f"/api/runs/{r['id']}/cycles").json() for r in runs}
        alarms = client.get("/api/alarms").json()
    with LocalClient(create_app(settings)) as client:  # a new process's view of the same database
        assert {r["id"]: client.get(f"/api/runs/{r['id']}/cycles").json() for r in runs} == before
        assert client.get("/api/alarms").json() == alarms
        trail = client.get("/api/alarms/audit", params={"alarm_id": shutdown["id"]}).json()
        assert [e["action"] for e in trail] == ["activate", "return_to_normal", "acknowledge"]


def pg_schema(url: str) -> dict:
    """Tables, columns, keys, constraints and indexes, as PostgreSQL reports them."""
    engine = create_engine(url)
    insp = inspect(engine)
    schema = {
        t: {
            "columns": [(c["name"], str(c["type"]), c["nullable"], c.get("default")) for c in insp.get_columns(t)],
            "primary_key": insp.get_pk_constraint(t),
            "foreign_keys": sorted(map(str, insp.get_foreign_keys(t))),
            "unique": sorted(map(str, insp.get_unique_constraints(t))),
            "indexes": sorted(map(str, insp.get_indexes(t))),
        }
        for t in insp.get_table_names()
        if t != "alembic_version"
    }
    engine.dispose()
    return schema


def clean(url: str) -> None:
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    engine.dispose()


def test_migrations_make_the_schema_create_all_made(postgres_url):
    engine = create_engine(postgres_url)
    Base.metadata.create_all(engine)  # what the service did before migrations
    engine.dispose()
    made_by_create_all = pg_schema(postgres_url)
    clean(postgres_url)
    engine = create_engine(postgres_url)
    upgrade(engine)
    assert pg_schema(postgres_url) == made_by_create_all
    with engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    assert current_revision(engine) == head_revision()
    engine.dispose()


def utc(value):
    """Times as instants (PostgreSQL answers in the session's time zone)."""
    if isinstance(value, dict):
        return {k: utc(v) for k, v in value.items()}
    if isinstance(value, list):
        return [utc(v) for v in value]
    if isinstance(value, str) and ISO_TIME.fullmatch(value):
        return datetime.fromisoformat(value.replace("Z", "+00:00")).astimezone(UTC)
    return value


def test_a_database_made_before_migrations_is_stamped_and_read_back(tmp_path, postgres_url):
    """main 58fcff7's create_all on PostgreSQL, holding the runs of tests/api/legacy_db, then today's service."""
    (tmp_path / "old").mkdir()
    old, new = create_engine(f"sqlite:///{legacy_copy(tmp_path / 'old')}"), create_engine(postgres_url)
    # What create_all made then: the old tables with their old columns (later revisions add some).
    legacy = MetaData()
    for name, columns in PRE_MIGRATION_SCHEMA.items():
        model = Base.metadata.tables[name]
        Table(
            name,
            legacy,
            *[c._copy() for c in model.c if c.name in columns],
            *[
                UniqueConstraint(*k.columns.keys(), name=k.name)
                for k in list(model.constraints)
                if isinstance(k, UniqueConstraint) and set(k.columns.keys()) <= columns
            ],
        )
    legacy.create_all(new)
    with old.connect() as src, new.begin() as dst:
        for table in legacy.sorted_tables:
            rows = [
                {k: v.replace(tzinfo=UTC) if isinstance(v, datetime) else v for k, v in row.items()}
                for row in src.execute(select(table)).mappings()
            ]
            if rows:
                dst.execute(insert(table), rows)
            if "id" in table.c:
                dst.execute(
                    text(
                        f"SELECT setval(pg_get_serial_sequence('{table.name}', 'id'), "
                        f"(SELECT max(id) FROM {table.name}))"
                    )
                )
    old.dispose()
    assert "alembic_version" not in inspect(new).get_table_names()
    new.dispose()
    settings = make_settings(tmp_path, database_url=postgres_url)
    with LocalClient(create_app(settings)) as client:
        assert_read_back(read_back(client), normalize=utc)
        created = client.post("/api/runs", json={"scenario": "cstr_fixture", "algorithm": "ecm"})
        assert created.status_code == 201 and created.json()["id"] == 7
    assert revision_of(postgres_url) == head_revision()
