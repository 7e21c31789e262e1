"""The storage a server writes: one writer per data directory, checked before it is used.

* **One writer.** A server holds an OS lock (``flock``) on ``<database>.lock`` beside its SQLite
  file for its whole life; a second server on the same database refuses to start and names the
  first (its pid and start time, from the lock file). The kernel drops the lock when the
  process dies, however it dies. On PostgreSQL, where several servers may share a database, a
  run is stepped only under a session advisory lock of its own
  (:class:`idopt.api.services.run_locks.RunLocks`).
* **A clean shutdown is recorded** in the lock file, so the next start can tell a crash (kill,
  power loss) from a stop, and say so on the runs it interrupted.
* **Checked before use**: the directory must be writable, a database file that exists must be a
  non-empty SQLite file and pass ``PRAGMA quick_check``; otherwise the server does not start and
  says why in one line, leaving the file as it was.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sqlite3
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import exc as sa_exc
from sqlalchemy.engine import make_url

from idopt.errors import IdoptError

SQLITE_HEADER = b"SQLite format 3\x00"


class StorageError(IdoptError):
    """Storage the server cannot use (held by another server, unwritable, empty or corrupt)."""


def sqlite_path(url: str) -> Path | None:
    """The file of an SQLite URL; None for other databases and in-memory SQLite."""
    parsed = make_url(url)
    if not parsed.drivername.startswith("sqlite") or parsed.database in (None, "", ":memory:"):
        return None
    return Path(parsed.database)


@dataclass(frozen=True)
class PreviousServer:
    """What the lock file says about the last server on this database."""

    pid: int | None
    started: str | None
    host: str | None
    clean: bool

    def why_interrupted(self) -> str:
        who = f"the server (pid {self.pid}, started {self.started})" if self.pid else "the server"
        return f"{who} ended without shutting down (killed, crashed or lost power)"


class WriterLock:
    """The OS lock of one database file, held from :meth:`acquire` to :meth:`release`."""

    def __init__(self, database: Path) -> None:
        self.path = database.with_name(database.name + ".lock")
        self.fd: int | None = None
        self.previous: PreviousServer | None = None

    def acquire(self) -> WriterLock:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise StorageError(f"cannot write to the data directory {self.path.parent}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(fd)
            os.close(fd)
            raise StorageError(
                f"another idopt server holds {self.path.parent} (pid {holder.pid}, started {holder.started}"
                f"{f' on {holder.host}' if holder.host else ''}): one server per data directory; stop it "
                f"first or give this one another IDOPT_DATA_DIR"
            ) from None
        self.fd = fd
        self.previous = _read(fd) if os.fstat(fd).st_size else None
        self._write(clean=False)
        return self

    def release(self, clean: bool = True) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            self._write(clean=clean)
        os.close(self.fd)  # drops the lock
        self.fd = None

    def _write(self, clean: bool) -> None:
        assert self.fd is not None
        state = {"pid": os.getpid(), "started": _started(), "host": socket.gethostname(), "clean": clean}
        data = json.dumps(state).encode()
        os.lseek(self.fd, 0, os.SEEK_SET)
        os.ftruncate(self.fd, 0)
        os.write(self.fd, data)
        os.fsync(self.fd)


_STARTED = datetime.now(UTC).isoformat(timespec="seconds")


def _started() -> str:
    return _STARTED


def _read(fd: int) -> PreviousServer:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        state = json.loads(os.read(fd, 4096) or b"{}")
    except (OSError, ValueError):
        state = {}
    if not isinstance(state, dict):
        state = {}
    return PreviousServer(state.get("pid"), state.get("started"), state.get("host"), bool(state.get("clean", True)))


def check_directory(folder: Path) -> None:
    """The data directory exists (made if need be) and takes a file: else one clear StorageError."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-probe-{os.getpid()}"
        with probe.open("wb") as f:
            f.write(b"idopt")
            f.flush()
            os.fsync(f.fileno())
        probe.unlink()
    except OSError as exc:
        raise StorageError(f"cannot write to the data directory {folder}: {exc.strerror or exc}") from None


