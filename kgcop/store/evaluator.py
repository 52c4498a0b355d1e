"""Algorithm 2's spatial queries in PostGIS: the static part of the compiled plans as SQL.

:class:`PostGISEvaluator` is a :class:`kgcop.runtime.behavior_map.FilterEvaluator`. At a full regeneration
of a behavior map (never per tick) it turns every static filtered-SA expression (a
:class:`~kgcop.runtime.compiled.FilterNode` that depends on no displaceable SA) into one SQL query over
``kgcop.sa`` and runs it; with ``tsq="postgis"`` the BufferArea and AroundArea TSQs of SBs whose whole
filter is static run there too (``ST_Buffer(geom, r, 'quad_segs=8')``, ``ST_Difference``).

SQL shape (one query per static expression; ``docs/postgis.md`` shows a plan)::

    Contains(Lane, Goal)  ->  select a.id from (select id, geom from kgcop.sa
                                                where classes && '{Lane}' and not displaceable) a
                              where exists (select 1 from (select id, geom from kgcop.sa
                                                           where (classes || '{}') && '{Goal}' and not displaceable) b
                                            where ST_Contains(a.geom, b.geom))

Intersects -> ``ST_Intersects(a, b)``, Contains -> ``ST_Contains(a, b)``, ContainedIn -> ``ST_Within(a, b)``:
the same DE-9IM predicates as shapely's STRtree, so the same SAs pass. The class test of the inner side
is written so that it cannot use the GIN index (``classes || '{}'``): with it the planner ANDs a GIN scan
into every GiST probe and a Contains query takes 20x longer (measured in the feasibility study).

What the robot knows that the database does not: the behavior map's own copy of the map (``bm.store``) may
differ from the database — the destination is per robot (``set_destination`` moves ``kg:Destination`` between
goals locally), and an application may change an SA locally. ``reference`` is the map as the database
holds it (the SAs loaded from it, kept current by :class:`kgcop.store.sync.SharedMap`); at ``begin`` the
evaluator compares it with ``bm.store`` and every SA that differs is sent with the query as WKB (a
``unnest(ids, wkbs)`` relation) instead of being read from the table. So the result is always that of the
robot's own map.

The result of a query is a set of ids; the evaluator answers with ``bm.store``'s SA objects, whose
geometry came from the same rows (WKB round-trips exactly), in the in-process order. With
``tsq="shapely"`` (the default) areas are then built in process from that geometry, so the behavior areas
are identical to the in-process path by construction; with ``tsq="postgis"`` they come from PostGIS's GEOS,
which may differ from shapely's in the last bits (``docs/postgis.md``, "Same behavior areas").

A failing database never stops a regeneration: a driver error makes the evaluator answer None (the map
evaluates in process, with the same result) for ``retry_after`` seconds; :attr:`stats` counts queries,
time and fallbacks.
"""
from __future__ import annotations

import contextlib
import time
import warnings
from collections.abc import Mapping
from typing import Any

import shapely
from shapely.geometry import Polygon

from kgcop.runtime import spatial
from kgcop.runtime.compiled import ClassLeaf, FilterNode, Node, Plan, SALeaf
from kgcop.runtime.spatial import SA, SASet
from kgcop.store.db import is_db_error, scrub
from kgcop.store.postgis import PostGISMap

__all__ = ["PostGISEvaluator", "StoreWarning"]

_PREDICATES = {"Intersects": "ST_Intersects", "Contains": "ST_Contains", "ContainedIn": "ST_Within"}


class StoreWarning(UserWarning):
    """The shared map's database misbehaved; kgcop carried on in process (the message says what failed)."""


