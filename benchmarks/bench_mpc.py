"""MPC solve time — a thin wrapper of ``kgcop bench --sections mpc``.

    PYTHONPATH=. python benchmarks/bench_mpc.py [--quick] [--out FILE.json]

The default MPC (problem built once per structure, re-solved with new parameters and a warm start) against a
baseline that rebuilds a ``casadi.Opti`` problem and calls ``solve()`` every tick, on the same COPs recorded in
closed loop (:func:`kgcop.tools.bench.mpc_scenes`: a lane with a pillar, an avoid area and a stop area under both
priorities of §5.2.1, and a U-shaped no-enter area), interleaved tick by tick, for IPOPT and sqpmethod. The
code is :func:`kgcop.tools.bench.record_mpc` / :func:`kgcop.tools.bench.replay_mpc`.
"""
from __future__ import annotations

import sys

from kgcop.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--sections", "mpc", *sys.argv[1:]]))
