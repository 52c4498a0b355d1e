"""Start-up and regeneration of big maps, in wall-clock and CPU time (issue 16, part 1).

    PYTHONPATH=. python benchmarks/bench_scale.py [--sizes 10000,100000] [--repeats 3] [--out FILE.json]

For each size a synthetic warehouse (:func:`kgcop.tools.synthetic.make_warehouse`, seed 1, as ``kgcop bench``)
is written to a temporary folder and measured in a fresh Python process of its own, so that every size's
memory is its own: the floor (read the map, a shapely geometry, an STRtree and a buffer per geometry: the
work no map reader can avoid), reading the files (``load_sources``: GeoJSON map layers + the SB file's
graph), ``validate``, the behavior map (read, compile, build, generate: what ``kgcop behavior-map`` does
before writing), a full regeneration (``BehaviorMap.generate``) and the per-tick update
with the robot moving. Each stage is timed ``--repeats`` times, floor and kgcop stages interleaved.

Wall-clock time is what a user waits; on a machine shared with other jobs it grows with the load, so the
process CPU time (``time.process_time``: kgcop is single-threaded here) is reported beside it. Memory: the
resident size after reading and after building the behavior map, and the process's high-water mark (VmHWM).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAGES = ("floor", "load", "validate", "behavior_map", "regeneration", "update")


def _rss_mib(field: str = "VmRSS") -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w0, time.process_time() - c0, out


def measure(n: int, repeats: int, folder: Path) -> dict:
    """One size, in this process (run by :func:`main` in a process of its own)."""
    import gc

    from kgcop.assembly import build_behavior_map
    from kgcop.knowledge.graph import load_sources
    from kgcop.knowledge.validate import validate
    from kgcop.tools.bench import _write_warehouse, floor
    from kgcop.tools.synthetic import first_goal_and_start

    rss_start = _rss_mib()
    wh, paths = _write_warehouse(n, 1, folder)
    goal, start = first_goal_and_start(wh)
    del wh
    gc.collect()
    times: dict[str, list[tuple[float, float]]] = {s: [] for s in STAGES}
    rss: dict[str, float] = {"start": rss_start}
    for _ in range(repeats):
        gc.collect()
        times["floor"].append(_timed(lambda: floor(paths[0]))[:2])
        gc.collect()
        wall, cpu, sources = _timed(lambda: load_sources(paths))
        times["load"].append((wall, cpu))
        rss["after_load"] = _rss_mib()
        del sources
        gc.collect()
        wall, cpu, report = _timed(lambda: validate(paths))
        assert report.conforms, [p.message for p in report.errors][:3]
        times["validate"].append((wall, cpu))
        del report
        gc.collect()
        wall, cpu, bm = _timed(lambda: build_behavior_map(paths, goal=goal))
        w2, c2, bas = _timed(bm.generate)
        times["behavior_map"].append((wall + w2, cpu + c2))
        n_bas = len(bas)
        rss["after_behavior_map"] = _rss_mib()
    bm.set_robot_pose(*start)
    bm.generate()
    for _ in range(max(3, repeats)):
        gc.collect()
        times["regeneration"].append(_timed(bm.generate)[:2])     # generate() regenerates everything
    x, y, th = start
    for k in range(60):
        pose = (x + 0.01 * (k % 30), y, th)
        w, c, _ = _timed(lambda p=pose: (bm.set_robot_pose(*p), bm.update()))
        if k >= 10:
            times["update"].append((w, c))
    stats = {}
    for s, vals in times.items():
        walls, cpus = [v[0] for v in vals], [v[1] for v in vals]
        stats[s] = {"wall_s": statistics.median(walls), "cpu_s": statistics.median(cpus), "n": len(vals)}
    return {"static_sas": n, "map_mb": paths[0].stat().st_size / 1e6, "behavior_areas": n_bas, "stages": stats,
            "rss_mib": rss, "peak_rss_mib": _rss_mib("VmHWM")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one is not None:
        with tempfile.TemporaryDirectory(prefix="kgcop-scale-") as d:
            print(json.dumps(measure(args.one, args.repeats, Path(d))))
        return 0
    rows = []
    load0 = os.getloadavg()[0]
    for n in (int(s) for s in args.sizes.split(",")):
        out = subprocess.run([sys.executable, __file__, "--one", str(n), "--repeats", str(args.repeats)],
                             capture_output=True, text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    report = {"command": "PYTHONPATH=. python benchmarks/bench_scale.py " + " ".join(argv or sys.argv[1:]),
              "load_average": [load0, os.getloadavg()[0]], "cores": os.cpu_count(), "sizes": rows}
    print(f"load average {load0:.1f} -> {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; wall / CPU seconds, medians")
    print(f"{'SAs':>7} {'BAs':>7} " + " ".join(f"{s:>18}" for s in STAGES) + "  pipeline/floor (wall, CPU)  peak MiB")
    for r in rows:
        st = r["stages"]
        cells = []
        for s in STAGES:
            w, c = st[s]["wall_s"], st[s]["cpu_s"]
            cells.append(f"{w * 1e3:8.2f}/{c * 1e3:7.2f}ms" if s in ("regeneration", "update") else f"{w:8.2f}/{c:7.2f} s")
        ratio = [(st["validate"][k] + st["behavior_map"][k]) / st["floor"][k] for k in ("wall_s", "cpu_s")]
        print(f"{r['static_sas']:>7} {r['behavior_areas']:>7} " + " ".join(f"{c:>18}" for c in cells)
              + f"  {ratio[0]:.2f}x, {ratio[1]:.2f}x{'':>12}{r['peak_rss_mib']:.0f}")
    if args.out:
        args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
