"""The shared semantic map in PostgreSQL/PostGIS: push a map, read it back, inject behavior areas.

:class:`PostGISMap` is one database (a URL) holding the schema of :mod:`kgcop.store.schema`. It moves
geometry as WKB only (``shapely.to_wkb`` -> ``ST_GeomFromWKB`` / ``ST_AsBinary`` -> ``shapely.from_wkb``
round-trips byte for byte; WKT keeps 15 digits and would not), SRID 0, map-frame metres.

What comes back from the database is checked like a file: every SA's geometry goes through the same
check as a map file's (:func:`kgcop.runtime.values.check_geometry`), its classes must be SA classes of the
vocabulary, a ``direction`` annotation must be a 2-vector, an injected BA goes through
:meth:`kgcop.runtime.behavior_map.BehaviorMap.check_injection`. Errors name the redacted URL and table as
the "file" and the SA or BA id as the node; a database that cannot be reached or used is
:class:`~kgcop.store.db.DatabaseUnavailable` (exit 2).
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from decimal import Decimal
from typing import Any, Self

import shapely

from kgcop.errors import InvalidInput, KgcopError, UnreadableInput
from kgcop.runtime import spatial
from kgcop.runtime.compiled import KG, Vocabulary
from kgcop.runtime.spatial import SA
from kgcop.runtime.values import check_geometry
from kgcop.store import schema
from kgcop.store.db import DatabaseUnavailable, connect, driver, redact, scrub
from kgcop.units import MIN_AREA

__all__ = ["PostGISMap", "PushReport", "StoredBA", "annotations_from_json", "annotations_to_json"]

#: classes of physical bodies, which need an area (the loaders refuse them without one: kgcop.knowledge.checks)
PHYSICAL_CLASSES = (KG + "Wall", KG + "Pillar")


def has_area(geom: Any) -> bool:
    """Whether ``geom`` has an area (a polygon of at least :data:`kgcop.units.MIN_AREA` m²)."""
    return geom.geom_type in ("Polygon", "MultiPolygon") and geom.area >= MIN_AREA


def drawn_as(geom: Any) -> str:
    return f"a {geom.geom_type} of {geom.area:.2g} m²" if geom.geom_type in ("Polygon", "MultiPolygon") \
        else f"a {geom.geom_type}"


def short_class(iri: str) -> str:
    return "kg:" + iri[len(KG):] if iri.startswith(KG) else iri.rsplit("#", 1)[-1].rsplit("/", 1)[-1]


@dataclass(frozen=True)
class PushReport:
    """What :meth:`PostGISMap.push` did: SAs written and removed, classes written, seconds taken."""

    written: int
    removed: int
    classes: int
    seconds: float


@dataclass(frozen=True)
class StoredBA:
    """An injected BA as stored: its id, the paper's structure, the seconds of lifetime left when it was
    read (None: until removed; <= 0: expired), who injected it, when (Unix time, database clock)."""

    id: str
    ba: dict[str, Any]
    remaining: float | None
    origin: str | None
    created: float | None = None


def _plain_json(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return [_plain_json(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain_json(v) for k, v in value.items()}
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, (float, Decimal)):
        f = float(value)
        return f if math.isfinite(f) else str(value)
    return str(value)


def annotations_to_json(annotations: Mapping[str, Any]) -> str:
    """An SA's annotations as a JSON object (tuples as arrays; values JSON has no type for as strings)."""
    return json.dumps(_plain_json(dict(annotations)), allow_nan=False, sort_keys=True)


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


def annotations_from_json(obj: Any, sa_id: str, where: str) -> dict[str, Any]:
    """The annotations of SA ``sa_id`` read from the database (arrays as tuples, as the compiler gives them;
    a ``direction`` checked and normalised to a unit vector)."""
    if not isinstance(obj, dict):
        raise InvalidInput(f"SA {sa_id}: annotations must be a JSON object, got {type(obj).__name__}",
                           file=where, node=sa_id, fix="store a JSON object such as {\"direction\": [1, 0]}")
    out = {str(k): _tuples(v) for k, v in obj.items()}
    if "direction" in out:
        d = out["direction"]
        try:
            if not isinstance(d, tuple) or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in d):
                raise TypeError
            out["direction"] = spatial.unit_vector(d)
        except (TypeError, ValueError):
            raise InvalidInput(f"SA {sa_id}: direction {obj['direction']!r} is not a 2-vector", file=where,
                               node=sa_id, fix="store \"direction\": [1, 0]") from None
    return out


