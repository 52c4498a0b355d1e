"""Cost per update of the progress bars (issue 17): the hand-written bar kgcop had (one stderr write per tick)
against kgcop.progress (tqdm, redraws throttled to 5 per second), both writing to /dev/null.

    python benchmarks/bench_progress.py [--updates 20000]

Prints microseconds per update (median of 5 repetitions).
"""
from __future__ import annotations

import argparse
import io
import os
import statistics
import sys
import time


def hand_written(n: int, out: io.TextIOBase) -> float:
    """The bar kgcop.sim.runner had before (kgcop 5d87fe1, ``_progress``), writing to ``out``."""
    started = time.perf_counter()
    t0 = time.perf_counter()
    for i in range(n):
        width = 30
        done = int(width * (i + 1) / n)
        rate = (i + 1) / max(time.perf_counter() - started, 1e-9)
        out.write(f"\r  [{'#' * done}{'.' * (width - done)}] t={i * 0.1:5.1f} s  {rate:5.0f} ticks/s")
        out.flush()
    return (time.perf_counter() - t0) / n * 1e6


def with_tqdm(n: int, out: io.TextIOBase) -> float:
    from kgcop import progress
    saved, sys.stderr = sys.stderr, out
    try:
        t0 = time.perf_counter()
        with progress.bar(n, desc="bench", unit="tick") as b:
            for i in range(n):
                b.update(1, t=f"{i * 0.1:.1f} s")
        return (time.perf_counter() - t0) / n * 1e6
    finally:
        sys.stderr = saved


def disabled(n: int) -> float:
    from kgcop import progress
    t0 = time.perf_counter()
    b = progress.bar(n, enabled=False)
    for i in range(n):
        b.update(1, t=f"{i * 0.1:.1f} s")
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--updates", type=int, default=20000)
    n = ap.parse_args().updates
    with open(os.devnull, "w") as null:
        rows = {"hand-written (before)": [hand_written(n, null) for _ in range(5)],
                "kgcop.progress / tqdm": [with_tqdm(n, null) for _ in range(5)],
                "kgcop.progress disabled": [disabled(n) for _ in range(5)]}
    for name, v in rows.items():
        print(f"{name:26s} {statistics.median(v):7.2f} us/update")


if __name__ == "__main__":
    main()
