"""``kgcop map``: the shared semantic map in a PostgreSQL/PostGIS database (``docs/postgis.md``).

    kgcop map push MAP... --db URL [--append] [--name NAME] [--origin LAT,LON]
    kgcop map inject --db URL BA.json [--lifetime S] [--id ID] [--behaviors FILE...]
    kgcop map remove --db URL BA_ID
    kgcop map info --db URL

``push`` loads the map files exactly as ``kgcop behavior-map --map`` does (same checks, same messages),
creates the kgcop schema if the database has none, and replaces the map's SAs (rows the robots write and
injected BAs stay; ``--append`` adds and updates without removing). The CRS the maps are in (a projected
``crs`` taken as it is, or the local frame a geographic map is projected into around ``--origin``) is kept
with the map, and ``kgcop behavior-map --db`` names it in its output. ``inject`` stores a behavior area in the
paper's structure (``EB_type``, ``EB_parameter_type``, ``EB_parameter_value``, ``intention_type``,
``coordinates_x``, ``coordinates_y``, optional ``remove_at_every_loop``, ``id``, ``lifetime`` in s), or a
list of them, checked as a scenario's injected BA is; every robot on the map receives it through
LISTEN/NOTIFY. ``remove`` deletes an injected BA; ``info`` prints what the database holds.

URLs are libpq's (``postgresql://USER@HOST[:PORT]/DBNAME``, ``?host=/socket/dir`` for a Unix socket); keep
passwords in ``~/.pgpass`` or ``PGPASSWORD``: messages show URLs with the password elided. Exit 2 when the
database cannot be reached, the files cannot be read, or the database holds no kgcop map; 1 when an input
was read but is wrong.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from kgcop.cli import _args
from kgcop.errors import InvalidInput, KgcopError, UnreadableInput

#: largest BA file read (bytes)
MAX_BA_FILE_BYTES = 1 << 20


def _db_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--db", required=True, metavar="URL", help="PostgreSQL connection URL, e.g. postgresql://kgcop@db/site")


def _lifetime(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number of seconds")
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The subcommands of ``kgcop map``."""
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = sub.add_parser("push", help="load map files into the database (replaces the map's SAs)",
                       description="Load semantic map files into the database: SAs with classes, annotations, "
                                   "displaceability and geometry, and the class hierarchy.")
    p.add_argument("maps", nargs="+", metavar="MAP", help="semantic map file(s) (.geojson, .ttl or .jsonld)")
    _db_argument(p)
    p.add_argument("--append", action="store_true", help="add and update SAs, remove none")
    p.add_argument("--name", help="a name for the map (kept in kgcop.meta)")
    _args.add_origin(p)
    p = sub.add_parser("inject", help="inject behavior area(s) for every robot on the map",
                       description="Store behavior area(s) in the paper's structure; every robot on the map "
                                   "receives them within milliseconds (LISTEN/NOTIFY).")
    _db_argument(p)
    p.add_argument("ba", type=Path, metavar="BA.json", help="a BA object or a list of them (JSON)")
    p.add_argument("--lifetime", type=_lifetime, metavar="S",
                   help="seconds after which the BA disappears (overrides the file's 'lifetime'; default: until removed)")
    p.add_argument("--id", dest="ba_id", metavar="ID", help="id of the BA (one BA only; default: the file's 'id' or ba_<n>)")
    p.add_argument("--behaviors", nargs="+", metavar="FILE", default=[],
                   help="application files that define further EB types or intentions the BA may use")
    p = sub.add_parser("remove", help="remove an injected behavior area", description="Remove an injected BA.")
    _db_argument(p)
    p.add_argument("ba_id", metavar="BA_ID", help="id of the injected BA")
    p = sub.add_parser("info", help="what the database holds", description="Schema version, counts, map name.")
    _db_argument(p)


def run(args: argparse.Namespace) -> int:
    return {"push": _push, "inject": _inject, "remove": _remove, "info": _info}[args.action](args)


def _push(args: argparse.Namespace) -> int:
    from kgcop.assembly import compile_sources
    from kgcop.store.postgis import PostGISMap

    files = [str(m) for m in args.maps]
    knowledge = compile_sources(files, origin=args.origin)   # errors name the file, as for behavior-map --map
    if not knowledge.sas:
        raise InvalidInput("the map files hold no semantic annotation (no feature with an SA class and a geometry)",
                           file=files[0], fix="name GeoJSON/Turtle map files")
    crs = _map_crs(knowledge, files)
    with PostGISMap(args.db, purpose="kgcop-map-push") as db:
        report = db.push(knowledge.sas, knowledge.vocabulary, append=args.append,
                         name=args.name or ", ".join(Path(f).name for f in files),
                         crs=None if crs is None else (crs.name, crs.label))
        counts = db.counts()
    removed = f", {report.removed} removed" if report.removed else ""
    print(f"pushed {report.written} SAs ({report.classes} classes{removed}) to {db.shown} in "
          f"{report.seconds:.2f} s; the database holds {counts['map']} map SAs, {counts['sa'] - counts['map']} "
          f"written by robots, {counts['behavior_areas']} injected BAs")
    return 0


