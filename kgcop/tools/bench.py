"""The benchmark suite behind ``kgcop bench``: speed and scaling of the whole loop, against baselines.

Four sections, each a plain dict in the JSON report (format :data:`FORMAT`):

1. ``ticks`` — the paper's experiments (the bundled ``data/scenarios/exp*.yaml``) run headless in closed loop
   with :func:`kgcop.sim.runner.run_scenario`; per tick the stage times the loop reports
   (:class:`kgcop.runtime.loop.TickDiagnostics` ``timings``): behavior-map update, monitors, COP generation
   (Algorithm 3), MPC call and solver call alone, whole tick.
2. ``scaling`` — synthetic warehouses (:func:`kgcop.tools.synthetic.make_warehouse`) with a given number of static
   SAs: load (:func:`kgcop.knowledge.graph.load_application`) and validation (:func:`kgcop.knowledge.validate.validate`),
   building the :class:`~kgcop.runtime.behavior_map.BehaviorMap` (all SPARQL, Algorithms 1-2 graph side), a full
   regeneration (:meth:`BehaviorMap.generate`, Algorithm 2 for every SB) against a per-tick update with
   only displaceable SAs moving (:meth:`BehaviorMap.update`, as the control loop calls it), run alternately in the same process; the whole
   :class:`~kgcop.runtime.loop.ControlLoop` tick with the robot driving on the map (a closed-loop run); peak memory.
3. ``mpc`` — the MPC on the same recorded COPs: the default (:meth:`kgcop.runtime.mpc.MPC.solve`, built once
   per structure, warm started) against the baseline that rebuilds a ``casadi.Opti`` problem and calls
   ``solve()`` (:meth:`~kgcop.runtime.mpc.MPC.solve_rebuilding`), interleaved tick by tick, for IPOPT and for
   sqpmethod; and IPOPT against sqpmethod.
4. ``sparql`` — the queries a BehaviorMap runs at construction (``kgcop/queries/*.rq``, recorded with
   their bindings) replayed on rdflib's in-memory store (prepared, as the engine runs them), on rdflib with
   the Oxigraph store (oxrdflib) and on pyoxigraph directly, passes interleaved; every result is compared
   with rdflib's (as a multiset of rows) and a difference is reported as a mismatch.

Every figure is a median and a p95 (numpy's linear-interpolation percentile) over repeated runs after a
warm-up; times are wall-clock (``time.perf_counter``) in ms unless the key says ``_s``. The targets of
the project (:data:`TARGETS`) are evaluated with PASS / MISS / NOT RUN and a plain sentence for every miss.
The report records the machine (CPU model, cores, load average before and after: the figures are only
comparable on an otherwise idle machine) and the versions of Python and of the libraries that do the work.
:func:`render_text` and :func:`render_markdown` turn a report into tables.
"""
from __future__ import annotations

import dataclasses
import gc
import itertools
import json
import math
import os
import platform
import re
import resource
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from decimal import Decimal
from functools import partial
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from kgcop import jsonout

__all__ = ["FORMAT", "SECTIONS", "TARGETS", "BenchConfig", "Target", "evaluate_targets", "machine_info",
           "mpc_scenes", "record_mpc", "render_markdown", "render_text", "replay_mpc", "run_bench",
           "scaling_size", "scenario_ticks", "sparql_compare", "summarize"]

#: format tag of the JSON report
FORMAT = "kgcop-bench/1"
#: the sections, in the order they run
SECTIONS = ("ticks", "scaling", "mpc", "sparql")
#: libraries whose versions the report records
LIBRARIES = ("rdflib", "pyshacl", "owlrl", "shapely", "casadi", "numpy", "pyoxigraph", "oxrdflib")
#: stage keys of ``TickDiagnostics.timings`` shown in the tick breakdown, with their labels
STAGES = (("behavior_map", "behavior map"), ("navigation", "navigator"), ("monitor", "monitors"), ("cop", "COP"),
          ("mpc", "MPC call"), ("mpc_solve", "MPC solver"), ("tick", "whole tick"))
#: the size the scaling targets refer to (static SAs)
TARGET_SIZE = 10_000
#: the big size of the scaling targets (static SAs; in the full run, not in --quick)
BIG_SIZE = 100_000
#: displaceable SAs moved in the per-tick update benchmark
N_HUMANS = 5
N_LASER_POINTS = 40

Log = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


# ------------------------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class BenchConfig:
    """What to run and how often. Use :meth:`create` for the full and the ``--quick`` settings."""

    quick: bool = False
    #: static SAs of the synthetic warehouses
    sizes: tuple[int, ...] = (100, 1000, 10_000, 100_000)
    #: scenario files of section 1 (None: every bundled ``exp*.yaml``)
    scenarios: tuple[Path, ...] | None = None
    #: at most this many ticks per paper scenario and per MPC recording scene (None: as written)
    max_ticks: int | None = None
    sections: tuple[str, ...] = SECTIONS
    seed: int = 1
    #: MPC solvers the paper scenarios run with (the first is the default, which the target applies to)
    tick_solvers: tuple[str, ...] = ("ipopt", "sqpmethod")
    #: ticks at the start of every closed-loop run that are not counted (first map generation, first solves)
    warmup_ticks: int = 10
    #: timed repetitions of load, validation and BehaviorMap construction per size
    heavy_repeats: int = 3
    #: full regenerations per size (alternating with update ticks)
    regen_repeats: int = 7
    #: per-tick updates per size
    update_ticks: int = 210
    #: closed-loop ticks on each synthetic map
    drive_ticks: int = 150
    #: share of the MPC recording scenes' ticks that are run (1 = as written)
    mpc_fraction: float = 1.0
    #: the rebuild baseline solves every k-th recorded COP
    mpc_every: int = 2
    #: timed passes of the recorded queries per engine and graph
    sparql_repeats: int = 5

    @classmethod
    def create(cls, *, quick: bool = False, sizes: Sequence[int] | None = None,
               scenarios: Sequence[Path] | None = None, max_ticks: int | None = None,
               sections: Sequence[str] | None = None, seed: int = 1) -> BenchConfig:
        """The full settings, or with ``quick`` the short ones (sizes 100 and 1,000, fewer repeats, at most
        200 ticks per scenario); explicit arguments override either."""
        base: dict[str, Any] = {}
        if quick:
            base = {"quick": True, "sizes": (100, 1000), "max_ticks": 200, "warmup_ticks": 5, "heavy_repeats": 2,
                    "regen_repeats": 3, "update_ticks": 60, "drive_ticks": 60, "mpc_fraction": 0.3, "mpc_every": 6,
                    "sparql_repeats": 3}
        if sizes is not None:
            base["sizes"] = tuple(int(n) for n in sizes)
        if scenarios is not None:
            base["scenarios"] = tuple(Path(p) for p in scenarios)
        if max_ticks is not None:
            base["max_ticks"] = int(max_ticks)
        if sections is not None:
            unknown = set(sections) - set(SECTIONS)
            if unknown:
                raise ValueError(f"unknown section(s) {sorted(unknown)}; known: {', '.join(SECTIONS)}")
            base["sections"] = tuple(s for s in SECTIONS if s in sections)
        base["seed"] = seed
        cfg = cls(**base)
        if any(n < 8 for n in cfg.sizes):
            raise ValueError("a synthetic warehouse needs at least 8 static SAs")
        return cfg

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["scenarios"] = None if self.scenarios is None else [str(p) for p in self.scenarios]
        return d


def bundled_scenarios() -> list[Path]:
    """The paper's experiments: ``data/scenarios/exp*.yaml``, sorted."""
    from kgcop import resources
    return sorted((resources.data_dir() / "scenarios").glob("exp*.yaml"))


