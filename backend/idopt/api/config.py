"""Service settings: the package's settings (:mod:`idopt.settings`) and those of the service,
from ``IDOPT_*`` environment variables and an optional ``.env`` file; read with
``idopt.settings.get_settings(ServiceSettings)``."""

from __future__ import annotations

from enum import IntEnum
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator

from idopt.settings import Settings


class Role(IntEnum):
    """Access levels; each includes the ones below it."""

    viewer = 1  # read and stream
    operator = 2  # + acknowledge and shelve alarms, run control
    engineer = 3  # + scenario upload and advisory input


class ServiceSettings(Settings):
    data_dir: Path = Field(default=Path("data"), description="folder of the embedded SQLite database")
    database_url: str | None = Field(default=None, description="SQLAlchemy URL; default SQLite in data_dir")
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    tokens: dict[str, Role] = Field(default_factory=dict,
                                    description='bearer tokens and their roles, JSON: {"token": "operator"}')
    cors_origins: list[str] = Field(default_factory=list, description="allowed browser origins (never '*')")
    max_upload_bytes: int = Field(default=256 * 1024, ge=1024)
    websocket_queue: int = Field(default=512, ge=8, description="messages buffered per client before it is dropped")
    default_pace: float | None = Field(default=2.0, gt=0, description="cycles per second; null = as fast as possible")
    log_json: bool = True
    frontend_dir: Path | None = Field(default=None, description="the page's folder; default frontend/ of the repo")
    plant_server: str | None = Field(default=None, description="serve this scenario's simulated plant over OPC UA "
                                                               "beside the service (idopt serve --plant-server)")
    plant_server_endpoint: str = Field(default="opc.tcp://127.0.0.1:4840/idopt/", pattern=r"^opc\.tcp://\S+$")
    plant_server_seed: int | None = Field(default=None, ge=0, lt=2**63, description="its noise seed; default the "
                                                                                    "scenario's")
    plant_server_settle: float = Field(default=1.0, ge=0, le=3600, description="seconds from a setpoint write to "
                                                                               "the plant's next steady state")
    plant_server_period: float | None = Field(default=10.0, gt=0, le=86400,
                                              description="seconds between steady states without a write (null: "
                                                          "only after writes)")

    @field_validator("tokens", mode="before")
    @classmethod
    def _roles_by_name(cls, v: Any) -> Any:
        if isinstance(v, dict):
            return {k: Role[r] if isinstance(r, str) and r in Role.__members__ else r for k, r in v.items()}
        return v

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
    def url(self) -> str:
        """The database's SQLAlchemy URL."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'idopt.sqlite3').resolve()}"