def _map_crs(knowledge: Any, files: list[str]) -> Any:
    """The CRS the pushed map's coordinates are in (:func:`kgcop.crs.resolve_crs` on the maps read), or None."""
    from kgcop.crs import centre_of, resolve_crs
    at = centre_of(sa.geometry for sa in knowledge.sas if not sa.displaceable)
    return resolve_crs(None, files, at=at, frame=knowledge.frame)


def _read_bas(path: Path) -> list[dict[str, Any]]:
    from kgcop.knowledge.io import _json_loads, _read_text

    try:
        if path.is_file() and path.stat().st_size > MAX_BA_FILE_BYTES:
            raise UnreadableInput(f"file is larger than {MAX_BA_FILE_BYTES} bytes", file=str(path),
                                  fix="inject fewer BAs per file")
    except OSError:
        pass
    doc = _json_loads(_read_text(path), str(path))
    items = doc if isinstance(doc, list) else [doc]
    if not items or not all(isinstance(b, dict) for b in items):
        raise InvalidInput("a BA file holds one BA (a JSON object in the paper's structure) or a list of them",
                           file=str(path), fix='write {"EB_type": "stop", "EB_parameter_type": [], ...}')
    return items


def _inject(args: argparse.Namespace) -> int:
    from kgcop.assembly import compile_sources
    from kgcop.runtime.behavior_map import BehaviorMap
    from kgcop.store.postgis import PostGISMap

    items = _read_bas(args.ba)
    if args.ba_id is not None and len(items) != 1:
        raise InvalidInput(f"--id names one BA, but {args.ba} holds {len(items)}", node="--id",
                           fix="drop --id and give each BA an 'id' in the file")
    knowledge = compile_sources([str(f) for f in args.behaviors])
    checker = BehaviorMap(knowledge)
    checked = []
    for i, raw in enumerate(items):
        where = f"[{i}]" if len(items) > 1 else ""
        ba = dict(raw)
        lifetime = args.lifetime if args.lifetime is not None else ba.pop("lifetime", None)
        ba.pop("lifetime", None)
        ba_id = args.ba_id if args.ba_id is not None else ba.pop("id", None)
        ba.pop("id", None)
        if ba_id is not None and (not isinstance(ba_id, str) or not ba_id or len(ba_id) > 200):
            raise InvalidInput(f"id {ba_id!r} is not a non-empty string of at most 200 characters",
                               file=str(args.ba), node=f"{where}id" if where else "id")
        try:
            area = checker.check_injection(ba, lifetime=lifetime, now=0.0, where="", resolve=False)
        except KgcopError as exc:
            field = getattr(exc, "field", ())
            node = where + "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if where or j else k)
                                   for j, k in enumerate(field))
            if field and field[0] == "duration":
                node = f"{where}.lifetime" if where else "lifetime"
            raise exc.at(str(args.ba), node or None) from None
        checked.append((ba, area.polygon, lifetime, ba_id))
    with PostGISMap(args.db, purpose="kgcop-map-inject", origin="kgcop-map-inject") as db:
        ids = []
        with db.guarded("injecting"), db.conn.transaction():
            for ba, polygon, lifetime, ba_id in checked:
                ids.append(db.inject(ba, polygon, lifetime=lifetime, ba_id=ba_id))
    for (_, _, lifetime, _), ba_id in zip(checked, ids):
        life = f" for {lifetime:g} s" if lifetime is not None else " until removed"
        print(f"injected {ba_id}{life} into {db.shown}")
    return 0


def _remove(args: argparse.Namespace) -> int:
    from kgcop.store.postgis import PostGISMap

    with PostGISMap(args.db, purpose="kgcop-map-remove") as db:
        if not db.remove_ba(args.ba_id):
            raise InvalidInput(f"the database holds no injected BA {args.ba_id!r}", file=db.shown,
                               node=args.ba_id, fix="kgcop map info --db URL lists them")
    print(f"removed {args.ba_id} from {db.shown}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from kgcop.store.postgis import PostGISMap

    with PostGISMap(args.db, purpose="kgcop-map-info") as db:
        db.require_schema()
        counts = db.counts()
        with db.guarded("reading the map"):
            meta = dict(db.execute("select key, value from kgcop.meta order by key").fetchall())
            owners = db.execute("select owner, count(*) from kgcop.sa where owner is not null group by owner "
                                "order by owner").fetchall()
        bas = db.load_bas()
    print(f"{db.shown}: kgcop schema version {meta.get('schema_version')}, map {meta.get('map_name', '?')!r} "
          f"pushed {meta.get('pushed_at', '?')} by {meta.get('pushed_by', '?')}")
    print(f"  {counts['map']} map SAs, {counts['classes']} classes, {counts['behavior_areas']} injected BAs stored")
    for owner, n in owners:
        print(f"  {n} SA(s) written by {owner}")
    for b in bas:
        left = "until removed" if b.remaining is None else f"{b.remaining:.1f} s left"
        print(f"  BA {b.id}: {b.ba.get('EB_type')} ({b.ba.get('intention_type')}), {left}")
    return 0
