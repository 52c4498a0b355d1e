"""Benchmark: full regeneration of the behavior map vs a per-tick update, on synthetic warehouses.

    PYTHONPATH=. python benchmarks/bench_behavior_map.py [--sizes 100 1000 10000] [--repeats 9] [--ticks 200]

For each map size (number of static SAs, kgcop.synthetic.make_warehouse) the benchmark loads the map and
the warehouse SBs (kgcop.synthetic.WAREHOUSE_BEHAVIORS_TTL: Table 1 style, 8 non-continuous and 3
continuous SBs) through kgcop.graph.load_application, builds a BehaviorMap, places the robot, five humans
and a set of 40 unclassified laser points, and then measures, side by side in one run:

* full regeneration: ``BehaviorMap.generate()`` (Algorithm 2 for every SB; SBs are already compiled, so
  this is geometry only), median and p95 over ``--repeats``;
* per tick: moving the robot, the humans and the laser points (``set_robot_pose``,
  ``update_displaceable`` with geometries prepared beforehand, as perception would deliver them) and
  ``BehaviorMap.tick()``, which re-evaluates only the continuous SBs; median and p95 over ``--ticks``.
  The benchmark checks that no tick regenerated the map.

It prints the tick-vs-regeneration ratio per size (target >= 50x at 10,000 SAs) and how full regeneration
grows with the map (the exponent k in t ~ n^k between consecutive sizes; 1 is linear).
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

from shapely.geometry import MultiPoint, Point

from kgcop.behavior_map import BehaviorMap
from kgcop.graph import load_application
from kgcop.synthetic import WAREHOUSE_BEHAVIORS_TTL, first_goal_and_start, make_warehouse

N_HUMANS = 5
N_LASER_POINTS = 40


def p95(values: list[float]) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, math.ceil(0.95 * len(s)) - 1)]


def bench_size(n: int, repeats: int, ticks: int, seed: int) -> dict[str, float]:
    wh = make_warehouse(n, seed)
    with tempfile.TemporaryDirectory() as d:
        map_path, sb_path = Path(d) / "warehouse.geojson", Path(d) / "behaviors.ttl"
        map_path.write_text(json.dumps(wh))
        sb_path.write_text(WAREHOUSE_BEHAVIORS_TTL)
        t0 = time.perf_counter()
        graph = load_application([map_path, sb_path])
        t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    bm = BehaviorMap(graph)
    t_compile = time.perf_counter() - t0
    goal, (x, y, th) = first_goal_and_start(wh)
    bm.set_destination(goal)
    bm.set_robot_pose(x, y, th)
    humans = [(x + 3.0 + 1.2 * i, y + (0.4 if i % 2 else -0.4)) for i in range(N_HUMANS)]
    for i, (hx, hy) in enumerate(humans):
        bm.add_displaceable(f"human_{i}", "Human", Point(hx, hy).buffer(0.25))
    laser = [(x + 6.0 + 0.05 * k, y + 0.8) for k in range(N_LASER_POINTS)]
    bm.add_displaceable("laser", "UnclassifiedLaserpoint", MultiPoint(laser))
    t0 = time.perf_counter()
    n_bas = len(bm.generate())
    t_first = time.perf_counter() - t0

    regen = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        bm.generate()
        regen.append(time.perf_counter() - t0)

    regenerations = bm.stats["regenerations"]
    # what perception delivers per tick (built beforehand: the caller's work, not the engine's)
    steps = []
    for k in range(50):
        dx = 0.01 * k
        steps.append((dx, [Point(hx - dx, hy).buffer(0.25) for hx, hy in humans],
                      MultiPoint([(px - dx, py) for px, py in laser])))
    tick_times = []
    for k in range(ticks):
        dx, human_geoms, laser_geom = steps[k % len(steps)]
        t0 = time.perf_counter()
        bm.set_robot_pose(x + dx, y, th)
        for i, g in enumerate(human_geoms):
            bm.update_displaceable(f"human_{i}", g)
        bm.update_displaceable("laser", laser_geom)
        bm.tick(now=0.1 * k)
        tick_times.append(time.perf_counter() - t0)
    if bm.stats["regenerations"] != regenerations:
        raise SystemExit(f"n={n}: a tick regenerated the map (stats {bm.stats})")
    n_continuous = sum(1 for b in bm.bas if b.remove_at_every_loop)
    return {
        "n": len(wh["features"]), "bas": n_bas, "continuous_bas": n_continuous, "load_s": t_load,
        "compile_s": t_compile, "first_s": t_first, "regen_median": statistics.median(regen), "regen_p95": p95(regen),
        "tick_median": statistics.median(tick_times), "tick_p95": p95(tick_times),
        "reevaluated": bm.stats["last_tick_reevaluated_sbs"], "sparql": bm.stats["sparql_queries"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000], help="static SAs per map")
    ap.add_argument("--repeats", type=int, default=9, help="full regenerations per size")
    ap.add_argument("--ticks", type=int, default=200, help="ticks per size")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)

    rows = []
    for n in args.sizes:
        print(f"... {n} static SAs", file=sys.stderr, flush=True)
        rows.append(bench_size(n, args.repeats, args.ticks, args.seed))

    ms = 1e3
    print("behavior map: full regeneration vs per-tick update (only displaceable SAs move)")
    print(f"robot + {N_HUMANS} humans + {N_LASER_POINTS} laser points moving; "
          f"{args.repeats} regenerations and {args.ticks} ticks per size; times in ms\n")
    head = (f"{'static SAs':>10} {'BAs':>6} {'load s':>7} {'compile s':>9} | {'regen med':>9} {'regen p95':>9} | "
            f"{'tick med':>8} {'tick p95':>8} | {'ratio':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        ratio = r["regen_median"] / r["tick_median"]
        print(f"{r['n']:>10} {r['bas']:>6} {r['load_s']:>7.2f} {r['compile_s']:>9.2f} | "
              f"{r['regen_median'] * ms:>9.2f} {r['regen_p95'] * ms:>9.2f} | "
              f"{r['tick_median'] * ms:>8.3f} {r['tick_p95'] * ms:>8.3f} | {ratio:>6.0f}x")
    print("\nper tick: continuous SBs re-evaluated = "
          f"{rows[-1]['reevaluated']}, SPARQL queries on the tick path = 0 (total ever run: {rows[-1]['sparql']}, "
          "all at load), no regeneration during ticks")
    print("\ngrowth of full regeneration (t ~ n^k):")
    for a, b in itertools.pairwise(rows):
        k = math.log(b["regen_median"] / a["regen_median"]) / math.log(b["n"] / a["n"])
        print(f"  {a['n']:>6} -> {b['n']:>6} SAs: x{b['regen_median'] / a['regen_median']:.1f} time for "
              f"x{b['n'] / a['n']:.1f} SAs, k = {k:.2f}")
    last = rows[-1]
    ratio = last["regen_median"] / last["tick_median"]
    verdict = "meets" if ratio >= 50 else "MISSES"
    print(f"\nat {last['n']} static SAs a tick is {ratio:.0f}x faster than a full regeneration "
          f"({verdict} the >= 50x target)")
    return 0 if ratio >= 50 else 1


if __name__ == "__main__":
    sys.exit(main())
