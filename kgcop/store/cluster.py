"""A throwaway local PostgreSQL + PostGIS server, for the test suite and the benchmarks.

:class:`LocalCluster` runs ``initdb`` on a fresh temporary directory and starts ``postgres`` on it as a child
process, listening only on a Unix socket in that directory (or, with ``tcp=True``, on a free port of
127.0.0.1): nothing is reachable from outside the machine. :meth:`LocalCluster.stop` (also on ``with`` exit and
at interpreter exit) shuts it down and removes the directory. If the Python process is killed, the server
gets SIGQUIT from the kernel (``PR_SET_PDEATHSIG``) and ends too.

``initdb`` and ``postgres`` refuse to run as root: as root, the directory is handed to the ``postgres`` user
(created by Debian's ``postgresql-common``; else ``nobody``) and the binaries run as that user.

:func:`find_bindir` looks for the server binaries in this order: ``$KGCOP_PG_BINDIR`` (only that directory),
``initdb`` on ``PATH``, the newest ``/usr/lib/postgresql/*/bin`` (Debian, Ubuntu), ``pg_config --bindir``.
A directory counts only if ``initdb`` and ``postgres`` in it are executable (``pg_config`` answers with
the client alone installed).

Not part of the library's runtime: nothing in kgcop starts a server by itself.
"""
from __future__ import annotations

import atexit
import ctypes
import glob
import os
import pwd
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from typing import Any, Self

__all__ = ["ClusterError", "LocalCluster", "find_bindir"]

_BINARIES = ("initdb", "postgres")


class ClusterError(RuntimeError):
    """The throwaway server could not be created or started (the message holds the server's log tail)."""


def _has_server(d: str | None) -> bool:
    return bool(d) and all(os.access(os.path.join(d, b), os.X_OK) for b in _BINARIES)  # type: ignore[arg-type]


