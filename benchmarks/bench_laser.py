"""Laser timing: a 541-beam scan (Hokuyo UTM-30LX-like, 270 deg) of the bundled lab map.

Run:  python benchmarks/bench_laser.py [--map PATH] [--scans N] [--range-max M]

Obstacles are the Wall and Pillar features (``SA_type`` containing "Wall" or "Pillar") of the bundled GeoJSON map
``kgcop/data/maps/paper_lab.geojson``, plus two scripted humans; without the map a synthetic room with 80
pillars is used. Scans are taken from random free poses inside the map's bounding box. Prints the number
of edges and the median, p95 and max time per scan in milliseconds, and the same for the per-tick ground
truth queries the run metrics use (``World.clearances``).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from shapely.geometry import Point, box, shape

from kgcop.sim.laser import LaserConfig, LaserScanner, polygon_edges
from kgcop.sim.world import KIND_PILLAR, KIND_WALL, Obstacle, ScriptedHuman, World

DEFAULT_MAP = Path(__file__).resolve().parents[1] / "kgcop" / "data" / "maps" / "paper_lab.geojson"


def map_obstacles(path: Path) -> list[Obstacle]:
    """Walls and pillars of a kgcop GeoJSON map (features with properties ``id`` and ``SA_type``)."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    out = []
    for f in doc["features"]:
        sa_type = str(f["properties"].get("SA_type", ""))
        kind = KIND_WALL if "wall" in sa_type.lower() else KIND_PILLAR if "pillar" in sa_type.lower() else None
        if kind:
            out.append(Obstacle(str(f["properties"]["id"]), kind, shape(f["geometry"])))
    return out


def synthetic_room(rng: np.random.Generator) -> list[Obstacle]:
    """A 20 m x 20 m room with 80 octagonal pillars (about 650 edges)."""
    obs = [Obstacle("room", KIND_WALL, box(-10.2, -10.2, 10.2, 10.2).difference(box(-10, -10, 10, 10)))]
    while len(obs) < 81:
        x, y = rng.uniform(-9, 9, 2)
        obs.append(Obstacle(f"P{len(obs)}", KIND_PILLAR, Point(x, y).buffer(0.2, quad_segs=2)))
    return obs


def stats(ts: list[float]) -> str:
    a = np.asarray(ts) * 1e3
    return f"median {np.median(a):.3f} ms  p95 {np.percentile(a, 95):.3f} ms  max {a.max():.3f} ms"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", type=Path, default=DEFAULT_MAP, help="GeoJSON map (default: the bundled lab)")
    ap.add_argument("--scans", type=int, default=2000, help="number of scans timed")
    ap.add_argument("--range-max", type=float, default=30.0, help="laser range (m); scenarios use 8")
    ap.add_argument("--beams", type=int, default=541)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    if args.map.exists():
        obstacles, source = map_obstacles(args.map), str(args.map)
    else:
        obstacles, source = synthetic_room(rng), "synthetic room (map not found)"
    edges, _ = polygon_edges([o.polygon for o in obstacles])
    xmin, ymin = np.min(edges[:, [0, 1]], axis=0)
    xmax, ymax = np.max(edges[:, [0, 1]], axis=0)
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    humans = [ScriptedHuman("H1", ((cx - 2, cy), (cx + 2, cy))), ScriptedHuman("H2", ((cx, cy - 2), (cx, cy + 2)))]
    world = World(obstacles, humans, radius=0.3)
    laser = LaserScanner(LaserConfig(beams=args.beams, range_max=args.range_max))
    poses = []
    while len(poses) < args.scans:
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        world.set_pose(x, y, 0.0)
        if min(c.clearance for c in world.clearances()) > 0.05:
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    for p in poses[:50]:                                   # warm-up
        world.set_pose(*p)
        laser.scan(world)
    scan_t, query_t, hits = [], [], []
    for p in poses:
        world.set_pose(*p)
        t0 = time.perf_counter()
        scan = laser.scan(world)
        t1 = time.perf_counter()
        world.clearances()
        t2 = time.perf_counter()
        scan_t.append(t1 - t0)
        query_t.append(t2 - t1)
        hits.append(len(scan.points))
    print(f"map: {source}")
    print(f"{len(obstacles)} obstacles, {len(edges)} edges, 2 humans; {args.beams} beams, 270 deg, "
          f"range_max {args.range_max:g} m; {args.scans} scans, {np.mean(hits):.0f} hits per scan on average")
    print(f"laser scan          {stats(scan_t)}")
    print(f"World.clearances()  {stats(query_t)}")


if __name__ == "__main__":
    main()
