"""Benchmark: behavior-map scaling on synthetic warehouses — a thin wrapper of ``kgcop bench --sections scaling``.

    PYTHONPATH=. python benchmarks/bench_behavior_map.py [--sizes 100,1000,10000] [--quick] [--out FILE.json]

Per size (static SAs, :func:`kgcop.tools.synthetic.make_warehouse`): load + validation time, BehaviorMap
construction (all SPARQL), full regeneration (:meth:`BehaviorMap.generate`) against the per-tick update with
only displaceable SAs moving (:meth:`BehaviorMap.tick`), alternating in one process, the whole ControlLoop
tick with the robot driving, and peak memory. The code is :func:`kgcop.tools.bench.scaling_size`; any other
``kgcop bench`` option may be given.
"""
from __future__ import annotations

import sys

from kgcop.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--sections", "scaling", *sys.argv[1:]]))
