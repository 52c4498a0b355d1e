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
the machine's load, and without kgcop's liveness layer (``navigation=False``: no route legs, no guidance
field; docs/liveness.md): it explains the paper's method, as ``kgcop analyze`` analyses it. Exit codes: 0 explained, 1 invalid input (unknown goal, bad priority), 2 unreadable files.
"""
from __future__ import annotations

import argparse
import json

from kgcop.cli import _args
from kgcop.errors import EXIT_OK, InvalidInput, KgcopError, printable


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
    try:
        return _args.pose(text)
    except ValueError as exc:
        raise InvalidInput(f"--robot: {exc}", node="--robot",
                           fix="write e.g. --robot 2.5,11.25,0 (metres, metres, radians)") from None


def run(args: argparse.Namespace) -> int:
    """Explain the command at the pose; return the exit code."""
    from kgcop.analysis.explain import explain_controller
    from kgcop.assembly import RobotDescription, assemble
    from kgcop.knowledge.rdf_out import sb_labels

    x, y, theta = _pose(args.robot)
    if not (0 < args.radius <= 5 and 0 < args.v_max <= 20 and 0 < args.omega_max <= 20):
        raise InvalidInput("--radius, --v-max or --omega-max is out of range",
                           fix="0 < --radius <= 5 m, 0 < --v-max <= 20 m/s, 0 < --omega-max <= 20 rad/s "
                               "(as in scenario files)")
    files = [*args.maps, *args.behaviors]
    robot = RobotDescription(radius=args.radius, v_max=args.v_max, omega_max=args.omega_max,
                             kinematics=args.kinematics)
    try:
        loop = assemble(files, robot, priority=args.priority, goal=args.goal, wall_clock=False,
                        navigation=False)     # the paper's method: no route legs, no guidance field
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
        print(printable(ex.to_text()))
    return EXIT_OK
