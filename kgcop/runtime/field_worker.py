"""Guidance fields built off the control thread, with a fixed latency.

Building a cost-to-go field (:func:`kgcop.runtime.guidance.build_field`) takes 5-60 ms on lane maps: more
than a 10 ms tick can spend. The navigator therefore *requests* a field at one tick and *installs* it
``latency`` s later (:class:`kgcop.runtime.navigation.NavigationSettings` ``field_latency``); in between the
robot is guided by the field it has. Where the field is computed does not change what is installed when:

* ``"process"`` (default): a child interpreter (``python -m kgcop.runtime.field_worker``), started on first
  use and shared by every navigator of this process (a fleet simulated in one process), builds the fields
  in parallel with the control loop. Jobs go to it over a pipe through a sender thread and come back
  through a receiver thread, so that a tick never waits for the pipe.
* ``"inline"``: the field is built in the control thread at the tick it is due (no second process; the
  same result at the same tick, the tick that installs it pays for it).

A job that is due but not back yet is waited for when ``wait`` is set (runs without a wall clock:
outcomes then never depend on the machine's speed); otherwise (a real-time loop) the robot keeps its
field and the job is installed at the first tick after it came back. If the worker cannot be started, dies
or does not answer within ``timeout`` s, the job is built inline instead, and the worker is not used again
in this process (``FieldBuilder.problem`` says why).

The pipe carries pickles between this process and its own child only; nothing read from a user's file is
unpickled here.
"""
from __future__ import annotations

import atexit
import itertools
import os
import pickle
import struct
import subprocess
import sys
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from queue import SimpleQueue
from typing import Any

_HEADER = struct.Struct("!Q")
#: worker modes (see the module docstring)
MODES = ("process", "inline")


def _read_frame(stream: Any) -> bytes | None:
    """One length-prefixed frame from ``stream``, or None at the end of the input."""
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None
    (n,) = _HEADER.unpack(head)
    body = stream.read(n)
    return body if len(body) == n else None


def _frame(obj: Any) -> bytes:
    payload = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return _HEADER.pack(len(payload)) + payload


def build_all(parts: Mapping[str, Mapping[str, Any] | None]) -> dict[str, Any]:
    """Build every field of one job: ``{name: build_field kwargs or None}`` -> ``{name: GuidanceField or
    None}``. The same function runs in the worker and inline."""
    from kgcop.runtime.guidance import build_field
    return {name: (build_field(**kw) if kw is not None else None) for name, kw in parts.items()}


@dataclass
class FieldJob:
    """One request: the fields to build (``parts``), when it is due (s, the loop's clock) and what the
    requester wants to remember with it (``meta``)."""

    due: float
    parts: dict[str, dict[str, Any] | None]
    meta: dict[str, Any] = field(default_factory=dict)
    id: int = -1
    result: dict[str, Any] | None = None


