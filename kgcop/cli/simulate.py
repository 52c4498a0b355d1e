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
    p.add_argument("--db", metavar="URL", help="read the map from this PostGIS database (shared with other robots) "
                                               "instead of the scenario's map file")
    p.add_argument("--robot-id", metavar="ID", help="with --db: this robot's name in the fleet (default: the "
                                                    "scenario's store.robot_id, else 'robot')")


def run(args: argparse.Namespace) -> int:
    from kgcop.sim.runner import run_scenario, write_outputs
    from kgcop.sim.scenario import load_scenario

    scn = load_scenario(args.scenario)
    if args.db or args.robot_id:   # --- PostGIS store hook (issue 16) ---
        import dataclasses

        from kgcop.sim.scenario import StoreSpec
        if not args.db and scn.store is None:
            raise KgcopError("--robot-id needs a database (--db URL or the scenario's store:)", node="--robot-id")
        base = scn.store or StoreSpec(url=args.db)
        scn = dataclasses.replace(scn, store=dataclasses.replace(
            base, url=args.db or base.url, robot_id=args.robot_id or base.robot_id))
    try:
        result = run_scenario(scn, priority=args.priority, progress=None if not args.no_progress else False,
                              frame_every=2 if args.animate else 0, solver=args.solver)
    except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
        raise exc.locate([*([str(scn.map)] if scn.map else []), *(str(b) for b in scn.behaviors)]) from None
    written = write_outputs(result, args.out, animate=args.animate)
    s = result.summary
    reached = ", ".join(f"{g['id']} at {g['t']:.1f} s" for g in s["goals_reached"]) or "none"
    print(f"{scn.name}: goals reached {reached}; collisions {s['collisions']['ticks']}; "
          f"no-enter entries {s['no_enter']['entries']}; fallbacks {s['solver']['fallbacks']}; "
          f"tick median {s['tick_time_ms']['median']:.1f} ms, p95 {s['tick_time_ms']['p95']:.1f} ms")
    for f in written:
        print(f"  wrote {f}")
    for failure in result.failures:
        print(f"  EXPECTATION FAILED: {failure}")
    return EXIT_OK if result.ok else EXIT_INVALID
