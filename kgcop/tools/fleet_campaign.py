"""Fleet worlds for the randomized campaign: ``kgcop campaign --robots N``.

Each fleet case is a generated campaign case (:func:`kgcop.tools.campaign.generate_case`: its map, people,
unknown obstacles, injected BAs and laser dropouts) with N-1 more robots placed on its lanes, in free space
at least :data:`MIN_SPACING` m from each other and from the first robot's start, heading along their lane,
each driving the case's goal sequence. Every robot runs the paper's Table 1 plus the fleet SBs
(``data/behaviors/fleet.ttl``: slow down near other robots, never touch them) through
:func:`kgcop.sim.runner.run_fleet`, and the same invariants as the one-robot campaign are checked for
every robot after every step — collisions (now including robot-robot contacts), no-enter entries,
out-of-limit commands — plus the fleet's robot-robot contacts counted by the simulator. 0 contacts is an
invariant; reaching goals is reported, not required (two robots may block each other in a corridor).
"""
from __future__ import annotations

import dataclasses
import math
import os
import random
import time
from collections.abc import Callable, Sequence
from typing import Any

import shapely
from shapely.geometry import Point

from kgcop.resources import data_dir
from kgcop.tools import campaign as C

#: the smallest distance (m) between the centres of two robots' start poses
MIN_SPACING = 1.5
FORMAT = "kgcop-fleet-campaign/1"
#: totals of the summary, at its top level
TOTAL_KEYS = ("runs", "robots", "robot_runs", "goal_sequences_completed", "collisions", "robot_contacts",
              "no_enter_entries", "out_of_limit_commands", "errors")


def fleet_behaviors_path() -> Any:
    """The fleet SBs every fleet case adds to Table 1 (bundled)."""
    return data_dir() / "behaviors" / "fleet.ttl"


def fleet_case(case: C.Case, robots: int) -> C.Case:
    """``case`` with ``robots`` robots: the case's own first, the others placed by a generator seeded with
    the case seed (the same case and count always give the same fleet). Raises ValueError when the lanes
    have no room for them."""
    from kgcop.sim.scenario import FleetMember

    scn = case.scenario
    rng = random.Random(case.seed * 7919 + robots)
    r0 = scn.robot
    lanes = [(f["properties"], shapely.geometry.shape(f["geometry"])) for f in case.geojson["features"]
             if f["properties"].get("SA_type") == "Lane"]
    bodies = [shapely.geometry.shape(f["geometry"]) for f in case.geojson["features"]
              if f["properties"].get("SA_type") in ("Wall", "Pillar", "FunctionalArea", "Goal")]
    bodies += [o.polygon for o in scn.obstacles]
    margin = r0.radius + 0.25
    free = shapely.union_all([g for _, g in lanes]).buffer(-margin)
    if bodies:
        free = free.difference(shapely.union_all(bodies).buffer(margin))
    members = [FleetMember("r1", r0, scn.goals)]
    taken = [Point(r0.start[0], r0.start[1])]
    x0, y0, x1, y1 = free.bounds if not free.is_empty else (0, 0, 0, 0)
    tries = 0
    while len(members) < robots:
        tries += 1
        if tries > 5000 or free.is_empty:
            raise ValueError(f"case {case.seed}: no room for {robots} robots on its lanes")
        p = Point(rng.uniform(x0, x1), rng.uniform(y0, y1))
        if not free.contains(p) or any(p.distance(q) < MIN_SPACING for q in taken):
            continue
        props = next((pr for pr, g in lanes if g.contains(p)), {})
        d = props.get("direction") or (math.cos(r0.start[2]), math.sin(r0.start[2]))
        start = (round(p.x, 4), round(p.y, 4), round(math.atan2(d[1], d[0]), 6))
        members.append(FleetMember(f"r{len(members) + 1}", dataclasses.replace(r0, start=start), scn.goals))
        taken.append(p)
    fleet = dataclasses.replace(scn, name=f"{scn.name} ({robots} robots)", fleet=tuple(members))
    return dataclasses.replace(case, scenario=fleet, info={**case.info, "robots": robots})


_CACHE: dict[str, Any] = {}