class FieldBuilder:
    """Builds :class:`FieldJob` s in a worker process (or inline). One per process: :func:`shared_builder`."""

    def __init__(self, timeout: float = 10.0):
        self.timeout = float(timeout)
        #: why the worker is not used (None while it is, or before it was needed)
        self.problem: str | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._ids = itertools.count(1)
        self._done: dict[int, Any] = {}
        self._cond = threading.Condition()
        self._outbox: SimpleQueue[bytes | None] = SimpleQueue()
        self._lock = threading.Lock()

    # -- the worker ------------------------------------------------------------------------------------
    def _ensure(self) -> bool:
        with self._lock:
            if self.problem is not None:
                return False
            if self._proc is not None:
                if self._proc.poll() is None:
                    return True
                self._fail(f"the field worker exited (code {self._proc.returncode})")
                return False
            try:
                import kgcop
                root = os.path.dirname(os.path.dirname(os.path.abspath(kgcop.__file__)))
                env = dict(os.environ)
                env["PYTHONPATH"] = os.pathsep.join([root, *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])])
                self._proc = subprocess.Popen([sys.executable, "-m", "kgcop.runtime.field_worker"],
                                              stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                              stderr=subprocess.DEVNULL, env=env, cwd=root, close_fds=True)
            except (OSError, ValueError) as exc:
                self._fail(f"the field worker could not be started: {exc}")
                return False
            threading.Thread(target=self._send, args=(self._proc,), name="kgcop-field-sender", daemon=True).start()
            threading.Thread(target=self._receive, args=(self._proc,), name="kgcop-field-receiver",
                             daemon=True).start()
            atexit.register(self.close)
            return True

    def _fail(self, why: str) -> None:
        if self.problem is None:
            self.problem = why
        with self._cond:
            self._cond.notify_all()

    def _send(self, proc: subprocess.Popen[bytes]) -> None:
        stdin = proc.stdin
        assert stdin is not None
        try:
            while True:
                frame = self._outbox.get()
                if frame is None:
                    break
                stdin.write(frame)
                stdin.flush()
        except (OSError, ValueError) as exc:
            self._fail(f"the field worker stopped reading: {exc}")
        finally:
            try:
                stdin.close()
            except OSError:
                pass

    def _receive(self, proc: subprocess.Popen[bytes]) -> None:
        stdout = proc.stdout
        assert stdout is not None
        try:
            while (body := _read_frame(stdout)) is not None:
                job_id, result = pickle.loads(body)
                with self._cond:
                    self._done[job_id] = result
                    self._cond.notify_all()
        except (OSError, ValueError, pickle.UnpicklingError, EOFError) as exc:
            self._fail(f"the field worker's answer could not be read: {exc}")
            return
        self._fail("the field worker exited")

    def close(self) -> None:
        """Stop the worker (it exits at the end of its input)."""
        proc = self._proc
        if proc is None:
            return
        self._outbox.put(None)
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
        self._proc = None
        if self.problem is None:
            self.problem = "closed"

    # -- jobs ----------------------------------------------------------------------------------------------
    def submit(self, job: FieldJob, mode: str = "process") -> FieldJob:
        """Hand ``job`` to the worker (mode "process") or keep it to be built when collected ("inline")."""
        job.id = next(self._ids)
        if mode == "process" and self._ensure():
            try:
                frame = _frame((job.id, job.parts))
            except (pickle.PicklingError, TypeError, AttributeError):
                job.id = -job.id          # cannot travel: built inline
                return job
            self._outbox.put(frame)
        else:
            job.id = -job.id
        return job

    def ready(self, job: FieldJob) -> bool:
        """Whether ``job`` can be collected without waiting for the worker."""
        if job.result is not None or job.id < 0:
            return True
        with self._cond:
            return job.id in self._done or self.problem is not None

    def collect(self, job: FieldJob, wait: bool = True) -> dict[str, Any] | None:
        """The built fields of ``job``: from the worker (waiting up to ``timeout`` s when ``wait``; None if
        not back and not ``wait``), or built here (inline jobs, or the worker failed)."""
        if job.result is not None:
            return job.result
        if job.id > 0:
            with self._cond:
                if wait:
                    self._cond.wait_for(lambda: job.id in self._done or self.problem is not None, self.timeout)
                if job.id not in self._done:
                    if not wait and self.problem is None:
                        return None
                    if self.problem is None:
                        self.problem = f"the field worker did not answer within {self.timeout:g} s"
                    out: Any = None
                else:
                    out = self._done.pop(job.id)
            if isinstance(out, dict):
                job.result = out
                return out
        job.result = build_all(job.parts)   # inline, or the worker's answer was an error
        return job.result

    def discard(self, job: FieldJob) -> None:
        """Forget ``job`` (superseded): its answer is dropped when it comes."""
        if job.id > 0:
            with self._cond:
                self._done.pop(job.id, None)


_SHARED: FieldBuilder | None = None


def shared_builder() -> FieldBuilder:
    """The process's one :class:`FieldBuilder`."""
    global _SHARED
    if _SHARED is None:
        _SHARED = FieldBuilder()
    return _SHARED


def _serve() -> None:
    """The worker: read jobs from stdin, answer on stdout, until the input ends."""
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    while (body := _read_frame(stdin)) is not None:
        job_id, parts = pickle.loads(body)
        try:
            result: Any = build_all(parts)
        except Exception as exc:  # noqa: BLE001 - reported to the parent, which builds the job itself
            result = f"{type(exc).__name__}: {exc}"
        stdout.write(_frame((job_id, result)))
        stdout.flush()


if __name__ == "__main__":
    _serve()
