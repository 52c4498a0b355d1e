"""A shared semantic map in PostgreSQL/PostGIS (issue 16), next to the in-process default.

* :mod:`kgcop.store.schema` — the database schema (SAs with classes, annotations, displaceability and a
  GiST-indexed SRID-0 geometry; the class hierarchy; injected BAs; a change feed through LISTEN/NOTIFY);
* :mod:`kgcop.store.postgis` — :class:`PostGISMap`: push a map, read it back (checked like a file), inject BAs;
* :mod:`kgcop.store.knowledge` — compiled knowledge whose semantic map is the database;
* :mod:`kgcop.store.evaluator` — :class:`PostGISEvaluator`: Algorithm 2's static FSQs (and optionally TSQs)
  in PostGIS at regeneration time;
* :mod:`kgcop.store.sync` — :class:`SharedMap`: a robot's behavior map kept in step with the database
  (a background writer for its displaceable SAs, a LISTEN thread for everyone else's changes, applied
  between ticks without waiting);
* :mod:`kgcop.store.db` — connections, redacted URLs, errors; :mod:`kgcop.store.cluster` — a throwaway
  local server for tests and benchmarks.

The driver (psycopg 3, ``pip install 'kgcop[postgis]'``) is imported only when a database is used.
``docs/postgis.md`` documents the schema, the commands and the measured figures.
"""
from __future__ import annotations

from typing import Any

_EXPORTS = {
    "PostGISMap": "kgcop.store.postgis",
    "PostGISEvaluator": "kgcop.store.evaluator",
    "StoreWarning": "kgcop.store.evaluator",
    "SharedMap": "kgcop.store.sync",
    "compile_with_store": "kgcop.store.knowledge",
    "DatabaseUnavailable": "kgcop.store.db",
    "redact": "kgcop.store.db",
    "SCHEMA_VERSION": "kgcop.store.schema",
}

__all__ = ["SCHEMA_VERSION", "DatabaseUnavailable", "PostGISEvaluator", "PostGISMap", "SharedMap",
           "StoreWarning", "compile_with_store", "redact"]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'kgcop.store' has no attribute {name!r}")