def find_bindir() -> str | None:
    """The directory holding the PostgreSQL server binaries (``initdb``, ``postgres``), or None."""
    env = os.environ.get("KGCOP_PG_BINDIR")
    if env:
        return env if _has_server(env) else None
    candidates: list[str] = []
    found = shutil.which("initdb")
    if found:
        candidates.append(os.path.dirname(os.path.realpath(found)))

    def version(p: str) -> int:
        m = re.search(r"/(\d+)/bin$", p)
        return int(m.group(1)) if m else -1

    candidates += sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=version, reverse=True)
    pg_config = shutil.which("pg_config")
    if pg_config:
        try:
            out = subprocess.run([pg_config, "--bindir"], capture_output=True, text=True, check=True, timeout=10)
            candidates.append(out.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            pass
    return next((d for d in candidates if _has_server(d)), None)


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGQUIT)  # PR_SET_PDEATHSIG: immediate shutdown
    except (OSError, AttributeError):
        pass


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LocalCluster:
    """A private PostgreSQL server with PostGIS in a temporary directory (see the module docstring).

    ``start()`` creates and starts it and a database ``kgcop_template`` with the PostGIS extension, the
    template of :meth:`create_database` (about 0.1 s per database instead of 0.35 s for ``CREATE EXTENSION``). Settings are for throwaway data: ``fsync``, ``synchronous_commit`` and
    ``full_page_writes`` off.
    """

    def __init__(self, bindir: str, *, tcp: bool = False, run_as: str = "postgres",
                 settings: dict[str, str] | None = None):
        self.bindir = bindir
        self.tcp = tcp
        root = os.geteuid() == 0
        # short path (a Unix socket path holds at most 107 bytes), and reachable by the server's user:
        # as root, /tmp rather than $TMPDIR or pytest's 0700 folders
        self.base = tempfile.mkdtemp(prefix="kgcop-pg-", dir="/tmp" if root else None)
        self.data = os.path.join(self.base, "data")
        self.log = os.path.join(self.base, "server.log")
        self.port = _free_port() if tcp else 5432
        self.settings = {"fsync": "off", "synchronous_commit": "off", "full_page_writes": "off",
                         "max_connections": "60", "jit": "off", **(settings or {})}
        self.proc: subprocess.Popen[bytes] | None = None
        self._user: dict[str, Any] = {}
        if root:
            try:
                pw = pwd.getpwnam(run_as)
            except KeyError:
                pw = pwd.getpwnam("nobody")
            os.chown(self.base, pw.pw_uid, pw.pw_gid)
            self._user = {"user": pw.pw_uid, "group": pw.pw_gid, "extra_groups": []}
        atexit.register(self.stop)

    # -- lifecycle ------------------------------------------------------------------------------------------
    def start(self, timeout: float = 60.0) -> Self:
        """initdb, start the server, create PostGIS; ClusterError with the log tail on failure."""
        try:
            subprocess.run([os.path.join(self.bindir, "initdb"), "-D", self.data, "-U", "postgres", "-A", "trust",
                            "-E", "UTF8", "--locale=C", "--no-sync"], check=True, capture_output=True,
                           cwd=self.base, timeout=timeout, **self._user)
        except subprocess.CalledProcessError as exc:
            self.stop()
            raise ClusterError(f"initdb failed: {exc.stderr.decode(errors='replace')[-2000:]}") from None
        except (OSError, subprocess.TimeoutExpired) as exc:
            self.stop()
            raise ClusterError(f"initdb could not run: {exc}") from None
        opts = ["-k", self.base, "-p", str(self.port),
                "-c", "listen_addresses=" + ("127.0.0.1" if self.tcp else "")]
        for k, v in self.settings.items():
            opts += ["-c", f"{k}={v}"]
        with open(self.log, "ab") as logf:
            self.proc = subprocess.Popen([os.path.join(self.bindir, "postgres"), "-D", self.data, *opts],
                                         cwd=self.base, stdout=logf, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL,
                                         # only prctl() runs between fork and exec (no lock is taken)
                                         preexec_fn=_die_with_parent, **self._user)  # noqa: PLW1509
        import psycopg

        deadline = time.monotonic() + timeout
        sock = os.path.join(self.base, f".s.PGSQL.{self.port}")
        while True:
            if self.proc.poll() is not None:
                tail = self.log_tail()
                self.stop()
                raise ClusterError(f"postgres exited with {self.proc.returncode}: {tail}")
            if os.path.exists(sock):
                try:
                    with psycopg.connect(self.url(), autocommit=True, connect_timeout=5) as conn:
                        if conn.execute("select 1 from pg_available_extensions where name = 'postgis'").fetchone() \
                                is None:
                            self.stop()
                            raise ClusterError("the server runs but PostGIS is not installed for it "
                                               "(Debian: apt-get install postgresql-15-postgis-3)")
                        conn.execute("create database kgcop_template")
                    with psycopg.connect(self.url("kgcop_template"), autocommit=True, connect_timeout=5) as conn:
                        conn.execute("create extension postgis")
                    return self
                except psycopg.OperationalError:
                    pass
            if time.monotonic() > deadline:
                tail = self.log_tail()
                self.stop()
                raise ClusterError(f"postgres did not accept connections within {timeout:g} s: {tail}")
            time.sleep(0.02)

    def stop(self) -> None:
        """Fast shutdown (SIGINT, then SIGQUIT) and remove the directory. Safe to call twice."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGQUIT)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(10)
        shutil.rmtree(self.base, ignore_errors=True)

    def __enter__(self) -> Self:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log_tail(self, n: int = 2000) -> str:
        try:
            with open(self.log, encoding="utf-8", errors="replace") as f:
                return f.read()[-n:]
        except OSError:
            return "(no server log)"

    # -- databases -----------------------------------------------------------------------------------------
    def url(self, dbname: str = "postgres", *, user: str = "postgres", password: str | None = None) -> str:
        """A connection URL to ``dbname`` (Unix socket in the private directory, or 127.0.0.1:port)."""
        auth = user + (f":{password}" if password else "")
        if self.tcp:
            return f"postgresql://{auth}@127.0.0.1:{self.port}/{dbname}"
        return f"postgresql://{auth}@/{dbname}?host={self.base}&port={self.port}"

    def create_database(self, name: str) -> str:
        """A new database cloned from ``kgcop_template`` (PostGIS already in it); returns its URL."""
        import psycopg
        from psycopg import sql

        with psycopg.connect(self.url(), autocommit=True) as conn:
            conn.execute(sql.SQL("create database {} template kgcop_template").format(sql.Identifier(name)))
        return self.url(name)

    def drop_database(self, name: str) -> None:
        import psycopg
        from psycopg import sql

        with psycopg.connect(self.url(), autocommit=True) as conn:
            conn.execute(sql.SQL("drop database if exists {} with (force)").format(sql.Identifier(name)))
