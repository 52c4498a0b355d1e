"""``kgcop analyze --map MAP... --behaviors FILE... [--priority A,B,C,D] [--goal ID] [--robot-radius R]
[--resolution M] --out DIR [--format json]``: where does this composition of behaviors work?

Samples poses over the drivable region (the lanes and the areas drive SBs run on; footprint-aware; a few
headings per position, along the drive direction and off it), builds the behavior map for each as the
control loop would on its first tick with the robot placed there, runs the monitors, Algorithm 3 and one
MPC solve, and classifies each sample: progress, zero input (only a standstill is left, the paper's
§5.2.2 case), infeasible (no admissible input), no drive area (nothing says where to go), no progress
(moves without advancing) or at the goal. Also checks, without a solver, the semantic consistency of the
SBs on this map (SBs that never yield a BA, unreachable stop areas and goals, opposing drive directions,
avoid areas across a lane, speed-limit traps). The paper's method is analysed, without kgcop's liveness
layer (lane routing, guidance field) that the closed loop adds. See docs/analysis.md.

Writes ``DIR/analysis.json`` (composability = share of samples classified progress, counts per class,
conflicts between SBs, findings, reachability), ``DIR/regions.geojson`` (one Feature per connected region
of a non-progress class) and ``DIR/analysis.png``.

Exit codes: 0 nothing worse than warnings; 1 the goal is unreachable or a deadlock region cuts every route
to it (or the input is invalid); 2 unreadable input.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from kgcop.cli import _args
from kgcop.errors import InvalidInput, KgcopError, printable


def _positive(text: str) -> float:
    try:
        v = _args.number(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{printable(text)!r} is not a positive number")
    return v


def _count(text: str) -> int:
    v = int(text) if text.strip().isascii() and text.strip().isdigit() else 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"{printable(text)!r} is not a positive whole number")
    return v


def _headings(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(_args.number(t) for t in text.split(","))
    except ValueError:
        vals = ()
    if not vals or not all(abs(v) <= 360 for v in vals):
        raise argparse.ArgumentTypeError(f"{printable(text)!r} is not a list of headings in degrees, e.g. 0,45,-45")
    return vals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``kgcop analyze``."""
    from kgcop.analysis.composability import AnalysisSettings, default_workers
    d = AnalysisSettings()
    parser.add_argument("--map", dest="maps", action="extend", nargs="+", required=True, metavar="MAP",
                        help="semantic map file(s) (.geojson, .ttl, .jsonld)")
    parser.add_argument("--behaviors", action="extend", nargs="+", required=True, metavar="FILE",
                        help="semantic behavior file(s) (.ttl, .jsonld); may also hold a priority or control knowledge")
    parser.add_argument("--priority", metavar="A,B,C,D", help="intentions, highest first (default: the files')")
    parser.add_argument("--goal", metavar="ID", help="the Goal SA that is the destination (default: the map's "
                                                     "destination, else its first goal)")
    parser.add_argument("--robot-radius", type=_positive, default=0.3, metavar="R", help="footprint radius in m (0.3)")
    parser.add_argument("--v-max", type=_positive, default=1.0, help="platform speed limit in m/s (1.0)")
    parser.add_argument("--omega-max", type=_positive, default=1.5, help="platform rotational limit in rad/s (1.5)")
    parser.add_argument("--kinematics", choices=("unicycle", "holonomic"), default="unicycle")
    parser.add_argument("--resolution", type=_positive, default=d.resolution, metavar="M",
                        help=f"grid cell size in m ({d.resolution})")
    parser.add_argument("--headings", type=_headings, default=d.headings, metavar="DEG,...",
                        help="headings per position in degrees, relative to the drive direction (0,45,-45)")
    parser.add_argument("--stride", type=_count, default=d.stride, metavar="N",
                        help=f"solve every N-th cell first and fill uniform blocks from it; 1 solves every sample "
                             f"({d.stride})")
    parser.add_argument("--workers", type=_count, default=None, metavar="N",
                        help=f"worker processes (default: the CPUs available, here {default_workers()})")
    parser.add_argument("--solver", choices=("ipopt", "sqpmethod"), default="ipopt", help="MPC solver (ipopt)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created if missing)")
    parser.add_argument("--format", choices=("text", "json"), default="text",
                        help="what to print: a summary (text) or analysis.json (json)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")