class PostGISEvaluator:
    """Static filter expressions (and optionally BufferArea/AroundArea) in PostGIS; see the module docstring.

    ``db``: the map's database (its connection is used from the thread that regenerates the behavior map,
    normally the control loop's); ``reference``: SA id -> SA as the database holds it (default: the
    behavior map's knowledge SAs at the first regeneration, i.e. what was loaded from the database);
    ``tsq``: ``"shapely"`` or ``"postgis"``; ``statement_timeout``: seconds a query may run.
    """

    def __init__(self, db: PostGISMap, *, reference: Mapping[str, SA] | None = None, tsq: str = "shapely",
                 statement_timeout: float = 10.0, retry_after: float = 30.0):
        if tsq not in ("shapely", "postgis"):
            raise ValueError(f"tsq must be 'shapely' or 'postgis', got {tsq!r}")
        self.db = db
        self.reference = reference
        self.tsq = tsq
        self.statement_timeout = statement_timeout
        self.retry_after = retry_after
        self.stats: dict[str, Any] = {"regenerations": 0, "queries": 0, "seconds": 0.0, "fallbacks": 0,
                                      "local_sas": 0, "last_error": None}
        self._offline_until = 0.0
        self._configured = False
        self._dirty_ids: frozenset[str] = frozenset()
        self._ref_classes: frozenset[str] = frozenset()
        self._ref_key: Any = None
        self._cache: dict[tuple[str, tuple[Any, ...]], frozenset[str]] = {}

    # -- FilterEvaluator -----------------------------------------------------------------------------------
    def begin(self, bm: Any) -> None:
        """Find what ``bm.store`` holds differently from the database (see the module docstring)."""
        self.stats["regenerations"] += 1
        self._cache.clear()
        if self.reference is None:
            self.reference = {sa.id: sa for sa in bm.knowledge.sas}
        ref = self.reference
        key = (id(ref), len(ref), getattr(ref, "version", None))
        if key != self._ref_key:
            self._ref_classes = frozenset().union(*(sa.classes for sa in ref.values() if not sa.displaceable)) \
                if ref else frozenset()
            self._ref_key = key
        dirty = set()
        store = bm.store
        for sa in store:
            if sa.displaceable:
                continue
            r = ref.get(sa.id)
            if r is None or r.displaceable or not _same(sa, r):
                dirty.add(sa.id)
        for rid, r in ref.items():
            if not r.displaceable and rid not in store:
                dirty.add(rid)
        self._dirty_ids = frozenset(dirty)
        self.stats["local_sas"] = len(dirty)

    def filter(self, node: FilterNode, bm: Any) -> SASet | None:
        """The members of ``node`` computed by one PostGIS query (None: evaluate in process)."""
        if not self._online():
            return None
        params: list[Any] = []
        query = "select r.id from (" + self._relation(node, bm, params, inner=False) + ") r"
        ids = self._ids(query, params)
        if ids is None:
            return None
        members = self._order_leaf_members(node, bm)
        return SASet(sa for sa in members if sa.id in ids)

    def transform(self, plan: Plan, sas: SASet, bm: Any) -> list[list[Polygon] | None] | None:
        """BufferArea / AroundArea of ``sas`` from PostGIS when ``tsq="postgis"`` (else None)."""
        if self.tsq != "postgis" or plan.has_tokens or plan.tsq not in ("BufferArea", "AroundArea") \
                or not len(sas) or not self._online():
            return None
        r = float(plan.tsq_parameters[0])
        if not r > 0:
            return None
        if plan.tsq == "BufferArea":
            expr = "ST_Buffer(s.geom, %s, 'quad_segs=8')"
        else:
            expr = ("case when ST_Area(s.geom) > 0 then ST_Difference(ST_Buffer(s.geom, %s, 'quad_segs=8'), s.geom) "
                    "else ST_Buffer(s.geom, %s, 'quad_segs=8') end")
        ids = [sa.id for sa in sas if sa.id not in self._dirty_ids]
        if not ids:
            return None
        params = [r] * expr.count("%s") + [ids]
        query = (f"select u.id, ST_AsBinary({expr}) from unnest(%s::text[]) u(id) "
                 "join kgcop.sa s on s.id = u.id and not s.displaceable")
        rows = self._run(query, params)
        if rows is None:
            return None
        try:
            geoms = dict(zip((row[0] for row in rows), shapely.from_wkb([bytes(row[1]) for row in rows])))
        except shapely.errors.GEOSException:
            return None
        out: list[list[Polygon] | None] = []
        for sa in sas:
            g = geoms.get(sa.id)
            out.append(None if g is None else spatial.simple_polygons(g))
        return out

    # -- SQL --------------------------------------------------------------------------------------------------
    def _local_relation(self, sas: list[SA], params: list[Any]) -> str:
        params.append([sa.id for sa in sas])
        params.append(list(shapely.to_wkb([sa.geometry for sa in sas])))
        return ("select u.id, ST_GeomFromWKB(u.wkb, 0) as geom "
                "from unnest(%s::text[], %s::bytea[]) as u(id, wkb)")

    def _relation(self, node: Node, bm: Any, params: list[Any], *, inner: bool) -> str:
        """A SQL relation ``(id, geom)`` of the members of ``node`` (``inner``: the class test may not use
        the GIN index, see the module docstring)."""
        store = bm.store
        if isinstance(node, ClassLeaf):
            local = [sa for sa in store.static_by_class(node.cls) if sa.id in self._dirty_ids]
            parts = []
            if node.cls in self._ref_classes:
                test = "(classes || '{}'::text[]) && %s::text[]" if inner else "classes && %s::text[]"
                params.append([node.cls])
                sql = f"select id, geom from kgcop.sa where {test} and not displaceable"
                dirty = sorted(self._dirty_ids)
                if dirty:
                    sql += " and id <> all(%s::text[])"
                    params.append(dirty)
                parts.append(sql)
            if local:
                parts.append(self._local_relation(local, params))
            if not parts:
                return "select null::text as id, null::geometry as geom where false"
            return " union all ".join(parts)
        if isinstance(node, SALeaf):
            if node.sa_id in self._dirty_ids or node.sa_id not in self.reference:  # type: ignore[operator]
                sas = [store.get(node.sa_id)] if node.sa_id in store else []
                if not sas:
                    return "select null::text as id, null::geometry as geom where false"
                return self._local_relation(sas, params)
            params.append(node.sa_id)
            return "select id, geom from kgcop.sa where id = %s and not displaceable"
        a = self._relation(node.first, bm, params, inner=inner)
        b = self._relation(node.second, bm, params, inner=True)
        pred = _PREDICATES[node.fsq]
        return (f"select a.id, a.geom from ({a}) a where exists "
                f"(select 1 from ({b}) b where {pred}(a.geom, b.geom))")

    def _order_leaf_members(self, node: Node, bm: Any) -> list[SA]:
        """The members of the end of ``node``'s first-argument chain, in the in-process order: an FSQ keeps
        a subset of its first argument in that argument's order."""
        while isinstance(node, FilterNode):
            node = node.first
        store = bm.store
        if isinstance(node, ClassLeaf):
            return list(store.static_by_class(node.cls))
        return [store.get(node.sa_id)] if node.sa_id in store else []

    # -- running queries --------------------------------------------------------------------------------------
    def _online(self) -> bool:
        return time.monotonic() >= self._offline_until

    def _ids(self, query: str, params: list[Any]) -> frozenset[str] | None:
        key = (query, tuple(tuple(p) if isinstance(p, list) else p for p in params))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        rows = self._run(query, params)
        if rows is None:
            return None
        ids = frozenset(r[0] for r in rows)
        self._cache[key] = ids
        return ids

    def _run(self, query: str, params: list[Any]) -> list[Any] | None:
        t0 = time.perf_counter()
        try:
            conn = self.db.conn
            if not self._configured:
                conn.execute("select set_config('statement_timeout', %s, false)",
                             (f"{int(self.statement_timeout * 1000)}ms",))
                self._configured = True
            rows = self.db.execute(query, params).fetchall()
        except Exception as exc:
            if not (is_db_error(exc) or hasattr(exc, "problem")):
                raise
            self._offline_until = time.monotonic() + self.retry_after
            self._configured = False
            self.stats["fallbacks"] += 1
            message = scrub(getattr(exc, "problem", exc), self.db.url)
            self.stats["last_error"] = message
            warnings.warn(f"PostGIS evaluation failed ({message}); evaluating in process for the next "
                          f"{self.retry_after:g} s", StoreWarning, stacklevel=2)
            with contextlib.suppress(Exception):   # the connection is broken anyway
                self.db.close()
            return None
        finally:
            self.stats["seconds"] += time.perf_counter() - t0
        self.stats["queries"] += 1
        return rows


def _same(a: SA, b: SA) -> bool:
    """Whether two SAs have the same classes and geometry (identity first: copies share both objects)."""
    if a.classes is not b.classes and a.classes != b.classes:
        return False
    return a.geometry is b.geometry or bool(shapely.equals_exact(a.geometry, b.geometry, tolerance=0.0))
