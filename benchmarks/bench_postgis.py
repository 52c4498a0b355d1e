"""The shared semantic map on PostGIS: push, start, regeneration, notify latency and database load.

    PYTHONPATH=. python benchmarks/bench_postgis.py [--sizes 10000] [--robots 3] [--seconds 30] [--out FILE.json]

Starts a throwaway PostgreSQL + PostGIS server (:class:`kgcop.store.cluster.LocalCluster`, Unix socket) and
measures, on the synthetic warehouse of :func:`kgcop.tools.synthetic.make_warehouse` and the paper's map:

1. **push** — ``kgcop map push`` of the warehouse (reading the GeoJSON map as every command does, then the
   database part alone) and start from the database (:func:`kgcop.store.compile_with_store`: SB
   files compiled, SAs read from the table) against start from the files;
2. **regeneration** — a full regeneration of the behavior map in process against through PostGIS (TSQs in
   shapely, and in PostGIS), the three interleaved, median of 7, with the time spent in the database;
3. **fleet** — ``--robots`` processes, each a closed control loop at 10 Hz on the paper's map (MPC and all,
   a kinematic integrator as the world) with a :class:`kgcop.store.SharedMap`: publish after each tick,
   poll before; as many loops without a store at the same time (the same machine load, for the tick
   comparison); a fleet-manager process injects a BA every 0.25 s (lifetime 2 s). Reported: inject commit
   -> fetched by the robot's listener, and -> in the robot's behavior map at its next tick (median / p95 /
   max), another robot's pose -> visible, tick time with the store against without, and the database's
   load: commits and rows per second (``pg_stat_database``) and the CPU time of the server processes per
   second of wall time (``/proc``).

Timings are wall clock on whatever machine runs it; the figures in docs/postgis.md name theirs.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import shutil
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kgcop.resources import data_dir

MAP = str(data_dir() / "maps" / "paper_lab.geojson")
SBS = str(data_dir() / "behaviors" / "paper_table1.ttl")


def pct(values: list[float], scale: float = 1e3) -> dict[str, float] | None:
    if not values:
        return None
    v = sorted(values)
    return {"n": len(v), "median": round(statistics.median(v) * scale, 3),
            "p95": round(v[min(len(v) - 1, int(0.95 * len(v)))] * scale, 3), "max": round(v[-1] * scale, 3)}


def server_cpu(cluster: Any) -> float:
    """CPU seconds (user + system) of every process of the cluster so far (children of the postmaster)."""
    tick = os.sysconf("SC_CLK_TCK")
    root = cluster.proc.pid
    total = 0.0
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        ppid = int(fields[1])
        if int(pid) == root or ppid == root:
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def db_counters(url: str) -> dict[str, int]:
    from kgcop.store.postgis import PostGISMap
    with PostGISMap(url) as db:
        return db.database_stats()


# ------------------------------------------------------------------------------------------- 1 + 2
def bench_map(cluster: Any, n: int, reps: int) -> dict[str, Any]:
    from kgcop.assembly import build_behavior_map, compile_sources
    from kgcop.cli import main as cli
    from kgcop.store.evaluator import PostGISEvaluator
    from kgcop.store.knowledge import compile_with_store
    from kgcop.store.postgis import PostGISMap
    from kgcop.tools.synthetic import WAREHOUSE_BEHAVIORS_TTL, first_goal_and_start, make_warehouse

    out: dict[str, Any] = {"sas": n}
    d = Path(tempfile.mkdtemp(prefix="kgcop-bench-"))
    doc = make_warehouse(n, seed=0)
    (d / "wh.geojson").write_text(json.dumps(doc))
    (d / "wh.ttl").write_text(WAREHOUSE_BEHAVIORS_TTL)
    goal, start = first_goal_and_start(doc)
    url = cluster.create_database(f"bench_{n}")
    t0 = time.perf_counter()
    assert cli(["map", "push", str(d / "wh.geojson"), "--db", url]) == 0
    out["push_cli_s"] = round(time.perf_counter() - t0, 3)
    t0 = time.perf_counter()
    files = compile_sources([str(d / "wh.geojson"), str(d / "wh.ttl")])
    out["start_from_files_s"] = round(time.perf_counter() - t0, 3)
    with PostGISMap(url) as db:
        report = db.push(files.sas, files.vocabulary)
        out["push_database_s"] = round(report.seconds, 3)
        t0 = time.perf_counter()
        stored = compile_with_store([str(d / "wh.ttl")], db)
        out["start_from_database_s"] = round(time.perf_counter() - t0, 3)
        size = db.execute("select pg_total_relation_size('kgcop.sa')").fetchone()[0]
        out["table_mb"] = round(size / 2**20, 1)
        configs = (("in_process", None), ("postgis_tsq_shapely", "shapely"), ("postgis_tsq_postgis", "postgis"))
        maps = {}
        for label, tsq in configs:
            bm = build_behavior_map(stored, goal=goal)
            bm.evaluator = PostGISEvaluator(db, tsq=tsq) if tsq else None
            bm.set_robot_pose(*start)
            bm.generate()                      # warm: caches, connection
            maps[label] = (bm, [], bm.evaluator.stats["seconds"] if bm.evaluator else 0.0)
        for _ in range(reps):                  # interleaved, so that the machine's load hits all alike
            for label, _ in configs:
                bm, times, _ = maps[label]
                t0 = time.perf_counter()
                bas = bm.generate()
                times.append(time.perf_counter() - t0)
        for label, _ in configs:
            bm, times, before = maps[label]
            out[f"regeneration_{label}_ms"] = round(statistics.median(times) * 1e3, 1)
            if bm.evaluator is not None:
                out[f"regeneration_{label}_database_ms"] = round((bm.evaluator.stats["seconds"] - before) / reps * 1e3, 1)
                out[f"regeneration_{label}_queries"] = bm.evaluator.stats["queries"] // (reps + 1)
        out["bas"] = len(bas)
    cluster.drop_database(f"bench_{n}")
    shutil.rmtree(d, ignore_errors=True)
    return out


# ---------------------------------------------------------------------------------------------- 3
def robot_process(url: str, rid: str, start: tuple[float, float, float], seconds: float, use_store: bool,
                  go: Any, results: Any) -> None:
    warnings.simplefilter("ignore")
    import numpy as np

    from kgcop.assembly import RobotDescription, assemble
    from kgcop.runtime.state import Perception, RobotState
    from kgcop.store.knowledge import compile_with_store
    from kgcop.store.postgis import PostGISMap
    from kgcop.store.sync import SharedMap

    with PostGISMap(url) as db:
        stored = compile_with_store([SBS], db)
    loop = assemble(stored, RobotDescription(radius=0.3, v_max=1.0, omega_max=1.5, dt=0.1), goal="G1")
    bm = loop.behavior_map
    shared = SharedMap(url, bm, robot_id=rid).start(now=0.0) if use_store else None
    x, y, th = start
    ticks, seen_lat, last_sent = [], [], {}
    stages: dict[str, list[float]] = {}
    go.wait()
    t_start = time.perf_counter()
    k = 0
    while time.perf_counter() - t_start < seconds:
        t = k * 0.1
        target = t_start + t
        while time.perf_counter() < target:
            time.sleep(0.001)
        t0 = time.perf_counter()
        if shared is not None:
            shared.poll(t)
            now_wall = time.time()
            for sa in bm.store.displaceable:
                sent = sa.annotations.get("sent")
                if sa.id.endswith("/robot") and sent is not None and last_sent.get(sa.id) != sent:
                    last_sent[sa.id] = sent
                    seen_lat.append(now_wall - sent)
        cmd, diag = loop.tick(RobotState(x=x, y=y, theta=th, stamp=t), Perception(stamp=t, scan=np.empty((0, 2))), t)
        for key in ("behavior_map", "mpc", "tick"):
            stages.setdefault(key, []).append(diag.timings.get(key, 0.0) / 1e3)
        if shared is not None:
            bm.store.get("robot").annotations["sent"] = time.time()
            shared.publish()
        ticks.append(time.perf_counter() - t0)
        x, y, th = x + cmd.v * 0.1 * np.cos(th), y + cmd.v * 0.1 * np.sin(th), th + cmd.omega * 0.1
        k += 1
    report = shared.close() if shared is not None else {}
    results.put({"robot": rid, "store": use_store, "ticks": ticks, "pose_latency": seen_lat, "stages": stages,
                 "inject_latency": shared.stats.inject_latency if shared else [],
                 "inject_transport": shared.stats.inject_transport if shared else [],
                 "poll": shared.stats.poll_time if shared else [], "publish": shared.stats.publish_time if shared else [],
                 "writer": report.get("writer"), "listener": report.get("listener"),
                 "write_latency": list(shared.writer.latencies) if shared else []})


def manager_process(url: str, seconds: float, go: Any, results: Any) -> None:
    import shapely

    from kgcop.store.postgis import PostGISMap
    ba = {"EB_type": "avoid", "EB_parameter_type": ["translational speed limit", "rotational speed limit"],
          "EB_parameter_value": [0.3, 0.5], "intention_type": "Safety",
          "coordinates_x": [30, 31, 31, 30], "coordinates_y": [1, 1, 2, 2]}
    area = shapely.box(30, 1, 31, 2)
    with PostGISMap(url, origin="fleet-manager") as db:
        db.execute("select 1")     # connected before the start
        go.wait()
        t_start = time.perf_counter()
        k = 0
        while time.perf_counter() - t_start < seconds - 1.0:
            db.inject(ba, area, lifetime=2.0, ba_id=f"m{k % 8}")
            k += 1
            time.sleep(0.25)
    results.put({"manager": k})


def bench_fleet(cluster: Any, robots: int, seconds: float) -> dict[str, Any]:
    """``robots`` loops with the store and ``robots`` loops without it run at the same time (the same load
    on the machine for both), plus the fleet manager."""
    from kgcop.cli import main as cli
    url = cluster.create_database("fleet")
    assert cli(["map", "push", MAP, "--db", url]) == 0
    ctx = mp.get_context("spawn")
    starts = [(2.5, 11.25, 0.0), (8.0, 11.25, 0.0), (14.0, 11.25, 0.0), (20.0, 11.25, 0.0), (5.0, 8.0, 0.0)]
    out: dict[str, Any] = {"robots": robots, "seconds": seconds}
    go, results = ctx.Event(), ctx.Queue()
    procs = [ctx.Process(target=robot_process, args=(url, f"{'r' if use_store else 'plain'}{i + 1}",
                                                     starts[i % len(starts)], seconds, use_store, go, results))
             for use_store in (True, False) for i in range(robots)]
    procs.append(ctx.Process(target=manager_process, args=(url, seconds, go, results)))
    for p in procs:
        p.start()
    time.sleep(10.0)          # every process has compiled its knowledge and built its MPC
    c0, cpu0, w0 = db_counters(url), server_cpu(cluster), time.perf_counter()
    load0 = os.getloadavg()[0]
    go.set()
    got = [results.get(timeout=seconds + 120) for _ in procs]
    wall = time.perf_counter() - w0
    c1, cpu1 = db_counters(url), server_cpu(cluster)
    for p in procs:
        p.join(30)
    out["load_average"] = [round(load0, 2), round(os.getloadavg()[0], 2)]
    out["manager_injections"] = next(g["manager"] for g in got if "manager" in g)
    out["database_load"] = {
        "wall_s": round(wall, 1),
        "commits_per_s": round((c1["commits"] - c0["commits"]) / wall, 1),
        "rows_written_per_s": round(sum(c1[k] - c0[k] for k in ("rows_inserted", "rows_updated", "rows_deleted"))
                                    / wall, 1),
        "rows_read_per_s": round((c1["rows_fetched"] - c0["rows_fetched"]) / wall, 1),
        "server_cpu_s_per_s": round((cpu1 - cpu0) / wall, 4),
    }
    with_store = [g for g in got if g.get("store") is True]
    without = [g for g in got if g.get("store") is False]
    out["tick_without_store_ms"] = pct([t for r in without for t in r["ticks"]])
    out["tick_with_store_ms"] = pct([t for r in with_store for t in r["ticks"]])
    for key in ("behavior_map", "mpc", "tick"):
        out[f"stage_{key}_without_store_ms"] = pct([t for r in without for t in r["stages"][key]])
        out[f"stage_{key}_with_store_ms"] = pct([t for r in with_store for t in r["stages"][key]])
    out["poll_ms"] = pct([t for r in with_store for t in r["poll"]])
    out["publish_ms"] = pct([t for r in with_store for t in r["publish"]])
    out["inject_to_mailbox_ms"] = pct([t for r in with_store for t in r["inject_transport"]])
    out["inject_to_every_robot_ms"] = pct([t for r in with_store for t in r["inject_latency"]])
    out["other_robot_pose_visible_ms"] = pct([t for r in with_store for t in r["pose_latency"]])
    out["write_latency_ms"] = pct([t for r in with_store for t in r["write_latency"]])
    out["writer_errors"] = sum(r["writer"]["errors"] for r in with_store)
    out["held_back"] = sum(r["writer"]["held_back"] for r in with_store)
    cluster.drop_database("fleet")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[10_000])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from kgcop.store.cluster import LocalCluster, find_bindir
    bindir = find_bindir()
    if bindir is None:
        sys.exit("no PostgreSQL server binaries (apt-get install postgresql-15-postgis-3)")
    result: dict[str, Any] = {"machine": f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start"}
    with LocalCluster(bindir) as cluster:
        import psycopg
        with psycopg.connect(cluster.url("kgcop_template")) as c:
            result["server"] = c.execute("select version(), postgis_full_version()").fetchone()
        import shapely
        result["shapely"] = f"{shapely.__version__} (GEOS {shapely.geos_version_string})"
        result["maps"] = [bench_map(cluster, n, args.reps) for n in args.sizes]
        for m in result["maps"]:
            print(json.dumps(m))
        if args.robots:
            result["fleet"] = bench_fleet(cluster, args.robots, args.seconds)
            print(json.dumps(result["fleet"], indent=1))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
