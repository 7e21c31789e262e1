"""Settings of idopt, from ``IDOPT_*`` environment variables and an optional ``.env`` file.

The numerics need only the folders below; the service's settings
(:class:`idopt.api.config.ServiceSettings`) extend these, so one object carries both and a
script never imports the web layer to find its scenarios.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import TypeVar, overload

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

#: the repository, when the package is used from a checkout
REPO_ROOT = Path(__file__).resolve().parents[2]
PREFIX = "IDOPT_"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix=PREFIX, env_file=".env", extra="ignore")

    scenarios_dir: Path = Field(default=REPO_ROOT / "scenarios", description="folder of the named scenarios")
    reference_dir: Path = Field(
        default=REPO_ROOT.parent / "shared" / "reference",
        description="the original code's recorded runs, noise and covariances",
    )


S = TypeVar("S", bound=Settings)


@overload
def get_settings() -> Settings: ...
@overload
def get_settings(kind: type[S]) -> S: ...


def get_settings(kind: type[Settings] = Settings) -> Settings:
    """The settings of this process as ``kind`` (:class:`Settings` or a subclass).

    Read once per value of the ``IDOPT_*`` environment and working directory (the ``.env`` file
    is looked up there), so a changed variable is seen without clearing a cache.
    """
    environment = tuple(sorted((k.upper(), v) for k, v in os.environ.items() if k.upper().startswith(PREFIX)))
    return _read(kind, environment, os.getcwd())


@lru_cache(maxsize=16)
def _read(kind: type[Settings], environment: tuple[tuple[str, str], ...], cwd: str) -> Settings:
    return kind()


__all__ = ["REPO_ROOT", "Settings", "get_settings"]
