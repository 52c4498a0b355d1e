"""``kgcop behavior-map``: the behavior map of a semantic map and SB files, as GeoJSON (and a PNG).

    kgcop behavior-map --map MAP... --behaviors FILE... [--robot X,Y,THETA] [--goal ID] --out BM.geojson [--png BM.png]

The output is a GeoJSON FeatureCollection with one Feature per behavior area: its geometry is the BA's
polygon (metres, map frame) and its properties are the paper's BA fields (``EB_type``,
``EB_parameter_type``, ``EB_parameter_value`` in SI, ``intention_type``, ``coordinates_x``,
``coordinates_y``, ``remove_at_every_loop``) plus ``semantic_behavior``, ``source_sas`` and ``id``.
``--crs`` names the projected CRS (metres) the map is in
(default: the map's own GeoJSON ``crs`` member); it is written as the output's ``crs`` member, so QGIS
places the behavior map where the map is. ``--robot`` places the robot SA (a disc of ``--robot-radius`` m); ``--goal`` makes that Goal SA the
destination. Warnings (e.g. an SB that yields nothing) go to stderr; they do not change the exit code.

With ``--out BM.ttl`` (or ``.jsonld``, ``.nt``, ``.rdf``, ``.n3``) the behavior map is written as RDF (any
other extension: GeoJSON): each BA a ``kg:BehaviorArea`` with its paper fields, a GeoSPARQL ``geo:asWKT``
geometry and PROV links to its SB and SAs (:mod:`kgcop.knowledge.rdf_out`, docs/analysis.md); ``--crs``
does not apply to it (the WKT is in map-frame metres).

With ``--db URL`` the SAs come from a PostGIS database (``kgcop map push``) and the static spatial queries
run there (``docs/postgis.md``); the output is the same as with the map files.
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections import Counter
from pathlib import Path

from kgcop.cli import _args
from kgcop.errors import InvalidInput, KgcopError, printable

#: largest robot footprint radius (m) accepted, as in the scenario schema
MAX_RADIUS = 5.0


def _pose(text: str) -> tuple[float, float, float]:
    try:
        return _args.pose(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _radius(text: str) -> float:
    try:
        r = _args.number(text)
    except ValueError:
        r = float("nan")
    if not (0 < r <= MAX_RADIUS):
        raise argparse.ArgumentTypeError(f"{printable(text)!r} is not a radius in metres (0 < r <= {MAX_RADIUS:g})")
    return r


def _crs_members(args: argparse.Namespace, bm: object, db: object = None) -> dict:
    """The output's ``crs`` member (GeoJSON 2008, as GDAL / QGIS read it) and a ``frame`` note: ``--crs``,
    the CRS the maps declare or were projected into (``--origin``), or the one the database keeps."""
    from kgcop.crs import MapCRS, centre_of, resolve_crs
    at = centre_of(sa.geometry for sa in bm.store if not sa.displaceable)  # type: ignore[attr-defined]
    stored = None
    if db is not None:
        kept = db.map_crs()  # type: ignore[attr-defined]
        stored = None if kept is None else MapCRS(name=kept[0], label=kept[1], source=db.where("meta"))  # type: ignore[attr-defined]
    crs = resolve_crs(getattr(args, "crs", None), args.maps or (), at=at,
                      frame=bm.knowledge.frame, stored=stored)  # type: ignore[attr-defined]
    if crs is None:
        return {"frame": "the map frame of the semantic map (metres, no CRS given)"}
    return {"crs": crs.geojson_member(), "frame": crs.label}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``kgcop behavior-map``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--map", dest="maps", action="extend", nargs="+", metavar="MAP",
                        help="semantic map file(s) (.geojson, .ttl or .jsonld)")
    source.add_argument("--db", metavar="URL", help="read the semantic map from this PostGIS database instead")
    parser.add_argument("--tsq", choices=("shapely", "postgis"), default="shapely",
                        help="with --db: where static BufferArea/AroundArea run (default shapely, on the fetched geometry)")
    parser.add_argument("--behaviors", required=True, nargs="+", metavar="FILE",
                        help="semantic behavior files (.ttl or .jsonld)")
    parser.add_argument("--robot", type=_pose, metavar="X,Y,THETA",
                        help="robot pose in the map frame (m, m, rad); places the robot SA")
    parser.add_argument("--robot-radius", type=_radius, default=0.3, metavar="R",
                        help="robot footprint radius in metres (default 0.3)")
    parser.add_argument("--goal", metavar="ID", help="id of the Goal SA that is the current destination")
    parser.add_argument("--out", required=True, metavar="BM.geojson",
                        help="where to write the behavior map; the format follows the extension: RDF for .ttl, "
                             ".jsonld, .nt, .rdf, .n3, GeoJSON for anything else (.geojson)")
    parser.add_argument("--png", metavar="BM.png", help="also draw the semantic map and the BAs into a PNG")
    _args.add_origin(parser)
    parser.add_argument("--crs", metavar="CRS", help="projected CRS (metres) the map coordinates are in, e.g. "
                        "EPSG:25832; written as the output's crs member (default: the map's own crs member)")


def run(args: argparse.Namespace) -> int:
    """Build the behavior map and write it; returns the exit code."""
    from kgcop.assembly import build_behavior_map

    files = [*(args.maps or []), *args.behaviors]
    if args.db and args.origin is not None:
        raise InvalidInput("--origin applies to map files (--map); a map in the database is in the frame it was "
                           "pushed in", node="--origin", fix="give --origin to kgcop map push instead")
    _args.check_output_file(Path(args.out), "--out")
    if args.png:
        _args.check_output_file(Path(args.png), "--png")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if args.db:   # --- PostGIS store hook (issue 16) ---
                from kgcop.store.evaluator import PostGISEvaluator
                from kgcop.store.knowledge import compile_with_store
                from kgcop.store.postgis import PostGISMap
                db = PostGISMap(args.db, purpose="kgcop-behavior-map")
                bm = build_behavior_map(compile_with_store(args.behaviors, db), robot_radius=args.robot_radius)
                bm.evaluator = PostGISEvaluator(db, tsq=args.tsq)
            else:
                bm = build_behavior_map(files, robot_radius=args.robot_radius, origin=args.origin)
        except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
            raise exc.locate(files) from None
        if args.goal:
            set_goal(bm, args.goal)
        try:
            if args.robot:
                bm.set_robot_pose(*args.robot)
            bas = bm.bas
        except KgcopError as exc:
            raise exc.locate(files) from None
    notes = list(dict.fromkeys(str(w.message) for w in caught))
    if bm.destination is None:
        notes.append("no Goal is the destination, so SBs on kg:Destination yield no BA (use --goal ID)")
    if bm.robot_id is None:
        notes.append("the map has no robot, so SBs that filter on kg:Robot yield no BA (use --robot X,Y,THETA)")
    for note in notes:
        print(printable(f"kgcop behavior-map: warning: {note}"), file=sys.stderr)

    from kgcop.knowledge.rdf_out import FORMATS
    if args.db:
        from kgcop.store.db import redact
        try:
            crs_members = _crs_members(args, bm, db)
        finally:
            db.close()
    else:
        crs_members = _crs_members(args, bm)
    source = redact(args.db) if args.db else ", ".join(Path(m).name for m in args.maps)
    head = {"type": "FeatureCollection", "name": "behavior map of " + source, "destination": bm.destination,
            **crs_members}
    out = Path(args.out)
    rdf = out.suffix.lower() in FORMATS      # RDF: WKT in map-frame metres, the crs members do not apply
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if rdf:  # --- behavior map as RDF (issue 15) ---
            from kgcop.knowledge.rdf_out import write_behavior_map
            write_behavior_map(out, bas, bm.knowledge, files=files, destination=bm.destination,
                               robot=args.robot)
        else:
            _write_feature_lines(out, head, bas)
        if args.png:
            from kgcop.plot import save_behavior_map_png
            title = source + f": {len(bas)} behavior areas"
            if bm.destination:
                title += f", destination {bm.destination}"
            Path(args.png).parent.mkdir(parents=True, exist_ok=True)
            save_behavior_map_png(args.png, bm, bas, title=title)
    except OSError as exc:
        raise KgcopError(f"cannot write the output: {exc}", file=str(exc.filename or out),
                         fix="choose a writable --out / --png path") from None
    counts = Counter(b.EB_type for b in bas)
    summary = ", ".join(f"{n} {t}" for t, n in sorted(counts.items())) or "none"
    print(printable(f"{len(bas)} behavior areas ({summary}) -> {out}" + (f", {args.png}" if args.png else "")))
    return 0


def _write_feature_lines(path: Path, head: dict, bas: list) -> None:
    """Write the BAs as a GeoJSON FeatureCollection with one feature per line (:func:`bas_to_geojson`'s
    features), streamed: readable and diffable like an indented file, written by the C encoder (``indent``
    makes json use its pure-Python encoder: 5 s for 12,000 BAs) and never held whole in memory."""
    from kgcop.perf import paused_gc
    from kgcop.runtime.behavior_map import bas_to_geojson

    with path.open("w", encoding="utf-8") as fh, paused_gc():
        fh.write(json.dumps(head)[:-1] + (", " if head else "") + '"features": [')
        for k in range(0, len(bas), 1000):
            for j, feature in enumerate(bas_to_geojson(bas[k:k + 1000])["features"]):
                fh.write(("\n" if k + j == 0 else ",\n") + json.dumps(feature))
        fh.write("\n]}\n" if bas else "]}\n")


def set_goal(bm: object, goal: str) -> None:
    """Make ``goal`` (from ``--goal``) the destination; an unknown id is an error of the option, not of a file
    (it used to be "located" in the map file by its text, e.g. at line 2 for ``--goal Feature``)."""
    from kgcop.runtime.behavior_map import BehaviorMap

    assert isinstance(bm, BehaviorMap)
    try:
        bm.set_destination(goal)
    except InvalidInput as exc:
        goals = sorted(sa.id for sa in bm.store.static_by_class("https://w3id.org/kgcop#Goal"))
        raise InvalidInput(f"{goal!r}: {exc.problem.message}", node="--goal",
                           fix=f"name a Goal of the map: {', '.join(goals) or '(the map has none)'}") from None
