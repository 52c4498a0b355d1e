"""``kgcop import lanelet2 MAP.osm --origin LAT,LON --out map.geojson``: a Lanelet2 map as a kgcop map.

Lanelets become lanes (with the direction of their centreline when one-way), areas and regulatory
elements (speed limits, right of way, stop lines) become semantic annotations with their attributes, in
metres east/north of ``--origin`` (Lanelet2's LocalCartesianProjector). Next to ``map.geojson`` the
command writes ``map.lanelet2.ttl``, the classes the map uses: load it together with your semantic
behaviors (``--behaviors my_sbs.ttl map.lanelet2.ttl``). Exit 0 when written, 1 for wrong options,
2 for a map that cannot be read.
"""
from __future__ import annotations

import argparse
import math
import sys


def _origin(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        lat, lon = (float(p) for p in parts)
    except ValueError:
        lat = lon = float("nan")
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r} is not LAT,LON (degrees, WGS 84), e.g. 49.0,8.4")
    return lat, lon


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The subcommands of ``kgcop import``."""
    sub = parser.add_subparsers(dest="format", metavar="FORMAT", required=True)
    ll = sub.add_parser("lanelet2", help="a Lanelet2 OSM map", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    ll.add_argument("map", metavar="MAP.osm", help="the Lanelet2 map (OSM XML)")
    ll.add_argument("--origin", type=_origin, required=True, metavar="LAT,LON",
                    help="origin of the metric map frame (degrees, WGS 84)")
    ll.add_argument("--participant", default="vehicle",
                    choices=("vehicle", "car", "bus", "truck", "bicycle", "pedestrian"),
                    help="whose traffic rules decide one-way and speed limits (default vehicle; German rules)")
    ll.add_argument("--ignore-errors", action="store_true",
                    help="import what loaded even when Lanelet2 reports errors in the map")
    ll.add_argument("--out", required=True, metavar="map.geojson", help="where to write the semantic map")


def run(args: argparse.Namespace) -> int:
    """Import the map and write it; returns the exit code."""
    from kgcop.importers.lanelet2 import import_lanelet2, write_import

    result = import_lanelet2(args.map, args.origin, participant=args.participant,
                             ignore_errors=args.ignore_errors)
    for w in result.warnings:
        print(f"kgcop import: warning: {w}", file=sys.stderr)
    written = write_import(result, args.out)
    counts = ", ".join(f"{n} {c}" for c, n in sorted(result.counts.items())) or "nothing"
    print(f"{len(result.document['features'])} semantic annotations ({counts}) -> {written[0]}")
    print(f"  wrote {written[1]} (the classes: load it with your behaviors, --behaviors SB.ttl {written[1].name})")
    return 0
