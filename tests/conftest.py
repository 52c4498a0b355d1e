"""Shared fixtures. ``audit``: see :mod:`_guards` (no socket, no file other than the named ones)."""
from __future__ import annotations

import pytest
from _guards import Audit
from _postgres import pg_cluster, pg_url  # noqa: F401 - fixtures of the PostGIS tests (a real, throwaway server)


@pytest.fixture
def audit() -> Audit:
    """Run a callable with an audit hook recording socket use, process starts and opens of files that are
    neither allowed nor bundled with kgcop: ``audit.run(fn, allowed=[...])``, then ``audit.violations``."""
    return Audit()
