"""Persistence through SQLAlchemy: SQLite (WAL) by default, any SQLAlchemy URL (PostgreSQL) alike.

Every cycle record, stream message, alarm and audit entry is committed before it is broadcast.
The tables are made and changed by the Alembic migrations (:mod:`idopt.api.migrate`); a change
to a model here needs a migration beside it (``tests/api/test_migrations.py`` checks they agree).
"""

from __future__ import annotations

import threading
from datetime import UTC, datetime
from enum import StrEnum
from typing import Any, ClassVar, Generic, TypeVar

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    create_engine,
    event,
)
from sqlalchemy.engine import Dialect, Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, Mapper, mapped_column, sessionmaker

from idopt.api.migrate import upgrade
from idopt.api.states import AlarmState, ApprovalStatus, Priority, RunStatus

E = TypeVar("E", bound=StrEnum)


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    type_annotation_map: ClassVar = {dict: JSON, list: JSON}


class EnumText(TypeDecorator[E], Generic[E]):
    """A string enum stored as its value in a plain VARCHAR (no database enum type, no CHECK), so
    the column is what it was when it held bare strings."""

    impl = String
    cache_ok = True

    def __init__(self, enum: type[E], length: int) -> None:
        super().__init__(length)
        self.enum, self.length = enum, length

    def process_bind_param(self, value: E | str | None, dialect: Dialect) -> str | None:
        return None if value is None else self.enum(value).value

    def process_result_value(self, value: str | None, dialect: Dialect) -> E | None:
        return None if value is None else self.enum(value)


class ScenarioRow(Base):
    """An uploaded scenario (the built-in ones live in the scenarios folder)."""

    __tablename__ = "scenarios"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    text: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class GroupRow(Base):
    __tablename__ = "groups"
    id: Mapped[int] = mapped_column(primary_key=True)
    scenario: Mapped[str] = mapped_column(String(100))
    seed: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class RunRow(Base):
    __tablename__ = "runs"
    id: Mapped[int] = mapped_column(primary_key=True)
    scenario: Mapped[str] = mapped_column(String(100))
    scenario_data: Mapped[dict] = mapped_column(JSON)  # the scenario as submitted (presets re-applied on load)
    base_dir: Mapped[str] = mapped_column(Text)
    algorithm: Mapped[str] = mapped_column(String(20))
    seed: Mapped[int] = mapped_column(Integer)
    advisory: Mapped[bool] = mapped_column(Boolean, default=False)
    status: Mapped[RunStatus] = mapped_column(EnumText(RunStatus, 20), default=RunStatus.created)
    pace: Mapped[float | None] = mapped_column(Float, nullable=True)
    group_id: Mapped[int | None] = mapped_column(ForeignKey("groups.id"), nullable=True)
    horizon: Mapped[int] = mapped_column(Integer)
    cycles: Mapped[int] = mapped_column(Integer, default=0)
    last_seq: Mapped[int] = mapped_column(Integer, default=0)
    shutdown_cycle: Mapped[int | None] = mapped_column(Integer, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow)
    #: where the plant is (``{"opcua": {...}}``, :class:`idopt.plant.opcua.PlantConnection`); None: simulated
    plant: Mapped[dict | None] = mapped_column(JSON, nullable=True)


class CycleRow(Base):
    __tablename__ = "cycles"
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    cycle: Mapped[int] = mapped_column(Integer, primary_key=True)
    record: Mapped[dict] = mapped_column(JSON)
    state: Mapped[dict] = mapped_column(JSON)  # the engine state after this cycle (resume point)


class MessageRow(Base):
    """Every stream message of a run, by its sequence number (for ``resume_from``)."""

    __tablename__ = "messages"
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, primary_key=True)
    payload: Mapped[dict] = mapped_column(JSON)


class AlarmRow(Base):
    __tablename__ = "alarms"
    __table_args__ = (UniqueConstraint("run_id", "engine_id"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    engine_id: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(40))
    source: Mapped[str] = mapped_column(String(100), default="")
    priority: Mapped[Priority] = mapped_column(EnumText(Priority, 20))
    state: Mapped[AlarmState] = mapped_column(EnumText(AlarmState, 30))
    active: Mapped[bool] = mapped_column(Boolean, default=True)  # the condition is present
    message: Mapped[str] = mapped_column(Text)
    values: Mapped[dict] = mapped_column(JSON, default=dict)
    raised_cycle: Mapped[int] = mapped_column(Integer)
    cleared_cycle: Mapped[int | None] = mapped_column(Integer, nullable=True)
    acked_by: Mapped[str | None] = mapped_column(String(100), nullable=True)
    ack_comment: Mapped[str | None] = mapped_column(Text, nullable=True)
    acked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    shelved_until: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow)


class AuditRow(Base):
    """Append-only trail of every alarm transition: who did what, when. Its id orders the alarm stream."""

    __tablename__ = "audit"
    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    actor: Mapped[str] = mapped_column(String(100))
    role: Mapped[str] = mapped_column(String(20))
    action: Mapped[str] = mapped_column(String(30))
    alarm_id: Mapped[int] = mapped_column(ForeignKey("alarms.id"))
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    from_state: Mapped[AlarmState | None] = mapped_column(EnumText(AlarmState, 30), nullable=True)
    to_state: Mapped[AlarmState] = mapped_column(EnumText(AlarmState, 30))
    comment: Mapped[str | None] = mapped_column(Text, nullable=True)