# ------------------------------------------------------------------------------------------------ helpers
def summarize(values: Iterable[float]) -> dict[str, float | int | None]:
    """``n``, ``median``, ``p95`` (linear interpolation), ``max``, ``mean`` of ``values`` (None when empty)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0, "median": None, "p95": None, "max": None, "mean": None}
    return {"n": int(a.size), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max()), "mean": float(a.mean())}


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or not b > 0 or not math.isfinite(a) or not math.isfinite(b):
        return None
    return a / b


def _rss_mib() -> float | None:
    """Current resident set size (MiB) from /proc/self/statm; None where there is no /proc."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def _maxrss_mib() -> float:
    """The process's high-water mark of resident memory (``ru_maxrss``; KiB on Linux, bytes on macOS)."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 2 ** 20 if sys.platform == "darwin" else r / 1024


def _time(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


# ------------------------------------------------------------------------------------------------ machine
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "cpu model")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git_commit() -> str | None:
    """The commit of the source tree kgcop runs from (read from .git, no subprocess), if any."""
    root = Path(__file__).resolve().parents[1] / ".git"
    try:
        head = (root / "HEAD").read_text().strip()
        if head.startswith("ref: "):
            ref = head[5:]
            p = root / ref
            if p.exists():
                return p.read_text().strip()
            for line in (root / "packed-refs").read_text().splitlines():
                if line.endswith(" " + ref):
                    return line.split()[0]
            return None
        return head
    except OSError:
        return None


def machine_info() -> dict[str, Any]:
    """CPU model, cores, load average, Python and library versions."""
    from kgcop import __version__
    versions = {}
    for lib in LIBRARIES:
        try:
            versions[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            versions[lib] = None
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    return {
        "cpu_model": _cpu_model(), "logical_cores": os.cpu_count(), "usable_cores": usable,
        "platform": platform.platform(), "python": platform.python_version(),
        "python_implementation": platform.python_implementation(), "kgcop": __version__,
        "git_commit": _git_commit(), "libraries": versions,
        "load_average_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


# ------------------------------------------------------------------------------------------------ targets
@dataclass(frozen=True)
class Target:
    """A benchmark target: ``value <op> threshold``."""

    id: str
    description: str
    threshold: float
    unit: str
    op: str  # "<=" or ">="

    def holds(self, value: float) -> bool:
        return value <= self.threshold if self.op == "<=" else value >= self.threshold


TARGETS = (
    Target("paper_tick_p95", "whole tick p95 <= 10 ms on each paper scenario", 10.0, "ms", "<="),
    Target("warehouse_tick_p95", "whole tick p95 <= 20 ms with 10,000 and 100,000 static SAs", 20.0, "ms", "<="),
    Target("pipeline_floor_ratio", "validate + read, compile, build and generate the behavior map <= 5x the floor "
           "(read the map, shapely geometry, STRtree, a buffer per geometry), in one process, at 10,000 and "
           "100,000 static SAs", 5.0, "x", "<="),
    Target("command_floor_ratio", "kgcop validate and kgcop behavior-map, each as a process, <= 5x the floor as a "
           "process, at 10,000 and 100,000 static SAs", 5.0, "x", "<="),
    Target("regeneration_big", "full regeneration <= 1 s with 100,000 static SAs", 1000.0, "ms", "<="),
    Target("update_speedup", "per-tick update >= 50x faster than full regeneration at 10,000 static SAs",
           50.0, "x", ">="),
    Target("mpc_speedup", "MPC solve median >= 5x faster than the rebuild-Opti-and-solve baseline", 5.0, "x",
           ">="),
)
_TARGET = {t.id: t for t in TARGETS}


def _verdict(target: Target, value: float | None, where: str, why_not_run: str = "") -> dict[str, Any]:
    if value is None:
        return {"id": target.id, "description": target.description, "where": where, "value": None,
                "threshold": target.threshold, "unit": target.unit, "status": "NOT RUN", "note": why_not_run}
    status = "PASS" if target.holds(value) else "MISS"
    note = "" if status == "PASS" else (
        f"MISSED: {where}: {value:.3g} {target.unit} against the target {target.op} {target.threshold:g} "
        f"{target.unit}")
    return {"id": target.id, "description": target.description, "where": where, "value": value,
            "threshold": target.threshold, "unit": target.unit, "status": status, "note": note}


def evaluate_targets(sections: dict[str, Any]) -> list[dict[str, Any]]:
    """One verdict per target and place it applies to (each paper scenario; each MPC solver)."""
    out: list[dict[str, Any]] = []
    ticks = sections.get("ticks")
    t = _TARGET["paper_tick_p95"]
    default = [s for s in (ticks or {}).get("scenarios", []) if s["solver"] == "ipopt"]
    if default:
        for s in default:
            out.append(_verdict(t, s["stages"]["tick"]["p95"], f"{s['name']} ({s['ticks_measured']} ticks)"))
    else:
        out.append(_verdict(t, None, "paper scenarios", "section 'ticks' was not run"))
    scaling = sections.get("scaling")
    rows = {r["static_sas"]: r for r in (scaling or {}).get("sizes", [])}

    def why(size: int) -> str:
        return "section 'scaling' was not run" if not scaling else f"size {size} was not in --sizes"
    row, big = rows.get(TARGET_SIZE), rows.get(BIG_SIZE)
    for size, r in ((TARGET_SIZE, row), (BIG_SIZE, big)):
        out.append(_verdict(_TARGET["warehouse_tick_p95"], None if r is None else r["whole_tick_ms"]["p95"],
                            f"{size} static SAs", why(size)))
    out.append(_verdict(_TARGET["update_speedup"], None if row is None else row["ratio_regen_over_update"],
                        f"{TARGET_SIZE} static SAs, median full regeneration / median per-tick update", why(TARGET_SIZE)))
    for size, r in ((TARGET_SIZE, row), (BIG_SIZE, big)):
        out.append(_verdict(_TARGET["pipeline_floor_ratio"], None if r is None else r["ratio_pipeline_over_floor"],
                            f"{size} static SAs, median (validate + behavior map) / median floor, interleaved",
                            why(size)))
    for size, r in ((TARGET_SIZE, row), (BIG_SIZE, big)):
        pr = None if r is None else r.get("processes")
        worst = None if pr is None or None in (pr["ratio_validate"], pr["ratio_behavior_map"]) else \
            max(pr["ratio_validate"], pr["ratio_behavior_map"])
        out.append(_verdict(_TARGET["command_floor_ratio"], worst,
                            f"{size} static SAs, the slower command's median wall time / the floor process's",
                            why(size)))
    out.append(_verdict(_TARGET["regeneration_big"], None if big is None else big["regen_ms"]["median"],
                        f"{BIG_SIZE} static SAs, median", why(BIG_SIZE)))
    mpc = sections.get("mpc")
    t = _TARGET["mpc_speedup"]
    if mpc:
        for r in mpc["solvers"]:
            default = " (the default solver)" if r["solver"] == "ipopt" else ""
            out.append(_verdict(t, r["ratio_median"], f"{r['solver']}{default}, median baseline call / median "
                                                      "default call"))
    else:
        out.append(_verdict(t, None, "MPC", "section 'mpc' was not run"))
    return out


# ============================================================================ (1) tick breakdown, paper
def scenario_ticks(path: Path, *, max_ticks: int | None, warmup: int, solver: str = "ipopt") -> dict[str, Any]:
    """Run one scenario headless in closed loop with MPC ``solver`` and summarise its per-tick stage times (ms)."""
    from kgcop.sim.runner import run_scenario
    from kgcop.sim.scenario import load_scenario

    scn = load_scenario(path)
    if max_ticks is not None and scn.n_ticks > max_ticks:
        scn = dataclasses.replace(scn, duration=max_ticks * scn.dt)
    timings: list[dict[str, float]] = []
    wall, result = _time(lambda: run_scenario(scn, progress=False, solver=solver, on_tick=lambda d: timings.append(
        dict(d.timings))))
    kept = timings[warmup:] if len(timings) > warmup else timings
    s = result.summary
    return {
        "name": scn.name, "file": path.name, "solver": solver, "ticks_run": len(timings), "warmup_ticks": len(timings) - len(kept),
        "ticks_measured": len(kept), "sim_time_s": s.get("sim_time"), "wall_s": wall,
        "stages": {k: summarize(t[k] for t in kept if k in t) for k, _ in STAGES},
        # the guidance fields installed in the run: their build time (ms), spent off the control thread
        # (kgcop.runtime.field_worker), so not part of any stage above
        "guidance_build": summarize(t["guidance_build"] for t in timings if "guidance_build" in t),
        "ticks_over_10ms": sum(1 for t in kept if t.get("tick", 0.0) > 10.0),
        "goals_reached": [g["id"] for g in s.get("goals_reached", [])],
        "all_goals_reached": bool(s.get("all_goals_reached")),
        "fallbacks": s.get("solver", {}).get("fallbacks"),
        "truncated": max_ticks is not None and len(timings) >= max_ticks,
    }


# ============================================================================ (2) scaling, synthetic maps
def _recording_behavior_map(sources: Any, **kwargs: Any) -> tuple[Any, list[tuple[str, dict[str, Any]]]]:
    """A BehaviorMap built from ``sources`` (the graph and map layers of :func:`kgcop.knowledge.graph.load_sources`,
    or an RDF graph; knowledge compiled, then the map) and the (query name, bindings) of every SPARQL query the
    compilation ran."""
    from kgcop.knowledge.compiler import Compiler, compile_knowledge
    from kgcop.knowledge.graph import Sources
    from kgcop.runtime.behavior_map import BehaviorMap

    calls: list[tuple[str, dict[str, Any]]] = []

    class _Recording(Compiler):
        def _query(self, name: str, **bindings: Any) -> list[Any]:
            calls.append((name, dict(bindings)))
            return super()._query(name, **bindings)

    if isinstance(sources, Sources):
        knowledge = compile_knowledge(sources.graph, maps=sources.layers, compiler=_Recording)
    else:
        knowledge = compile_knowledge(sources, compiler=_Recording)
    return BehaviorMap(knowledge, **kwargs), calls


def _write_warehouse(n: int, seed: int, folder: Path) -> tuple[dict[str, Any], list[Path]]:
    from kgcop.tools.synthetic import WAREHOUSE_BEHAVIORS_TTL, make_warehouse

    wh = make_warehouse(n, seed)
    map_path, sb_path = folder / f"warehouse_{n}.geojson", folder / "warehouse_behaviors.ttl"
    map_path.write_text(json.dumps(wh), encoding="utf-8")
    sb_path.write_text(WAREHOUSE_BEHAVIORS_TTL, encoding="utf-8")
    return wh, [map_path, sb_path]


def _update_vs_regen(bm: Any, start: tuple[float, float, float], rounds: int, ticks: int
                     ) -> tuple[list[float], list[float], int]:
    """Full regenerations and per-tick updates, alternating (one regeneration, then ticks/rounds ticks).

    Moves the robot, ``N_HUMANS`` humans and ``N_LASER_POINTS`` unclassified laser points (a face of an
    unknown object ahead, as :func:`kgcop.runtime.perception.scan_surfaces` turns them into a geometry for the loop);
    geometries are made beforehand (what perception delivers). Returns the regeneration times, the tick
    times (s) and the number of regenerations that happened inside ticks (should be 0).
    """
    from shapely.geometry import Point

    from kgcop.runtime.perception import scan_surfaces

    x, y, th = start
    ahead = math.copysign(1.0, math.cos(th))
    humans = [(x + ahead * (1.5 + 1.0 * i), y + (0.4 if i % 2 else -0.4)) for i in range(N_HUMANS)]
    laser = [(x + ahead * (2.0 + 0.05 * k), y + 0.8) for k in range(N_LASER_POINTS)]
    bm.set_robot_pose(x, y, th)
    for i, (hx, hy) in enumerate(humans):
        bm.add_displaceable(f"bench_human_{i}", "Human", Point(hx, hy).buffer(0.25))
    bm.add_displaceable("bench_laser", "UnclassifiedLaserpoint", scan_surfaces(np.asarray(laser)))
    bm.generate()  # warm-up
    steps = []
    for k in range(50):
        d = 0.01 * k * ahead
        steps.append((d, [Point(hx + d, hy).buffer(0.25) for hx, hy in humans],
                      scan_surfaces(np.asarray([(px + d, py) for px, py in laser]))))
    per_round = max(1, math.ceil(ticks / rounds))
    regen, tick_times, inside = [], [], 0
    k = 0
    for r in range(rounds + 1):  # round 0 is the warm-up of the tick path
        dt, _ = _time(bm.generate)
        if r:
            regen.append(dt)
        before = bm.stats["regenerations"]
        for _ in range(per_round if r else 5):
            d, human_geoms, laser_geom = steps[k % len(steps)]
            t0 = time.perf_counter()
            bm.set_robot_pose(x + d, y, th)
            for i, g in enumerate(human_geoms):
                bm.update_displaceable(f"bench_human_{i}", g)
            bm.update_displaceable("bench_laser", laser_geom)
            bm.update(now=0.1 * k)    # what the control loop calls (it reads bas_near, not the list)
            if r:
                tick_times.append(time.perf_counter() - t0)
            k += 1
        inside += bm.stats["regenerations"] - before
    for i in range(N_HUMANS):
        bm.remove_displaceable(f"bench_human_{i}")
    bm.remove_displaceable("bench_laser")
    return regen, tick_times, inside


def _drive(wh: dict[str, Any], paths: list[Path], folder: Path, ticks: int, warmup: int) -> dict[str, Any]:
    """A closed-loop run of ``ticks`` ticks on the warehouse: the robot drives to the first goal (about 3.5 m,
    past a pillar; 11 s) while a person walks toward it on the neighbouring lane, behind the rack (seen by
    perception, so the continuous SBs work, but no obstacle to the robot); the loop's stage times (ms)
    after ``warmup`` ticks."""
    from kgcop.knowledge.graph import FALLBACK_PRIORITY
    from kgcop.sim.laser import LaserConfig
    from kgcop.sim.runner import run_scenario
    from kgcop.sim.scenario import RobotSpec, Scenario
    from kgcop.sim.world import ScriptedHuman
    from kgcop.tools.synthetic import BAY_WIDTH, first_goal_and_start

    goal, (x, y, th) = first_goal_and_start(wh)
    ahead = math.copysign(1.0, math.cos(th))
    person = ScriptedHuman("walker", ((x + ahead * 6.0, y + BAY_WIDTH), (x - ahead * 3.0, y + BAY_WIDTH)), speed=0.8)
    scn = Scenario(name=f"warehouse {len(wh['features'])}", path=folder / "warehouse_scenario.yaml",
                   map=paths[0], behaviors=tuple(paths[1:]), priority=tuple(FALLBACK_PRIORITY),
                   robot=RobotSpec(start=(x, y, th), radius=0.3, v_max=1.0, omega_max=1.5), goals=(goal,),
                   duration=ticks * 0.1, dt=0.1, humans=(person,), laser=LaserConfig(range_max=8.0))
    timings: list[dict[str, float]] = []
    result = run_scenario(scn, progress=False, stop_when_done=False,
                          on_tick=lambda d: timings.append(dict(d.timings)))
    kept = timings[warmup:] if len(timings) > warmup else timings
    return {"ticks_run": len(timings), "ticks_measured": len(kept),
            "stages": {k: summarize(t[k] for t in kept if k in t) for k, _ in STAGES},
            "goal_reached": bool(result.summary.get("all_goals_reached")),
            "fallbacks": result.summary.get("solver", {}).get("fallbacks")}


#: The floor: a Python process that reads the map and builds every shapely geometry, an STRtree and a
#: buffer per geometry (issue 16). Run in this process (interleaved with kgcop's pipeline) and as a process.
FLOOR_SCRIPT = """
import json, sys
import shapely
from shapely.geometry import shape
with open(sys.argv[1], encoding="utf-8") as fh:
    doc = json.load(fh)
