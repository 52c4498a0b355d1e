"""``kgcop export nav2|vda5050``: the behavior map in the formats of Nav2 and VDA 5050 fleets.

    kgcop export nav2 --map MAP... --behaviors FILE... [--goal ID] [--robot X,Y,THETA] [--resolution M]
                      [--crs CRS] --out DIR
    kgcop export vda5050 --map MAP... --behaviors FILE... [--goal ID] [--robot X,Y,THETA] [--crs CRS]
                         [--map-id ID] [--manufacturer M] [--serial-number S] --out zones.json

``nav2`` writes DIR/keepout_mask.pgm + .yaml and DIR/speed_mask.pgm + .yaml as Nav2's map server reads
them, DIR/nav2_params.yaml with the CostmapFilterInfoServer and costmap filter entries, and
DIR/kgcop_export.json (what became of each BA). ``vda5050`` writes a VDA 5050 3.0.0 zoneSet message,
checked against the schema shipped with kgcop (``--report FILE`` for the per-BA account).

The export is a snapshot of the behavior map for ``--goal`` and ``--robot``; what has no equivalent in
the target (directions and priorities in Nav2, stop areas, rotational limits ...) is listed on stdout and
in the report. Coordinates are the map's; ``--crs`` names the projected CRS they are in (checked against
the map's own GeoJSON ``crs`` member) and is written into the outputs; a map in longitude/latitude is read
with ``--origin LAT,LON`` (or its ``origin`` member, ``docs/map-format.md``) into the local frame around that
origin, which the outputs then name. Exit 0 when written, 1 for input that is wrong, 2 for input that
cannot be read.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from kgcop.cli import _args
from kgcop.cli.behavior_map import _pose, _radius


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return v


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a number between 0 and 1")
    return v


def _cost(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 99:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number from 1 to 99")
    return int(text)


def _uint32(text: str) -> int:
    if not text.isdigit() or int(text) > 4294967295:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number from 0 to 4294967295")
    return int(text)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", dest="maps", action="extend", nargs="+", required=True, metavar="MAP",
                   help="semantic map file(s) (.geojson, .ttl or .jsonld)")
    p.add_argument("--behaviors", required=True, nargs="+", metavar="FILE",
                   help="semantic behavior files (.ttl or .jsonld)")
    p.add_argument("--goal", metavar="ID", help="id of the Goal SA that is the destination of the snapshot")
    p.add_argument("--robot", type=_pose, metavar="X,Y,THETA",
                   help="robot pose of the snapshot in the map frame (m, m, rad); places the robot SA")
    p.add_argument("--robot-radius", type=_radius, default=0.3, metavar="R",
                   help="robot footprint radius in metres (default 0.3)")
    p.add_argument("--v-max", type=_positive, default=1.0, metavar="V",
                   help="the robot's top speed in m/s (default 1.0): sets the look-ahead of avoid areas")
    p.add_argument("--priority", metavar="A,B,C,D",
                   help="priority between intentions, highest first (default: the knowledge's)")
    p.add_argument("--crs", metavar="CRS",
                   help="projected CRS (metres) the map coordinates are in, e.g. EPSG:25832; written into the output")
    _args.add_origin(p)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The subcommands of ``kgcop export``."""
    sub = parser.add_subparsers(dest="format", metavar="FORMAT", required=True)
    nav = sub.add_parser("nav2", help="Nav2 keepout and speed filter masks + parameters",
                         description="Nav2 costmap-filter masks (keepout, speed) and nav2_params.yaml entries.")
    _common(nav)
    nav.add_argument("--resolution", type=_positive, default=0.05, metavar="M",
                     help="mask resolution in metres per cell (default 0.05)")
    nav.add_argument("--speed-zones", choices=("monitored", "drawn"), default="monitored",
                     help="speed mask cells: where kgcop's monitors apply a limit (default) or the BAs as drawn")
    nav.add_argument("--speed-step", type=_positive, metavar="M/S",
                     help="speed per mask unit (the filter's multiplier; default: largest limit / 100, >= 0.01)")
    nav.add_argument("--avoid-cost", type=_cost, metavar="N",
                     help="also write avoid areas into the keepout mask as weighted cells of value N (1-99)")
    nav.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (created if missing)")
    vda = sub.add_parser("vda5050", help="VDA 5050 3.0 zone set (zoneSet message)",
                         description="A VDA 5050 3.0.0 zoneSet message of the behavior map.")
    _common(vda)
    vda.add_argument("--map-id", metavar="ID", help="mapId of the zone set (default: the map file's name)")
    vda.add_argument("--manufacturer", default="", help="header manufacturer of the robot that gets the zones")
    vda.add_argument("--serial-number", default="", help="header serialNumber of the robot that gets the zones")
    vda.add_argument("--header-id", type=_uint32, default=0, metavar="N", help="header id (default 0)")
    vda.add_argument("--directed-limitation", choices=("SOFT", "RESTRICTED", "STRICT"), default="RESTRICTED",
                     help="directedLimitation of drive directions (default RESTRICTED)")
    vda.add_argument("--avoid-penalty", type=_fraction, metavar="F",
                     help="also write avoid areas as PENALTY zones with penaltyFactor F (0-1)")
    vda.add_argument("--out", required=True, type=Path, metavar="zones.json", help="where to write the zone set")
    vda.add_argument("--report", type=Path, metavar="FILE", help="also write the per-BA export report (JSON)")


def run(args: argparse.Namespace) -> int:
    """Take the snapshot and write the chosen format; returns the exit code."""
    from kgcop.assembly import RobotDescription
    from kgcop.export.snapshot import take_snapshot

    robot = RobotDescription(radius=args.robot_radius, v_max=args.v_max)
    snap = take_snapshot(args.maps, args.behaviors, goal=args.goal, robot_pose=args.robot, robot=robot,
                         priority=args.priority, crs=args.crs, origin=args.origin)
    for note in snap.warnings:
        print(f"kgcop export: warning: {note}", file=sys.stderr)
    if args.format == "nav2":
        from kgcop.export.nav2 import write_nav2
        exp = write_nav2(snap, args.out, resolution=args.resolution, speed_zones=args.speed_zones,
                         avoid_cost=args.avoid_cost, speed_step=args.speed_step)
        g = exp.grid
        print(f"{len(snap.bas)} behavior areas -> Nav2 masks of {g.width} x {g.height} cells at {g.resolution:g} m, "
              f"origin ({g.origin[0]:g}, {g.origin[1]:g}); speed step {exp.speed_step:g} m/s; frame {snap.frame()}")
        report = exp.report
    else:
        from kgcop.export.vda5050 import write_vda5050
        message, report = write_vda5050(snap, args.out, report_path=args.report, map_id=args.map_id,
                                        manufacturer=args.manufacturer, serial_number=args.serial_number,
                                        header_id=args.header_id, directed_limitation=args.directed_limitation,
                                        avoid_penalty=args.avoid_penalty)
        zones = message["zoneSet"]["zones"]
        kinds: dict[str, int] = {}
        for z in zones:
            kinds[z["zoneType"]] = kinds.get(z["zoneType"], 0) + 1
        summary = ", ".join(f"{n} {k}" for k, n in sorted(kinds.items())) or "none"
        print(f"{len(snap.bas)} behavior areas -> {len(zones)} VDA 5050 zones ({summary}), zone set "
              f"{message['zoneSet']['zoneSetId']}; frame {snap.frame()}")
    for line in report.lines():
        print(f"  {line}")
    for f in report.files:
        print(f"  wrote {f}")
    return 0
