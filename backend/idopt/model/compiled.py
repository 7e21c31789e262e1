"""NLP functions compiled to C with the system compiler, cached on disk by a hash of the problem.

A library is compiled once per problem and machine, into ``<cache>/<key>.so``; the key hashes
the problem's symbolic content and options, the CasADi version, the compiler and its flags.
The C code is generated in this process; the compiler runs in a detached job
(:mod:`idopt.model.compile_job`) that finishes and stores the library even if this process
ends first, and that two processes needing the same library share through a file lock.
With ``IDOPT_COMPILE=background`` (the default) solves stay interpreted until the library is
ready, one compile at a time per process; with ``wait`` the first solve waits for it. Without a
compiler, or after a failed compile (``<key>.failed`` holds the reason), the functions stay
interpreted and one log line says so.

The flags keep the interpreter's arithmetic: no fast-math and no fused multiply-add contraction
(``-ffp-contract=off``), so compiled and interpreted functions give bitwise the same numbers
(``tests/test_numerics.py``). ``-O1``: on the CSTR JSDR problem ``-O2`` took 20 times longer to
compile and evaluated no faster; ``-O0`` evaluated no faster than the interpreter.
"""

from __future__ import annotations

import logging
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

from idopt._lazy import casadi as ca
from idopt.model import compile_job
from idopt.model.shared import Registry, content_key
from idopt.model.symbolic import SYMBOLIC_LOCK

log = logging.getLogger(__name__)

_libraries: Registry[Library] = Registry(capacity=1024)
_registry_lock = threading.Lock()
_jobs: queue.Queue = queue.Queue()
_worker: threading.Thread | None = None
_said: set[str] = set()


def _say_once(topic: str, message: str, *args) -> None:
    with _registry_lock:
        if topic in _said:
            return
        _said.add(topic)
    log.warning(message, *args)


def compiler() -> str | None:
    """The C compiler: ``$CC``, else gcc, else cc; None if none is installed."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and (path := shutil.which(name)):
            return path
    return None


class Library:
    """The compiled library of one problem: ready, being compiled, or failed."""

    def __init__(self, path: Path):
        self.path = path
        self._done = threading.Event()
        self.ok = False

    @property
    def ready(self) -> bool:
        if not self._done.is_set() and self.path.is_file():  # e.g. compiled by another process
            self._finish(True)
        return self._done.is_set() and self.ok

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the compile ends (at most ``timeout`` s); True if the library is usable."""
        self._done.wait(timeout)
        return self.ready

    def _finish(self, ok: bool) -> None:
        self.ok = ok
        self._done.set()


def library(
    key: str, functions: Callable[[], list[ca.Function]], cache_dir: Path, wait: bool = False
) -> Library | None:
    """The compiled library of the problem ``key``, compiled if need be; None where none will exist.

    Args:
        key: content hash of the problem (see :func:`idopt.model.shared.content_key`).
        functions: the CasADi functions to put into the library (the NLP oracle named ``nlp``
            and its derivative functions ``nlp_f``, ``nlp_grad_f``, ``nlp_jac_g``, ...).
        cache_dir: where libraries live.
        wait: return only when the compile has ended.
    """
    cc = compiler()
    name = content_key(key, ca.__version__, compile_job.FLAGS, cc)  # type: ignore[attr-defined]
    path = Path(cache_dir).expanduser() / f"{name}.so"
    with _registry_lock:
        known = _libraries.get(path)
        fresh = known is None
        lib = _libraries.put(path, Library(path)) if known is None else known
    if lib.ready:
        return lib
    if fresh:
        failed = path.with_suffix(".failed")
        if cc is None:
            _say_once(
                "no-compiler",
                "no C compiler found (gcc or cc; or set CC): the NLP functions stay "
                "interpreted, which is slower; install gcc to compile them",
            )
            lib._finish(False)
        elif failed.is_file():
            _say_once(
                f"failed-{name}",
                "an earlier compile of %s failed (%s); the NLP functions stay interpreted "
                "(delete that file to try again)",
                path,
                failed.read_text().strip()[:300],
            )
            lib._finish(False)
        elif wait:
            _compile(lib, cc, functions)
        else:
            _submit(lib, cc, functions)
    if wait:
        lib.wait()
    return lib if (lib.ready or not lib._done.is_set()) else None


def _submit(lib: Library, cc: str, functions: Callable[[], list[ca.Function]]) -> None:
    global _worker
    _jobs.put((lib, cc, functions))
    with _registry_lock:
        if _worker is None or not _worker.is_alive():
            _worker = threading.Thread(target=_work, name="idopt-compile", daemon=True)
            _worker.start()


def _work() -> None:
    while True:
        lib, cc, functions = _jobs.get()
        try:
            _compile(lib, cc, functions)
        finally:
            _jobs.task_done()


def _compile(lib: Library, cc: str, functions: Callable[[], list[ca.Function]]) -> None:
    """Generate the C code here, compile it in a detached job, and wait for that job."""
    ok = False
    try:
        lib.path.parent.mkdir(parents=True, exist_ok=True)
        if lib.path.is_file():
            ok = True
            return
        folder = tempfile.mkdtemp(prefix=f".{lib.path.stem}.", dir=lib.path.parent)
        with SYMBOLIC_LOCK:  # code generation walks the expression graphs
            generator = ca.CodeGenerator("idopt_nlp", {"with_header": False})
            for fn in functions():
                generator.add(fn)
            source = generator.generate(folder + os.sep)
        job = subprocess.Popen(
            [sys.executable, compile_job.__file__, cc, source, str(lib.path)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )  # outlives this process if it must
        job.wait()
        ok = lib.path.is_file()
        if ok:
            log.info("compiled NLP functions into %s", lib.path)
        else:
            failed = lib.path.with_suffix(".failed")
            reason = failed.read_text().strip()[-500:] if failed.is_file() else f"exit {job.returncode}"
            _say_once(
                f"failed-{lib.path.name}",
                "compiling NLP functions into %s failed (%s); they stay interpreted",
                lib.path,
                reason,
            )
    except (OSError, RuntimeError) as exc:
        _say_once(
            f"oserror-{lib.path.parent}",
            "cannot compile NLP functions into %s (%s); they stay interpreted (IDOPT_CACHE_DIR sets the folder)",
            lib.path.parent,
            exc,
        )
    finally:
        lib._finish(ok)
