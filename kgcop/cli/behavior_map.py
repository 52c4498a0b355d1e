"""``kgcop behavior-map``: the behavior map of a semantic map and SB files, as GeoJSON (and a PNG).

    kgcop behavior-map --map MAP... --behaviors FILE... [--robot X,Y,THETA] [--goal ID] --out BM.geojson [--png BM.png]

The output is a GeoJSON FeatureCollection with one Feature per behavior area: its geometry is the BA's
polygon (metres, map frame) and its properties are the paper's BA fields (``EB_type``,
``EB_parameter_type``, ``EB_parameter_value`` in SI, ``intention_type``, ``coordinates_x``,
``coordinates_y``, ``remove_at_every_loop``) plus ``semantic_behavior``, ``source_sas`` and ``id``.
``--robot`` places the robot SA (a disc of ``--robot-radius`` m); ``--goal`` makes that Goal SA the
destination. With ``--out BM.ttl`` (or ``.jsonld``, ``.nt``, ``.rdf``, ``.n3``) the behavior map is written
as RDF (any other extension: GeoJSON): each BA a ``kg:BehaviorArea`` with its paper fields, a GeoSPARQL
``geo:asWKT`` geometry and PROV links to its SB and SAs (:mod:`kgcop.knowledge.rdf_out`,
docs/analysis.md). Warnings (e.g. an SB that yields nothing) go to stderr; they do not change the exit code.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections import Counter
from pathlib import Path

from kgcop.errors import KgcopError


def _pose(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y,THETA (three numbers: metres, metres, radians)")
    return values  # type: ignore[return-value]


def _radius(text: str) -> float:
    try:
        r = float(text)
    except ValueError:
        r = float("nan")
    if not (math.isfinite(r) and r > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive radius in metres")
    return r


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``kgcop behavior-map``."""
    parser.add_argument("--map", dest="maps", action="extend", nargs="+", required=True, metavar="MAP",
                        help="semantic map file(s) (.geojson, .ttl or .jsonld)")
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


def run(args: argparse.Namespace) -> int:
    """Build the behavior map and write it; returns the exit code."""
    from kgcop.assemble import build_behavior_map
    from kgcop.runtime.behavior_map import bas_to_geojson

    files = [*args.maps, *args.behaviors]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            bm = build_behavior_map(files, robot_radius=args.robot_radius, goal=args.goal)
            if args.robot:
                bm.set_robot_pose(*args.robot)
            bas = bm.bas
        except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
            raise exc.locate(files) from None
    notes = list(dict.fromkeys(str(w.message) for w in caught))
    if bm.destination is None:
        notes.append("no Goal is the destination, so SBs on kg:Destination yield no BA (use --goal ID)")
    if bm.robot_id is None:
        notes.append("the map has no robot, so SBs that filter on kg:Robot yield no BA (use --robot X,Y,THETA)")
    for note in notes:
        print(f"kgcop behavior-map: warning: {note}", file=sys.stderr)

    from kgcop.knowledge.rdf_out import FORMATS
    out = Path(args.out)
    rdf = out.suffix.lower() in FORMATS
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if rdf:  # --- behavior map as RDF (issue 15) ---
            from kgcop.knowledge.rdf_out import write_behavior_map
            write_behavior_map(out, bas, bm.knowledge, files=files, destination=bm.destination,
                               robot=args.robot)
        else:
            doc = bas_to_geojson(bas)
            doc = {"type": "FeatureCollection",
                   "name": "behavior map of " + ", ".join(Path(m).name for m in args.maps),
                   "destination": bm.destination, "features": doc["features"]}
            out.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        if args.png:
            from kgcop.plot import save_behavior_map_png
            title = ", ".join(Path(m).name for m in args.maps) + f": {len(bas)} behavior areas"
            if bm.destination:
                title += f", destination {bm.destination}"
            Path(args.png).parent.mkdir(parents=True, exist_ok=True)
            save_behavior_map_png(args.png, bm, bas, title=title)
    except OSError as exc:
        raise KgcopError(f"cannot write the output: {exc}", file=str(exc.filename or out),
                         fix="choose a writable --out / --png path") from None
    counts = Counter(b.EB_type for b in bas)
    summary = ", ".join(f"{n} {t}" for t, n in sorted(counts.items())) or "none"
    print(f"{len(bas)} behavior areas ({summary}) -> {out}" + (f", {args.png}" if args.png else ""))
    return 0
