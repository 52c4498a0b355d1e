"""MPC solve time: the default (problem built once per structure, re-solved with new parameters and a warm
start) against a straightforward baseline that rebuilds a ``casadi.Opti`` problem and calls ``solve()``
every tick — on the same recorded COPs, in the same run, for IPOPT and the alternative solver.

Run:  PYTHONPATH=. python benchmarks/bench_mpc.py [--every K] [--json OUT]

Recording: closed-loop runs (unicycle, simple Euler integration, no simulator) of three scenes — a lane
with a pillar, an avoid area and a stop area under both priorities of §5.2.1, and a U-shaped (non-convex)
no-enter area in front of the robot — each tick's (state, COP, previous input) is recorded, together with
the whole controller step time (monitors + Algorithm 3 + MPC + safety).

Replay per solver: the default MPC solves every recorded tick in order (warm start as in closed loop;
the first tick of each structure includes building it); the baseline rebuilds and solves every K-th tick.
Printed: median / p95 / max (ms) of the whole call, of the solver call alone, the share of accepted
solutions, and the ratio of the medians baseline / default.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from kgcop.behavior_area import BehaviorArea
from kgcop.control.cop import COP
from kgcop.control.mpc import MPC, MPCSettings, RobotLimits
from kgcop.control.safety import Controller, ControllerSettings, SafetySettings

DRIVE = ("translational speed limit", "rotational speed limit", "direction array")
ROBOT = RobotLimits(v_max=1.0, omega_max=1.5)
DT = 0.1


def _rect(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    return Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def _ba(ba_id: str, eb: str, poly: Polygon, intention: str, ptypes=(), values=()) -> BehaviorArea:
    return BehaviorArea.from_polygon(ba_id, poly, EB_type=eb, EB_parameter_type=tuple(ptypes),
                                     EB_parameter_value=tuple(values), intention_type=intention,
                                     remove_at_every_loop=False)


def scenes() -> list[tuple[str, list[BehaviorArea], tuple[float, float, float], tuple[str, ...], int]]:
    """(name, BAs, start pose, priority, ticks)."""
    lane = _ba("lane", "drive", _rect(-1, -3, 22, 3), "Progress", DRIVE, (1.0, 1.5, (1.0, 0.0)))
    corridor = [lane, _ba("pillar", "no_enter", _rect(3, 0.5, 4, 2), "NoDamage"),
                _ba("puddle", "avoid", _rect(6, -2, 9, -0.4), "Safety", DRIVE[:2], (0.4, 0.5)),
                _ba("goal", "stop", _rect(15, -3, 19, 3), "CompleteTask")]
    u = Polygon([(3, -1.5), (5, -1.5), (5, 1.5), (3, 1.5), (3, 0.8), (4.5, 0.8), (4.5, -0.8), (3, -0.8)])
    trap = [_ba("lane", "drive", _rect(-2, -4, 10, 4), "Progress", DRIVE, (1.0, 1.5, (1.0, 0.0))),
            _ba("U", "no_enter", u, "NoDamage")]
    return [
        ("corridor, Safety > Progress", corridor, (0.0, 0.0, 0.0), ("NoDamage", "CompleteTask", "Safety", "Progress"), 230),
        ("corridor, Progress > Safety", corridor, (0.0, 0.0, 0.0), ("NoDamage", "CompleteTask", "Progress", "Safety"), 170),
        ("U-shaped no-enter area", trap, (0.0, 0.5, 0.3), ("NoDamage", "CompleteTask", "Safety", "Progress"), 80),
    ]


@dataclass
class Record:
    state: np.ndarray
    cop: COP
    u_prev: np.ndarray


def record(solver: str) -> tuple[list[list[Record]], list[float], int]:
    """Closed-loop runs with the full controller; returns per scene the ticks, step times (ms), fallbacks."""
    out, steps, fallbacks = [], [], 0
    for _, bas, start, prio, ticks in scenes():
        ctl = Controller(settings=ControllerSettings(mpc=MPCSettings(solver=solver),
                                                     safety=SafetySettings(time_budget=1.0)))
        x = np.array(start, dtype=float)
        recs = []
        for k in range(ticks):
            prev = ctl.last_command
            t0 = time.perf_counter()
            cmd, diag = ctl.step(x, bas, prio, ROBOT, now=k * DT)
            steps.append((time.perf_counter() - t0) * 1e3)
            fallbacks += diag["fallback"] is not None
            if ctl.last_cop is not None:
                recs.append(Record(x.copy(), ctl.last_cop, np.array([prev.v, prev.omega])))
            for _ in range(10):
                th = x[2]
                x = x + DT / 10 * np.array([cmd.v * math.cos(th), cmd.v * math.sin(th), cmd.omega])
        out.append(recs)
    return out, steps, fallbacks


def stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max()), "n": len(a)}


def replay(runs: list[list[Record]], solver: str, every: int) -> dict[str, object]:
    default_total, default_solve, baseline_total, baseline_solve = [], [], [], []
    accepted = baseline_accepted = 0
    n_default = n_baseline = 0
    for recs in runs:
        mpc = MPC(MPCSettings(solver=solver))
        for i, r in enumerate(recs):
            t0 = time.perf_counter()
            res = mpc.solve(r.state, r.cop, ROBOT, r.u_prev)
            default_total.append((time.perf_counter() - t0) * 1e3)
            default_solve.append(res.solve_time * 1e3)
            accepted += res.accepted
            n_default += 1
            if i % every == 0:
                base = MPC(MPCSettings(solver=solver))
                t0 = time.perf_counter()
                b = base.solve_rebuilding(r.state, r.cop, ROBOT, r.u_prev)
                baseline_total.append((time.perf_counter() - t0) * 1e3)
                baseline_solve.append((b.solve_time - b.build_time) * 1e3)
                baseline_accepted += b.accepted
                n_baseline += 1
    d, b = stats(default_total), stats(baseline_total)
    return {"solver": solver, "default_call": d, "default_solver_only": stats(default_solve),
            "baseline_call": b, "baseline_solve_only": stats(baseline_solve),
            "default_accepted": accepted / n_default, "baseline_accepted": baseline_accepted / n_baseline,
            "ratio_median": b["median"] / d["median"], "ratio_p95": b["p95"] / d["p95"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--every", type=int, default=2, help="baseline on every K-th recorded tick (default 2)")
    ap.add_argument("--json", help="write the figures to this JSON file")
    args = ap.parse_args()
    results = {"controller_step": {}, "mpc": []}
    runs = None
    for solver in ("ipopt", "sqpmethod"):
        rec, steps, fallbacks = record(solver)
        results["controller_step"][solver] = {**stats(steps), "fallbacks": fallbacks}
        if runs is None:
            runs = rec   # both solvers replay the COPs recorded with the default solver
    assert runs is not None
    print(f"recorded {sum(len(r) for r in runs)} ticks in {len(runs)} scenes; baseline on every {args.every}. tick")
    print("\nwhole controller step (monitors + Algorithm 3 + MPC + safety), closed loop, ms:")
    for solver, s in results["controller_step"].items():
        print(f"  {solver:10s} median {s['median']:6.2f}  p95 {s['p95']:6.2f}  max {s['max']:6.1f}  "
              f"(n={s['n']}, fallbacks {s['fallbacks']})")
    print("\nMPC on the same recorded COPs, ms (call = everything the caller waits for):")
    header = f"  {'solver':10s} {'':22s} {'median':>8s} {'p95':>8s} {'max':>8s}   accepted"
    print(header)
    for solver in ("ipopt", "sqpmethod"):
        r = replay(runs, solver, args.every)
        results["mpc"].append(r)
        for label, key, acc in (("default (built once)", "default_call", "default_accepted"),
                                ("  solver call only", "default_solver_only", None),
                                ("baseline (rebuild Opti)", "baseline_call", "baseline_accepted"),
                                ("  solve() only", "baseline_solve_only", None)):
            s = r[key]
            tail = f"   {r[acc]:.1%}" if acc else ""
            print(f"  {solver:10s} {label:22s} {s['median']:8.2f} {s['p95']:8.2f} {s['max']:8.1f}{tail}")
        print(f"  {solver:10s} ratio baseline/default: median {r['ratio_median']:.1f}x, p95 {r['ratio_p95']:.1f}x")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
