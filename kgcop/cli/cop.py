"""``kgcop cop --map FILE --behaviors FILE... --robot X,Y,THETA [--goal ID] [--priority A,B,C,D]
[--format text|json]``: print the constraint-based optimisation problem (COP) for one robot pose.

Builds the behavior map of the semantic map and behaviors (Algorithms 1-2), places the robot footprint at
X, Y (m, map frame) with heading THETA (rad), applies the monitors and Algorithm 3, and prints the COP:
the kept objectives, the resolved constraints (each with the BA it came from) and the dismissed objectives.

Exit codes: 0 printed, 1 invalid input (unknown goal, bad priority), 2 unreadable files.
"""
from __future__ import annotations

import argparse
import json

from kgcop.cli import _args
from kgcop.errors import EXIT_OK, InvalidInput, KgcopError, printable
from kgcop.runtime.cop import build_cop


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``kgcop cop``."""
    parser.add_argument("--map", dest="maps", action="extend", nargs="+", required=True, metavar="FILE",
                        help="semantic map file(s) (.geojson, .ttl, .jsonld)")
    parser.add_argument("--behaviors", action="extend", nargs="+", required=True, metavar="FILE",
                        help="semantic behavior file(s) (.ttl, .jsonld, .json); may also hold a priority")
    parser.add_argument("--robot", required=True, metavar="X,Y,THETA",
                        help="robot pose: x, y in m (map frame) and heading theta in rad")
    parser.add_argument("--goal", metavar="ID", help="make this Goal SA the current destination")
    parser.add_argument("--priority", metavar="A,B,C,D",
                        help="intentions, highest priority first (default: the files' priority, else "
                             "control.ttl's default NoDamage,CompleteTask,Safety,Progress)")
    parser.add_argument("--radius", type=float, default=0.3, help="robot footprint radius in m (default 0.3)")
    parser.add_argument("--v-max", type=float, default=1.0,
                        help="platform speed limit in m/s, sizes the look-ahead region (default 1.0)")
    parser.add_argument("--horizon", type=int, default=15, help="MPC horizon steps N (default 15)")
    parser.add_argument("--dt", type=float, default=0.1, help="MPC step in s (default 0.1)")
    parser.add_argument("--format", choices=("text", "json"), default="text", help="output format")
    _args.add_origin(parser)


def _pose(text: str) -> tuple[float, float, float]:
    try:
        return _args.pose(text)
    except ValueError as exc:
        raise InvalidInput(f"--robot: {exc}", node="--robot",
                           fix="write e.g. --robot 2.5,11.25,0 (metres, metres, radians)") from None


def run(args: argparse.Namespace) -> int:
    """Print the COP for the pose; return the exit code."""
    from kgcop.assembly import RobotDescription, assemble
    from kgcop.cli.behavior_map import set_goal
    from kgcop.runtime.mpc import MPCSettings

    x, y, theta = _pose(args.robot)
    if not (0 < args.radius <= 5 and 0 <= args.v_max <= 20 and 1 <= args.horizon <= 200 and 0.01 <= args.dt <= 1):
        raise InvalidInput("--radius, --v-max, --horizon or --dt is out of range",
                           fix="0 < --radius <= 5 m, 0 <= --v-max <= 20 m/s, 1 <= --horizon <= 200, "
                               "0.01 <= --dt <= 1 s (as in scenario files)")
    loop = assemble([*args.maps, *args.behaviors], RobotDescription(radius=args.radius, v_max=max(args.v_max, 1e-9),
                                                                    dt=args.dt),
                    priority=args.priority, mpc=MPCSettings(horizon=args.horizon), origin=args.origin)
    bm = loop.behavior_map
    if args.goal:
        set_goal(bm, args.goal)
    try:
        bm.set_robot_pose(x, y, theta, args.radius)
        bas = bm.tick(0.0)
    except KgcopError as exc:
        raise exc.locate([*args.maps, *args.behaviors]) from None
    ctl = loop.controller
    regions = ctl.monitor_regions(x, y)
    cop = build_cop(bas, regions.footprint, regions.lookahead, loop.priority, ctl.spec, regions.proximity)
    if args.format == "json":
        out = {"robot": {"x": x, "y": y, "theta": theta, "radius": args.radius},
               "destination": bm.destination,
               "lookahead_radius": args.v_max * args.horizon * args.dt + args.radius,
               **cop.to_dict()}
        print(json.dumps(out, indent=2))
    else:
        print(printable(f"robot at ({x:g}, {y:g}, {theta:g} rad), radius {args.radius:g} m, "
                        f"destination {bm.destination or '(none)'}"))
        print(printable(str(cop)))
    return EXIT_OK
