"""``kgcop simulate SCENARIO --out DIR [--animate] [--priority A,B,C,D] [--solver ipopt|sqpmethod]``.

Runs the scenario in closed loop and writes ``trajectory.csv``, ``summary.json``, ``trajectory.png`` (and
``animation.gif``) to DIR. Exit 0 when the run finished and the scenario's ``expect`` block holds, 1 when
an expectation failed, 2 when the scenario or its files could not be read.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from kgcop.errors import EXIT_INVALID, EXIT_OK, KgcopError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="scenario YAML file")
    p.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    p.add_argument("--animate", action="store_true", help="also write animation.gif")
    p.add_argument("--priority", help="override the scenario's priority, e.g. NoDamage,CompleteTask,Safety,Progress")
    p.add_argument("--solver", choices=("ipopt", "sqpmethod"), default="ipopt", help="MPC solver (default ipopt)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")


def run(args: argparse.Namespace) -> int:
    from kgcop.cli._args import check_output_dir
    from kgcop.errors import printable
    from kgcop.sim.runner import run_scenario, write_outputs
    from kgcop.sim.scenario import load_scenario

    check_output_dir(args.out, "--out")     # before the run, not after it
    scn = load_scenario(args.scenario)
    try:
        result = run_scenario(scn, priority=args.priority, progress=None if not args.no_progress else False,
                              frame_every=2 if args.animate else 0, solver=args.solver)
    except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
        raise exc.locate([str(scn.map), *(str(b) for b in scn.behaviors)]) from None
    try:
        written = write_outputs(result, args.out, animate=args.animate)
    except OSError as exc:
        raise KgcopError(f"cannot write the outputs: {exc.strerror or exc}", file=str(exc.filename or args.out),
                         fix="choose a writable --out folder") from None
    s = result.summary
    reached = ", ".join(f"{g['id']} at {g['t']:.1f} s" for g in s["goals_reached"]) or "none"
    print(printable(f"{scn.name}: goals reached {reached}; collisions {s['collisions']['ticks']}; "
                    f"no-enter entries {s['no_enter']['entries']}; fallbacks {s['solver']['fallbacks']}; "
                    f"tick median {s['tick_time_ms']['median']:.1f} ms, p95 {s['tick_time_ms']['p95']:.1f} ms"))
    for f in written:
        print(printable(f"  wrote {f}"))
    for failure in result.failures:
        print(printable(f"  EXPECTATION FAILED: {failure}"))
    return EXIT_OK if result.ok else EXIT_INVALID