geoms = [shape(f["geometry"]) for f in doc["features"]]
tree = shapely.STRtree(geoms)
buffers = [g.buffer(0.3) for g in geoms]
"""


def floor(map_path: Path) -> int:
    """The floor work (:data:`FLOOR_SCRIPT`) on ``map_path`` in this process; the number of geometries."""
    import shapely
    from shapely.geometry import shape
    with open(map_path, encoding="utf-8") as fh:
        doc = json.load(fh)
    geoms = [shape(f["geometry"]) for f in doc["features"]]
    shapely.STRtree(geoms)
    [g.buffer(0.3) for g in geoms]
    return len(geoms)


#: Runs a script or ``-m module`` with arguments and, at exit, writes the process's peak resident memory
#: (VmHWM of /proc/self/status: this process image's own, which ru_maxrss is not after fork and exec from a
#: large parent) to the file named first.
_MEASURED = """
import atexit, runpy, sys
out, argv = sys.argv[1], sys.argv[2:]
def report():
    try:
        with open("/proc/self/status") as fh:
            peak = next((line.split()[1] for line in fh if line.startswith("VmHWM:")), "")
    except OSError:
        peak = ""
    with open(out, "w") as fh:
        fh.write(peak)
atexit.register(report)
if argv[0] == "-m":
    sys.argv = [argv[1], *argv[2:]]
    runpy.run_module(argv[1], run_name="__main__", alter_sys=True)
else:
    sys.argv = argv
    runpy.run_path(argv[0], run_name="__main__")
