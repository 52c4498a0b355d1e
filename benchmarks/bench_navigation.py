"""Whole-tick time on the paper scenarios with routing and guidance (kgcop.navigation) against without,
run side by side, and the guidance field's rebuild time reported separately.

    PYTHONPATH=. python benchmarks/bench_navigation.py [--reps 2] [--variants off,on] [--scenarios exp1,exp4]

Variants: ``off`` (the paper's method, no navigator), ``on`` (routing, terminal cost and direction field,
the default), ``terminal`` (terminal cost only), ``direction`` (direction field only). Each scenario runs
every variant alternately ``--reps`` times, so that the machine's load affects them alike. Printed per
run: tick median / p95 / max (ms), the navigation stage's median and p95 (ms; it includes the field
rebuilds), the field rebuilds (count, median and max ms), the goals and their times.
"""
from __future__ import annotations

import argparse

import numpy as np

from kgcop.resources import data_dir
from kgcop.runtime.navigation import NavigationSettings
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario

VARIANTS = {
    "off": False,
    "on": NavigationSettings(),
    "terminal": NavigationSettings(direction_field=False),
    "direction": NavigationSettings(terminal_cost=False),
}
PRIORITY = {"exp1_safety_first": ("NoDamage", "CompleteTask", "Safety", "Progress")}


def run(path, variant: str, priority=None) -> dict:
    scn = load_scenario(path)
    ticks, nav, builds = [], [], []

    def on_tick(d):
        ticks.append(d.timings.get("tick", 0.0))
        if "navigation" in d.timings:
            nav.append(d.timings["navigation"])
        if "guidance_build_ms" in d.navigation:
            builds.append(d.navigation["guidance_build_ms"])

    result = run_scenario(scn, progress=False, on_tick=on_tick, navigation=VARIANTS[variant], priority=priority)
    t = np.asarray(ticks[5:])
    return {"median": float(np.median(t)), "p95": float(np.percentile(t, 95)), "max": float(t.max()),
            "nav_median": float(np.median(nav)) if nav else 0.0, "nav_p95": float(np.percentile(nav, 95)) if nav else 0.0,
            "builds": len(builds), "build_median": float(np.median(builds)) if builds else 0.0,
            "build_max": float(max(builds)) if builds else 0.0,
            "goals": ", ".join(f"{g['id']}@{g['t']:.1f}s" for g in result.summary["goals_reached"]) or "none",
            "ticks": len(ticks)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--variants", default="off,on")
    ap.add_argument("--scenarios", default="exp1,exp1_safety_first,exp2,exp3,exp4")
    a = ap.parse_args()
    variants = a.variants.split(",")
    scenarios = []
    for name in a.scenarios.split(","):
        if name == "exp1_safety_first":
            scenarios.append((name, data_dir() / "scenarios" / "exp1_pillar_passage.yaml", PRIORITY[name]))
        else:
            path = next(p for p in sorted((data_dir() / "scenarios").glob("exp*.yaml")) if p.stem.startswith(name))
            scenarios.append((path.stem, path, None))
    print(f"{'scenario':24s} {'variant':9s} {'ticks':>5s} {'med':>6s} {'p95':>6s} {'max':>6s} {'nav med':>7s} "
          f"{'nav p95':>7s} {'builds':>6s} {'b med':>6s} {'b max':>6s}  goals")
    for name, path, prio in scenarios:
        for _ in range(a.reps):
            for v in variants:
                r = run(path, v, prio)
                print(f"{name:24s} {v:9s} {r['ticks']:5d} {r['median']:6.2f} {r['p95']:6.2f} {r['max']:6.1f} "
                      f"{r['nav_median']:7.2f} {r['nav_p95']:7.2f} {r['builds']:6d} {r['build_median']:6.1f} "
                      f"{r['build_max']:6.1f}  {r['goals']}", flush=True)


if __name__ == "__main__":
    main()
