"""Run ``kgcop analyze`` on the paper map (both priority orders; pictures for the README) and on a synthetic
100 m x 100 m warehouse at 0.25 m (the issue's run-time target), and record the wall times.

    PYTHONPATH=. python benchmarks/bench_analyze.py [--workers N] [--only paper|warehouse|warehouse-all]

Writes docs/figures/analysis/<case>/{analysis.png,analysis.json,regions.geojson} for the paper cases and
benchmarks/analyze_latest.json with the times, the machine's CPU count and load average. The warehouse is
:func:`kgcop.tools.synthetic.make_warehouse` with 864 static SAs (10 x 20 bays of 10 m x 5 m): first with
its Table-1-style SBs (a drive area only on the lane that contains the goal and the robot), then with the
drive SB applied to every lane the robot is on (every lane position needs MPC solves: the worst case).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(args: list[str]) -> tuple[int, float]:
    from kgcop.cli import main
    t = time.perf_counter()
    rc = main(args)
    return rc, time.perf_counter() - t


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--only", choices=("paper", "warehouse", "warehouse-all"))
    a = p.parse_args()
    from kgcop.analysis.composability import default_workers
    from kgcop.resources import data_dir
    from kgcop.tools.synthetic import WAREHOUSE_BEHAVIORS_TTL, make_warehouse

    workers = a.workers or default_workers()
    out = {"cpus": os.cpu_count(), "workers": workers, "cases": {}}
    os.chdir(ROOT)      # the committed analysis.json files name the bundled data relative to the checkout
    lab = os.path.relpath(data_dir() / "maps" / "paper_lab.geojson")
    table1 = os.path.relpath(data_dir() / "behaviors" / "paper_table1.ttl")
    figs = ROOT / "docs" / "figures" / "analysis"
    cases = []
    if a.only in (None, "paper"):
        for name, prio in (("paper_progress_first", "NoDamage,CompleteTask,Progress,Safety"),
                           ("paper_safety_first", "NoDamage,CompleteTask,Safety,Progress")):
            cases.append((name, ["--map", lab, "--behaviors", table1, "--goal", "G1", "--priority", prio,
                                 "--out", str(figs / name)]))
    tmp = Path(tempfile.mkdtemp(prefix="kgcop_bench_analyze_"))
    wh = tmp / "warehouse_864.geojson"
    wh.write_text(json.dumps(make_warehouse(864)))
    sbs = tmp / "warehouse.ttl"
    sbs.write_text(WAREHOUSE_BEHAVIORS_TTL)
    every = tmp / "warehouse_every_lane.ttl"
    every.write_text(WAREHOUSE_BEHAVIORS_TTL.replace(
        ":own_lane kg:filter_SQ kg:Contains ; kg:first_argument :lane_to_goal ; kg:second_argument :SA_robot .",
        ":own_lane kg:filter_SQ kg:Intersects ; kg:first_argument :SA_lane ; kg:second_argument :SA_robot ."))
    if a.only in (None, "warehouse"):
        cases.append(("warehouse_100m", ["--map", str(wh), "--behaviors", str(sbs), "--goal", "G_0_0",
                                         "--out", str(tmp / "warehouse")]))
    if a.only in (None, "warehouse-all"):
        cases.append(("warehouse_100m_every_lane", ["--map", str(wh), "--behaviors", str(every), "--goal", "G_0_0",
                                                    "--out", str(tmp / "warehouse_every")]))
    for name, args in cases:
        load = os.getloadavg()[0]
        rc, secs = run(["analyze", *args, "--workers", str(workers), "--no-progress"])
        doc = json.loads((Path(args[args.index("--out") + 1]) / "analysis.json").read_text())
        out["cases"][name] = {"exit_code": rc, "wall_s": round(secs, 1), "load_before": round(load, 2),
                              "positions": doc["positions"], "samples": doc["samples"],
                              "composability": doc["composability"], "cost": doc["cost"]}
        print(f"{name}: {secs:.1f} s, exit {rc}, composability {doc['composability']:.3f}", file=sys.stderr)
    path = ROOT / "benchmarks" / "analyze_latest.json"
    old = json.loads(path.read_text()) if path.exists() else {"cases": {}}
    old.update({k: v for k, v in out.items() if k != "cases"})
    old["cases"].update(out["cases"])
    path.write_text(json.dumps(old, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