"""


def _process(args: list[str], folder: Path) -> dict[str, Any]:
    """Run ``python args`` (with this kgcop on the path) and return its wall time (s), peak resident memory
    (MiB, VmHWM of the process; None without /proc) and exit code."""
    import subprocess

    import kgcop
    env = dict(os.environ)
    root = str(Path(kgcop.__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    peak_file = folder / "peak.txt"
    peak_file.write_text("")
    t0 = time.perf_counter()
    code = subprocess.call([sys.executable, "-c", _MEASURED, str(peak_file), *args], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    text = peak_file.read_text().strip()
    return {"wall_s": wall, "peak_rss_mib": int(text) / 1024 if text.isdigit() else None, "exit_code": code}


def _processes(paths: list[Path], folder: Path, goal: str, reps: int) -> dict[str, Any]:
    """The floor as a process against ``kgcop validate`` and ``kgcop behavior-map`` as processes (each from
    a cold start: interpreter, imports, bundled files, then the work), interleaved ``reps`` times."""
    script = folder / "floor.py"
    script.write_text(FLOOR_SCRIPT, encoding="utf-8")
    files = [str(p) for p in paths]
    runs: dict[str, list[dict[str, Any]]] = {"floor": [], "validate": [], "behavior_map": []}
    for _ in range(reps):
        runs["floor"].append(_process([str(script), files[0]], folder))
        runs["validate"].append(_process(["-m", "kgcop", "validate", *files], folder))
        runs["behavior_map"].append(_process(["-m", "kgcop", "behavior-map", "--map", files[0], "--behaviors",
                                              *files[1:], "--goal", goal, "--out", str(folder / "bm.geojson")],
                                             folder))
    out: dict[str, Any] = {}
    for k, rs in runs.items():
        peaks = [r["peak_rss_mib"] for r in rs if r["peak_rss_mib"] is not None]
        out[k] = {"wall_s": summarize(r["wall_s"] for r in rs), "peak_rss_mib": max(peaks) if peaks else None,
                  "exit_codes": sorted({r["exit_code"] for r in rs})}
    f = out["floor"]["wall_s"]["median"]
    v, b = out["validate"]["wall_s"]["median"], out["behavior_map"]["wall_s"]["median"]
    out["ratio_validate"] = _ratio(v, f)
    out["ratio_behavior_map"] = _ratio(b, f)
    out["ratio_both"] = _ratio(None if v is None or b is None else v + b, f)
    return out


def scaling_size(n: int, cfg: BenchConfig, folder: Path, log: Log = _quiet,
                 sparql: bool = False) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Section 2 for one warehouse size; with ``sparql`` also section 4 on its RDF graph (sizes the RDF
    reading accepts).

    Against the floor (:func:`floor`, measured in the same run, interleaved): the pipeline of ``kgcop
    validate`` and ``kgcop behavior-map`` in this process (validate the files; read, compile and build the
    behavior map, generate it), and the two commands as processes against the floor as a process.

    Memory: ``peak_rss_delta_mib`` is the process's ``ru_maxrss`` after load, validation, construction,
    regenerations and update ticks minus the resident size just before this size started. Sizes run in
    increasing order, so this size's high-water mark is normally its own; ``peak_is_new`` says whether the
    high-water mark rose during this size at all (if not, the figure is an upper bound). The processes' peaks
    (``processes``) are each process's own.
    """
    from kgcop.assembly import build_behavior_map
    from kgcop.knowledge.graph import load_application, load_sources
    from kgcop.knowledge.io import MAX_STATEMENTS
    from kgcop.knowledge.validate import validate
    from kgcop.tools.synthetic import first_goal_and_start

    gc.collect()
    rss0, maxrss0 = _rss_mib(), _maxrss_mib()
    wh, paths = _write_warehouse(n, cfg.seed, folder)
    goal, start = first_goal_and_start(wh)
    reps = max(1, cfg.heavy_repeats)
    floor_t: list[float] = []
    load_t: list[float] = []
    val_t: list[float] = []
    bm_t: list[float] = []
    sources: Any = None
    report: Any = None
    for _ in range(reps):   # interleaved, so that the ratio sees the same machine load
        gc.collect()
        dt, _ = _time(partial(floor, paths[0]))
        floor_t.append(dt)
        sources = None
        gc.collect()
        dt, sources = _time(partial(load_sources, paths))
        load_t.append(dt)
        dt, report = _time(partial(validate, paths))
        val_t.append(dt)
        gc.collect()
        dt, _ = _time(lambda: build_behavior_map(paths, goal=goal).generate())
        bm_t.append(dt)
    log(f"  {n} static SAs: floor {min(floor_t):.2f} s; validate {min(val_t):.2f} s; load {min(load_t):.2f} s; "
        f"behavior map (read, compile, build, generate) {min(bm_t):.2f} s")
    build_t, bm, calls = [], None, []
    for _ in range(reps):
        bm = None
        gc.collect()
        dt, (bm, calls) = _time(partial(_recording_behavior_map, sources))
        build_t.append(dt)
    bm.set_destination(goal)
    regen, ticks, inside = _update_vs_regen(bm, start, cfg.regen_repeats, cfg.update_ticks)
    n_bas = len(bm.bas)
    maxrss1 = _maxrss_mib()
    ms = [t * 1e3 for t in regen], [t * 1e3 for t in ticks]
    regen_s, tick_s = summarize(ms[0]), summarize(ms[1])
    build_s = summarize(t * 1e3 for t in build_t)
    floor_s, val_s, bm_s = summarize(floor_t), summarize(val_t), summarize(bm_t)
    pipeline_s = summarize(a + b for a, b in zip(val_t, bm_t))
    row: dict[str, Any] = {
        "static_sas": len(wh["features"]), "vertices": sum(len(r) for f in wh["features"]
                                                           for r in f["geometry"]["coordinates"]),
        "map_bytes": paths[0].stat().st_size, "behavior_areas": n_bas,
        "continuous_bas": sum(1 for b in bm.bas if b.remove_at_every_loop),
        "sparql_queries_at_build": len(calls), "validation_conforms": bool(report.conforms),
        "floor_s": floor_s, "load_s": summarize(load_t), "validate_s": val_s, "behavior_map_s": bm_s,
        "load_validate_s": summarize(a + b for a, b in zip(load_t, val_t)), "pipeline_s": pipeline_s,
        "ratio_pipeline_over_floor": _ratio(pipeline_s["median"], floor_s["median"]),
        "ratio_validate_over_floor": _ratio(val_s["median"], floor_s["median"]),
        "ratio_behavior_map_over_floor": _ratio(bm_s["median"], floor_s["median"]),
        "build_ms": build_s, "regen_ms": regen_s, "update_ms": tick_s,
        "regenerations_inside_ticks": inside,
        "reevaluated_sbs_per_tick": bm.stats["last_tick_reevaluated_sbs"],
        "ratio_regen_over_update": _ratio(regen_s["median"], tick_s["median"]),
        "ratio_build_regen_over_update": _ratio(
            None if build_s["median"] is None or regen_s["median"] is None else build_s["median"] + regen_s["median"],
            tick_s["median"]),
        "peak_rss_delta_mib": None if rss0 is None else maxrss1 - rss0,
        "peak_rss_mib": maxrss1, "rss_before_mib": rss0, "peak_is_new": maxrss1 > maxrss0,
    }
    log(f"  {n} static SAs: pipeline / floor x{row['ratio_pipeline_over_floor'] or float('nan'):.2f}; regeneration "
        f"{regen_s['median']:.1f} ms, update {tick_s['median']:.2f} ms (x{row['ratio_regen_over_update'] or float('nan'):.0f})")
    sparql_row = None
    if sparql and 5 * row["static_sas"] < MAX_STATEMENTS:   # the RDF reading of the map (statement bound)
        graph = load_application(paths)
        _, rdf_calls = _recording_behavior_map(graph)
        sparql_row = sparql_compare(f"warehouse {row['static_sas']}", graph, rdf_calls, cfg.sparql_repeats)
        log(f"  {n} static SAs: SPARQL replay, rdflib/pyoxigraph x{sparql_row['ratios'].get('pyoxigraph') or 0:.0f}"
            f"{'' if sparql_row['equal'] else '  RESULTS DIFFER'}")
        del graph
    del bm, sources, calls
    gc.collect()
    row["processes"] = _processes(paths, folder, goal, reps)
    pr = row["processes"]
    log(f"  {n} static SAs: processes: floor {pr['floor']['wall_s']['median']:.2f} s, validate x"
        f"{pr['ratio_validate'] or float('nan'):.2f}, behavior-map x{pr['ratio_behavior_map'] or float('nan'):.2f}")
    row["whole_tick"] = _drive(wh, paths, folder, cfg.drive_ticks, cfg.warmup_ticks)
    row["whole_tick_ms"] = row["whole_tick"]["stages"]["tick"]
    log(f"  {n} static SAs: whole tick median {row['whole_tick_ms']['median']:.1f} ms, "
        f"p95 {row['whole_tick_ms']['p95']:.1f} ms")
    return row, sparql_row


# ============================================================================ (3) MPC solvers
_DRIVE_PARAMS = ("translational speed limit", "rotational speed limit", "direction array")
_DT = 0.1


@dataclass
class MPCRecord:
    """One recorded tick: state (x, y, θ), the COP and the previous input."""

    state: np.ndarray
    cop: Any
    u_prev: np.ndarray


def _robot_limits() -> Any:
    from kgcop.runtime.mpc import RobotLimits
    return RobotLimits(v_max=1.0, omega_max=1.5)


def mpc_scenes() -> list[tuple[str, list[Any], tuple[float, float, float], tuple[str, ...], int]]:
    """(name, BAs, start pose, priority, ticks) of the recording scenes: a lane with a pillar, an avoid
    area and a stop area under both priorities of §5.2.1, and a U-shaped (non-convex) no-enter area."""
    from shapely.geometry import Polygon

    from kgcop.testing import behavior_area as ba
    from kgcop.testing import rect

    lane = ba("lane", "drive", rect(-1, -3, 22, 3), "Progress", _DRIVE_PARAMS, (1.0, 1.5, (1.0, 0.0)))
    corridor = [lane, ba("pillar", "no_enter", rect(3, 0.5, 4, 2), "NoDamage"),
                ba("puddle", "avoid", rect(6, -2, 9, -0.4), "Safety", _DRIVE_PARAMS[:2], (0.4, 0.5)),
                ba("goal", "stop", rect(15, -3, 19, 3), "CompleteTask")]
    u = Polygon([(3, -1.5), (5, -1.5), (5, 1.5), (3, 1.5), (3, 0.8), (4.5, 0.8), (4.5, -0.8), (3, -0.8)])
    trap = [ba("lane", "drive", rect(-2, -4, 10, 4), "Progress", _DRIVE_PARAMS, (1.0, 1.5, (1.0, 0.0))),
            ba("U", "no_enter", u, "NoDamage")]
    return [
        ("corridor, Safety > Progress", corridor, (0.0, 0.0, 0.0),
         ("NoDamage", "CompleteTask", "Safety", "Progress"), 230),
        ("corridor, Progress > Safety", corridor, (0.0, 0.0, 0.0),
         ("NoDamage", "CompleteTask", "Progress", "Safety"), 170),
        ("U-shaped no-enter area", trap, (0.0, 0.5, 0.3), ("NoDamage", "CompleteTask", "Safety", "Progress"), 80),
    ]


