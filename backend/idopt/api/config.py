"""Service settings: the package's settings (:mod:`idopt.settings`) and those of the service,
from ``IDOPT_*`` environment variables and an optional ``.env`` file; read with
``idopt.settings.get_settings(ServiceSettings)``."""

from __future__ import annotations

import os
from enum import IntEnum
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, field_validator, model_validator

from idopt.settings import Settings


class Role(IntEnum):
    """Access levels; each includes the ones below it."""

    viewer = 1  # read and stream
    operator = 2  # + acknowledge and shelve alarms, run control
    engineer = 3  # + scenario upload and advisory input


#: the shortest bearer token accepted (``idopt token create`` makes 43-character ones)
MIN_TOKEN_LENGTH = 20
#: the slowest pace of a run, cycles per second (one cycle in about 17 minutes)
MIN_PACE = 1e-3
MAX_PACE = 1000.0


class TokenSpec(BaseModel):
    """A token of ``IDOPT_TOKENS``: the identity it stands for, and its role."""

    name: str = Field(min_length=1, max_length=100)
    role: Role


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class ServiceSettings(Settings):
    data_dir: Path = Field(default=Path("data"), description="folder of the embedded SQLite database")
    certificate_dir: Path | None = Field(
        default=None,
        description="the only folder whose files a run's OPC UA security may name (certificates, "
        "keys); default: <data_dir>/pki",
    )
    database_url: str | None = Field(default=None, description="SQLAlchemy URL; default SQLite in data_dir")
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    tokens: dict[str, TokenSpec] = Field(
        default_factory=dict,
        description='bearer tokens, JSON: {"<token>": {"name": "alice", "role": "operator"}} '
        '(or {"<token>": "operator"}: named by the role); see also idopt token',
    )
    cors_origins: list[str] = Field(default_factory=list, description="allowed browser origins (never '*')")
    allowed_hosts: list[str] = Field(
        default_factory=list, description="host names answered without tokens besides the loopback ones"
    )
    max_upload_bytes: int = Field(default=256 * 1024, ge=1024, le=16 * 1024 * 1024)
    max_body_bytes: int = Field(
        default=1024 * 1024, ge=1024, le=64 * 1024 * 1024, description="largest request body (JSON) of any route"
    )
    websocket_queue: int = Field(
        default=512, ge=8, le=100_000, description="messages buffered per client before it is dropped"
    )
    websocket_send_timeout: float = Field(
        default=10.0, gt=0, le=300, description="seconds a send to a client may wait before it is closed (4008)"
    )
    websocket_send_buffer: int = Field(
        default=256 * 1024,
        ge=4096,
        le=16 * 1024 * 1024,
        description="bytes the kernel and the server each buffer per websocket",
    )
    websocket_close_grace: float = Field(
        default=2.0, gt=0, le=60, description="seconds a closing websocket has to take what was sent"
    )
    websocket_auth_timeout: float = Field(
        default=10.0, gt=0, le=300, description="seconds a websocket has to send its token"
    )
    default_pace: float | None = Field(
        default=2.0, ge=MIN_PACE, le=MAX_PACE, description="cycles per second; null = as fast as possible"
    )
    workers: Literal["process", "thread"] = Field(
        default="process", description="where runs step: a pool of processes, or threads"
    )
    worker_processes: int | None = Field(
        default=None, ge=1, le=64, description="processes of the pool; default one per core"
    )
    worker_niceness: int = Field(
        default=10,
        ge=0,
        le=19,
        description="niceness the pool's processes add to their own (os.nice): the cycles take the CPU "
        "the service's event loop and commits leave, so they cannot delay a request",
    )
    storage_retry_seconds: float = Field(
        default=2.0, gt=0, le=300, description="seconds between retries of a commit that failed"
    )
    log_json: bool = True
    frontend_dir: Path | None = Field(default=None, description="the page's folder; default frontend/ of the repo")
    plant_server: str | None = Field(
        default=None,
        description="serve this scenario's simulated plant over OPC UA beside the service (idopt serve --plant-server)",
    )
    plant_server_endpoint: str = Field(default="opc.tcp://127.0.0.1:4840/idopt/", pattern=r"^opc\.tcp://\S+$")
    plant_server_seed: int | None = Field(
        default=None, ge=0, lt=2**63, description="its noise seed; default the scenario's"
    )
    plant_server_settle: float = Field(
        default=1.0, ge=0, le=3600, description="seconds from a setpoint write to the plant's next steady state"
    )
    plant_server_period: float | None = Field(
        default=10.0,
        gt=0,
        le=86400,
        description="seconds between steady states without a write (null: only after writes)",
    )

    @field_validator("tokens", mode="before")
    @classmethod
    def _roles_by_name(cls, v: Any) -> Any:
        def spec(r: Any) -> Any:
            if isinstance(r, str) and r in Role.__members__:
                return {"name": r, "role": Role[r]}
            if isinstance(r, Role):
                return {"name": r.name, "role": r}
            if isinstance(r, dict) and isinstance(r.get("role"), str) and r["role"] in Role.__members__:
                return {**r, "role": Role[r["role"]]}
            return r

        return {k: spec(r) for k, r in v.items()} if isinstance(v, dict) else v

    @field_validator("tokens")
    @classmethod
    def _long_enough(cls, v: dict[str, TokenSpec]) -> dict[str, TokenSpec]:
        short = [spec.name for token, spec in v.items() if len(token) < MIN_TOKEN_LENGTH]
        if short:
            raise ValueError(
                f"tokens must be at least {MIN_TOKEN_LENGTH} characters (those of {', '.join(short)} "
                f"are shorter); idopt token create makes long random ones"
            )
        return v

    @model_validator(mode="after")
    def _pool_size(self) -> ServiceSettings:
        if self.worker_processes is None:
            self.worker_processes = cores()
        return self

    @field_validator("default_pace", "plant_server_period", mode="before")
    @classmethod
    def _null_pace(cls, v: Any) -> Any:
        return None if isinstance(v, str) and v.strip().lower() in ("", "null", "none") else v

    @field_validator("cors_origins")
    @classmethod
    def _no_wildcard(cls, v: list[str]) -> list[str]:
        if any("*" in origin for origin in v):
            raise ValueError("wildcard CORS origins are not allowed; list the origins")
        return v

    @property
    def pki_dir(self) -> Path:
        """Where a run's OPC UA certificates and keys must lie."""
        return self.certificate_dir if self.certificate_dir is not None else self.data_dir / "pki"

    @property
    def url(self) -> str:
        """The database's SQLAlchemy URL."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'idopt.sqlite3').resolve()}"
