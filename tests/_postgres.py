"""A real PostgreSQL + PostGIS server for the tests of the shared semantic map (no mocks).

``pg_cluster`` (session scope) starts a throwaway cluster with :class:`kgcop.store.cluster.LocalCluster`:
``initdb`` on a temporary directory (owned by the ``postgres`` user when the tests run as root), the server
listening only on a Unix socket in that directory, stopped and removed at the end of the session, also
when tests fail (and by the kernel if pytest is killed). ``pg_url`` gives each test a fresh database cloned
from a template that already has PostGIS (~0.1 s).

Without the server binaries (or the psycopg driver) the tests that use these fixtures are skipped, and
the reason says what to install; under CI (``CI=true``) that is a failure instead: CI must run them.
The binaries are looked for in ``$KGCOP_PG_BINDIR``, on ``PATH``, in ``/usr/lib/postgresql/*/bin`` and
with ``pg_config --bindir``.
"""
from __future__ import annotations

import itertools
import os
from collections.abc import Iterator

import pytest

INSTALL = ("install the PostgreSQL server with PostGIS (Debian/Ubuntu: apt-get install postgresql-15-postgis-3) "
           "and the driver (pip install 'kgcop[postgis]'), or set KGCOP_PG_BINDIR to the folder holding initdb "
           "and postgres")
_counter = itertools.count(1)


def _unavailable(reason: str) -> None:
    message = f"PostGIS tests need a local server: {reason}; {INSTALL}"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{message} (CI=true: a missing server is a failure)", pytrace=False)
    pytest.skip(message)


@pytest.fixture(scope="session")
def pg_cluster() -> Iterator[object]:
    """The session's throwaway server (see the module docstring)."""
    try:
        import psycopg  # noqa: F401
    except ImportError:
        _unavailable("the psycopg driver is not installed")
    from kgcop.store.cluster import ClusterError, LocalCluster, find_bindir

    bindir = find_bindir()
    if bindir is None:
        _unavailable("the server binaries (initdb, postgres) were not found")
    cluster = LocalCluster(bindir)
    try:
        try:
            cluster.start()
        except ClusterError as exc:
            _unavailable(f"the server in {bindir} could not be started ({str(exc)[:300]})")
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture
def pg_url(pg_cluster) -> Iterator[str]:
    """A URL to a fresh, empty database with PostGIS, dropped after the test."""
    name = f"kgcop_test_{next(_counter)}"
    url = pg_cluster.create_database(name)
    try:
        yield url
    finally:
        pg_cluster.drop_database(name)
