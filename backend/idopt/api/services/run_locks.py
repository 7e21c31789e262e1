"""One stepper per run on a shared PostgreSQL database: a session advisory lock per run.

Several servers may share one PostgreSQL database (SQLite has one writer per file anyway,
:mod:`idopt.api.storage`). A server steps a run, or takes an observation of an advisory run,
only while it holds that run's advisory lock, on a connection of its own (outside the pool, so
that stepping runs never starve the requests); the lock goes with the connection, so a server
that dies drops the locks of its runs. A server starting up pauses only the "running" runs
whose lock nobody holds: the others are being stepped by a live server. Before each commit of a
cycle the stepping server checks that its lock's connection is still alive (:meth:`RunLocks.ensure`):
a connection that died took the lock with it, and another server may have taken the run since.
"""

from __future__ import annotations

import contextlib
import logging
import threading

from sqlalchemy import create_engine, text
from sqlalchemy.engine import Connection, Engine
from sqlalchemy.pool import NullPool

from idopt.errors import Conflict

log = logging.getLogger(__name__)

#: the high 32 bits of every run lock's key (the migration lock of idopt.api.migrate is another)
NAMESPACE = 0x1D0B7


def lock_key(run_id: int) -> int:
    return (NAMESPACE << 32) | (run_id & 0xFFFFFFFF)


class RunBusy(Conflict):
    """The run is stepped by another server on this database."""


class RunLocks:
    """Advisory locks of the runs this server steps; no-ops unless the database is PostgreSQL."""

    def __init__(self, url: str | None) -> None:
        self.engine: Engine | None = None
        if url is not None and url.startswith("postgresql"):
            self.engine = create_engine(url, poolclass=NullPool)
        self._held: dict[int, Connection] = {}
        self._lock = threading.Lock()

    def acquire(self, run_id: int) -> None:
        """Hold the run's lock; :class:`RunBusy` if another server holds it."""
        if self.engine is None:
            return
        with self._lock:
            if run_id in self._held:
                return
            conn = self.engine.connect()
            try:
                got = conn.execute(text("SELECT pg_try_advisory_lock(:key)"), {"key": lock_key(run_id)}).scalar()
                conn.commit()
            except BaseException:
                conn.close()
                raise
            if not got:
                conn.close()
                raise RunBusy(f"run {run_id} is being stepped by another server on this database")
            self._held[run_id] = conn

    def release(self, run_id: int) -> None:
        with self._lock:
            conn = self._held.pop(run_id, None)
        if conn is not None:
            try:
                conn.execute(text("SELECT pg_advisory_unlock(:key)"), {"key": lock_key(run_id)})
                conn.commit()
            except Exception:  # the connection died, and the lock went with it
                log.warning("run %d: its advisory lock's connection was lost before the release", run_id)
            finally:
                with contextlib.suppress(Exception):
                    conn.close()

    def ensure(self, run_id: int) -> bool:
        """Make sure this server still holds the run's lock (before it commits a cycle of the run).

        The lock goes with its connection, which can die (PostgreSQL restarted, a network fault,
        ``pg_terminate_backend``): then the lock is taken again. True when it had been lost and was
        taken again (another server may have stepped the run meanwhile), False when it was held all
        along; :class:`RunBusy` when another server holds it now, and the database's error when it
        cannot be reached (a storage fault: the caller retries)."""
        if self.engine is None:
            return False
        with self._lock:
            conn = self._held.get(run_id)
            if conn is not None:
                try:
                    conn.execute(text("SELECT 1"))
                    conn.commit()
                    return False
                except Exception:
                    del self._held[run_id]
                    with contextlib.suppress(Exception):
                        conn.close()
                    log.warning("run %d: the connection holding its advisory lock was lost; taking it again", run_id)
        self.acquire(run_id)
        return True

    def held_elsewhere(self, run_id: int) -> bool:
        """Whether another server holds the run's lock now."""
        if self.engine is None:
            return False
        with self._lock:
            if run_id in self._held:
                return False
        try:
            self.acquire(run_id)
        except RunBusy:
            return True
        self.release(run_id)
        return False

    def close(self) -> None:
        for run_id in list(self._held):
            self.release(run_id)
        if self.engine is not None:
            self.engine.dispose()


__all__ = ["RunBusy", "RunLocks", "lock_key"]
