"""Alembic's environment for the service database.

:func:`idopt.api.migrate.upgrade` passes the connection to migrate (in its transaction); the
``alembic`` command (configured in pyproject.toml) migrates the database of the settings.
"""

from __future__ import annotations

from typing import Any, Literal

from alembic import context
from alembic.autogenerate.api import AutogenContext
from sqlalchemy.engine import Connection

from idopt.api.config import ServiceSettings
from idopt.api.db import Base, Database, EnumText
from idopt.settings import get_settings


def render_item(kind: str, obj: Any, autogen: AutogenContext) -> str | Literal[False]:
    """Migrations name plain types: an enum column is the VARCHAR it is stored in."""
    if kind == "type" and isinstance(obj, EnumText):
        return f"sa.String(length={obj.length})"
    return False


def run(connection: Connection) -> None:
    # SQLite cannot alter most of a table in place: later migrations rebuild it ("batch" mode).
    context.configure(
        connection=connection,
        target_metadata=Base.metadata,
        render_item=render_item,
        render_as_batch=connection.dialect.name == "sqlite",
    )
    with context.begin_transaction():
        context.run_migrations()


def run_offline() -> None:
    context.configure(
        url=get_settings(ServiceSettings).url,
        target_metadata=Base.metadata,
        literal_binds=True,
        render_item=render_item,
    )
    with context.begin_transaction():
        context.run_migrations()


if context.is_offline_mode():
    run_offline()
elif (given := context.config.attributes.get("connection")) is not None:
    run(given)
else:
    settings = get_settings(ServiceSettings)
    if settings.database_url is None:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    db = Database(settings.url, migrate=False)
    with db.engine.connect() as conn:
        run(conn)
        conn.commit()
    db.dispose()