def run(args: argparse.Namespace) -> int:
    """Analyse, write the outputs, print the summary; return the exit code."""
    from kgcop.analysis.composability import AnalysisSettings, analyze, default_workers, terminal_progress
    from kgcop.analysis.figure import save_analysis_png
    from kgcop.assembly import RobotDescription
    from kgcop.jsonout import finite

    files = [*args.maps, *args.behaviors]
    settings = AnalysisSettings(resolution=args.resolution, headings=tuple(args.headings), stride=args.stride,
                                workers=args.workers or default_workers(), solver=args.solver)
    robot = RobotDescription(radius=args.robot_radius, v_max=args.v_max, omega_max=args.omega_max,
                             kinematics=args.kinematics)
    show = sys.stderr.isatty() and not args.no_progress
    _args.check_output_dir(args.out, "--out")     # before the analysis, not after it
    try:
        out = args.out
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise KgcopError(f"cannot create the output folder: {exc}", file=str(args.out),
                         fix="choose a writable --out folder") from None
    started = time.perf_counter()
    try:
        a = analyze(files, robot, priority=args.priority, goal=args.goal, settings=settings,
                    progress=terminal_progress if show else None)
    except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
        raise exc.locate(files) from None
    if not a.classes:
        raise InvalidInput("no pose of the drivable region can hold the robot's footprint", node="--resolution",
                           fix="check the map (lanes, walls) and --robot-radius, or use a finer --resolution")
    doc = finite(a.to_dict())
    names = " + ".join(Path(f).name for f in files)
    title = (f"{', '.join(Path(m).name for m in args.maps)}: composability {a.composability:.0%} "
             f"(goal {a.goal}, {' > '.join(a.priority)})")
    try:
        (out / "analysis.json").write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        (out / "regions.geojson").write_text(json.dumps(finite(a.regions_geojson()), indent=1) + "\n",
                                             encoding="utf-8")
        save_analysis_png(out / "analysis.png", a, title=title)
    except OSError as exc:
        raise KgcopError(f"cannot write the output: {exc}", file=str(exc.filename or out),
                         fix="choose a writable --out folder") from None
    if args.format == "json":
        print(json.dumps(doc, indent=2, allow_nan=False))
        return a.exit_code

    def say(text: str) -> None:     # names and messages come from the user's files
        print(printable(text))

    c = a.counts
    took = time.perf_counter() - started
    say(f"kgcop analyze: {names}; goal {a.goal or '(none)'}; priority {' > '.join(a.priority)}")
    say(f"  {len(a.classes)} positions x {len(settings.headings)} headings = {a.samples} samples at "
        f"{settings.resolution:g} m in {took:.1f} s ({a.solves} MPC solves, {len(a.inferred)} positions filled "
        f"in from the lattice, {a.signatures} behavior maps, {settings.workers} worker(s))")
    say(f"  composability {a.composability:.3f}: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in c.items()))
    if a.regions:
        say(f"  {len(a.regions)} non-progress region(s), largest first:")
        for r in a.regions[:8]:
            say(f"    {r.id}: {r.area:.2f} m² at {tuple(round(v, 2) for v in r.polygon.representative_point().coords[0])}"
                f" - {r.cause or r.cls}")
    if a.conflicts:
        say(f"  {len(a.conflicts)} conflict(s) between SBs, most widespread first:")
        for cf in a.conflicts[:6]:
            say(f"    {cf['text']} ({cf['where']['area_m2']:.1f} m², e.g. at {tuple(cf['where']['example'])})")
    order = {"error": 0, "warning": 1, "info": 2}
    for f in sorted(a.findings, key=lambda f: order.get(f["severity"], 3)):
        say(f"  {f['severity']}: {f['message']}" + (f"\n    fix: {f['fix']}" if f.get("fix") else ""))
    say(f"  wrote {out / 'analysis.json'}, {out / 'regions.geojson'}, {out / 'analysis.png'}")
    return a.exit_code
