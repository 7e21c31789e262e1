"""NLP functions compiled to C with the system compiler, cached on disk by a hash of the problem.

A library is compiled once per problem and machine: ``<cache>/<key>.so``, where the key hashes
the problem's symbolic content, the CasADi version and the compiler flags. Two processes that
need the same library take a file lock, so the second waits for the first instead of compiling
again. Compiling happens in a background thread (``IDOPT_COMPILE=background``) or before the
first solve (``wait``); without a compiler, or when a compile fails, the functions stay
interpreted and one log line says so.

The flags keep the arithmetic of the interpreted functions: no fast-math, and no fused
multiply-add contraction (``-ffp-contract=off``), so compiled and interpreted functions give
bitwise the same numbers. ``-O1``: ``-O2`` took 20 times longer to compile the JSDR Hessian
and evaluated it no faster (``benchmarks/profile.py --help`` has the figures).
"""

from __future__ import annotations

import atexit
import fcntl
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import casadi as ca

from idopt.model.shared import content_key
from idopt.model.symbolic import SYMBOLIC_LOCK

log = logging.getLogger(__name__)

FLAGS = ("-O1", "-fPIC", "-shared", "-ffp-contract=off")
#: bound on one compile (the subsea JSDR NLP takes about 30 s on a loaded 2-core machine)
COMPILE_TIMEOUT_S = 900.0

#: compiles in progress and their temporary folders (removed at exit)
_running: dict[subprocess.Popen, str] = {}
_exiting = threading.Event()
_libraries: dict[Path, Library] = {}
_registry_lock = threading.Lock()
_said: set[str] = set()


def _say_once(topic: str, message: str, *args) -> None:
    if topic not in _said:
        _said.add(topic)
        log.warning(message, *args)


def compiler() -> str | None:
    """The C compiler: ``$CC``, else gcc, else cc; None if none is installed."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and (path := shutil.which(name)):
            return path
    return None


class Library:
    """A compiled library of one problem: ready, being compiled, or failed."""

    def __init__(self, path: Path):
        self.path = path
        self.ok = path.is_file()
        self._done = threading.Event()
        if self.ok:
            self._done.set()

    @property
    def ready(self) -> bool:
        return self._done.is_set() and self.ok

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the compile ends (at most ``timeout`` s); True if the library is usable."""
        self._done.wait(timeout)
        return self.ready

    def _finish(self, ok: bool) -> None:
        self.ok = ok
        self._done.set()


def library(key: str, functions: Callable[[], list[ca.Function]], cache_dir: Path,
            wait: bool = False) -> Library | None:
    """The compiled library of the problem ``key``, started if needed; None where none can exist.

    Args:
        key: content hash of the problem (see :func:`idopt.model.shared.content_key`).
        functions: the CasADi functions to put into the library (the NLP oracle named ``nlp``
            and its derivative functions ``nlp_f``, ``nlp_grad_f``, ``nlp_jac_g``, ...).
        cache_dir: where libraries live.
        wait: compile now instead of in a background thread.
    """
    cc = compiler()
    name = content_key(key, ca.__version__, FLAGS, cc)
    path = Path(cache_dir) / f"{name}.so"
    with _registry_lock:
        lib = _libraries.get(path)
        if lib is not None:
            return lib
        if path.is_file():
            lib = _libraries[path] = Library(path)
            return lib
        if cc is None:
            _say_once("no-compiler", "no C compiler found (gcc or cc; set CC): NLP functions stay interpreted, "
                      "which is slower; install gcc to compile them")
            return None
        lib = _libraries[path] = Library(path)
    if wait:
        _build(lib, cc, functions)
    else:
        threading.Thread(target=_build, args=(lib, cc, functions), name=f"idopt-compile-{name[:8]}",
                         daemon=True).start()
    return lib


def _build(lib: Library, cc: str, functions: Callable[[], list[ca.Function]]) -> None:
    ok = False
    tmp: str | None = None
    try:
        lib.path.parent.mkdir(parents=True, exist_ok=True)
        with open(lib.path.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be compiling the same library
            if lib.path.is_file():
                ok = True
                return
            tmp = tempfile.mkdtemp(prefix=f".{lib.path.stem}.", dir=lib.path.parent)
            with SYMBOLIC_LOCK:  # code generation walks the expression graphs
                generator = ca.CodeGenerator("idopt_nlp", {"with_header": False})
                for fn in functions():
                    generator.add(fn)
                source = generator.generate(tmp + os.sep)
            target = Path(tmp) / "nlp.so"
            proc = subprocess.Popen([cc, *FLAGS, source, "-o", str(target)], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            _running[proc] = tmp
            try:
                _, err = proc.communicate(timeout=COMPILE_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                _, err = proc.communicate()
                err = f"timed out after {COMPILE_TIMEOUT_S:.0f} s"
            finally:
                _running.pop(proc, None)
            if proc.returncode == 0 and target.is_file():
                os.replace(target, lib.path)  # atomic: a library is complete or absent
                ok = True
                log.info("compiled NLP functions into %s", lib.path)
            elif not _exiting.is_set():
                _say_once(f"failed-{lib.path.name}", "compiling NLP functions failed (%s exit %s): %s; they stay "
                          "interpreted", cc, proc.returncode, (err or "").strip()[-500:])
    except OSError as exc:
        _say_once(f"oserror-{lib.path.parent}", "cannot compile NLP functions into %s (%s); they stay interpreted "
                  "(IDOPT_CACHE_DIR sets the folder)", lib.path.parent, exc)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        lib._finish(ok)


@atexit.register
def _stop_compiles() -> None:
    """A process that ends mid-compile leaves nothing running (and nothing half-written)."""
    _exiting.set()
    for proc, tmp in list(_running.items()):
        proc.kill()
        proc.wait()
        shutil.rmtree(tmp, ignore_errors=True)
