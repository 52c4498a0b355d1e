"""Whole-tick time on scenario 5.2.4 with the MPC's second start rate-limited (``escape_every`` 5, the
default) against trying it at every standing tick (``escape_every`` 1, the baseline), run side by side.

    PYTHONPATH=. python benchmarks/bench_escape.py [--reps 3]

While the robot of 5.2.4 waits for the person to leave the lane it stands, and a standing robot gets a
second MPC start that turns toward the drive direction (a way out of local minima). Solving twice on
every standing tick is what made 5.2.4's p95 tick the slowest of the paper scenarios. The two settings
run alternately, ``--reps`` times each, on the same scenario; the script prints the median and p95 tick
of each run, the ratio of the medians over the runs, and checks that the outcome (the goal and its time)
is the same.
"""
from __future__ import annotations

import argparse
import functools

import numpy as np

from kgcop.resources import data_dir
from kgcop.runtime.mpc import MPCSettings
from kgcop.sim import runner
from kgcop.sim.scenario import load_scenario


def run(escape_every: int) -> tuple[float, float, str]:
    scn = load_scenario(data_dir() / "scenarios" / "exp4_human_and_bin.yaml")
    original = runner.MPCSettings
    runner.MPCSettings = functools.partial(MPCSettings, escape_every=escape_every)
    try:
        ticks: list[float] = []
        result = runner.run_scenario(scn, progress=False, on_tick=lambda d: ticks.append(d.timings["tick"]))
    finally:
        runner.MPCSettings = original
    goals = ", ".join(f"{g['id']}@{g['t']:.1f}s" for g in result.summary["goals_reached"]) or "none"
    return float(np.median(ticks)), float(np.percentile(ticks, 95)), goals


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="runs per setting (default 3)")
    reps = ap.parse_args().reps
    rows: dict[int, list[tuple[float, float, str]]] = {1: [], 5: []}
    for _ in range(reps):
        for k, runs in rows.items():
            runs.append(run(k))
    for k, runs in rows.items():
        label = "baseline (escape_every 1)" if k == 1 else "default (escape_every 5)"
        for med, p95, goals in runs:
            print(f"{label:26s} tick median {med:5.2f} ms  p95 {p95:5.2f} ms  goals {goals}")
    base_p95 = float(np.median([r[1] for r in rows[1]]))
    new_p95 = float(np.median([r[1] for r in rows[5]]))
    base_med = float(np.median([r[0] for r in rows[1]]))
    new_med = float(np.median([r[0] for r in rows[5]]))
    print(f"median over runs: p95 {base_p95:.2f} -> {new_p95:.2f} ms (x{base_p95 / new_p95:.2f}), "
          f"median {base_med:.2f} -> {new_med:.2f} ms (x{base_med / new_med:.2f})")
    same = len({r[2] for r in rows[1] + rows[5]}) == 1
    print("outcome identical in every run" if same else "OUTCOMES DIFFER: " + "; ".join(r[2] for r in rows[1] + rows[5]))


if __name__ == "__main__":
    main()