def _graph(case: C.Case) -> Any:
    """Ontology + control knowledge + the case's SBs (Table 1 or the user set) + the fleet SBs + the case's
    map, built in memory."""
    from kgcop.knowledge import io
    from kgcop.knowledge.graph import expand, load_parts, merge
    from kgcop.knowledge.vocab import APP

    files = [*(case.scenario.behaviors or (C.behaviors_path(),)), fleet_behaviors_path()]
    key = "|".join(str(f) for f in files)
    if key not in _CACHE:
        _CACHE[key] = load_parts(files)
    name = f"campaign_{case.seed}.geojson"
    g = io._parse_jsonld(io._geojson_to_jsonld(case.geojson, name), name, str(APP))
    io._check_graph(g, name)
    graph = merge([*_CACHE[key], (name, g)])
    expand(graph)
    return graph


def run_fleet_case(case: C.Case, *, solver: str = "ipopt", wall_clock: bool = True,
                   processes: bool = False) -> dict[str, Any]:
    """Run one fleet case and check every robot's invariants; returns its record (JSON-serialisable)."""
    from kgcop.sim.runner import run_fleet

    t0 = time.perf_counter()
    scn = case.scenario
    rec: dict[str, Any] = {"index": case.index, "seed": case.seed, "kind": case.kind,
                           "robots": len(scn.members)}
    checks = {m.id: C._Checks() for m in scn.members}
    prev_speed = {m.id: 0.0 for m in scn.members}
    specs = {m.id: m.robot for m in scn.members}

    def observe(steps: dict[str, Any]) -> str | None:
        for rid, step in steps.items():
            ch, world, command = checks[rid], step.world, step.command
            speed = math.hypot(command.v, command.vy)
            ch.command(world.t, command, step.diag.controller.get("active_limits"), specs[rid],
                       step.measured.speed_excess)
            ch.bodies(world, (step.before.x, step.before.y), speed, prev_speed[rid])
            for ba_id in step.measured.no_enter_entries:
                ch.no_enter_entries += 1
                if len(ch.no_enter_events) < 10:
                    ch.no_enter_events.append({"t": world.t, "id": ba_id})
            if step.diag.fallback:
                ch.fallbacks[C.fallback_cause(step.diag.fallback)] += 1
            prev_speed[rid] = speed
        return None

    try:
        res = run_fleet(scn, progress=False, solver=solver, graph=_graph(case), wall_clock=wall_clock,
                        processes=processes, observer=observe)
        per = {rid: checks[rid].to_dict() for rid in checks}
        rec.update({
            "outcome": "ok",
            "robot_contacts": res.summary["robot_contacts"]["ticks"],
            "collisions": sum(p["collisions"] for p in per.values()),
            "no_enter_entries": sum(p["no_enter_entries"] for p in per.values()),
            "out_of_limit_commands": sum(p["out_of_limit_commands"] for p in per.values()),
            "goal_sequences_completed": sum(bool(r.summary["all_goals_reached"]) for r in res.runs.values()),
            "per_robot": {rid: {k: v for k, v in p.items() if v} for rid, p in per.items()},
            "ticks": max(len(r.records) for r in res.runs.values()),
        })
    except Exception as exc:  # noqa: BLE001 - a crash is a failing run, reported with its reason
        rec.update({"outcome": "error", "reason": f"{type(exc).__name__}: {exc}", "robot_contacts": 0,
                    "collisions": 0, "no_enter_entries": 0, "out_of_limit_commands": 0,
                    "goal_sequences_completed": 0})
    rec["wall_time"] = round(time.perf_counter() - t0, 2)
    rec["failed"] = bool(rec["outcome"] == "error" or rec["collisions"] or rec["robot_contacts"]
                         or rec["no_enter_entries"] or rec["out_of_limit_commands"])
    return rec