class RunAuditRow(Base):
    """Append-only trail of what people did to runs (control actions, retracted observations): who, when."""

    __tablename__ = "run_audit"
    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    actor: Mapped[str] = mapped_column(String(100))
    role: Mapped[str] = mapped_column(String(20))
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    action: Mapped[str] = mapped_column(String(30))
    cycle: Mapped[int | None] = mapped_column(Integer, nullable=True)
    comment: Mapped[str | None] = mapped_column(Text, nullable=True)


class ObservationRow(Base):
    """An advisory run's observation as the external plant sent it (kept to re-run the estimate
    after a retraction); a retracted one stays, marked."""

    __tablename__ = "observations"
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    cycle: Mapped[int] = mapped_column(Integer, primary_key=True)
    body: Mapped[dict] = mapped_column(JSON)
    received_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    retracted_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    retracted_by: Mapped[str | None] = mapped_column(String(100), nullable=True)
    retraction_comment: Mapped[str | None] = mapped_column(Text, nullable=True)


class TokenRow(Base):
    """A named bearer token (``idopt token create``); only its SHA-256 is stored."""

    __tablename__ = "tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    role: Mapped[str] = mapped_column(String(20))
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class ProbeRow(Base):
    """One row that readiness rewrites: proof that the database takes writes."""

    __tablename__ = "probe"
    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


@event.listens_for(RunAuditRow, "before_update")
@event.listens_for(AuditRow, "before_update")
def _audit_is_append_only(mapper: Mapper[Any], connection: Any, target: Any) -> None:
    raise RuntimeError("the audit trail is append-only")


class ApprovalRow(Base):
    """A recommended setpoint change of a supervised run: the recommendation, the setpoints when it
    was proposed, what the limits allow (what is written on approval), and its decision."""

    __tablename__ = "approvals"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    cycle: Mapped[int] = mapped_column(Integer)  # the cycle whose recommendation it is
    status: Mapped[ApprovalStatus] = mapped_column(EnumText(ApprovalStatus, 20), default=ApprovalStatus.pending)
    recommended: Mapped[dict] = mapped_column(JSON)  # {input: value}, the engine's u_next
    current: Mapped[dict] = mapped_column(JSON)  # {input: value}, the setpoints when proposed
    proposed: Mapped[dict] = mapped_column(JSON)  # {input: value} within the limits: what an approval writes
    limited_by: Mapped[dict] = mapped_column(JSON, default=dict)  # {input: why it differs from the recommendation}
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    decided_by: Mapped[str | None] = mapped_column(String(100), nullable=True)
    decided_role: Mapped[str | None] = mapped_column(String(20), nullable=True)
    decided_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    comment: Mapped[str | None] = mapped_column(Text, nullable=True)
    written: Mapped[dict | None] = mapped_column(JSON, nullable=True)  # {input: value} as written
    written_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    message: Mapped[str | None] = mapped_column(Text, nullable=True)  # why a write failed or it expired


class SetpointAuditRow(Base):
    """Append-only trail of every proposal, decision and setpoint write: who, what, when."""

    __tablename__ = "setpoint_audit"
    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"))
    approval_id: Mapped[int] = mapped_column(ForeignKey("approvals.id"))
    cycle: Mapped[int] = mapped_column(Integer)
    action: Mapped[str] = mapped_column(String(20))  # proposed, approved, rejected, written, write_failed, expired
    actor: Mapped[str] = mapped_column(String(100))
    role: Mapped[str] = mapped_column(String(20))
    values: Mapped[dict] = mapped_column(JSON, default=dict)
    comment: Mapped[str | None] = mapped_column(Text, nullable=True)


@event.listens_for(SetpointAuditRow, "before_update")
def _setpoint_audit_is_append_only(mapper: Mapper[SetpointAuditRow], connection: Any, target: SetpointAuditRow) -> None:
    raise RuntimeError("the setpoint audit trail is append-only")


class Database:
    """Engine, sessions and (for SQLite) a single-writer lock so threads never hit 'database is locked'.

    ``migrate``: bring the database to the newest schema first (what the service does at start).
    """

    def __init__(self, url: str, migrate: bool = True) -> None:
        self.url = url
        self.sqlite = url.startswith("sqlite")
        kwargs: dict[str, Any] = {"connect_args": {"check_same_thread": False, "timeout": 30}} if self.sqlite else {}
        self.engine: Engine = create_engine(url, **kwargs)
        if self.sqlite:
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self.sessions = sessionmaker(self.engine, expire_on_commit=False)
        self.write_lock = threading.RLock()
        if migrate:
            try:
                upgrade(self.engine)
            except BaseException:
                self.engine.dispose()
                raise

    def ping(self) -> bool:
        with self.engine.connect() as conn:
            return conn.exec_driver_sql("SELECT 1").scalar() == 1

    def dispose(self) -> None:
        self.engine.dispose()


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cur = dbapi_connection.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=FULL")  # a commit survives a killed process and power loss
    cur.execute("PRAGMA foreign_keys=ON")
    cur.close()
