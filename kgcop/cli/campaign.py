"""``kgcop campaign --runs N --seed S [--out FILE.json] [--workers W] [--case SEED ...] [--export DIR]``.

Runs the randomized closed-loop safety campaign (:mod:`kgcop.tools.campaign`): N generated cases (seed S, run i
has the case seed ``case_seed(S, i)``) on W worker processes, prints a table and, with ``--out``, writes the
JSON summary (totals ``runs``, ``goals_reached``, ``collisions``, ``no_enter_entries``,
``out_of_limit_commands``, ``standstills``, ``fallbacks`` by cause, and one record per failing run).
``--case`` reruns given case seeds (as printed for failing runs; ``--generator 1`` for seeds of the first
case generator); ``--export DIR`` writes those cases as map + scenario files for ``kgcop simulate``.

Exit 0 when no run failed (no collision, no no-enter entry, no out-of-limit command, no oscillation, no
error), 1 otherwise.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kgcop.errors import EXIT_INVALID, EXIT_OK, InvalidInput


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=int, default=50, help="number of generated cases (default 50)")
    p.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    p.add_argument("--out", type=Path, help="write the JSON summary to this file")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: number of CPUs)")
    p.add_argument("--case", type=int, nargs="+", metavar="SEED", help="run these case seeds instead")
    p.add_argument("--export", type=Path, metavar="DIR",
                   help="with --case: write the cases as scenario files for `kgcop simulate` and exit")
    p.add_argument("--profile", choices=("full", "quick"), default="full",
                   help="case sizes: full (default) or quick (smaller maps, shorter runs)")
    p.add_argument("--solver", choices=("ipopt", "sqpmethod"), default="ipopt", help="MPC solver (default ipopt)")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.add_argument("--robots", type=int, default=1, metavar="N",
                   help="fleet worlds: N robots per case (each its own loop; 0 robot-robot contacts is an invariant)")
    p.add_argument("--generator", type=int, choices=(1, 2), default=None, metavar="VERSION",
                   help="case generator version the seeds refer to (default: the current one, 2; 1 reruns "
                        "the seeds found with the first generator)")
    p.add_argument("--no-wall-clock", action="store_true",
                   help="no per-tick deadline and no solver time limit: totals that do not depend on the "
                        "machine's load (to compare two versions); never how a robot runs")


def run(args: argparse.Namespace) -> int:
    from kgcop.tools import campaign

    if args.runs < 1:
        raise InvalidInput(f"{args.runs} runs: at least one is needed", node="--runs", fix="e.g. --runs 50")
    if args.workers is not None and args.workers < 1:
        raise InvalidInput(f"{args.workers} workers: at least one is needed", node="--workers",
                           fix="omit --workers to use one per CPU")
    version = args.generator or campaign.GENERATOR_VERSION
    if args.export is not None:
        if not args.case:
            raise InvalidInput("writes the cases named by --case, and none is named", node="--export",
                               fix="e.g. kgcop campaign --case 1234 --export cases/")
        for s in args.case:
            p = campaign.export_case(campaign.generate_case(s, profile=args.profile, version=version), args.export)
            print(f"wrote {p}  (run: kgcop simulate {p} --out <dir>)")
        return EXIT_OK
    from kgcop.progress import bar
    runs_bar = bar(len(args.case) if args.case else args.runs, desc="campaign", unit="run",
                   enabled=not args.no_progress and sys.stderr.isatty())

    def progress(done: int, total: int, rec: dict) -> None:
        runs_bar.update(1, last=f"{rec['kind']} {rec['outcome']}" + (" FAILED" if rec.get("failed") else ""))

    if not 1 <= args.robots <= 10:
        raise InvalidInput(f"{args.robots} robots: a fleet case has 1 to 10", node="--robots", fix="e.g. --robots 3")
    if args.robots > 1:
        if version != campaign.GENERATOR_VERSION:
            raise InvalidInput(f"fleet worlds are built from generator {campaign.GENERATOR_VERSION}'s cases only",
                               node="--generator", fix="omit --generator with --robots")
        from kgcop.tools import fleet_campaign as F
        fs = F.run_fleet_campaign(args.runs, args.seed, args.robots, workers=args.workers, profile=args.profile,
                                  solver=args.solver, wall_clock=not args.no_wall_clock, seeds=args.case,
                                  progress=progress)
        print(F.format_table(fs))
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            from kgcop import jsonout
            jsonout.write_json(fs, args.out)
            print(f"\n  wrote {args.out}")
        return EXIT_OK if fs["failing_run_count"] == 0 else EXIT_INVALID
    summary = campaign.run_campaign(args.runs, args.seed, workers=args.workers, profile=args.profile,
                                    solver=args.solver, progress=progress, seeds=args.case,
                                    wall_clock=not args.no_wall_clock, version=version)
    runs_bar.close()
    summary["command"] = "kgcop campaign " + " ".join(sys.argv[sys.argv.index("campaign") + 1:]) \
        if "campaign" in sys.argv else "kgcop campaign"
    print(campaign.format_table(summary))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        campaign.write_summary(summary, args.out)
        print(f"\n  wrote {args.out}")
    return EXIT_OK if summary["failing_run_count"] == 0 else EXIT_INVALID