def record_mpc(solver: str, fraction: float = 1.0, max_ticks: int | None = None
               ) -> tuple[list[list[MPCRecord]], list[float], int]:
    """Closed-loop runs of :func:`mpc_scenes` with the full controller (unicycle, Euler integration, no
    simulator); returns per scene the recorded ticks, the controller step times (ms) and the fallbacks."""
    from kgcop.assembly import build_controller
    from kgcop.knowledge.control import default_spec
    from kgcop.runtime.safety import SafetySettings

    robot = _robot_limits()
    out, steps, fallbacks = [], [], 0
    for _, bas, start, prio, ticks in mpc_scenes():
        n = max(1, round(ticks * fraction))
        if max_ticks is not None:
            n = min(n, max_ticks)
        ctl = build_controller(default_spec(), solver=solver, safety=SafetySettings(time_budget=1.0))
        x = np.array(start, dtype=float)
        recs = []
        for k in range(n):
            prev = ctl.last_command
            t0 = time.perf_counter()
            cmd, diag = ctl.step(x, bas, prio, robot, now=k * _DT)
            steps.append((time.perf_counter() - t0) * 1e3)
            fallbacks += diag["fallback"] is not None
            if ctl.last_cop is not None:
                recs.append(MPCRecord(x.copy(), ctl.last_cop, np.array([prev.v, prev.omega])))
            for _ in range(10):
                th = x[2]
                x = x + _DT / 10 * np.array([cmd.v * math.cos(th), cmd.v * math.sin(th), cmd.omega])
        out.append(recs)
    return out, steps, fallbacks


def replay_mpc(runs: list[list[MPCRecord]], solver: str, every: int, warmup: int = 3) -> dict[str, Any]:
    """Solve the recorded COPs with the default MPC (in order, warm started; the first ``warmup`` ticks of
    each scene untimed) and, interleaved on every ``every``-th tick, with the rebuild baseline (one untimed
    warm-up call first). Times in ms: the whole call (what the caller waits for) and the solver alone."""
    from kgcop.runtime.mpc import MPC, MPCSettings

    robot = _robot_limits()
    d_call, d_solve, b_call, b_solve = [], [], [], []
    accepted = b_accepted = 0
    warmed = False
    for recs in runs:
        mpc = MPC(MPCSettings(solver=solver))
        for i, r in enumerate(recs):
            t0 = time.perf_counter()
            res = mpc.solve(r.state, r.cop, robot, r.u_prev)
            dt = (time.perf_counter() - t0) * 1e3
            if i >= warmup:
                d_call.append(dt)
                d_solve.append(res.solve_time * 1e3)
                accepted += res.accepted
            if i % every == 0:
                if not warmed:
                    MPC(MPCSettings(solver=solver)).solve_rebuilding(r.state, r.cop, robot, r.u_prev)
                    warmed = True
                base = MPC(MPCSettings(solver=solver))
                t0 = time.perf_counter()
                b = base.solve_rebuilding(r.state, r.cop, robot, r.u_prev)
                b_call.append((time.perf_counter() - t0) * 1e3)
                b_solve.append((b.solve_time - b.build_time) * 1e3)
                b_accepted += b.accepted
    d, b = summarize(d_call), summarize(b_call)
    return {"solver": solver, "default_call_ms": d, "default_solver_only_ms": summarize(d_solve),
            "baseline_call_ms": b, "baseline_solve_only_ms": summarize(b_solve),
            "default_accepted": accepted / max(1, len(d_call)), "baseline_accepted": b_accepted / max(1, len(b_call)),
            "ratio_median": _ratio(b["median"], d["median"]), "ratio_p95": _ratio(b["p95"], d["p95"])}


def mpc_section(cfg: BenchConfig, log: Log = _quiet) -> dict[str, Any]:
    """Section 3: COPs recorded in closed loop with IPOPT, replayed with both solvers."""
    controller: dict[str, Any] = {}
    runs = None
    for solver in ("ipopt", "sqpmethod"):
        rec, steps, fallbacks = record_mpc(solver, cfg.mpc_fraction, cfg.max_ticks)
        controller[solver] = {"step_ms": summarize(steps), "fallbacks": fallbacks}
        if runs is None:
            runs = rec  # both solvers replay the COPs recorded with the default solver
    assert runs is not None
    log(f"  recorded {sum(len(r) for r in runs)} COPs in {len(runs)} scenes")
    solvers = []
    for solver in ("ipopt", "sqpmethod"):
        r = replay_mpc(runs, solver, cfg.mpc_every)
        solvers.append(r)
        log(f"  {solver}: default {r['default_call_ms']['median']:.2f} ms, baseline "
            f"{r['baseline_call_ms']['median']:.2f} ms (x{r['ratio_median'] or float('nan'):.1f})")
    ip, sq = solvers
    return {"recorded_cops": sum(len(r) for r in runs), "scenes": [s[0] for s in mpc_scenes()],
            "baseline_every": cfg.mpc_every, "controller_step": controller, "solvers": solvers,
            "ratio_ipopt_over_sqpmethod": _ratio(ip["default_call_ms"]["median"], sq["default_call_ms"]["median"]),
            "ratio_ipopt_over_sqpmethod_p95": _ratio(ip["default_call_ms"]["p95"], sq["default_call_ms"]["p95"])}


# ============================================================================ (4) SPARQL engines
_XSD_STRING = "http://www.w3.org/2001/XMLSchema#string"


class _OxTerms:
    """rdflib <-> pyoxigraph terms; blank nodes keep their rdflib ids (one map both ways)."""

    def __init__(self) -> None:
        import pyoxigraph as ox
        self.ox = ox
        self._bnodes: dict[str, Any] = {}
        self._back: dict[str, str] = {}

    def to_ox(self, t: Any) -> Any:
        from rdflib import BNode, Literal, URIRef
        ox = self.ox
        if isinstance(t, URIRef):
            return ox.NamedNode(str(t))
        if isinstance(t, BNode):
            b = self._bnodes.get(str(t))
            if b is None:
                b = ox.BlankNode(f"b{len(self._bnodes)}")
                self._bnodes[str(t)] = b
                self._back[b.value] = str(t)
            return b
        if isinstance(t, Literal):
            if t.language:
                return ox.Literal(str(t), language=t.language)
            return ox.Literal(str(t), datatype=ox.NamedNode(str(t.datatype)) if t.datatype else None)
        raise TypeError(f"not an RDF term: {t!r}")

    def from_ox(self, t: Any) -> Any:
        from rdflib import BNode, Literal, URIRef
        ox = self.ox
        if t is None:
            return None
        if isinstance(t, ox.NamedNode):
            return URIRef(t.value)
        if isinstance(t, ox.BlankNode):
            return BNode(self._back.get(t.value, t.value))
        if isinstance(t, ox.Literal):
            if t.language:
                return Literal(t.value, lang=t.language)
            return Literal(t.value, datatype=URIRef(t.datatype.value))
        raise TypeError(f"unexpected Oxigraph term {t!r}")


def _project(text: str, names: Sequence[str]) -> str:
    """``text`` with the variables ``names`` put in front of its SELECT projection and into its GROUP BY."""
    if not names:
        return text
    body = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
    extra = " ".join(f"?{n}" for n in names) + " "
    m = re.search(r"\bSELECT\s+((DISTINCT|REDUCED)\s+)?", body, re.IGNORECASE)
    if m is None:
        raise ValueError("not a SELECT query")
    body = body[:m.end()] + extra + body[m.end():]
    g = re.search(r"\bGROUP\s+BY\s+", body, re.IGNORECASE)
    if g is not None:
        body = body[:g.end()] + extra + body[g.end():]
    return body


def _norm(t: Any) -> Any:
    """A hashable, engine-independent value of an RDF term (typed literals by value, so that ``"1.0"``
    and ``"1"`` as xsd:decimal compare equal, as SPARQL's ``=`` would)."""
    from rdflib import BNode, Literal, URIRef
    if t is None:
        return None
    if isinstance(t, URIRef):
        return ("iri", str(t))
    if isinstance(t, BNode):
        return ("bnode", str(t))
    if isinstance(t, Literal):
        if t.language:
            return ("lit", None, t.language.lower(), str(t))
        dt = str(t.datatype) if t.datatype else _XSD_STRING
        v = t.toPython()
        if not isinstance(v, (bool, int, float, Decimal, str)) or isinstance(v, Literal):
            v = str(t)
        return ("lit", dt, None, v)
    return ("other", str(t))


def _rows(result: Iterable[Any]) -> Counter:
    return Counter(tuple(_norm(v) for v in row) for row in result)