def check_sqlite_file(path: Path) -> None:
    """A database file that exists is a non-empty SQLite file whose pages pass ``PRAGMA
    quick_check``; else a StorageError naming it (the file is not changed)."""
    if not path.exists():
        return
    try:
        with path.open("rb") as f:
            header = f.read(len(SQLITE_HEADER))
    except OSError as exc:
        raise StorageError(f"cannot read the database {path}: {exc.strerror}") from None
    if not header:
        raise StorageError(
            f"the database {path} is an empty file (0 bytes), not idopt's database: if the history "
            f"is elsewhere, restore it there; to start afresh, move this file away"
        )
    if header != SQLITE_HEADER:
        raise StorageError(
            f"{path} is not an SQLite database (its first bytes are not SQLite's header); it was left unchanged"
        )
    rows = quick_check(path)
    if rows != ["ok"]:
        raise StorageError(
            f"the database {path} is damaged (PRAGMA quick_check: {'; '.join(rows[:3])}); "
            f"restore it from a backup (it was left unchanged)"
        )


def prepare(url: str, data_dir: Path, own_directory: bool) -> WriterLock | None:
    """Check the storage of ``url`` and take its writer lock (SQLite files only); raise
    StorageError with the reason when the server must not start."""
    path = sqlite_path(url)
    if own_directory:
        check_directory(data_dir)
    if path is None:
        return None
    check_directory(path.parent)
    lock = WriterLock(path).acquire()
    try:
        check_sqlite_file(path)
    except BaseException:
        lock.release(clean=lock.previous.clean if lock.previous else True)
        raise
    return lock


def is_storage_fault(exc: BaseException) -> bool:
    """Whether a database error is the storage failing (full, read-only, I/O error, damaged, the
    server gone) rather than a bug in what was written (a constraint, a bad statement)."""
    if isinstance(exc, sa_exc.OperationalError | sa_exc.InterfaceError):
        return True
    return isinstance(exc, sa_exc.DatabaseError) and not isinstance(
        exc, sa_exc.IntegrityError | sa_exc.DataError | sa_exc.ProgrammingError | sa_exc.NotSupportedError
    )


def fault_text(exc: BaseException) -> str:
    """The database's own words for a storage fault (one line, without SQL)."""
    orig = getattr(exc, "orig", None) or exc
    return str(orig).splitlines()[0][:300] if str(orig) else orig.__class__.__name__


class StorageHealth:
    """The storage faults seen while serving: readiness reports them until storage is shown
    sound again (a commit or a probe succeeds; a quick check passes after a damaged page)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.last_fault: str | None = None
        self.suspect_damage = False

    def fault(self, exc: BaseException) -> str:
        text = fault_text(exc)
        with self._lock:
            self.last_fault = text
            if "malformed" in text or "not a database" in text or "corrupt" in text:
                self.suspect_damage = True
        return text

    def recovered(self) -> None:
        with self._lock:
            self.last_fault = None

    def damage_cleared(self) -> None:
        with self._lock:
            self.suspect_damage = False


def quick_check(path: Path) -> list[str]:
    """``PRAGMA quick_check`` of an SQLite file: ``["ok"]`` or the problems found."""
    try:
        conn = sqlite3.connect(f"file:{path}?mode=rw", uri=True, timeout=30)
        try:
            return [r[0] for r in conn.execute("PRAGMA quick_check").fetchall()]
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        return [str(exc)]


__all__ = [
    "PreviousServer",
    "StorageError",
    "StorageHealth",
    "WriterLock",
    "check_directory",
    "check_sqlite_file",
    "fault_text",
    "is_storage_fault",
    "prepare",
    "quick_check",
    "sqlite_path",
]