class PostGISMap:
    """One shared semantic map database (see the module docstring). ``purpose`` names the connection in
    ``pg_stat_activity``; ``origin`` is written with every change this object makes (the ``kgcop.origin``
    setting the change feed reports, so that a robot can skip its own echoes)."""

    def __init__(self, url: str, *, purpose: str = "kgcop", origin: str | None = None):
        self.url = url
        self.shown = redact(url)
        self.purpose = purpose
        self.origin = origin
        self._conn: Any = None
        #: queries run on this object's connection (for the database-load figures)
        self.queries = 0

    # -- connection ------------------------------------------------------------------------------------------
    @property
    def conn(self) -> Any:
        if self._conn is None or self._conn.closed:
            self._conn = connect(self.url, purpose=self.purpose)
            if self.origin is not None:
                self._conn.execute("select set_config('kgcop.origin', %s, false)", (self.origin,))
        return self._conn

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.close()
            finally:
                self._conn = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def where(self, table: str) -> str:
        """How messages name a table of this database: ``<redacted URL> (kgcop.<table>)``."""
        return f"{self.shown} (kgcop.{table})"

    @contextmanager
    def guarded(self, what: str) -> Iterator[None]:
        """Turn a driver error while doing ``what`` into DatabaseUnavailable (exit 2) naming the URL."""
        psycopg = driver()
        try:
            yield
        except KgcopError:
            raise
        except psycopg.errors.InvalidSchemaName:
            raise self._no_schema() from None
        except psycopg.errors.UndefinedTable:
            raise self._no_schema() from None
        except psycopg.Error as exc:
            raise DatabaseUnavailable(f"{what} failed: {scrub(exc, self.url)}", file=self.shown,
                                      fix="check the server and that the database holds a kgcop map "
                                          "(kgcop map push MAP --db URL)") from None

    def _no_schema(self) -> UnreadableInput:
        return UnreadableInput("the database holds no kgcop map (no kgcop schema)", file=self.shown,
                               fix="push one first: kgcop map push MAP.geojson --db URL")

    def execute(self, query: str, params: Sequence[Any] | None = None) -> Any:
        self.queries += 1
        return self.conn.execute(query, params)

    # -- schema ----------------------------------------------------------------------------------------------
    def schema_version(self) -> int | None:
        """The schema version the database holds, or None when it holds no kgcop schema."""
        with self.guarded("reading the schema version"):
            row = self.execute("select to_regclass('kgcop.meta') is not null").fetchone()
            if not row[0]:
                return None
            row = self.execute("select value from kgcop.meta where key = 'schema_version'").fetchone()
        try:
            return int(row[0]) if row else 0
        except ValueError:
            return 0

    def require_schema(self) -> None:
        """Raise UnreadableInput (exit 2) unless the database holds this kgcop's schema version."""
        v = self.schema_version()
        if v is None:
            raise self._no_schema()
        if v != schema.SCHEMA_VERSION:
            raise UnreadableInput(f"the database holds kgcop schema version {v}; this kgcop reads version "
                                  f"{schema.SCHEMA_VERSION}", file=self.shown,
                                  fix="push the map again into a fresh database with this kgcop version")

    def ensure_schema(self) -> bool:
        """Create the schema if the database has none (PostGIS must be available); True if it was created."""
        v = self.schema_version()
        if v is not None:
            self.require_schema()
            return False
        with self.guarded("creating the kgcop schema"):
            has_postgis = self.execute("select 1 from pg_extension where extname = 'postgis'").fetchone()
            if not has_postgis:
                available = self.execute(
                    "select 1 from pg_available_extensions where name = 'postgis'").fetchone()
                if not available:
                    raise UnreadableInput("the database server has no PostGIS extension", file=self.shown,
                                          fix="install it (Debian: apt-get install postgresql-15-postgis-3)")
                try:
                    self.execute("create extension if not exists postgis")
                except driver().errors.InsufficientPrivilege:
                    raise UnreadableInput("PostGIS is not enabled in this database and this user may not "
                                          "enable it", file=self.shown,
                                          fix="ask the database owner to run CREATE EXTENSION postgis") from None
            with self.conn.transaction():
                self.execute(schema.DDL)
        return True

    # -- pushing a map -------------------------------------------------------------------------------------
    def push(self, sas: Iterable[SA], vocabulary: Vocabulary, *, append: bool = False,
             name: str | None = None, crs: tuple[str, str] | None = None) -> PushReport:
        """Write the SAs of a map and its class hierarchy in one transaction.

        Without ``append`` the pushed SAs replace the map (every row whose ``owner`` is NULL); rows written by
        robots and injected BAs stay. With ``append`` the SAs are added or updated and nothing is removed.
        ``crs`` = (name, label) is the CRS the coordinates are in (:class:`kgcop.crs.MapCRS`; None: kgcop's
        local map frame), kept in ``kgcop.meta`` (``crs``, ``crs_label``) for the outputs of the robots that
        read the map; appending in another CRS than the stored map's is refused.
        """
        from psycopg.types.json import Jsonb

        t0 = time.perf_counter()
        self.ensure_schema()
        if append:
            stored = self.map_crs()
            if (stored[0] if stored else None) != (crs[0] if crs else None):
                def say(c: tuple[str, str] | None) -> str:
                    return c[1] if c else "kgcop's local map frame (no CRS)"
                raise InvalidInput(f"the map files are in {say(crs)}, but the map in the database is in "
                                   f"{say(stored)}", file=self.where("meta"), node="crs",
                                   fix="push the files without --append (replacing the map), or reproject them")
        sas = list(sas)
        used = set().union(*(sa.classes for sa in sas)) if sas else set()
        classes = {c: vocabulary.closure(c) for c in (*vocabulary.classes, *used)}
        for c in list(classes):
            for s in classes[c]:
                classes.setdefault(s, vocabulary.closure(s))
        with self.guarded("pushing the map"), self.conn.transaction():
            self.queries += 1
            with self.conn.cursor() as cur:
                cur.executemany(
                    "insert into kgcop.sa_class (iri, superclasses, displaceable) values (%s, %s, %s) "
                    "on conflict (iri) do update set superclasses = excluded.superclasses, "
                    "displaceable = excluded.displaceable",
                    [(c, sorted(s), vocabulary.class_displaceable.get(c)) for c, s in sorted(classes.items())])
            self.execute("create temporary table kgcop_push (id text, classes text[], annotations jsonb, "
                         "displaceable boolean, geom geometry) on commit drop")
            hexes = shapely.to_wkb([sa.geometry for sa in sas], hex=True) if sas else []
            with self.conn.cursor() as cur, cur.copy(
                    "copy kgcop_push (id, classes, annotations, displaceable, geom) from stdin") as cp:
                for sa, wkb in zip(sas, hexes):
                    cp.write_row((sa.id, sorted(sa.classes), Jsonb(json.loads(annotations_to_json(sa.annotations))),
                                  bool(sa.displaceable), wkb))
            removed = 0
            if not append:
                removed = self.execute(
                    "delete from kgcop.sa s where s.owner is null and not exists "
                    "(select 1 from kgcop_push p where p.id = s.id)").rowcount
            self.execute(
                "insert into kgcop.sa (id, classes, annotations, displaceable, geom, owner) "
                "select id, classes, annotations, displaceable, geom, null from kgcop_push "
                "on conflict (id) do update set classes = excluded.classes, annotations = excluded.annotations, "
                "displaceable = excluded.displaceable, geom = excluded.geom, owner = null, "
                "updated_at = clock_timestamp()")
            from kgcop import __version__
            meta = {"pushed_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "pushed_by": f"kgcop {__version__}", **({"map_name": name} if name else {}),
                    **({"crs": crs[0], "crs_label": crs[1]} if crs else {})}
            if crs is None:
                self.execute("delete from kgcop.meta where key in ('crs', 'crs_label')")
            with self.conn.cursor() as cur:
                cur.executemany("insert into kgcop.meta (key, value) values (%s, %s) "
                                "on conflict (key) do update set value = excluded.value", list(meta.items()))
        with self.guarded("analyzing the map"):
            self.execute("analyze kgcop.sa")
        return PushReport(written=len(sas), removed=removed, classes=len(classes),
                          seconds=time.perf_counter() - t0)

    # -- reading the map -----------------------------------------------------------------------------------
    def map_crs(self) -> tuple[str, str] | None:
        """(name, label) of the CRS the map was pushed in (``kgcop.meta``), or None: kgcop's local map frame."""
        self.require_schema()
        with self.guarded("reading the map's CRS"):
            rows = dict(self.execute("select key, value from kgcop.meta where key in ('crs', 'crs_label')")
                        .fetchall())
        return (rows["crs"], rows.get("crs_label") or rows["crs"]) if rows.get("crs") else None

    def load_classes(self) -> dict[str, tuple[frozenset[str], bool | None]]:
        """The class table: IRI -> (the class and its superclasses, displaceable default or None)."""
        self.require_schema()
        with self.guarded("reading the class hierarchy"):
            rows = self.execute("select iri, superclasses, displaceable from kgcop.sa_class").fetchall()
        return {iri: (frozenset(sup), disp) for iri, sup, disp in rows}

    def load_sas(self, vocabulary: Vocabulary | None = None, *, ids: Iterable[str] | None = None) -> list[SA]:
        """The SAs of the database sorted by id (all, or those of ``ids``), checked like a map file's.

        ``vocabulary``: the SA classes every SA's classes must belong to (default: the class table).
        """
        self.require_schema()
        known: Mapping[str, Any] = vocabulary.classes if vocabulary is not None else self.load_classes()
        query = ("select id, classes, annotations, displaceable, ST_AsBinary(geom), owner from kgcop.sa "
                 "{} order by id collate \"C\"")
        with self.guarded("reading the semantic annotations"):
            if ids is None:
                rows = self.execute(query.format("")).fetchall()
            else:
                rows = self.execute(query.format("join unnest(%s::text[]) u(uid) on u.uid = id"),
                                    (list(ids),)).fetchall()
        return self.sas_from_rows(rows, known)

    def sas_from_rows(self, rows: Sequence[Sequence[Any]], known: Mapping[str, Any]) -> list[SA]:
        """SAs from rows ``(id, classes, annotations, displaceable, wkb, owner)``, checked (see load_sas)."""
        where = self.where("sa")
        if not rows:
            return []
        try:
            geoms = shapely.from_wkb([bytes(r[4]) for r in rows], on_invalid="raise")
        except shapely.errors.GEOSException:
            geoms = [None] * len(rows)   # find the one row at fault below
        out = []
        for row, geom in zip(rows, geoms):
            sa_id, classes, annotations, displaceable, wkb = row[:5]
            if geom is None:
                try:
                    geom = shapely.from_wkb(bytes(wkb))
                except shapely.errors.GEOSException as exc:
                    raise InvalidInput(f"SA {sa_id}: geometry is not readable WKB ({exc})", file=where,
                                       node=sa_id, fix="store geometry with ST_GeomFromWKB/ST_GeomFromText") from None
            try:
                check_geometry(geom, sa_id)
            except InvalidInput as exc:
                raise exc.at(where, sa_id) from None
            unknown = sorted(c for c in classes if c not in known)
            if unknown:
                raise InvalidInput(f"SA {sa_id}: class {unknown[0]} is not a semantic annotation class of the map",
                                   file=where, node=sa_id,
                                   fix="store class IRIs listed in kgcop.sa_class (push the map with kgcop map push)")
            physical = next((c for c in PHYSICAL_CLASSES if c in classes), None)
            if physical is not None and not has_area(geom):
                raise InvalidInput(
                    f"{sa_id} is a {short_class(physical)} (a physical body) drawn as {drawn_as(geom)}, which has no "
                    "area: the controller keeps the robot out of areas only, so it would drive through it",
                    file=where, node=sa_id,
                    fix="draw it as a polygon (its footprint), e.g. buffer the line or point by half the body's "
                        "thickness (shapely: geom.buffer(0.1); QGIS: Vector > Geoprocessing > Buffer)")
            out.append(SA(sa_id, frozenset(classes), geom, bool(displaceable),
                          annotations_from_json(annotations, sa_id, where)))
        return out

    def counts(self) -> dict[str, int]:
        """Rows per table: ``sa`` (all), ``map`` (owner NULL), ``classes``, ``behavior_areas``."""
        self.require_schema()
        with self.guarded("counting rows"):
            row = self.execute("select (select count(*) from kgcop.sa), "
                               "(select count(*) from kgcop.sa where owner is null), "
                               "(select count(*) from kgcop.sa_class), "
                               "(select count(*) from kgcop.behavior_area)").fetchone()
        return dict(zip(("sa", "map", "classes", "behavior_areas"), (int(v) for v in row)))

    # -- displaceable SAs written by robots ----------------------------------------------------------------
    def write_displaceable(self, upserts: Sequence[tuple[str, Sequence[str], str, bytes, str]],
                           deletes: Sequence[str] = ()) -> None:
        """Upsert displaceable SAs ``(id, classes, annotations JSON, WKB, owner)`` and delete ``deletes``, in
        one transaction (one notification per statement)."""
        with self.conn.transaction():
            if upserts:
                self.queries += 1
                with self.conn.cursor() as cur:
                    cur.execute(
                        "insert into kgcop.sa (id, classes, annotations, displaceable, geom, owner) "
                        "select u.id, string_to_array(u.classes, ' '), u.annotations::jsonb, true, "
                        "ST_GeomFromWKB(u.wkb, 0), u.owner "
                        "from unnest(%s::text[], %s::text[], %s::text[], %s::bytea[], %s::text[]) "
                        "as u(id, classes, annotations, wkb, owner) "
                        "on conflict (id) do update set classes = excluded.classes, "
                        "annotations = excluded.annotations, geom = excluded.geom, owner = excluded.owner, "
                        "displaceable = true, updated_at = clock_timestamp()",
                        ([u[0] for u in upserts], [" ".join(u[1]) for u in upserts], [u[2] for u in upserts],
                         [u[3] for u in upserts], [u[4] for u in upserts]))
            if deletes:
                self.execute("delete from kgcop.sa where id = any(%s) and displaceable", (list(deletes),))

    def remove_owned(self, owner: str) -> int:
        """Delete every SA written by ``owner`` (a robot leaving the fleet); returns how many."""
        with self.guarded("removing a robot's SAs"):
            return int(self.execute("delete from kgcop.sa where owner = %s", (owner,)).rowcount)

    # -- injected behavior areas ---------------------------------------------------------------------------
    def inject(self, ba: Mapping[str, Any], polygon: Any, *, lifetime: float | None = None,
               ba_id: str | None = None) -> str:
        """Store an injected BA (already checked) with its polygon (map frame) and lifetime (s, database
        clock); returns its id. An existing id is replaced (its lifetime starts again)."""
        from psycopg.types.json import Jsonb

        self.require_schema()
        with self.guarded("injecting the behavior area"):
            self.execute("delete from kgcop.behavior_area where expires_at < clock_timestamp()")
            if ba_id is None:
                row = self.execute("select coalesce(max(substring(id from '^ba_([0-9]+)$')::bigint), 0) + 1 "
                                   "from kgcop.behavior_area").fetchone()
                ba_id = f"ba_{row[0]}"
            body = {k: v for k, v in dict(ba).items() if k not in ("id", "lifetime")}
            self.execute(
                "insert into kgcop.behavior_area (id, ba, geom, lifetime, expires_at, origin) "
                "values (%s, %s, ST_GeomFromWKB(%s, 0), %s, clock_timestamp() + %s * interval '1 second', %s) "
                "on conflict (id) do update set ba = excluded.ba, geom = excluded.geom, lifetime = excluded.lifetime, "
                "created_at = clock_timestamp(), expires_at = excluded.expires_at, origin = excluded.origin",
                (ba_id, Jsonb(_plain_json(body)), shapely.to_wkb(polygon), lifetime, lifetime, self.origin))
        return ba_id

    def remove_ba(self, ba_id: str) -> bool:
        """Delete injected BA ``ba_id``; False if there was none."""
        self.require_schema()
        with self.guarded("removing the behavior area"):
            return self.execute("delete from kgcop.behavior_area where id = %s", (ba_id,)).rowcount > 0

    def load_bas(self, ids: Iterable[str] | None = None) -> list[StoredBA]:
        """The injected BAs that have not expired (all, or those of ``ids``), with their remaining lifetime."""
        query = ("select id, ba, extract(epoch from expires_at - clock_timestamp())::float8, origin, "
                 "extract(epoch from created_at)::float8 "
                 "from kgcop.behavior_area where (expires_at is null or expires_at > clock_timestamp()) {} "
                 "order by created_at, id")
        with self.guarded("reading the injected behavior areas"):
            if ids is None:
                rows = self.execute(query.format("")).fetchall()
            else:
                rows = self.execute(query.format("and id = any(%s)"), (list(ids),)).fetchall()
        return [StoredBA(r[0], dict(r[1]), None if r[2] is None else float(r[2]), r[3], r[4]) for r in rows]

    # -- load figures ------------------------------------------------------------------------------------------
    def database_stats(self) -> dict[str, Any]:
        """Counters of this database from ``pg_stat_database`` (commits, rows read/written, blocks) and the
        sessions connected now."""
        with self.guarded("reading the statistics"):
            row = self.execute(
                "select xact_commit, xact_rollback, tup_returned, tup_fetched, tup_inserted, tup_updated, "
                "tup_deleted, blks_read, blks_hit from pg_stat_database where datname = current_database()"
            ).fetchone()
            sessions = self.execute("select count(*) from pg_stat_activity where datname = current_database()"
                                    ).fetchone()[0]
        keys = ("commits", "rollbacks", "rows_returned", "rows_fetched", "rows_inserted", "rows_updated",
                "rows_deleted", "blocks_read", "blocks_hit")
        return {**dict(zip(keys, (int(v) for v in row))), "sessions": int(sessions)}