def sparql_compare(name: str, graph: Any, calls: Sequence[tuple[str, dict[str, Any]]], repeats: int
                   ) -> dict[str, Any]:
    """Replay the recorded queries ``calls`` on ``graph`` with three engines and compare the results.

    Engines: ``rdflib`` (the graph as loaded, in-memory store, prepared queries with ``initBindings`` —
    exactly :meth:`BehaviorMap._query`), ``oxrdflib`` (an rdflib ``Graph(store="Oxigraph")`` holding the same
    triples, the query text with ``initBindings``, which oxrdflib passes to Oxigraph as substitutions) and
    ``pyoxigraph`` (a ``pyoxigraph.Store`` with the same triples, ``Store.query(text, substitutions=...)``).
    One untimed pass per engine, then ``repeats`` timed passes, engines interleaved. Results of the last
    pass are compared with rdflib's, order ignored (the engine sorts itself). Different *sets* of solutions
    are a mismatch (``equal`` false). The same solutions with other multiplicities are counted apart in
    ``multiplicity_differences``: rdflib returns some solutions of zero-or-more paths (``p*``) more than
    once, where SPARQL 1.1 and Oxigraph return each once; the engine's consumers of these queries collect
    sets, so this does not change a behavior map.
    """
    import pyoxigraph as ox
    from rdflib import BNode, Graph, URIRef

    from kgcop import resources
    from kgcop.knowledge.compiler import _prepared

    texts = {q: resources.query_path(q).read_text(encoding="utf-8") for q in {c[0] for c in calls}}
    # Oxigraph takes bindings as SEP-0007 substitutions, which must name projected variables: for it the
    # bound variables are added in front of the projection (and to GROUP BY); the extra columns (constant
    # within a query) are dropped from its rows before anything else.
    ox_texts = {(q, names): _project(texts[q], names) for q, names in {(c[0], tuple(sorted(c[1]))) for c in calls}}
    t_setup = time.perf_counter()
    conv = _OxTerms()
    # RDF 1.1 has no literal subjects; an inferred graph may hold a few (OWL-RL bookkeeping): Oxigraph
    # refuses them, so they are left out of its copies and counted.
    triples = [(s, p, o) for s, p, o in graph if isinstance(s, (URIRef, BNode)) and isinstance(p, URIRef)]
    store = ox.Store()
    store.extend([ox.Quad(conv.to_ox(s), conv.to_ox(p), conv.to_ox(o), ox.DefaultGraph()) for s, p, o in triples])
    oxg = Graph(store="Oxigraph")
    oxg.addN((s, p, o, oxg) for s, p, o in triples)
    setup_s = time.perf_counter() - t_setup
    ox_calls = [(ox_texts[q, tuple(sorted(b))], len(b), {ox.Variable(k): conv.to_ox(v) for k, v in b.items()})
                for q, b in calls]

    def call_rdflib(i: int) -> list[Any]:
        q, b = calls[i]
        return list(graph.query(_prepared(q), initBindings=b))

    def call_oxrdflib(i: int) -> list[Any]:
        text, k, _ = ox_calls[i]
        return [tuple(row)[k:] for row in oxg.query(text, initBindings=calls[i][1])]

    def call_pyoxigraph(i: int) -> list[Any]:
        text, k, subs = ox_calls[i]
        return [tuple(s)[k:] for s in store.query(text, substitutions=subs)]

    engines: dict[str, Callable[[int], list[Any]]] = {
        "rdflib": call_rdflib, "oxrdflib": call_oxrdflib, "pyoxigraph": call_pyoxigraph}
    per_name: dict[str, dict[str, list[float]]] = {e: {} for e in engines}  # engine -> query -> ms per pass
    totals: dict[str, list[float]] = {e: [] for e in engines}               # engine -> ms per pass
    last: dict[str, list[list[Any]]] = {}
    errors: dict[str, str] = {}

    def one_pass(engine: str, timed: bool) -> None:
        fn = engines[engine]
        names: dict[str, float] = {}
        results = []
        t_all = time.perf_counter()
        for i, (q, _) in enumerate(calls):
            t0 = time.perf_counter()
            results.append(fn(i))
            names[q] = names.get(q, 0.0) + time.perf_counter() - t0
        if timed:
            totals[engine].append((time.perf_counter() - t_all) * 1e3)
            for q, t in names.items():
                per_name[engine].setdefault(q, []).append(t * 1e3)
        last[engine] = results

    for engine in engines:  # warm-up
        try:
            one_pass(engine, timed=False)
        except Exception as exc:  # noqa: BLE001 - an engine that cannot run the queries is reported, not fatal
            errors[engine] = f"{type(exc).__name__}: {exc}"
    live = [e for e in engines if e not in errors]
    for _ in range(max(1, repeats)):
        for engine in live:  # interleaved, so that both see the same machine
            one_pass(engine, timed=True)
    mismatches: list[dict[str, Any]] = []
    multiplicity: list[dict[str, Any]] = []
    if "rdflib" in last:
        ref = [_rows(r) for r in last["rdflib"]]
        for engine in live:
            if engine == "rdflib":
                continue
            results = last[engine]
            for i, ((q, b), rows) in enumerate(zip(calls, results)):
                if engine == "pyoxigraph":
                    rows = [tuple(conv.from_ox(v) for v in row) for row in rows]
                got = _rows(rows)
                if got == ref[i]:
                    continue
                entry = {"engine": engine, "call": i, "query": q, "bindings": {k: str(v) for k, v in b.items()},
                         "rdflib_rows": sum(ref[i].values()), "engine_rows": sum(got.values())}
                if set(got) == set(ref[i]):  # the same solutions, other multiplicities
                    multiplicity.append(entry)
                    continue
                missing, extra = set(ref[i]) - set(got), set(got) - set(ref[i])
                mismatches.append({**entry, "missing": [repr(r) for r in list(missing)[:3]],
                                   "extra": [repr(r) for r in list(extra)[:3]]})
    stats = {e: summarize(totals[e]) for e in live}
    ref_med = stats.get("rdflib", {}).get("median")
    queries = {}
    for q in sorted({c[0] for c in calls}):
        entry: dict[str, Any] = {"calls": sum(1 for c in calls if c[0] == q)}
        for e in live:
            entry[e] = summarize(per_name[e].get(q, []))["median"]
        entry["ratio_rdflib_over_pyoxigraph"] = _ratio(entry.get("rdflib"), entry.get("pyoxigraph"))
        entry["ratio_rdflib_over_oxrdflib"] = _ratio(entry.get("rdflib"), entry.get("oxrdflib"))
        queries[q] = entry
    return {"graph": name, "triples": len(graph), "triples_not_in_oxigraph": len(graph) - len(triples),
            "queries": len(calls), "distinct_queries": len(queries),
            "setup_s": setup_s, "engines": stats, "errors": errors,
            "ratios": {e: _ratio(ref_med, stats[e]["median"]) for e in live if e != "rdflib"},
            "per_query": queries, "equal": not mismatches and not errors, "mismatches": mismatches[:20],
            "mismatch_count": len(mismatches),
            "multiplicity_differences": {
                "count": len(multiplicity),
                "queries": sorted({m["query"] for m in multiplicity}),
                "extra_rows_rdflib": sum(m["rdflib_rows"] - m["engine_rows"] for m in multiplicity),
                "examples": multiplicity[:5]}}


def _paper_graph_sparql(cfg: BenchConfig) -> dict[str, Any]:
    from kgcop import resources
    from kgcop.knowledge.graph import load_application

    data = resources.data_dir()
    graph = load_application([data / "maps" / "paper_lab.geojson", data / "behaviors" / "paper_table1.ttl"])
    _, calls = _recording_behavior_map(graph)
    return sparql_compare("paper lab + Table 1 SBs", graph, calls, cfg.sparql_repeats)


