"""``kgcop demo [--out DIR] [--only KEY,...] [--animate]``: the paper's four experiments on the bundled data.

Validates the bundled application files, runs the §5.2 experiments in closed loop (§5.2.1 twice, once per
priority order), writes each run's ``trajectory.csv``, ``summary.json`` and ``trajectory.png`` to
``DIR/<experiment>/`` plus ``DIR/exp1_comparison.png``, and prints a table of outcomes with the paper's
claims checked on the runs. Exit 0 when every claim holds, 1 otherwise.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from kgcop.errors import EXIT_INVALID, EXIT_OK, UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("kgcop-demo"),
                   help="folder for the figures and run files (default ./kgcop-demo)")
    p.add_argument("--only", help="comma-separated experiment keys or unique prefixes of them, e.g. exp1,exp3 "
                                  "(default: all)")
    p.add_argument("--animate", action="store_true", help="also write animation.gif per experiment")


def select_experiments(only: str | None, experiments: list) -> list:
    """The experiments named by ``--only`` (keys, or prefixes matching one or more keys), in their order;
    all without ``--only``. An item that matches no key is a usage error listing the keys."""
    if not only:
        return list(experiments)
    keys = [e.key for e in experiments]
    wanted: set[str] = set()
    for item in (s.strip() for s in only.split(",")):
        hits = [k for k in keys if k == item] or [k for k in keys if item and k.startswith(item)]
        if not hits:
            raise UsageError(f"--only {item!r} names no experiment", node="--only",
                             fix=f"use keys or prefixes of: {', '.join(keys)}")
        wanted.update(hits)
    return [e for e in experiments if e.key in wanted]


def run(args: argparse.Namespace) -> int:
    from kgcop.knowledge.validate import validate
    from kgcop.resources import data_dir
    from kgcop.sim import figures
    from kgcop.sim.runner import run_scenario, write_outputs
    from kgcop.sim.scenario import load_scenario
    from kgcop.tools.experiments import EXPERIMENTS, compare_exp1

    chosen = select_experiments(args.only, EXPERIMENTS)
    files = sorted(p for p in (data_dir() / "behaviors").iterdir() if p.suffix in (".ttl", ".jsonld")) + \
        sorted(p for p in (data_dir() / "maps").iterdir() if p.suffix in (".ttl", ".jsonld", ".geojson"))
    for f in files:  # each file on its own: the maps reuse ids (L1, G1) and the SB files are alternatives
        report = validate([f])
        print(f"validate {f.parent.name}/{f.name}: {report.summary()}")
        if not report.conforms:
            print(report.to_text())
            return EXIT_INVALID

    results = {}
    rows = []
    ok = True
    for exp in chosen:
        t0 = time.perf_counter()
        print(f"\n{exp.key}: {exp.title}")
        scn = load_scenario(exp.path)
        res = run_scenario(scn, priority=exp.priority, frame_every=2 if args.animate else 0)
        written = write_outputs(res, args.out / exp.key, animate=args.animate)
        results[exp.key] = res
        claims = exp.claims(res)
        for c in claims:
            ok &= c.holds
            print(f"  [{'ok' if c.holds else 'FAILED'}] {c.text}: {c.detail}")
        s = res.summary
        reached = " ".join(f"{g['id']}@{g['t']:.1f}s" for g in s["goals_reached"]) or "-"
        rows.append((exp.key, " > ".join(p[:4] for p in res.priority), reached, s["collisions"]["ticks"],
                     s["no_enter"]["entries"], s["solver"]["fallbacks"],
                     s["min_clearance"].get("pillar", float("nan")), s["tick_time_ms"]["median"],
                     s["tick_time_ms"]["p95"], sum(c.holds for c in claims), len(claims)))
        print(f"  wrote {', '.join(str(p) for p in written)}  ({time.perf_counter() - t0:.0f} s)")
    if "exp1_progress_first" in results and "exp1_safety_first" in results:
        pr, sf = results["exp1_progress_first"], results["exp1_safety_first"]
        print("\nexp1 comparison (5.2.1):")
        for c in compare_exp1(pr, sf):
            ok &= c.holds
            print(f"  [{'ok' if c.holds else 'FAILED'}] {c.text}: {c.detail}")
        p = figures.save_comparison_png(args.out / "exp1_comparison.png", [pr, sf],
                                        ["Progress > Safety", "Safety > Progress"],
                                        title="5.2.1: the same map and SBs, only the priority changes")
        print(f"  wrote {p}")

    head = ("experiment", "priority", "goals", "coll.", "no-enter", "fallb.", "pillar clr [m]",
            "tick med [ms]", "tick p95 [ms]", "claims")
    print("\n| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]} | {r[5]} | {r[6]:.2f} | {r[7]:.1f} | {r[8]:.1f} "
              f"| {r[9]}/{r[10]} |")
    print(f"\nfigures in {args.out.resolve()}")
    return EXIT_OK if ok else EXIT_INVALID
