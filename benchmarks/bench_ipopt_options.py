"""IPOPT options of the MPC, replayed on the solves of a paper scenario: kgcop's options against each one
set back to IPOPT's / CasADi's default, side by side.

    PYTHONPATH=. python benchmarks/bench_ipopt_options.py [--scenario exp4_human_and_bin] [--reps 3]

The scenario runs once in closed loop (no wall clock) while every solver call's inputs (start, parameters,
bounds, multipliers) are recorded. Then each recorded solve is run again under every configuration, the
configurations in rotation, ``--reps`` times each, keeping the fastest time per solve and configuration.
Printed per configuration: mean time, mean time over the slowest tenth of the default's solves and its
ratio to the default, mean iterations, and the largest objective difference to the default's solutions.
"""
from __future__ import annotations

import argparse
import time
from typing import Any

import casadi as ca
import numpy as np

from kgcop.resources import data_dir
from kgcop.runtime import mpc as M
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario

#: each configuration: label, options changed against kgcop's
CONFIGS: list[tuple[str, dict[str, Any]]] = [
    ("kgcop's options", {}),
    ("refinement always (min_refinement_steps 1)", {"ipopt.min_refinement_steps": 1}),
    ("MUMPS scaling (IPOPT's default)", {"ipopt.mumps_permuting_scaling": 7, "ipopt.mumps_scaling": 77}),
    ("parameter multipliers (calc_lam_p)", {"calc_lam_p": True}),
    ("monotone mu from 1e-6", {"ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-6}),
]


class _Recorder:
    """Stands in for a problem's solver during the closed-loop run and records every call's inputs."""

    def __init__(self, solver: Any, name: str, calls: list):
        self._solver, self._name, self._calls = solver, name, calls

    def __call__(self, **kwargs: Any) -> Any:
        self._calls.append((self._name, {k: np.array(v, dtype=float) for k, v in kwargs.items()}))
        return self._solver(**kwargs)

    def stats(self) -> dict:
        return self._solver.stats()


def record(scenario: str) -> tuple[dict[str, tuple], list]:
    """Run ``scenario`` once; returns the problems built (name -> (plugin, nlp, options)) and the calls."""
    problems: dict[str, tuple] = {}
    calls: list = []
    nlpsol = M.ca.nlpsol
    build = M.MPC._build

    def recording_nlpsol(name: str, plugin: str, nlp: dict, opts: dict) -> Any:
        problems[name] = (plugin, nlp, opts)
        return nlpsol(name, plugin, nlp, opts)

    def recording_build(self: M.MPC, key: Any, slots: Any) -> Any:
        prob = build(self, key, slots)
        prob.solver = _Recorder(prob.solver, prob.solver.name(), calls)
        return prob

    M.ca.nlpsol, M.MPC._build = recording_nlpsol, recording_build
    try:
        run_scenario(load_scenario(data_dir() / "scenarios" / f"{scenario}.yaml"), progress=False, wall_clock=False)
    finally:
        M.ca.nlpsol, M.MPC._build = nlpsol, build
    return problems, calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="exp4_human_and_bin")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--skip", type=int, default=10, help="leave out the first solves (warm-up)")
    args = ap.parse_args()
    problems, calls = record(args.scenario)
    calls = calls[args.skip:]
    solvers = [{name: ca.nlpsol(f"{name}_{c}", plugin, nlp, {**opts, **extra})
                for name, (plugin, nlp, opts) in problems.items()} for c, (_, extra) in enumerate(CONFIGS)]
    n = len(CONFIGS)
    T = np.full((n, len(calls)), np.inf)
    iters = np.zeros((n, len(calls)))
    cost = np.zeros((n, len(calls)))
    for i, (name, kwargs) in enumerate(calls):
        for _ in range(args.reps):
            for c in range(n):
                solver = solvers[c][name]
                t0 = time.perf_counter()
                sol = solver(**kwargs)
                T[c, i] = min(T[c, i], (time.perf_counter() - t0) * 1e3)
                iters[c, i] = solver.stats()["iter_count"]
                cost[c, i] = float(sol["f"])
    slow = T[0] >= np.percentile(T[0], 90)
    print(f"{args.scenario}: {len(calls)} solves replayed, {args.reps} reps, fastest per solve (ms)")
    for c, (label, _) in enumerate(CONFIGS):
        print(f"  {label:44s} mean {T[c].mean():5.2f}  slowest tenth {T[c][slow].mean():5.2f} "
              f"(x{T[c][slow].mean() / T[0][slow].mean():.3f})  iterations {iters[c].mean():.2f} "
              f"(slowest tenth {iters[c][slow].mean():.2f}, max {iters[c].max():.0f})  "
              f"max |objective - kgcop's| {np.max(np.abs(cost[c] - cost[0])):.1e}")


if __name__ == "__main__":
    main()
