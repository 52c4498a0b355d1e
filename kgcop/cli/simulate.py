"""``kgcop simulate SCENARIO --out DIR [--animate] [--priority A,B,C,D] [--solver ipopt|sqpmethod]``.

Runs the scenario in closed loop and writes ``trajectory.csv``, ``summary.json``, ``trajectory.png`` (and
``animation.gif``) to DIR; with ``--explain`` also ``explain.jsonl``: per tick, the command and the chain
behind it (relevant BAs, every term's fate in Algorithm 3, binding constraints; see ``kgcop explain``). Exit 0 when the run finished and the scenario's ``expect`` block holds, 1 when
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
    p.add_argument("--explain", action="store_true",
                   help="also write explain.jsonl: per tick, why this command (see kgcop explain)")


def run(args: argparse.Namespace) -> int:
    from kgcop.sim.runner import run_scenario, write_outputs
    from kgcop.sim.scenario import load_scenario

    scn = load_scenario(args.scenario)
    writer = None
    if getattr(args, "explain", False):   # --explain (issue 15): an observer writes explain.jsonl
        from kgcop.analysis.explain import ExplainWriter
        from kgcop.assemble import compile_sources
        from kgcop.knowledge.rdf_out import sb_labels
        files = [str(scn.map), *(str(b) for b in scn.behaviors)]
        try:
            writer = ExplainWriter(args.out / "explain.jsonl", labels=sb_labels(compile_sources(files)))
        except OSError as exc:
            raise KgcopError(f"cannot write the output: {exc}", file=str(args.out),
                             fix="choose a writable --out folder") from None
    try:
        result = run_scenario(scn, priority=args.priority, progress=None if not args.no_progress else False,
                              frame_every=2 if args.animate else 0, solver=args.solver, observer=writer)
    except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
        raise exc.locate([str(scn.map), *(str(b) for b in scn.behaviors)]) from None
    finally:
        if writer is not None:
            writer.close()
    written = write_outputs(result, args.out, animate=args.animate)
    if writer is not None:
        written.append(writer.path)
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
