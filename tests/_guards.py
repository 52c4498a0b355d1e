"""Guards for tests that feed untrusted input to kgcop: no network, no unexpected file, no hang.

* :func:`audited` installs (once) an audit hook (:func:`sys.addaudithook`) that, while active, records every
  socket event and every process start, and every ``open`` of a file that is neither allowed nor part of
  kgcop's package (nor, with ``python=True``, part of the Python installation: imports read code there).
  Socket events are also blocked (:class:`NetworkBlocked`, an ``OSError``), so a bug cannot reach the
  network even once. The test asserts that the recorded list is empty.
* :func:`watchdog` turns a hang into a test failure: SIGALRM raises :class:`Hang` in the main thread after
  ``seconds``; if the hang is inside C code (where Python signal handlers wait), faulthandler writes every
  thread's stack to :data:`HANG_LOG` and ends the process 30 s later. It is a hang detector, not a speed
  assertion.

The ``audit`` fixture in ``tests/conftest.py`` wraps :func:`audited` for plain tests; hypothesis tests use
the context managers directly.
"""
from __future__ import annotations

import faulthandler
import os
import signal
import sys
import sysconfig
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from kgcop import resources

#: the kgcop package directory (bundled ontology, context, shapes, schemas, queries)
PKG = Path(resources.ontology_path()).resolve().parent.parent

#: the Python installation: the standard library and site-packages
PYTHON_DIRS = tuple(sorted({Path(p).resolve() for p in (
    sys.prefix, sys.base_prefix, sys.exec_prefix, *(sysconfig.get_paths()[k] for k in ("stdlib", "purelib", "platlib")),
)}))

#: generous per-case bound (s) of the watchdog
HANG_SECONDS = 20.0

#: where the watchdog's last resort writes the stacks of a hang in C code before ending the process
#: (pytest captures stderr, and the process is gone before it could show them)
HANG_LOG = Path(tempfile.gettempdir()) / "kgcop-tests-hang.log"
_hang_log: Any = None

_PROCESS_EVENTS = frozenset({"subprocess.Popen", "os.system", "os.exec", "os.posix_spawn", "os.spawn", "os.fork",
                             "os.forkpty", "pty.spawn", "urllib.Request", "http.client.connect",
                             "ftplib.connect", "smtplib.connect", "webbrowser.open"})


class NetworkBlocked(OSError):
    """Raised by the audit hook instead of letting a socket operation happen."""


class Hang(BaseException):
    """Raised by :func:`watchdog`. A BaseException, so that ``except Exception`` in the code under test
    (kgcop wraps parser errors that way) cannot swallow it."""


_STATE: dict[str, Any] = {"active": False, "allowed": frozenset(), "dirs": (), "violations": []}
_INSTALLED = False


def _hook(event: str, args: tuple[Any, ...]) -> None:
    state = _STATE
    if not state["active"]:
        return
    if event.startswith("socket."):
        state["violations"].append((event, repr(args)[:200]))
        raise NetworkBlocked(f"{event}: no network access while untrusted input is processed")
    if event in _PROCESS_EVENTS:
        state["violations"].append((event, repr(args)[:200]))
    elif event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
        path = Path(os.path.realpath(os.fsdecode(args[0])))   # realpath: a symbolic link loop must not raise here
        if path not in state["allowed"] and not any(d == path or d in path.parents for d in state["dirs"]):
            state["violations"].append((event, str(path)))


def _install() -> None:
    global _INSTALLED
    if not _INSTALLED:  # audit hooks cannot be removed; this one is inert unless a test activates it
        sys.addaudithook(_hook)
        _INSTALLED = True


@contextmanager
def audited(allowed: Iterable[str | os.PathLike[str]], *, python: bool = False) -> Iterator[list[tuple[str, str]]]:
    """Record socket use (blocked), process starts and opens of files other than ``allowed`` (files or
    folders), kgcop's package and, with ``python=True``, the Python installation. Yields the list of
    violations ``(event, detail)``, complete when the block ends."""
    _install()
    violations: list[tuple[str, str]] = []
    dirs = (PKG, *PYTHON_DIRS) if python else (PKG,)
    allowed_paths = {Path(os.path.realpath(p)) for p in allowed}
    _STATE.update(active=True, allowed=frozenset(allowed_paths),
                  dirs=dirs + tuple(p for p in allowed_paths if p.is_dir()), violations=violations)
    try:
        yield violations
    finally:
        _STATE["active"] = False


class Audit:
    """The ``audit`` fixture: ``audit.run(fn, allowed=[...])`` runs ``fn`` under :func:`audited`."""

    def __init__(self) -> None:
        self._violations: list[tuple[str, str]] = []

    def run(self, fn: Callable[[], Any], *, allowed: Iterable[str | os.PathLike[str]], python: bool = False) -> Any:
        with audited(allowed, python=python) as violations:
            try:
                return fn()
            finally:
                self._violations = violations

    @property
    def violations(self) -> list[tuple[str, str]]:
        return list(self._violations)


@contextmanager
def watchdog(seconds: float = HANG_SECONDS, what: str = "the call") -> Iterator[None]:
    """Fail with :class:`Hang` when the block runs longer than ``seconds`` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        raise RuntimeError("the watchdog needs the main thread (it uses SIGALRM)")

    def on_alarm(signum: int, frame: Any) -> None:
        raise Hang(f"{what} did not finish within {seconds:g} s: a hang")

    global _hang_log
    if _hang_log is None:
        _hang_log = open(HANG_LOG, "w")  # noqa: SIM115 - kept open for faulthandler, which writes to its fd
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    faulthandler.dump_traceback_later(seconds + 30.0, exit=True, file=_hang_log)  # a hang inside C code
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        faulthandler.cancel_dump_traceback_later()


@contextmanager
def guarded(allowed: Iterable[str | os.PathLike[str]], what: str,
            seconds: float = HANG_SECONDS) -> Iterator[list[tuple[str, str]]]:
    """:func:`watchdog` and :func:`audited` (Python installation allowed) together."""
    with watchdog(seconds, what), audited(allowed, python=True) as violations:
        yield violations
