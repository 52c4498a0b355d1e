"""Connections to the shared semantic map's database: the driver imported lazily, URLs shown without
passwords, and every failure turned into a kgcop error with an exit code.

* :func:`redact` — a connection URL (``postgresql://user:secret@host/db``) or key/value string
  (``host=... password=...``) with the password replaced by ``***``: what every message shows.
* :func:`connect` — a psycopg 3 connection (autocommit, ``jit`` off, an ``application_name`` that says
  which part of kgcop holds it, a connect timeout). An unreachable server, a refused login or a missing
  database raise :class:`DatabaseUnavailable` (exit 2) naming the redacted URL; a missing driver raises
  :class:`~kgcop.errors.UnreadableInput` saying what to install.

psycopg is imported here and only here (and in the modules of :mod:`kgcop.store`, through
:func:`driver`), never at import time of kgcop: the in-process default needs nothing beyond ``pip install
kgcop``.
"""
from __future__ import annotations

import re
import urllib.parse
from typing import Any

from kgcop.errors import UnreadableInput

__all__ = ["DatabaseUnavailable", "connect", "driver", "is_db_error", "redact"]

#: seconds libpq waits for a server that does not answer (an unreachable host, a full backlog)
CONNECT_TIMEOUT = 5

_KV_PASSWORD = re.compile(r"(\bpassword\s*=\s*)('(?:[^'\\]|\\.)*'|\S+)", re.IGNORECASE)
_URI_PASSWORD = re.compile(r"(\w+://[^\s/@:]*):[^\s@/]*@")


class DatabaseUnavailable(UnreadableInput):
    """The database could not be reached or used (exit 2). The message names the URL, password elided."""


def redact(url: str) -> str:
    """``url`` with any password replaced by ``***`` (URI userinfo, ``?password=`` or ``password=...``)."""
    text = str(url)
    if "://" not in text:
        return _KV_PASSWORD.sub(lambda m: m.group(1) + "***", text)
    try:
        parts = urllib.parse.urlsplit(text)
    except ValueError:
        return _URI_PASSWORD.sub(r"\1:***@", _KV_PASSWORD.sub(lambda m: m.group(1) + "***", text))
    netloc = parts.netloc
    if "@" in netloc:
        userinfo, host = netloc.rsplit("@", 1)
        if ":" in userinfo:
            userinfo = userinfo.split(":", 1)[0] + ":***"
        netloc = f"{userinfo}@{host}"
    query = parts.query
    if query:
        pairs = urllib.parse.parse_qsl(query, keep_blank_values=True)
        if any(k.lower() == "password" for k, _ in pairs):
            query = "&".join(f"{k}=***" if k.lower() == "password" else
                             f"{k}={urllib.parse.quote(v, safe='/:,')}" for k, v in pairs)
    return urllib.parse.urlunsplit((parts.scheme, netloc, parts.path, query, parts.fragment))


def _password_of(url: str) -> str | None:
    try:
        from psycopg.conninfo import conninfo_to_dict
        pw = conninfo_to_dict(url).get("password")
        return str(pw) if pw else None
    except Exception:  # noqa: BLE001 - only used to scrub messages
        return None


def scrub(message: str, url: str) -> str:
    """``message`` (from the driver) with the URL's password, if it appears, replaced by ``***``."""
    text = str(message).strip()
    if url:
        text = text.replace(str(url), redact(url))
    pw = _password_of(url)
    if pw:
        text = text.replace(pw, "***")
    text = _URI_PASSWORD.sub(r"\1:***@", text)
    return _KV_PASSWORD.sub(lambda m: m.group(1) + "***", text)


def driver() -> Any:
    """The psycopg module (UnreadableInput, exit 2, when it is not installed)."""
    try:
        import psycopg
    except ImportError:
        raise UnreadableInput("the PostGIS store needs the psycopg driver, which is not installed",
                              fix="pip install 'kgcop[postgis]' (or pip install 'psycopg[binary]>=3.2')") from None
    return psycopg


def is_db_error(exc: BaseException) -> bool:
    """Whether ``exc`` is an error of the database driver (connection lost, query refused, ...)."""
    try:
        import psycopg
    except ImportError:
        return False
    return isinstance(exc, psycopg.Error)


def connect(url: str, *, purpose: str = "kgcop", timeout: float = CONNECT_TIMEOUT) -> Any:
    """An autocommit psycopg connection to ``url`` for ``purpose`` (shown in ``pg_stat_activity``).

    Raises :class:`DatabaseUnavailable` (exit 2) with the redacted URL when the server cannot be reached or
    refuses the connection, and for a malformed URL.
    """
    psycopg = driver()
    if not isinstance(url, str) or not url.strip():
        raise DatabaseUnavailable("no database URL given", fix="pass --db postgresql://USER@HOST/DBNAME")
    try:
        conn = psycopg.connect(url, autocommit=True, connect_timeout=max(1, round(timeout)),
                               application_name=purpose[:63])
    except psycopg.ProgrammingError as exc:   # a malformed URL / conninfo string
        raise DatabaseUnavailable(f"{redact(url)} is not a usable database URL ({scrub(exc, url)})",
                                  file=redact(url),
                                  fix="write it as postgresql://USER@HOST[:PORT]/DBNAME (libpq URI) or "
                                      "'host=... dbname=...'") from None
    except psycopg.Error as exc:
        raise DatabaseUnavailable(f"cannot connect to the database: {scrub(exc, url)}", file=redact(url),
                                  fix="check that the server runs and the URL (host, port, database, user) is "
                                      "right; keep passwords in ~/.pgpass or PGPASSWORD rather than the URL") from None
    try:
        conn.execute("set jit = off")   # the planner's cost estimates for GiST joins trigger ~200 ms of JIT
    except psycopg.Error:
        pass
    return conn