def _work(args: tuple[int, int | None, str, str, bool, int]) -> dict[str, Any]:
    seed, index, profile, solver, wall_clock, robots = args
    case = C.generate_case(seed, index, profile)
    try:
        case = fleet_case(case, robots)
    except ValueError as exc:
        return {"index": index, "seed": seed, "kind": case.kind, "robots": 1, "outcome": "no_room",
                "reason": str(exc), "robot_contacts": 0, "collisions": 0, "no_enter_entries": 0,
                "out_of_limit_commands": 0, "goal_sequences_completed": 0, "failed": False}
    return run_fleet_case(case, solver=solver, wall_clock=wall_clock)


def run_fleet_campaign(runs: int, seed: int, robots: int, *, workers: int | None = None, profile: str = "full",
                       solver: str = "ipopt", wall_clock: bool = True,
                       progress: Callable[[int, int, dict[str, Any]], None] | None = None,
                       seeds: Sequence[int] | None = None) -> dict[str, Any]:
    """``runs`` fleet cases of ``robots`` robots (case seeds as in the one-robot campaign) on ``workers``
    processes; returns the summary (totals :data:`TOTAL_KEYS`, one record per run)."""
    jobs = [(int(s), None, profile, solver, wall_clock, robots) for s in seeds] if seeds is not None else \
        [(C.case_seed(seed, i), i, profile, solver, wall_clock, robots) for i in range(runs)]
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs) or 1))
    t0 = time.perf_counter()
    records: list[dict[str, Any]] = []
    if workers == 1:
        for j in jobs:
            records.append(_work(j))
            if progress:
                progress(len(records), len(jobs), records[-1])
    else:
        import multiprocessing as mp
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        with mp.get_context(method).Pool(workers, initializer=C._init_worker, maxtasksperchild=20) as pool:
            for rec in pool.imap_unordered(_work, jobs, chunksize=1):
                records.append(rec)
                if progress:
                    progress(len(records), len(jobs), rec)
    records.sort(key=lambda r: (r["index"] if r["index"] is not None else -1, r["seed"]))
    ran = [r for r in records if r["outcome"] != "no_room"]
    return {"format": FORMAT, "seed": seed, "profile": profile, "solver": solver, "wall_clock": wall_clock,
            "runs": len(records), "robots": robots, "robot_runs": sum(r["robots"] for r in ran),
            "without_room": len(records) - len(ran),
            "goal_sequences_completed": sum(r["goal_sequences_completed"] for r in ran),
            "collisions": sum(r["collisions"] for r in ran), "robot_contacts": sum(r["robot_contacts"] for r in ran),
            "no_enter_entries": sum(r["no_enter_entries"] for r in ran),
            "out_of_limit_commands": sum(r["out_of_limit_commands"] for r in ran),
            "errors": sum(r["outcome"] == "error" for r in ran),
            "failing_run_count": sum(r["failed"] for r in records),
            "wall_time_s": round(time.perf_counter() - t0, 1), "workers": workers,
            "failing_runs": [r for r in records if r["failed"]],
            "run_list": [{k: r.get(k) for k in ("index", "seed", "kind", "robots", "outcome",
                                                 "goal_sequences_completed", "robot_contacts")} for r in records]}


def format_table(s: dict[str, Any]) -> str:
    """The fleet campaign's summary as text."""
    lines = [f"kgcop campaign: seed {s['seed']}, {s['runs']} fleet runs of {s['robots']} robots, profile {s['profile']}",
             ""]
    for label, key in (("runs", "runs"), ("  without room for the fleet", "without_room"),
                       ("robot runs", "robot_runs"), ("goal sequences completed", "goal_sequences_completed"),
                       ("robot-robot contacts (ticks)", "robot_contacts"), ("collisions (ticks)", "collisions"),
                       ("no-enter entries", "no_enter_entries"),
                       ("out-of-limit commands (ticks)", "out_of_limit_commands"), ("errors", "errors"),
                       ("failing runs", "failing_run_count")):
        lines.append(f"  {label:<40}{s[key]:>8}")
    for f in s["failing_runs"][:20]:
        lines.append(f"    case {f['seed']}: {f.get('reason') or {k: f[k] for k in ('collisions', 'robot_contacts', 'no_enter_entries', 'out_of_limit_commands')}}")
    lines.append(f"\n  wall time {s['wall_time_s']:.0f} s on {s['workers']} worker(s)")
    return "\n".join(lines)