# ============================================================================ the whole run
def run_bench(cfg: BenchConfig, log: Log = _quiet, command: str | None = None,
              progress: bool = False) -> dict[str, Any]:
    """Run the sections of ``cfg`` and return the report (JSON-serialisable dict); ``progress`` shows
    progress bars (kgcop.progress) over the scenarios and the map sizes on stderr."""
    from kgcop.progress import bar
    started = time.time()
    t_start, c_start = time.perf_counter(), time.process_time()
    machine = machine_info()
    sections: dict[str, Any] = {}
    timing: dict[str, float] = {}
    cpu: dict[str, float] = {}

    def done(name: str, t0: float, c0: float) -> None:
        timing[name] = time.perf_counter() - t0
        cpu[name] = _ratio(time.process_time() - c0, timing[name]) or 0.0
    if "ticks" in cfg.sections:
        t0, c0 = time.perf_counter(), time.process_time()
        log("(1) tick breakdown on the paper scenarios")
        rows = []
        paths = cfg.scenarios or tuple(bundled_scenarios())
        with bar(len(paths) * len(cfg.tick_solvers), desc="(1) ticks", unit="run", enabled=progress) as b:
            for path in paths:
                for solver in cfg.tick_solvers:
                    row = scenario_ticks(Path(path), max_ticks=cfg.max_ticks, warmup=cfg.warmup_ticks, solver=solver)
                    log(f"  {row['name']} ({solver}): {row['ticks_run']} ticks, whole tick median "
                        f"{row['stages']['tick']['median']:.2f} ms, p95 {row['stages']['tick']['p95']:.2f} ms")
                    rows.append(row)
                    b.update(1)
        sections["ticks"] = {"warmup_ticks": cfg.warmup_ticks, "max_ticks": cfg.max_ticks, "scenarios": rows}
        done("ticks", t0, c0)
    sparql_rows: list[dict[str, Any]] = []
    if "sparql" in cfg.sections:
        t0, c0 = time.perf_counter(), time.process_time()
        log("(2) SPARQL engines on the paper application graph")
        sparql_rows.append(_paper_graph_sparql(cfg))
        done("sparql_paper", t0, c0)
    if "scaling" in cfg.sections or "sparql" in cfg.sections:
        t0, c0 = time.perf_counter(), time.process_time()
        log("(3) scaling on synthetic warehouses" if "scaling" in cfg.sections else
            "(4) SPARQL engines on synthetic warehouses")
        rows = []
        with tempfile.TemporaryDirectory(prefix="kgcop-bench-") as d:
            _warm_scaling(Path(d))
            with bar(len(cfg.sizes), desc="(2) sizes", unit="map", enabled=progress) as b:
                for n in sorted(cfg.sizes):
                    if "scaling" in cfg.sections:
                        row, srow = scaling_size(n, cfg, Path(d), log, sparql="sparql" in cfg.sections)
                        rows.append(row)
                    else:
                        srow = _sparql_only(n, cfg, Path(d)) if 5 * n < _max_statements() else None
                    if srow is not None:
                        sparql_rows.append(srow)
                    b.update(1)
        if "scaling" in cfg.sections:
            sections["scaling"] = {
                "behaviors": "kgcop.tools.synthetic.WAREHOUSE_BEHAVIORS_TTL (8 non-continuous, 3 continuous SBs)",
                "moving": f"robot + {N_HUMANS} humans + {N_LASER_POINTS} unclassified laser points",
                "memory_method": "resource.getrusage ru_maxrss (process high-water mark of resident memory) after "
                                 "load, validation, construction, regenerations and update ticks, minus the "
                                 "resident size (/proc/self/statm) before the size started",
                "sizes": rows, "growth": _growth(rows)}
        done("scaling", t0, c0)
    if "mpc" in cfg.sections:
        t0, c0 = time.perf_counter(), time.process_time()
        log("(4) MPC solvers on recorded COPs")
        sections["mpc"] = mpc_section(cfg, log)
        done("mpc", t0, c0)
    if "sparql" in cfg.sections:
        sections["sparql"] = {"engines": ["rdflib", "oxrdflib", "pyoxigraph"], "graphs": sparql_rows,
                              "all_equal": all(r["equal"] for r in sparql_rows)}
    machine["load_average_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    wall = time.perf_counter() - t_start
    # CPU time of this process / wall time: about 1 when the benchmark had a core to itself, lower when other
    # processes competed for the CPU (then every figure is inflated by roughly its inverse)
    machine["cpu_share"] = _ratio(time.process_time() - c_start, wall)
    machine["cpu_share_by_section"] = cpu
    targets = evaluate_targets(sections)
    problems = [f"SPARQL results differ: {r['graph']}, {r['mismatch_count']} queries; errors {r['errors']}"
                for r in sections.get("sparql", {}).get("graphs", []) if not r["equal"]]
    return {
        "format": FORMAT, "command": command, "mode": "quick" if cfg.quick else "full",
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "duration_s": wall, "section_duration_s": timing,
        "config": cfg.to_dict(), "machine": machine, "sections": sections, "targets": targets,
        "misses": [t["note"] for t in targets if t["status"] == "MISS"], "problems": problems,
        "ok": not problems,
    }


def _warm_scaling(folder: Path) -> None:
    """Warm-up of the scaling section: load, validate and build a tiny warehouse once (fills the TBox
    closure cache, parses the shapes and prepares the queries), so that no size pays for it."""
    from kgcop.assembly import build_behavior_map
    from kgcop.knowledge.validate import validate

    sub = folder / "warm"
    sub.mkdir()
    _, paths = _write_warehouse(20, 0, sub)
    build_behavior_map(paths).generate()
    validate(paths)


def _max_statements() -> int:
    from kgcop.knowledge.io import MAX_STATEMENTS
    return MAX_STATEMENTS


def _sparql_only(n: int, cfg: BenchConfig, folder: Path) -> dict[str, Any]:
    from kgcop.knowledge.graph import load_application

    _, paths = _write_warehouse(n, cfg.seed, folder)
    graph = load_application(paths)
    _, calls = _recording_behavior_map(graph)
    return sparql_compare(f"warehouse {n}", graph, calls, cfg.sparql_repeats)


def _growth(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Exponent k of t ~ n^k between consecutive sizes, for construction, regeneration, update, whole tick."""
    out = []
    for a, b in itertools.pairwise(rows):
        entry: dict[str, Any] = {"from": a["static_sas"], "to": b["static_sas"]}
        for key in ("build_ms", "regen_ms", "update_ms", "whole_tick_ms"):
            ta, tb = a[key]["median"], b[key]["median"]
            entry[key.replace("_ms", "_exponent")] = (
                math.log(tb / ta) / math.log(b["static_sas"] / a["static_sas"]) if ta and tb else None)
        out.append(entry)
    return out


# ============================================================================ rendering
def _f(v: Any, nd: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and not math.isfinite(v):
        return "–"
    if isinstance(v, float):
        if abs(v) >= 100:
            return f"{v:.0f}"
        if abs(v) >= 10:
            return f"{v:.1f}"
        return f"{v:.{nd}f}"
    return str(v)


def _mp(s: dict[str, Any] | None, nd: int = 2) -> str:
    """``median / p95`` of a statistics dict."""
    if not s or s.get("median") is None:
        return "–"
    return f"{_f(s['median'], nd)} / {_f(s['p95'], nd)}"


def _x(v: float | None) -> str:
    return "–" if v is None else (f"{v:.0f}x" if v >= 10 else f"{v:.1f}x")


def _status(targets: list[dict[str, Any]], tid: str, where_prefix: str = "") -> str:
    for t in targets:
        if t["id"] == tid and t["where"].startswith(where_prefix):
            return t["status"]
    return ""


def _builds(b: dict[str, Any] | None) -> str:
    """'n: median / max ms' of the guidance field builds of a run."""
    if not b or not b.get("n"):
        return "0"
    return f"{b['n']}: {b['median']:.1f} / {b['max']:.1f}"


def _tables(report: dict[str, Any]) -> list[tuple[str, list[str], list[list[str]], list[str]]]:
    """(title, header, rows, notes) for every table of the report."""
    out = []
    sec = report["sections"]
    targets = report["targets"]
    if "ticks" in sec:
        head = ["scenario", "solver", "ticks"] + [label for _, label in STAGES] + ["field builds", "goals",
                                                                                    "target p95 <= 10 ms"]
        rows = []
        for s in sec["ticks"]["scenarios"]:
            if s["solver"] == "ipopt":
                verdict = _status(targets, "paper_tick_p95", s["name"])
            else:  # the alternative solver: shown for comparison, not a verdict on the default
                p95 = s["stages"]["tick"]["p95"]
                verdict = "" if p95 is None else f"({'PASS' if _TARGET['paper_tick_p95'].holds(p95) else 'MISS'})"
            rows.append([s["name"], s["solver"], str(s["ticks_measured"])] +
                        [_mp(s["stages"][k]) for k, _ in STAGES] +
                        [_builds(s.get("guidance_build"))] +
                        [("all" if s["all_goals_reached"] else ", ".join(s["goals_reached"]) or "none") +
                         (" (cut)" if s["truncated"] else ""), verdict])
        out.append(("(1) Tick breakdown on the paper scenarios, ms, median / p95", head, rows,
                    [f"Closed loop, headless; the first {sec['ticks']['warmup_ticks']} ticks of each run are "
                     "warm-up and not counted. 'MPC call' includes parameter filling, a second start when the "
                     "robot stands still, and any problem build; 'MPC solver' is the solver calls alone; "
                     "'navigator' is the liveness layer's share of 'behavior map' (routing, installing guidance "
                     "fields). 'field builds': how many guidance fields were built, median / max build time, "
                     "in the field worker process, off the control thread (not part of the tick). The "
                     "target applies to the default solver (ipopt); sqpmethod rows are for comparison."
                     + ("" if sec["ticks"]["max_ticks"] is None else
                        f" '(cut)': the run was limited to {sec['ticks']['max_ticks']} ticks.")]))
    if "sparql" in sec:
        head = ["graph", "triples", "queries", "rdflib (memory), ms", "oxrdflib, ms", "pyoxigraph, ms",
                "rdflib / oxrdflib", "rdflib / pyoxigraph", "results"]
        rows = []
        for g in sec["sparql"]["graphs"]:
            e = g["engines"]
            rows.append([g["graph"], str(g["triples"]), str(g["queries"]), _mp(e.get("rdflib")),
                         _mp(e.get("oxrdflib")), _mp(e.get("pyoxigraph")), _x(g["ratios"].get("oxrdflib")),
                         _x(g["ratios"].get("pyoxigraph")),
                         "equal" if g["equal"] else f"MISMATCH ({g['mismatch_count']}) {g['errors'] or ''}".strip()])
        notes = [("All queries a BehaviorMap runs at construction (Algorithms 1-2, tables, map), replayed with "
                 "the same bindings; times are the whole set of queries per pass.")]
        if sec["sparql"]["graphs"]:
            big = max(sec["sparql"]["graphs"], key=lambda g: g["triples"])
            worst = sorted(big["per_query"].items(), key=lambda kv: -(kv[1].get("rdflib") or 0))[:4]
            notes.append(f"Slowest queries on {big['graph']} (rdflib ms -> pyoxigraph ms): " + ", ".join(
                f"{q} x{v['calls']} {_f(v.get('rdflib'))} -> {_f(v.get('pyoxigraph'))}" for q, v in worst) + ".")
        out.append(("(2) SPARQL engines, Algorithm 1-2 queries, median / p95", head, rows, notes))
    if "scaling" in sec:
        head = ["static SAs", "BAs", "floor, s", "validate, s", "behavior map, s", "(validate + map) / floor",
                "build (compile), ms", "full regeneration, ms", "per-tick update, ms", "regen / update",
                "whole tick, ms", "peak RSS delta, MiB"]
        rows = []
        for r in sec["scaling"]["sizes"]:
            size = r["static_sas"]
            marked = size in (TARGET_SIZE, BIG_SIZE)
            where = f"{size} static SAs"
            ratio = _x(r["ratio_regen_over_update"]) + (f" {_status(targets, 'update_speedup')}"
                                                        if size == TARGET_SIZE else "")
            tick = _mp(r["whole_tick_ms"]) + (f" {_status(targets, 'warehouse_tick_p95', where)}" if marked else "")
            regen = _mp(r["regen_ms"]) + (f" {_status(targets, 'regeneration_big')}" if size == BIG_SIZE else "")
            pipe = _x(r.get("ratio_pipeline_over_floor")) + (
                f" {_status(targets, 'pipeline_floor_ratio', where)}" if marked else "")
            rows.append([str(size), str(r["behavior_areas"]), _mp(r.get("floor_s")), _mp(r["validate_s"]),
                         _mp(r.get("behavior_map_s")), pipe, _mp(r["build_ms"], 0), regen, _mp(r["update_ms"]),
                         ratio, tick, "–" if r["peak_rss_delta_mib"] is None else f"{r['peak_rss_delta_mib']:.0f}"])
        notes = [(f"Synthetic warehouses, {sec['scaling']['moving']} moving in the per-tick update "
                 "(full regeneration and updates alternate in one process). Floor: read the map, build every "
                 "shapely geometry, an STRtree and a buffer per geometry, measured interleaved with validate "
                 "(kgcop.knowledge.validate.validate) and the behavior map (build_behavior_map: read, compile, "
                 "build, generate), in one process. Whole tick: ControlLoop ticks of a "
                 "closed-loop run, robot driving 3.5 m past a pillar to a goal, a person walking on the next lane. "
                 f"Targets: whole tick p95 <= 20 ms at {TARGET_SIZE} and {BIG_SIZE} static SAs, regen / update "
                 f">= 50x at {TARGET_SIZE}, (validate + map) / floor <= 5x at both, regeneration <= 1 s at "
                 f"{BIG_SIZE}."),
                 "Peak memory: " + sec["scaling"]["memory_method"] + "."]
        for g in sec["scaling"]["growth"]:
            notes.append(f"Growth {g['from']} -> {g['to']} static SAs (t ~ n^k): build k={_f(g['build_exponent'])}, "
                         f"regeneration k={_f(g['regen_exponent'])}, update k={_f(g['update_exponent'])}, "
                         f"whole tick k={_f(g['whole_tick_exponent'])}.")
        out.append(("(3) Scaling on synthetic warehouse maps, median / p95", head, rows, notes))
        head = ["static SAs", "map, MB", "floor process, s", "kgcop validate, s", "kgcop behavior-map, s",
                "validate / floor", "behavior-map / floor", "peak RSS floor / validate / behavior-map, MiB"]
        rows = []
        for r in sec["scaling"]["sizes"]:
            pr = r.get("processes")
            if not pr:
                continue
            size = r["static_sas"]
            mark = f" {_status(targets, 'command_floor_ratio', f'{size} static SAs')}" \
                if size in (TARGET_SIZE, BIG_SIZE) else ""
            rows.append([str(size), f"{r['map_bytes'] / 1e6:.1f}", _mp(pr["floor"]["wall_s"]),
                         _mp(pr["validate"]["wall_s"]), _mp(pr["behavior_map"]["wall_s"]),
                         _x(pr["ratio_validate"]), _x(pr["ratio_behavior_map"]) + mark,
                         " / ".join("–" if pr[k]["peak_rss_mib"] is None else f"{pr[k]['peak_rss_mib']:.0f}"
                                    for k in ("floor", "validate", "behavior_map"))])
        out.append(("(3a) The commands as processes against the floor as a process (cold start), median / p95",
                    head, rows, [("Each a fresh Python process: interpreter, imports and bundled files included; "
                                  "kgcop behavior-map writes the BAs as GeoJSON. Peak RSS: VmHWM of the process "
                                  "(/proc/<pid>/status at exit).")]))
        head = ["static SAs"] + [label for _, label in STAGES] + ["goal reached", "fallbacks"]
        rows = [[str(r["static_sas"])] + [_mp(r["whole_tick"]["stages"][k]) for k, _ in STAGES] +
                ["yes" if r["whole_tick"]["goal_reached"] else "no", str(r["whole_tick"]["fallbacks"])]
                for r in sec["scaling"]["sizes"]]
        out.append(("(3b) Whole tick on the synthetic maps by stage, ms, median / p95", head, rows, []))
    if "mpc" in sec:
        m = sec["mpc"]
        head = ["solver", "default call, ms", "default solver only, ms", "baseline call, ms",
                "baseline solve() only, ms", "accepted default / baseline", "baseline / default",
                "target >= 5x"]
        rows = [[r["solver"], _mp(r["default_call_ms"]), _mp(r["default_solver_only_ms"]), _mp(r["baseline_call_ms"]),
                 _mp(r["baseline_solve_only_ms"]), f"{r['default_accepted']:.0%} / {r['baseline_accepted']:.0%}",
                 f"{_x(r['ratio_median'])} (p95 {_x(r['ratio_p95'])})", _status(targets, "mpc_speedup", r["solver"])]
                for r in m["solvers"]]
        step = "; ".join(f"{k} {_mp(v['step_ms'])} ms ({v['fallbacks']} fallbacks)"
                         for k, v in m["controller_step"].items())
        out.append(("(4) MPC on the same recorded COPs, median / p95", head, rows,
                    [(f"{m['recorded_cops']} COPs recorded in closed loop ({'; '.join(m['scenes'])}); the baseline "
                     f"rebuilds a casadi.Opti problem and calls solve() on one COP in {m['baseline_every']}, "
                     "interleaved with the default."),
                     (f"IPOPT / sqpmethod (default call, median): {_x(m['ratio_ipopt_over_sqpmethod'])} "
                     f"(p95 {_x(m['ratio_ipopt_over_sqpmethod_p95'])})."),
                     f"Whole controller step in closed loop (monitors + Algorithm 3 + MPC + safety): {step}."]))
    return out


def _target_lines(report: dict[str, Any]) -> list[str]:
    lines = []
    for t in report["targets"]:
        value = "–" if t["value"] is None else f"{t['value']:.3g} {t['unit']}"
        extra = f" ({t['note']})" if t["status"] == "NOT RUN" and t["note"] else ""
        lines.append(f"{t['status']:<7} {t['description']} — {t['where']}: {value}{extra}")
    return lines


def _machine_line(report: dict[str, Any]) -> str:
    m = report["machine"]
    libs = ", ".join(f"{k} {v}" for k, v in m["libraries"].items() if v)
    la0 = m.get("load_average_start") or [float("nan")]
    la1 = m.get("load_average_end") or [float("nan")]
    share = m.get("cpu_share")
    share_text = "" if share is None else f", CPU share {share:.0%} (process CPU time / wall time)"
    return (f"{m['cpu_model']}, {m['usable_cores']} cores, Python {m['python']}; {libs}; "
            f"load average {la0[0]:.2f} at start, {la1[0]:.2f} at end{share_text}; run {report['started']}, "
            f"{report['duration_s']:.0f} s ({report['mode']})")


def render_text(report: dict[str, Any]) -> str:
    """The report as plain-text tables, the targets (PASS / MISS / NOT RUN) and every miss in words."""
    out = [f"kgcop bench — {_machine_line(report)}", ""]
    for title, head, rows, notes in _tables(report):
        widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
        out.append(title)
        out.append("  ".join(h.ljust(w) for h, w in zip(head, widths)))
        out.append("  ".join("-" * w for w in widths))
        out.extend("  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows)
        out.extend(notes)
        out.append("")
    out.append("Targets")
    out.extend(_target_lines(report))
    if report["misses"]:
        out.append("")
        out.extend(report["misses"])
    for p in report["problems"]:
        out.append(f"PROBLEM: {p}")
    return "\n".join(out) + "\n"


def render_markdown(report: dict[str, Any]) -> str:
    """The report as Markdown (for the README's Performance section): machine, tables, targets."""
    def cell(s: str) -> str:
        return s.replace("|", "\\|")

    out = []
    if report.get("command"):
        out += [f"Produced by `{report['command']}` on {_machine_line(report)}.", ""]
    else:
        out += [f"Machine: {_machine_line(report)}.", ""]
    for title, head, rows, notes in _tables(report):
        out.append(f"**{title}**")
        out.append("")
        out.append("| " + " | ".join(cell(h) for h in head) + " |")
        out.append("|" + "|".join("---" for _ in head) + "|")
        out.extend("| " + " | ".join(cell(c) for c in r) + " |" for r in rows)
        out.append("")
        out.extend(f"{n}" for n in notes)
        if notes:
            out.append("")
    out.append("**Targets**")
    out.append("")
    out.extend(f"- {line}" for line in _target_lines(report))
    if report["misses"]:
        out.append("")
        out.extend(f"- {m}" for m in report["misses"])
    for p in report["problems"]:
        out.append(f"- PROBLEM: {p}")
    return "\n".join(out) + "\n"


def write_json(report: dict[str, Any], path: Path) -> None:
    """Write the report (non-finite numbers as null)."""
    jsonout.write_json(report, path)

