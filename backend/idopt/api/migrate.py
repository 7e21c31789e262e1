"""Bring a database to the newest schema with the Alembic migrations of ``migrations/``.

The service does this at every start. A database made before there were migrations (by the
``create_all`` of main 58fcff7 and earlier: the tables, no ``alembic_version``) is recognised by
its tables and columns, stamped with the first revision (which creates exactly that schema) and
upgraded from there. A database that holds some of the tables but not that schema is refused
and left untouched.

The check, the stamp and the upgrade are one transaction that holds the database's write lock
(SQLite: ``BEGIN IMMEDIATE``; PostgreSQL: an advisory lock), so a failed migration changes nothing
and two services starting at once migrate once.
"""

from __future__ import annotations

import logging
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect, text
from sqlalchemy.engine import Connection, Engine

from idopt.errors import IdoptError

log = logging.getLogger(__name__)
MIGRATIONS = Path(__file__).with_name("migrations")
#: the first revision: the schema of the service before migrations
BASELINE = "0001"
#: the tables and columns that schema had (revision 0001 creates exactly these)
PRE_MIGRATION_SCHEMA: dict[str, frozenset[str]] = {
    "scenarios": frozenset({"id", "name", "text", "created_at"}),
    "groups": frozenset({"id", "scenario", "seed", "created_at"}),
    "runs": frozenset(
        {
            "id",
            "scenario",
            "scenario_data",
            "base_dir",
            "algorithm",
            "seed",
            "advisory",
            "status",
            "pace",
            "group_id",
            "horizon",
            "cycles",
            "last_seq",
            "shutdown_cycle",
            "error",
            "created_at",
            "updated_at",
        }
    ),
    "cycles": frozenset({"run_id", "cycle", "record", "state"}),
    "messages": frozenset({"run_id", "seq", "payload"}),
    "alarms": frozenset(
        {
            "id",
            "run_id",
            "engine_id",
            "kind",
            "source",
            "priority",
            "state",
            "active",
            "message",
            "values",
            "raised_cycle",
            "cleared_cycle",
            "acked_by",
            "ack_comment",
            "acked_at",
            "shelved_until",
            "created_at",
            "updated_at",
        }
    ),
    "audit": frozenset(
        {"id", "at", "actor", "role", "action", "alarm_id", "run_id", "from_state", "to_state", "comment"}
    ),
}
#: PostgreSQL advisory lock held while migrating (any constant that other software is unlikely to use)
ADVISORY_LOCK = 0x1D0B7_0001


class SchemaMismatch(IdoptError):
    """A database whose tables are not those of any idopt version; it was left untouched."""


def alembic_config(connection: Connection | None = None) -> Config:
    """The migrations' configuration, to run them on ``connection`` (or on the settings' database)."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.attributes["connection"] = connection
    return config


def head_revision() -> str:
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, "no migrations"
    return head


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Upgrade the database to ``revision`` (stamping one made before migrations first)."""
    with engine.connect() as conn:
        _lock(conn)
        tables = set(inspect(conn).get_table_names())
        if "alembic_version" not in tables and tables & PRE_MIGRATION_SCHEMA.keys():
            _check_pre_migration_schema(conn, tables)
            command.stamp(alembic_config(conn), BASELINE)
            log.info(
                "database %s was made before migrations: stamped with revision %s",
                engine.url.render_as_string(hide_password=True),
                BASELINE,
            )
        before = MigrationContext.configure(conn).get_current_revision()
        command.upgrade(alembic_config(conn), revision)
        after = MigrationContext.configure(conn).get_current_revision()
        conn.commit()
    if after != before:
        log.info(
            "database %s upgraded from revision %s to %s",
            engine.url.render_as_string(hide_password=True),
            before,
            after,
        )


def _lock(conn: Connection) -> None:
    """Begin the migration's transaction holding the database's write lock."""
    if conn.dialect.name == "sqlite":
        conn.exec_driver_sql("BEGIN IMMEDIATE")  # pysqlite would begin only at the first write
    elif conn.dialect.name == "postgresql":
        conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADVISORY_LOCK})


def _check_pre_migration_schema(conn: Connection, tables: set[str]) -> None:
    inspector = inspect(conn)
    missing = sorted(PRE_MIGRATION_SCHEMA.keys() - tables)
    differ = {
        t: sorted({c["name"] for c in inspector.get_columns(t)} ^ cols)
        for t, cols in PRE_MIGRATION_SCHEMA.items()
        if t in tables
    }
    differ = {t: cols for t, cols in differ.items() if cols}
    if missing or differ:
        raise SchemaMismatch(
            f"the database has some of idopt's tables but not the schema of any idopt version "
            f"(missing tables: {missing or 'none'}; columns that differ: {differ or 'none'}); "
            f"it was left unchanged"
        )


__all__ = [
    "BASELINE",
    "PRE_MIGRATION_SCHEMA",
    "SchemaMismatch",
    "alembic_config",
    "current_revision",
    "head_revision",
    "upgrade",
]
