"""``kgcop explain --map FILE... --behaviors FILE... --robot X,Y,THETA [--goal ID] [--priority A,B,C,D]
[--format text|json]``: why this command?

Builds the behavior map (the robot SA placed at X, Y with heading THETA, standing still), runs the monitors,
Algorithm 3 and one MPC solve as the control loop's first tick would, and prints the command (v, ω; v_y for
a holonomic robot) with the chain behind it: every relevant BA with its SB, the SAs it came from and the
monitor that selected it; every objective and constraint with its function id, SI parameters, intention,
source BA and its fate in Algorithm 3 (kept / dismissed by which higher intention / replaced by which
constraint / merged with which duplicate), and whether it is active at the solution. The text reads like
the paper's §4.2.5 worked example; ``--format json`` prints the same as one JSON object.

The solve runs without the wall-clock deadline (``wall_clock=False``), so the answer does not depend on
the machine's load. Exit codes: 0 explained, 1 invalid input (unknown goal, bad priority), 2 unreadable files.
"""
from __future__ import annotations

import argparse
import json

from kgcop.errors import EXIT_OK, InvalidInput, KgcopError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``kgcop explain``."""
    parser.add_argument("--map", dest="maps", action="extend", nargs="+", required=True, metavar="FILE",
                        help="semantic map file(s) (.geojson, .ttl, .jsonld)")
    parser.add_argument("--behaviors", action="extend", nargs="+", required=True, metavar="FILE",
                        help="semantic behavior file(s) (.ttl, .jsonld); may also hold a priority or control "
                             "knowledge")
    parser.add_argument("--robot", required=True, metavar="X,Y,THETA",
                        help="robot pose: x, y in m (map frame) and heading theta in rad")
    parser.add_argument("--goal", metavar="ID", help="make this Goal SA the current destination")
    parser.add_argument("--priority", metavar="A,B,C,D",
                        help="intentions, highest priority first (default: the files' priority)")
    parser.add_argument("--radius", type=float, default=0.3, help="robot footprint radius in m (default 0.3)")
    parser.add_argument("--v-max", type=float, default=1.0, help="platform speed limit in m/s (default 1.0)")
    parser.add_argument("--omega-max", type=float, default=1.5,
                        help="platform rotational speed limit in rad/s (default 1.5)")
    parser.add_argument("--kinematics", choices=("unicycle", "holonomic"), default="unicycle",
                        help="unicycle (v, ω) or holonomic (v_x, v_y, ω) robot (default unicycle)")
    parser.add_argument("--format", choices=("text", "json"), default="text", help="output format")


def _pose(text: str) -> tuple[float, float, float]:
    import math
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise InvalidInput(f"--robot {text!r} is not X,Y,THETA", node="--robot",
                           fix="write e.g. --robot 2.5,11.25,0 (metres, metres, radians)")
    return vals  # type: ignore[return-value]


def run(args: argparse.Namespace) -> int:
    """Explain the command at the pose; return the exit code."""
    from kgcop.analysis.explain import explain_controller
    from kgcop.assemble import RobotDescription, assemble
    from kgcop.knowledge.rdf_out import sb_labels

    x, y, theta = _pose(args.robot)
    files = [*args.maps, *args.behaviors]
    robot = RobotDescription(radius=args.radius, v_max=args.v_max, omega_max=args.omega_max,
                             kinematics=args.kinematics)
    try:
        loop = assemble(files, robot, priority=args.priority, goal=args.goal, wall_clock=False)
        bm = loop.behavior_map
        bm.set_robot_pose(x, y, theta, args.radius)
        bm.tick(0.0)
    except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
        raise exc.locate(files) from None
    ctl = loop.controller
    regions = ctl.monitor_regions(x, y)
    bas = bm.bas_near(regions.lookahead)
    _, diag = ctl.step((x, y, theta), bas, loop.priority, regions=regions)
    ex = explain_controller(ctl, (x, y, theta), bas, diag, destination=bm.destination,
                            labels=sb_labels(bm.knowledge))
    if args.format == "json":
        print(json.dumps(ex.to_dict(), indent=2, allow_nan=False))
    else:
        print(ex.to_text())
    return EXIT_OK
