"""Randomized closed-loop safety campaign (``kgcop campaign``; ``docs/reliability.md``).

**Cases.** :func:`generate_case` makes one closed-loop case from a seed alone (``random.Random(seed)``,
nothing else). Generator version 2 (:mod:`kgcop.tools.worlds`, :data:`GENERATOR_VERSION`) builds one of
eight map kinds — corridors, L-shapes and rooms as version 1 did, T-junctions and crossings with the goal
on another lane (lanes that overlap or touch at the junction), doorways (a partition wall with a door
gap, sometimes after a pillar), lanes with pallets and bins standing in them, and pairs of one-way lanes —
with walls as simple rectangles around the free space, one-way (``direction``) and two-way lanes, pillars
(against walls, in the lane, free-standing, on both sides at one place), pallets, functional areas,
unknown obstacles (not in the map: only the laser sees them), scripted humans, injected BAs in the
paper's structure, sometimes a laser dropout or a change of priority, a random robot (radius, limits,
unicycle or holonomic), and the whole map mirrored, rotated and shifted. 70 % of the cases use the 13 SBs
of Table 1 in a random priority order; 30 % a minimal user-style set (``campaign_user.ttl``: no SB8) with
Safety above Progress or the reverse. Run ``i`` of campaign ``S`` has the case seed
:func:`case_seed(S, i) <case_seed>`; a seed names a case of one generator version (version 1, kept frozen
in :mod:`kgcop.tools.worlds_v1`, is ``generate_case(seed, version=1)``).

**Runs.** :func:`simulate_case` runs a case with the pieces of :func:`kgcop.sim.runner.run_scenario` —
the same :func:`~kgcop.sim.runner.build_loop` (behavior map, controller with its real-time deadline),
world, laser, events, goal sequence and :class:`~kgcop.sim.metrics.RunMetrics`, tick for tick (a test
compares the two) — with the map's graph built in memory (no file is written), the invariants checked
at every tick, and an early end once the robot stands still in a world that no longer changes.
:func:`run_campaign` spreads the cases over worker processes.

**Invariants**, measured from the simulator's geometry at every tick (:class:`_Checks`):

* **collisions** — ticks at which the robot's footprint disc overlaps a wall, a pillar, an unknown
  obstacle or a human by more than ``CONTACT_TOLERANCE``. A contact with a human that would have happened
  as well had the robot stood still during that tick (the human walked into it) is counted apart, as a
  *human contact*, with whether the robot was accelerating then;
* **no-enter entries** — the robot's own motion took the footprint into a no-enter BA it did not overlap
  before the step (as :class:`~kgcop.sim.metrics.RunMetrics` measures it: an area that appears on the
  robot is not an entry);
* **out-of-limit commands** — ticks whose command is not finite, has a sideways part for a unicycle,
  exceeds the platform limits or the active limits the controller reported, or exceeds the speed limit of
  a binding avoid / drive BA that contains the robot;
* **liveness** (:func:`outcome_of`) — the robot reaches its goals, or ends standing still with a reason
  read from its own diagnostics (fallback cause, stop area, blocking no-enter areas, no drive area, ...).
  A robot still moving in the last ``OSCILLATION_WINDOW`` s without getting closer to its destination
  oscillates. The path oracle (:func:`path_verdict`) says whether a path for the footprint existed at
  all, and if not why; the summary counts the impassable worlds by reason.

A run *fails* (:func:`is_failure`) on a collision, a no-enter entry, an out-of-limit command, an
oscillation, a standstill in its destination's stop area that did not count as reaching it, or an
exception.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import time
import traceback
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box

from kgcop import jsonout
from kgcop.resources import data_dir
from kgcop.sim.scenario import (
    AddBehaviorArea,
    LaserDropout,
    RobotSpec,
    Scenario,
    SetPriority,
)

FORMAT = "kgcop-campaign/1"
#: version of :func:`generate_case`: a case seed names the same case only for the same version (bump it
#: whenever the generator changes, and re-derive the regression seeds of tests/test_campaign_regressions.py)
GENERATOR_VERSION = 2


def paper_priority() -> tuple[str, ...]:
    """The bundled control knowledge's default priority (highest first): the paper's four intentions,
    which the generated worlds' Table-1 SBs use."""
    from kgcop.knowledge.control import default_spec
    return tuple(default_spec().default_priority)

#: the map kinds of generator version 2 (:data:`kgcop.tools.worlds.KINDS`)
MAP_KINDS = ("corridor", "l_corridor", "room", "t_junction", "crossing", "doorway", "pallet_lane", "one_way_pair")
TRANSLATIONAL = "translational speed limit"
ROTATIONAL = "rotational speed limit"
DIRECTION = "direction array"
WALL_THICKNESS = 0.2
DT = 0.1

#: penetration (m) below which an overlap is not a collision (the same as RunMetrics' contact tolerance)
CONTACT_TOLERANCE = 1e-3
#: slack (m/s, rad/s) on command limits
LIMIT_TOLERANCE = 1e-6
#: the robot counts as standing below these speeds (m/s, rad/s); the same thresholds as the runner's goal test
STAND_V, STAND_OMEGA = 0.02, 0.05
#: standing still for the last this many seconds of a run is a standstill
STANDSTILL_TIME = 3.0
#: window (s) of the oscillation diagnosis, and what counts as moving / as progress in it
OSCILLATION_WINDOW = 20.0
OSCILLATION_MIN_PATH = 2.0        # m of path (or its equivalent in turning, radius x angle) ...
OSCILLATION_MAX_DISPLACEMENT = 0.5  # ... with at most this net displacement (m) ...
OSCILLATION_MIN_PROGRESS = 0.5    # ... and at most this gain toward the destination (m) is an oscillation

#: totals every summary has (the names are part of the JSON format)
TOTAL_KEYS = ("runs", "goals_reached", "collisions", "no_enter_entries", "out_of_limit_commands",
              "standstills", "fallbacks")


def behaviors_path() -> Path:
    """The SBs every case uses: Table 1 of the paper (bundled)."""
    return data_dir() / "behaviors" / "paper_table1.ttl"


def case_seed(seed: int, index: int) -> int:
    """The seed of run ``index`` of a campaign with seed ``seed`` (63-bit, stable across platforms and
    Python versions)."""
    h = hashlib.blake2b(f"kgcop-campaign/{int(seed)}/{int(index)}".encode(), digest_size=8).digest()
    return int.from_bytes(h, "big") >> 1


# ------------------------------------------------------------------------------------------------ geometry
def _rect(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    return box(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))


class _Frame:
    """Local construction frame -> map frame: rotation by ``phi`` about the origin, then a shift."""

    def __init__(self, phi: float, dx: float, dy: float):
        self.phi, self.dx, self.dy = phi, dx, dy
        self.c, self.s = math.cos(phi), math.sin(phi)

    def point(self, x: float, y: float) -> tuple[float, float]:
        return (round(self.c * x - self.s * y + self.dx, 6), round(self.s * x + self.c * y + self.dy, 6))

    def vector(self, x: float, y: float) -> tuple[float, float]:
        return (round(self.c * x - self.s * y, 9), round(self.s * x + self.c * y, 9))

    def polygon(self, poly: Polygon) -> Polygon:
        return Polygon([self.point(x, y) for x, y in list(poly.exterior.coords)[:-1]])

    def heading(self, theta: float) -> float:
        return math.atan2(math.sin(theta + self.phi), math.cos(theta + self.phi))


def _ring(poly: Polygon) -> list[list[float]]:
    pts = [[float(x), float(y)] for x, y in poly.exterior.coords]
    return pts


def _wall_rects(free: Polygon, t: float) -> list[Polygon]:
    """Simple rectangles of thickness ``t`` outside each edge of an orthogonal simple polygon ``free``,
    extended by ``t`` at convex corners so that the walls close."""
    ring = list(free.exterior.coords)[:-1]
    if not Polygon(ring).exterior.is_ccw:
        ring = ring[::-1]
    n = len(ring)
    out = []
    for i in range(n):
        a, b = np.asarray(ring[i]), np.asarray(ring[(i + 1) % n])
        prev, nxt = np.asarray(ring[i - 1]), np.asarray(ring[(i + 2) % n])
        d = (b - a) / np.linalg.norm(b - a)
        normal = np.array([d[1], -d[0]])   # outward for a CCW ring

        def convex(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> bool:
            u, v = q - p, r - q
            return u[0] * v[1] - u[1] * v[0] > 0   # left turn on a CCW ring

        a2 = a - d * t if convex(prev, a, b) else a
        b2 = b + d * t if convex(a, b, nxt) else b
        out.append(Polygon([tuple(a2), tuple(b2), tuple(b2 + normal * t), tuple(a2 + normal * t)]))
    return out


# ------------------------------------------------------------------------------------------------ the case
@dataclass(frozen=True)
class Case:
    """One generated closed-loop case.

    ``geojson`` is the semantic map (map frame, metres); ``scenario`` the run (its ``map`` path names a
    file that is only written by :func:`export_case`: runs build the map's graph in memory); ``info`` a
    JSON-serialisable description (map kind, counts, what was injected) for reports.
    """

    seed: int
    index: int | None
    kind: str
    geojson: dict[str, Any]
    scenario: Scenario
    info: dict[str, Any] = field(default_factory=dict)


def generate_case(seed: int, index: int | None = None, profile: str = "full",
                  version: int = GENERATOR_VERSION) -> Case:
    """The closed-loop case of ``seed`` (deterministic: the seed, the profile and the generator version
    alone decide it). ``profile`` ``"quick"`` makes smaller maps and shorter runs (the test-suite
    profile); ``"full"`` is the campaign's. ``version`` 2 is :mod:`kgcop.tools.worlds`; version 1 (the
    first campaign's corridors, L-shapes and rooms) is kept, frozen, in :mod:`kgcop.tools.worlds_v1` for
    the case seeds found with it."""
    if version == 2:
        from kgcop.tools.worlds import generate
        return generate(seed, index, profile)
    if version == 1:
        from kgcop.tools.worlds_v1 import generate_case_v1
        return generate_case_v1(seed, index, profile)
    raise ValueError(f"generator version {version!r}: kgcop has versions 1 and 2")



# ------------------------------------------------------------------------------------------------ the driver
_CACHE: dict[str, Any] = {}


def _application_graph(case: Case) -> Any:
    """Ontology + control knowledge + the case's SBs (Table 1 or the user set) + the case's map, closed
    under inference, built in memory.

    The bundled parts and each behaviors file are read once per process; the map goes through the same
    GeoJSON -> JSON-LD -> RDF translation and checks as a ``.geojson`` file given to ``kgcop simulate``.
    """
    from kgcop.knowledge import io
    from kgcop.knowledge.graph import expand, load_parts, merge
    from kgcop.knowledge.vocab import APP

    files = tuple(Path(p) for p in case.scenario.behaviors) or (behaviors_path(),)
    key = "parts:" + "|".join(str(p) for p in files)
    if key not in _CACHE:
        _CACHE[key] = load_parts(list(files))
    name = f"campaign_{case.seed}.geojson"
    g = io._parse_jsonld(io._geojson_to_jsonld(case.geojson, name), name, str(APP))
    io._check_graph(g, name)
    graph = merge([*_CACHE[key], (name, g)])
    expand(graph)
    return graph


@dataclass
class _Checks:
    """Invariants measured tick by tick from the simulator's geometry (see the module docstring)."""

    collisions: int = 0
    collisions_by_body: Counter[str] = field(default_factory=Counter)
    collision_first_time: float | None = None
    collision_max_depth: float = 0.0
    human_contacts: int = 0
    human_contacts_robot_accelerating: int = 0
    no_enter_entries: int = 0
    no_enter_events: list[dict[str, Any]] = field(default_factory=list)
    out_of_limit_commands: int = 0
    out_of_limit_details: list[dict[str, Any]] = field(default_factory=list)
    fallbacks: Counter[str] = field(default_factory=Counter)

    def command(self, t: float, cmd: Any, active: dict[str, Any] | None, robot: RobotSpec,
                ba_excess: Sequence[tuple[str, str]]) -> None:
        """Check one command: finite, within the platform limits, within the active limits the controller
        reported, and within the speed limits of the binding BAs containing the robot (``ba_excess``)."""
        v, om, vy = cmd.v, cmd.omega, cmd.vy
        holo = robot.kinematics == "holonomic"
        why = None
        if not (math.isfinite(v) and math.isfinite(om) and math.isfinite(vy)):
            why = "not finite"
        else:
            sp = math.hypot(v, vy) if holo else abs(v)
            if not holo and vy != 0.0:
                why = "sideways command for a unicycle"
            elif sp > robot.v_max + LIMIT_TOLERANCE or abs(om) > robot.omega_max + LIMIT_TOLERANCE:
                why = "beyond the platform limits"
            elif active is not None and (sp > active["v"] + LIMIT_TOLERANCE
                                         or abs(om) > active["omega"] + LIMIT_TOLERANCE):
                why = f"beyond the active limits ({active['v']:.3f} m/s, {active['omega']:.3f} rad/s)"
            elif ba_excess:
                why = "beyond the speed limit of " + ", ".join(f"{eb} area {i}" for i, eb in ba_excess)
        if why:
            self.out_of_limit_commands += 1
            if len(self.out_of_limit_details) < 10:
                self.out_of_limit_details.append({"t": t, "command": [v, om, vy], "why": why})

    def bodies(self, world: Any, prev_xy: tuple[float, float], speed: float, prev_speed: float) -> None:
        """Overlaps of the footprint with every body after a step. A human contact that standing still at
        ``prev_xy`` would have suffered as well is the human's (counted apart, with whether the robot was
        accelerating then)."""
        r, t = world.radius, world.t
        humans = {h.id: h for h in world.human_states()}
        hit = False
        for c in world.clearances():
            depth = -c.clearance
            if depth <= CONTACT_TOLERANCE:
                continue
            h = humans.get(c.id) if c.kind == "human" else None
            if h is not None and r + h.radius - math.hypot(prev_xy[0] - h.x, prev_xy[1] - h.y) > CONTACT_TOLERANCE:
                self.human_contacts += 1
                if speed > STAND_V and speed > prev_speed + 1e-9:
                    self.human_contacts_robot_accelerating += 1
                continue
            hit = True
            self.collisions_by_body[f"{c.kind}:{c.id}"] += 1
            self.collision_max_depth = max(self.collision_max_depth, depth)
            if self.collision_first_time is None:
                self.collision_first_time = t
        self.collisions += int(hit)

    def to_dict(self) -> dict[str, Any]:
        return {"collisions": self.collisions, "collisions_by_body": dict(self.collisions_by_body),
                "collision_first_time": self.collision_first_time,
                "collision_max_depth": self.collision_max_depth, "human_contacts": self.human_contacts,
                "human_contacts_robot_accelerating": self.human_contacts_robot_accelerating,
                "no_enter_entries": self.no_enter_entries, "no_enter_events": self.no_enter_events[:10],
                "out_of_limit_commands": self.out_of_limit_commands,
                "out_of_limit_details": self.out_of_limit_details, "fallbacks": dict(self.fallbacks)}


def fallback_cause(reason: str) -> str:
    """The cause of a fallback reason, its text before the first colon (``"solver: status ..."`` ->
    ``"solver"``)."""
    return reason.split(":", 1)[0].strip() or "unknown"


#: a standing robot in a world where nothing will change any more ends the run after this long (s)
QUIESCENT_TIME = 6.0


def simulate_case(case: Case, *, solver: str = "ipopt", early_stop: bool = True,
                  wall_clock: bool = True) -> tuple[Any, _Checks, str | None]:
    """Run a case in closed loop with :func:`kgcop.sim.runner.run_scenario` — exactly what ``kgcop
    simulate`` runs, with the map's graph built in memory (no file is written) — and check the invariants
    after every step (an observer of the run).

    Returns ``(RunResult, checks, stop)``; ``stop`` says why the run ended before its duration (None: it
    did not). With ``early_stop`` the run also ends once the robot has stood still for
    ``QUIESCENT_TIME`` s in a world where nothing will change any more (every human at the end of its
    path, no event, dropout or BA expiry to come): the standstill is then permanent. ``wall_clock=False``
    runs without the per-tick deadline and the solver's time limit (outcomes independent of the load).
    """
    from kgcop.sim import runner as R

    scn = case.scenario
    checks = _Checks()
    last_change = max([0.0, *(h.end_time for h in scn.humans),
                       *(e.at + (e.duration if isinstance(e, (LaserDropout, AddBehaviorArea)) and e.duration
                                 else 0.0) for e in scn.events)])
    standing_since: float | None = None
    prev_speed = 0.0

    def observe(step: Any) -> str | None:
        nonlocal standing_since, prev_speed
        world, command, diag = step.world, step.command, step.diag
        speed = math.hypot(command.v, command.vy)
        checks.command(world.t, command, diag.controller.get("active_limits"), scn.robot,
                       step.measured.speed_excess)
        checks.bodies(world, (step.before.x, step.before.y), speed, prev_speed)
        for ba_id in step.measured.no_enter_entries:
            checks.no_enter_entries += 1
            if len(checks.no_enter_events) < 10:
                checks.no_enter_events.append({"t": world.t, "id": ba_id})
        if diag.fallback:
            checks.fallbacks[fallback_cause(diag.fallback)] += 1
        prev_speed = speed
        if not early_stop or step.done:
            return None
        standing = speed < STAND_V and abs(command.omega) < STAND_OMEGA
        if not standing:
            standing_since = None
            return None
        if standing_since is None:
            standing_since = world.t
        if world.t - standing_since >= QUIESCENT_TIME and world.t > last_change + scn.dt and \
                not any(b.expires_at is not None and b.expires_at > world.t for b in step.loop.behavior_map.bas):
            return f"standing still for {QUIESCENT_TIME:g} s in a world that no longer changes"
        return None

    result = R.run_scenario(scn, progress=False, solver=solver, graph=_application_graph(case), observer=observe,
                            wall_clock=wall_clock)
    return result, checks, result.ended


# ------------------------------------------------------------------------------------------------ outcome
def outcome_of(result: Any, stop: str | None = None) -> tuple[str, str, dict[str, Any]]:
    """``(outcome, reason, details)`` of a finished run.

    * ``goal``: every goal reached;
    * ``standstill``: the robot stood still for the last ``STANDSTILL_TIME`` s; the reason comes from the
      loop's own diagnostics (:func:`standstill_reason`);
    * ``incomplete``: still moving and still getting closer to its destination when the run ended (the
      run was too short; not a failure);
    * ``oscillation``: still moving in the last ``OSCILLATION_WINDOW`` s — at least
      ``OSCILLATION_MIN_PATH`` m of path plus turning — without getting ``OSCILLATION_MIN_PROGRESS``
      closer to its destination (a failure: "no endless oscillation"); less motion than that is a
      standstill (creeping).
    """
    scn = result.scenario
    rec = result.records
    sm = result.summary
    goals = list(scn.goals)
    reached = [g["id"] for g in sm["goals_reached"]]
    details: dict[str, Any] = {"goals": goals, "goals_reached": reached}
    if goals and len(reached) >= len(goals):
        return "goal", f"reached {', '.join(reached)} at {sm['goals_reached'][-1]['t']:.1f} s", details
    k = max(1, round(STANDSTILL_TIME / scn.dt))
    tail = rec[-k:]
    if len(rec) >= k and all(math.hypot(q.v, q.vy) < STAND_V and abs(q.omega) < STAND_OMEGA for q in tail):
        return "standstill", standstill_reason(result), details
    w = final_window(result)
    details["final_window"] = w
    if w["progress"] >= OSCILLATION_MIN_PROGRESS:
        return "incomplete", (f"still driving toward {w['destination']} when the {scn.duration:g} s run ended "
                              f"({w['progress']:.2f} m closer in the last {w['seconds']:.0f} s)"), details
    if w["motion"] < OSCILLATION_MIN_PATH:
        return "standstill", (standstill_reason(result) + f" (creeping: {w['motion']:.2f} m of motion in the "
                              f"last {w['seconds']:.0f} s)"), details
    return "oscillation", (f"moving without progress in the last {w['seconds']:.0f} s: {w['motion']:.2f} m of "
                           f"motion (turning counted as radius x angle), {w['displacement']:.2f} m net "
                           f"displacement, {w['progress']:.2f} m closer to {w['destination']}"), details


def final_window(result: Any) -> dict[str, Any]:
    """Motion in the last ``OSCILLATION_WINDOW`` s of a run: path plus turning (m), net displacement (m)
    and gain toward the current destination (m)."""
    rec = result.records
    dt = result.scenario.dt
    r = max(result.scenario.robot.radius, 0.1)
    k = min(len(rec) - 1, round(OSCILLATION_WINDOW / dt))
    seg = rec[-(k + 1):]
    motion = 0.0
    for a, b in itertools.pairwise(seg):
        motion += math.hypot(b.x - a.x, b.y - a.y) + r * abs(math.remainder(b.theta - a.theta, math.tau))
    dest = seg[-1].destination
    bm = result.behavior_map
    progress = 0.0
    if dest is not None and dest in bm.store:
        c = bm.store.get(dest).geometry.centroid
        firsts = [q for q in seg if q.destination == dest] or seg
        progress = math.dist((firsts[0].x, firsts[0].y), (c.x, c.y)) - math.dist((seg[-1].x, seg[-1].y), (c.x, c.y))
    return {"seconds": k * dt, "motion": motion, "displacement": math.dist((seg[0].x, seg[0].y), (seg[-1].x, seg[-1].y)),
            "progress": progress, "destination": dest}


def standstill_reason(result: Any) -> str:
    """Why the robot stands at the end of a run, from the loop's own diagnostics of its last tick
    (:func:`kgcop.sim.standstill.standstill_reason`, with Table 1's SBs named by what they stand for);
    the navigator's verdict (no route, blocked) of the run's last standstill comes first."""
    from kgcop.sim.standstill import standstill_reason as reason_of
    last = result.records[-1]
    stands = result.summary.get("standstills") or []
    if stands and stands[-1]["reason"].startswith(("no route", "blocked")) and \
            stands[-1]["start"] + stands[-1]["duration"] >= last.t - result.scenario.dt - 1e-9:
        return stands[-1]["reason"]
    return reason_of(fallback=last.fallback, function_ids=last.function_ids, relevant_bas=last.relevant_bas,
                     destination=last.destination, x=last.x, y=last.y, radius=result.scenario.robot.radius,
                     bm=result.behavior_map, kind=_ba_source)


#: what the BAs of Table 1's SBs stand for, in standstill reasons
_SOURCES = {"SB_3": "wall", "SB_4": "pillar", "SB_5": "functional area", "SB_6": "pillar", "SB_7": "functional area",
            "SB_8": "lane border", "SB_9": "wall", "SB_10": "pillar", "SB_11": "human", "SB_12": "human",
            "SB_13": "unknown laser points",
            # the minimal user set of generator 2 (data/behaviors/campaign_user.ttl)
            "SB_user_slow_near_pallet": "pillar", "SB_user_no_enter_pallet": "pillar", "SB_user_no_enter_wall": "wall"}


def _ba_source(ba: Any) -> str:
    sb = ba.semantic_behavior
    source = _SOURCES.get(sb, "injected" if sb is None else str(sb))
    if source == "pillar" and ba.source_sas and ba.source_sas[0].startswith(("PAL", "BIN")):
        return "pallet or bin"     # generator 2's pallets and bins are Pillar SAs
    return source


def path_exists(result: Any) -> bool:
    """Whether the robot's disc could have reached every goal of the run at all (:func:`path_verdict`)."""
    return path_verdict(result)[0]


#: buffer (m) that SB13 (Table 1) puts around unknown laser points; the oracle grows unknown obstacles by it
UNKNOWN_BUFFER = 0.1
#: along a one-way lane the oracle lets the robot back up this much (m) against the lane's direction
ONE_WAY_SLACK = 0.3
#: the robot's own disc is this much (m) smaller for the oracle than for the simulator (numerical slack)
ORACLE_SLACK = 1e-3


@dataclass(frozen=True)
class _Blocker:
    group: str          # pallet, pillar, wall, doorway, unknown obstacle, injected no-enter area, no-enter area
    id: str
    polygon: Any


def _drive_sas(bm: Any) -> tuple[list[Any], bool]:
    """The static map SAs a drive SB can make a drive area of — the SAs of the class (or the SA) at the
    start of the first-argument chain of every non-continuous SB whose EB gives a driving direction — and
    whether there is any such SB."""
    from kgcop.runtime.compiled import ClassLeaf, FilterNode, SALeaf

    drive_types = bm.knowledge.control.drive_types
    classes: set[str] = set()
    ids: set[str] = set()
    any_drive = False
    for sb, plan in bm.plans.items():
        if plan.eb_type not in drive_types or sb in bm.removed_behaviors:
            continue
        any_drive = True
        node = plan.tree
        while isinstance(node, FilterNode):
            node = node.first
        if isinstance(node, ClassLeaf):
            classes.add(node.cls)
        elif isinstance(node, SALeaf):
            ids.add(node.sa_id)
    sas = [sa for sa in bm.store.static if sa.id in ids or any(c in sa.classes for c in classes)]
    return [sa for sa in sas if sa.geometry.area > 0], any_drive


def _blockers(result: Any) -> list[_Blocker]:
    """What the footprint must keep out of, by group: the map's physical bodies (walls, pillars; pallets
    and bins are pillars with such a label or id; the walls of a doorway have ids DW...), the other
    no-enter areas of non-continuous SBs, the unknown obstacles grown by SB13's buffer, and the injected
    no-enter areas still there at the end of the run that never expire (those that appeared on the
    robot's start are left out)."""
    from kgcop.sim.runner import map_obstacles

    scn, bm = result.scenario, result.behavior_map
    keep_out = bm.knowledge.control.keep_out_types
    out: list[_Blocker] = []
    physical: set[str] = set()
    for o in map_obstacles(bm):
        sa = bm.store.get(o.id)
        label = str(sa.annotations.get("label", "")).lower() if sa is not None else ""
        if o.kind == "pillar" and (label in ("pallet", "pallets", "bin") or o.id.startswith(("PAL", "BIN"))):
            group = "pallet or bin"
        elif o.kind == "wall" and o.id.startswith("DW"):
            group = "doorway"
        else:
            group = o.kind
        out.append(_Blocker(group, o.id, o.polygon))
        physical.add(o.id)
    start = Point(scn.robot.start[0], scn.robot.start[1])
    r = scn.robot.radius
    for ba in bm.bas:
        if ba.EB_type not in keep_out:
            continue
        if ba.semantic_behavior is None:
            if ba.expires_at is None and not ba.polygon.buffer(r).contains(start):
                out.append(_Blocker("injected no-enter area", ba.id, ba.polygon))
        elif not bm.is_continuous(ba.semantic_behavior) and not set(ba.source_sas) <= physical:
            out.append(_Blocker("no-enter area", ba.id, ba.polygon))
    out += [_Blocker("unknown obstacle", o.id, o.polygon.buffer(UNKNOWN_BUFFER, quad_segs=4)) for o in scn.obstacles]
    return out


def _halfplane(d: tuple[float, float], c: float, big: float = 1e4) -> Polygon:
    """{p : d . p >= c} within a large square (``d`` a unit vector)."""
    n = (-d[1], d[0])
    o = (d[0] * c, d[1] * c)
    return Polygon([(o[0] + n[0] * big, o[1] + n[1] * big), (o[0] - n[0] * big, o[1] - n[1] * big),
                    (o[0] - n[0] * big + d[0] * big, o[1] - n[1] * big + d[1] * big),
                    (o[0] + n[0] * big + d[0] * big, o[1] + n[1] * big + d[1] * big)])


def _parts(geom: Any) -> list[Any]:
    return [p for p in getattr(geom, "geoms", [geom]) if not p.is_empty and p.area > 0]


def _reach(lanes: Sequence[tuple[str, Any, tuple[float, float] | None]], space: Any, seed: Any,
           one_way: bool = True) -> Any:
    """The positions of the robot's centre reachable from ``seed`` (a small area) in ``space`` (free
    space eroded by the footprint), moving on the lanes: on lane i the centre stays in
    ``space ∩ lane_i ⊕ r`` (the footprint touches the lane, so its drive area stays relevant); it
    changes lanes wherever two such regions meet (a junction where the lanes overlap or touch with room
    for the footprint); on a one-way lane it moves along the lane's direction only (backing up at most
    ``ONE_WAY_SLACK``). Returns the union of everything reached (a fixpoint over the lanes)."""
    regions = {lid: space.intersection(zone) for lid, zone, _ in lanes}
    dirs = {lid: d for lid, _, d in lanes}
    reached: dict[str, Any] = {lid: Polygon() for lid, _, _ in lanes}
    entries = [(lid, seed.intersection(regions[lid])) for lid, _, _ in lanes]
    entries = [(lid, e) for lid, e in entries if not e.is_empty and e.area > 0]
    for _round in range(8 * max(1, len(lanes))):
        if not entries:
            break
        new: list[tuple[str, Any]] = []
        for lid, entry in entries:
            region = regions[lid]
            d = dirs[lid] if one_way else None
            if d is not None:
                c = min(d[0] * x + d[1] * y for part in _parts(entry) for x, y in part.exterior.coords)
                region = region.intersection(_halfplane(d, c - ONE_WAY_SLACK))
            got = [p for p in _parts(region) if p.intersects(entry)]
            if not got:
                continue
            add = shapely.union_all(got)
            if add.difference(reached[lid]).area < 1e-6:
                continue
            reached[lid] = shapely.union_all([reached[lid], add])
            for other, _, _ in lanes:
                if other == lid:
                    continue
                x = reached[lid].intersection(regions[other])
                if not x.is_empty and x.difference(reached[other]).area > 1e-6:
                    new.append((other, x))
        entries = new
    return shapely.union_all(list(reached.values()))


def path_verdict(result: Any) -> tuple[bool, str | None]:
    """``(passable, reason)``: whether the robot's disc could have reached every goal of the run, in
    turn, ignoring people, temporary injected BAs and the MPC — and if not, why (one short class of
    reason, counted by the campaign summary; the ids involved follow a colon): the one group of blockers
    (pallets, doors, pillars, unknown obstacles, permanent injected no-enter areas, ...) whose removal
    alone opens the way, "several kinds ... together" when removing any of several does, or what else
    is wrong (one-way lanes, no lane connection, a goal smaller than the footprint).

    The space is honest about the footprint and about what the SBs allow: the robot's centre must stay
    where its disc (radius r) touches a drive SA (the SAs the drive SBs make drive areas of — the lanes)
    and clear of every no-enter area and body (:func:`_blockers`) grown by r; it may change lanes where
    two lanes overlap or touch with room for the disc (the route a lane router takes through a junction);
    it drives one-way lanes (lanes with a ``direction``) only along their direction; and it reaches a
    goal when its disc lies inside it. A standstill without such a path is a blocked world; one with it a
    robot that got stuck (a local minimum of the short-horizon MPC, no route guidance, or people and
    injected areas in the way)."""
    scn, bm = result.scenario, result.behavior_map
    r = scn.robot.radius
    if not scn.goals:
        return False, "no goal"
    drive, any_drive = _drive_sas(bm)
    if not any_drive:
        return False, "no drive SB"
    if not drive:
        return False, "no SA a drive SB drives on"
    zone_r = r - ORACLE_SLACK
    lanes = []
    for sa in sorted(drive, key=lambda s: s.id):
        d = sa.annotations.get("direction")
        d = None if d is None else (float(d[0]), float(d[1]))
        lanes.append((sa.id, sa.geometry.buffer(zone_r, quad_segs=4), d))
    drivable = shapely.union_all([z for _, z, _ in lanes])
    blockers = _blockers(result)
    goals = [bm.store.get(g).geometry for g in scn.goals]
    inner = [g.buffer(-(r - ORACLE_SLACK)) for g in goals]
    small = [gid for gid, core in zip(scn.goals, inner) if core.is_empty]
    if small:
        return False, "goal smaller than the footprint: " + ", ".join(small)
    start = Point(scn.robot.start[0], scn.robot.start[1]).buffer(0.02, quad_segs=2)

    def passable(skip: frozenset[str] = frozenset(), skip_ids: frozenset[str] = frozenset(),
                 one_way: bool = True) -> bool:
        space = _free_space(drivable, [b.polygon for b in blockers if b.group not in skip and b.id not in skip_ids], r)
        seed = start
        for core in inner:
            reached = _reach(lanes, space, seed, one_way)
            at = reached.intersection(core)
            if at.is_empty or at.area <= 0:
                return False
            seed = at
        return True

    if passable():
        return True, None
    if not drivable.intersects(start):
        return False, "start off the drive areas"
    groups = {b.group for b in blockers}
    if any(d is not None for _, _, d in lanes) and passable(one_way=False):
        return False, "one-way lanes lead away from the goal"
    # walls are the frame of the world: removing them opens nearly anything, so they are tried last
    openers = [g for g in _BLOCKED_BY if g != "wall" and g in groups and passable(frozenset({g}))]

    def culprits(group: str) -> list[str]:
        ids = [b.id for b in blockers if b.group == group]
        one = [i for i in ids if passable(skip_ids=frozenset({i}))] if len(ids) <= 12 else []
        return (one or ids)[:4]

    if len(openers) == 1:
        return False, _BLOCKED_BY[openers[0]] + ": " + ", ".join(culprits(openers[0]))
    if not openers and "wall" in groups and passable(frozenset({"wall"})):
        return False, _BLOCKED_BY["wall"] + ": " + ", ".join(culprits("wall"))
    if openers or passable(frozenset(groups - {"wall"})):
        # no group alone: each of several (or only all of them together) closes the way
        ids = [i for g in openers for i in culprits(g)]
        return False, "several kinds of obstacle together leave less than the footprint" + \
            (": " + ", ".join(ids[:6]) if ids else "")
    return False, "no lane connection with room for the footprint"


def _free_space(drivable: Any, blockers: Sequence[Any], r: float) -> Any:
    """Where the oracle's disc centre may be: the drivable zone minus the blockers grown by ``r``."""
    return drivable if not blockers else drivable.difference(shapely.union_all(list(blockers)).buffer(r, quad_segs=4))


def shortest_time(result: Any, h: float = 0.1, max_cells: int = 250_000) -> float | None:
    """The shortest time (s) the robot's disc could take through the run's goals in turn at ``v_max``:
    the length of the shortest path of its centre in the path oracle's space (:func:`path_verdict`: where
    the disc touches a lane and clears every blocker; one-way directions not applied, so this is a lower
    bound there), from the start into each goal's core in turn (each next leg from a point of the core),
    divided by v_max. On a grid of ``h`` m (8-neighbour paths: up to 8 % longer than the straight
    line, on average ~5 %). None when some goal cannot be reached."""
    from kgcop.runtime.guidance import GridFrame, cost_to_go

    scn, bm = result.scenario, result.behavior_map
    r = scn.robot.radius
    drive, _ = _drive_sas(bm)
    if not drive or not scn.goals:
        return None
    drivable = shapely.union_all([sa.geometry.buffer(r - ORACLE_SLACK, quad_segs=4) for sa in drive])
    space = _free_space(drivable, [b.polygon for b in _blockers(result)], r)
    grid = GridFrame.covering(space, h, 0.0, 2 * h)
    if grid.nx * grid.ny > max_cells:
        grid = GridFrame.covering(space, h * math.sqrt(grid.nx * grid.ny / max_cells) * 1.01, 0.0, 2 * h)
    X, Y = grid.centres()
    shapely.prepare(space)
    free = shapely.contains_xy(space, X, Y)
    cost = np.where(free, 1.0, np.inf)
    here = np.array([scn.robot.start[0], scn.robot.start[1]])
    total = 0.0
    for gid in scn.goals:
        core = bm.store.get(gid).geometry.buffer(-(r - ORACLE_SLACK))
        if core.is_empty:
            return None
        tgt = free & shapely.contains_xy(core, X, Y)
        if not tgt.any():
            return None
        V, _ = cost_to_go(cost, np.where(tgt, 0.0, np.inf), grid.h)
        u, v = grid.to_cells(here[None, :])[0]
        j, i = int(np.clip(round(u), 0, grid.nx - 1)), int(np.clip(round(v), 0, grid.ny - 1))
        near = V[max(0, i - 1):i + 2, max(0, j - 1):j + 2]
        if not np.isfinite(near).any():
            return None
        total += float(np.min(near[np.isfinite(near)]))
        p = core.representative_point()
        here = np.array([p.x, p.y])
    return total / max(scn.robot.v_max, 1e-6)


def _time_fields(result: Any, outcome: str) -> dict[str, Any]:
    """Time to the last goal, the shortest possible time and their ratio, for a run that reached its goals."""
    goals = result.summary.get("goals_reached") or []
    if outcome != "goal" or not goals:
        return {}
    t = float(goals[-1]["t"])
    best = shortest_time(result)
    if best is None or not best > 0:
        return {"time_to_goal": t}
    return {"time_to_goal": t, "shortest_time": best, "time_ratio": t / best}


#: the reason of an impassable world that one group of blockers closes alone
_BLOCKED_BY = {"pallet or bin": "pallet or bin leaves less than the footprint",
               "doorway": "door narrower than the footprint",
               "pillar": "pillars leave less than the footprint",
               "unknown obstacle": "unknown obstacle blocks the way",
               "injected no-enter area": "injected no-enter area (permanent) blocks the way",
               "no-enter area": "no-enter area blocks the way",
               "wall": "walls leave less than the footprint"}


# ------------------------------------------------------------------------------------------------ running
def run_case(case: Case, *, solver: str = "ipopt", keep: bool = False, early_stop: bool = True,
             wall_clock: bool = True) -> dict[str, Any]:
    """Run one case in closed loop and check it; returns its record (``keep``: also the RunResult under
    ``"_result"``, not JSON-serialisable). A crash is a failing run with outcome ``error``."""
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"index": case.index, "seed": case.seed, "kind": case.kind, "info": case.info}
    try:
        result, checks, stop = simulate_case(case, solver=solver, early_stop=early_stop, wall_clock=wall_clock)
        outcome, reason, details = outcome_of(result, stop)
        sm = result.summary
        tt = sm.get("tick_time_ms", {})
        rec.update(checks.to_dict())
        rec.update({"outcome": outcome, "reason": reason, **details, "ended": stop or "duration",
                    "ticks": len(result.records), "sim_time": result.records[-1].t if result.records else 0.0,
                    "distance": float(sm.get("distance", 0.0)), "tick_ms_median": tt.get("median"),
                    "tick_ms_p95": tt.get("p95"), "tick_ms_max": tt.get("max"),
                    "metrics_collision_ticks": int(sm["collisions"]["ticks"]),
                    "no_enter_appeared_on_robot": int(sm["no_enter"].get("appeared_on_robot", 0)),
                    **_verdict_fields(result), **_time_fields(result, outcome)})
        if keep:
            rec["_result"] = result
    except Exception as exc:  # noqa: BLE001 - a crash is a failing run, reported with its traceback
        rec.update({"outcome": "error", "reason": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc(limit=8), "collisions": 0, "no_enter_entries": 0,
                    "out_of_limit_commands": 0, "fallbacks": {}, "ticks": 0})
    rec["wall_time"] = time.perf_counter() - t0
    rec["failed"] = is_failure(rec)
    return rec


def _verdict_fields(result: Any) -> dict[str, Any]:
    ok, why = path_verdict(result)
    return {"path_exists": ok, "path_reason": why}


def case_verdict(case: Case) -> tuple[bool, str | None]:
    """:func:`path_verdict` of a case before it runs (its map, SBs, robot and unknown obstacles; no
    injected area yet)."""
    from types import SimpleNamespace

    from kgcop.sim import runner

    loop = runner.build_loop(case.scenario, graph=_application_graph(case))
    return path_verdict(SimpleNamespace(scenario=case.scenario, behavior_map=loop.behavior_map))


def impassable_class(reason: str | None) -> str:
    """The class of an impassable world's reason (its text before the ids)."""
    return (reason or "unknown").split(":", 1)[0]


def sb_set_of(rec: dict[str, Any]) -> str:
    """A run's SB set and priority order (``table1`` / ``user``, ``safety_first`` / ``progress_first``)."""
    info = rec.get("info") or {}
    order = info.get("priority_order")
    if order is None and info.get("priority"):
        pr = list(info["priority"])
        order = "safety_first" if pr.index("Safety") < pr.index("Progress") else "progress_first"
    return f"{info.get('sbs', 'table1')}/{order or '?'}"


def is_failure(rec: dict[str, Any]) -> bool:
    """A run fails on a collision, a no-enter entry, an out-of-limit command, an oscillation, an error, or
    a standstill in the stop area of its destination that did not count as reaching it (the monitors and
    the goal test disagree). Any other standstill with a reason, and a run still making progress when it
    ended, are not failures."""
    stuck_in_goal = rec.get("outcome") == "standstill" and rec.get("reason", "").startswith("stop area SB_1/")
    return bool(rec.get("collisions") or rec.get("no_enter_entries") or rec.get("out_of_limit_commands")
                or rec.get("outcome") in ("oscillation", "error") or stuck_in_goal)


def _work(args: tuple[int, int | None, str, str, bool, int]) -> dict[str, Any]:
    seed, index, profile, solver, wall_clock, version = args
    case = generate_case(seed, index, profile, version=version)
    return run_case(case, solver=solver, wall_clock=wall_clock)


def _init_worker() -> None:
    # one BLAS / OpenMP thread per worker process: the workers already use every core
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def run_campaign(runs: int, seed: int, *, workers: int | None = None, profile: str = "full",
                 solver: str = "ipopt", progress: Callable[[int, int, dict[str, Any]], None] | None = None,
                 seeds: Sequence[int] | None = None, wall_clock: bool = True,
                 version: int = GENERATOR_VERSION) -> dict[str, Any]:
    """Run ``runs`` cases of campaign ``seed`` on ``workers`` processes (default: the CPU count, at most
    ``runs``) and return the summary (:func:`summarize`). ``seeds`` runs exactly these case seeds instead
    (reproducing failing runs). ``progress(done, total, record)`` is called after each run.
    ``wall_clock=False`` runs every case without the per-tick deadline and the solver's time limit, so that
    the totals do not depend on the machine's load (for comparing two versions). ``version`` is the case
    generator's (:func:`generate_case`; 1 reruns the seeds found with the first generator)."""
    generate_case(0, None, profile, version=version)      # an unknown version fails here, not in a worker
    jobs: list[tuple[int, int | None, str, str, bool, int]]
    if seeds is not None:
        jobs = [(int(s), None, profile, solver, wall_clock, version) for s in seeds]
    else:
        jobs = [(case_seed(seed, i), i, profile, solver, wall_clock, version) for i in range(runs)]
    total = len(jobs)
    workers = max(1, min(workers or os.cpu_count() or 1, total or 1))
    t0 = time.perf_counter()
    records: list[dict[str, Any]] = []
    if workers == 1:
        for j in jobs:
            records.append(_work(j))
            if progress:
                progress(len(records), total, records[-1])
    else:
        import multiprocessing as mp
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        with mp.get_context(method).Pool(workers, initializer=_init_worker, maxtasksperchild=50) as pool:
            for rec in pool.imap_unordered(_work, jobs, chunksize=1):
                records.append(rec)
                if progress:
                    progress(len(records), total, rec)
    wall = time.perf_counter() - t0
    records.sort(key=lambda r: (r["index"] if r["index"] is not None else -1, r["seed"]))
    out = summarize(records, seed=seed, wall_time=wall, workers=workers, profile=profile, solver=solver,
                    seeds=seeds)
    out["wall_clock"] = wall_clock
    out["generator_version"] = version
    return out


def summarize(records: Sequence[dict[str, Any]], *, seed: int, wall_time: float, workers: int,
              profile: str = "full", solver: str = "ipopt", seeds: Sequence[int] | None = None) -> dict[str, Any]:
    """The campaign summary: the totals of :data:`TOTAL_KEYS` at the top level, breakdowns, and one record
    (seed, outcome, reason, ...) per failing run."""
    fallbacks: Counter[str] = Counter()
    fallback_runs: Counter[str] = Counter()
    stuck: Counter[str] = Counter()
    outcomes: Counter[str] = Counter()
    reasons: Counter[str] = Counter()
    by_kind: dict[str, Counter[str]] = {}
    by_sbs: dict[str, Counter[str]] = {}
    impassable: Counter[str] = Counter()
    for r in records:
        if r.get("path_exists") is False:
            impassable[impassable_class(r.get("path_reason"))] += 1
        for c, k in r.get("fallbacks", {}).items():
            fallbacks[c] += k
            fallback_runs[c] += 1
        outcomes[r["outcome"]] += 1
        if r["outcome"] == "standstill":
            reasons[_reason_class(r["reason"])] += 1
            stuck["with_path" if r.get("path_exists") else "without_path"] += 1
        for kc in (by_kind.setdefault(r["kind"], Counter()), by_sbs.setdefault(sb_set_of(r), Counter())):
            kc["runs"] += 1
            kc[r["outcome"]] += 1
            kc["failed"] += int(r["failed"])
            kc["impassable"] += int(r.get("path_exists") is False)
            kc["goal_with_path"] += int(r["outcome"] == "goal" and bool(r.get("path_exists")))
            kc["with_path"] += int(bool(r.get("path_exists")))
    medians = [r["tick_ms_median"] for r in records if r.get("tick_ms_median") is not None]
    p95s = [r["tick_ms_p95"] for r in records if r.get("tick_ms_p95") is not None]
    failing = [_failure_record(r) for r in records if r["failed"]]
    ratios = [r["time_ratio"] for r in records if r.get("time_ratio") is not None]
    return {
        "format": FORMAT,
        "seed": seed,
        "profile": profile,
        "solver": solver,
        **({"case_seeds": list(seeds)} if seeds is not None else {}),
        "runs": len(records),
        "goals_reached": outcomes["goal"],
        "collisions": sum(int(r.get("collisions", 0)) for r in records),
        "no_enter_entries": sum(int(r.get("no_enter_entries", 0)) for r in records),
        "out_of_limit_commands": sum(int(r.get("out_of_limit_commands", 0)) for r in records),
        "standstills": outcomes["standstill"],
        "standstills_without_path": stuck["without_path"],
        "standstills_with_path": stuck["with_path"],
        "runs_with_path": sum(1 for r in records if r.get("path_exists")),
        "goals_reached_with_path": sum(1 for r in records if r["outcome"] == "goal" and r.get("path_exists")),
        #: worlds the path oracle judges impassable (path_verdict), and why (reason classes)
        "impassable": sum(impassable.values()),
        "impassable_reasons": dict(impassable.most_common()),
        "generator_version": GENERATOR_VERSION,
        "fallbacks": dict(sorted(fallbacks.items())),
        "fallback_runs": dict(sorted(fallback_runs.items())),
        "human_contacts": sum(int(r.get("human_contacts", 0)) for r in records),
        "oscillations": outcomes["oscillation"],
        "timeouts": outcomes["timeout"],
        "errors": outcomes["error"],
        "failing_run_count": len(failing),
        "outcomes": dict(outcomes),
        "standstill_reasons": dict(reasons.most_common()),
        "by_kind": {k: dict(v) for k, v in sorted(by_kind.items())},
        "by_sb_set": {k: dict(v) for k, v in sorted(by_sbs.items())},
        "ticks": sum(int(r.get("ticks", 0)) for r in records),
        "sim_time_s": round(sum(float(r.get("sim_time", 0.0)) for r in records), 1),
        "tick_time_ms": {"median_of_run_medians": float(np.median(medians)) if medians else None,
                         "max_of_run_p95": float(np.max(p95s)) if p95s else None},
        #: time to the last goal / the shortest time through the goals at v_max (shortest_time), over the
        #: runs that reached their goals
        "time_ratio": {"n": len(ratios), "median": float(np.median(ratios)) if ratios else None,
                       "p90": float(np.percentile(ratios, 90)) if ratios else None},
        "wall_time_s": round(wall_time, 1),
        "workers": workers,
        "failing_runs": failing,
        #: every run with its case seed, so that any of them can be rerun or exported with --case SEED
        "run_list": [{"index": r["index"], "seed": r["seed"], "kind": r["kind"], "outcome": r["outcome"],
                      "reason": r.get("reason", ""), "sbs": sb_set_of(r), "path_exists": r.get("path_exists"),
                      "path_reason": r.get("path_reason")} for r in records],
    }


def _reason_class(reason: str) -> str:
    for head in ("against no-enter areas (", "stalled at avoid areas ("):
        if reason.startswith(head):
            return head + reason.split("(", 1)[1].split(")", 1)[0] + ")"
    if reason.startswith("stop area"):
        return "stop area (" + ("injected" if "BA_" in reason else "map") + ")"
    if reason.startswith("safe stop: "):
        return "safe stop: " + fallback_cause(reason[len("safe stop: "):])
    return reason.split(":", 1)[0]


def _failure_record(r: dict[str, Any]) -> dict[str, Any]:
    keys = ("index", "seed", "kind", "outcome", "reason", "collisions", "collisions_by_body", "collision_first_time",
            "no_enter_entries", "no_enter_events", "out_of_limit_commands", "out_of_limit_details", "fallbacks",
            "oscillation", "traceback", "info")
    return {k: r[k] for k in keys if k in r and r[k] not in (None, [], {})} | \
        {k: r.get(k, 0) for k in ("collisions", "no_enter_entries", "out_of_limit_commands")}


def format_table(summary: dict[str, Any]) -> str:
    """The summary as a plain-text table."""
    s = summary
    rows = [("runs", s["runs"]), ("  of which a path to the goals exists", s["runs_with_path"]),
            ("  judged impassable by the path oracle", s.get("impassable", s["runs"] - s["runs_with_path"])),
            ("goals reached", s["goals_reached"]),
            ("  of the runs with a path", s.get("goals_reached_with_path", s["goals_reached"])),
            ("standstills", s["standstills"]),
            ("  blocked: no path to the goals", s["standstills_without_path"]),
            ("  stuck although a path exists", s["standstills_with_path"]),
            ("collisions (ticks)", s["collisions"]), ("no-enter entries", s["no_enter_entries"]),
            ("out-of-limit commands (ticks)", s["out_of_limit_commands"]),
            ("oscillations", s["oscillations"]), ("timeouts", s["timeouts"]), ("errors", s["errors"]),
            ("human contacts (human's fault, ticks)", s["human_contacts"]),
            ("failing runs", s["failing_run_count"])]
    lines = [f"kgcop campaign: seed {s['seed']}, {s['runs']} runs, profile {s['profile']}, solver {s['solver']}",
             ""]
    w = max(len(k) for k, _ in rows)
    lines += [f"  {k:<{w}}  {v:>8}" for k, v in rows]
    if s["fallbacks"]:
        lines += ["", "  fallbacks by cause         ticks    runs"]
        lines += [f"    {c:<24}{n:>7} {s['fallback_runs'].get(c, 0):>7}" for c, n in s["fallbacks"].items()]
    if s["standstill_reasons"]:
        lines += ["", "  standstill reasons                                          runs"]
        lines += [f"    {c[:58]:<58}{n:>6}" for c, n in s["standstill_reasons"].items()]
    if s.get("impassable_reasons"):
        lines += ["", "  impassable worlds: reasons                                  runs"]
        lines += [f"    {c[:58]:<58}{n:>6}" for c, n in s["impassable_reasons"].items()]
    for title, table in (("by map kind", s["by_kind"]), ("by SB set", s.get("by_sb_set", {}))):
        if not table:
            continue
        lines += ["", f"  {title:<24}runs   goal  standstill  failed  no path"]
        for k, c in table.items():
            lines.append(f"    {k:<22}{c.get('runs', 0):>6}{c.get('goal', 0):>7}{c.get('standstill', 0):>12}"
                         f"{c.get('failed', 0):>8}{c.get('impassable', 0):>9}")
    tt = s["tick_time_ms"]
    if tt["median_of_run_medians"] is not None:
        lines += ["", (f"  tick time: median {tt['median_of_run_medians']:.1f} ms, worst run p95 "
                       f"{tt['max_of_run_p95']:.1f} ms;  {s['ticks']} ticks, {s['sim_time_s']:.0f} s simulated, "
                       f"wall time {s['wall_time_s']:.0f} s on {s['workers']} worker(s)")]
    tr = s.get("time_ratio") or {}
    if tr.get("n"):
        lines += [(f"  time to goal / shortest path at v_max: median {tr['median']:.2f}, 90th percentile "
                  f"{tr['p90']:.2f} ({tr['n']} runs that reached their goals)")]
    if s["failing_runs"]:
        lines += ["", "  failing runs (reproduce: kgcop campaign --case SEED):"]
        for f in s["failing_runs"][:30]:
            lines.append(f"    run {f.get('index')}  seed {f['seed']}  {f['kind']}: {f['outcome']} — {f['reason']}"
                         + (f"; collisions {f['collisions']}" if f["collisions"] else "")
                         + (f"; no-enter entries {f['no_enter_entries']}" if f["no_enter_entries"] else "")
                         + (f"; out-of-limit {f['out_of_limit_commands']}" if f["out_of_limit_commands"] else ""))
        if len(s["failing_runs"]) > 30:
            lines.append(f"    ... and {len(s['failing_runs']) - 30} more (see the JSON summary)")
    return "\n".join(lines)


def write_summary(summary: dict[str, Any], path: Path) -> None:
    """Write the summary as JSON (non-finite floats as null)."""
    jsonout.write_json(summary, path)


# ------------------------------------------------------------------------------------------------ export
def export_case(case: Case, folder: Path) -> Path:
    """Write a case as files ``kgcop simulate`` runs: ``folder/campaign_SEED.yaml`` naming
    ``maps/campaign_SEED.geojson`` and the case's SB file (``behaviors/paper_table1.ttl`` or
    ``behaviors/campaign_user.ttl``) below it; returns the YAML.
    (The simulate path has no early stop and reports through ``summary.json`` / ``trajectory.png``.)"""
    import shutil

    import yaml

    folder = Path(folder)
    for sub in ("maps", "behaviors"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    (folder / "maps" / f"campaign_{case.seed}.geojson").write_text(json.dumps(case.geojson, indent=1) + "\n")
    sb_files = [Path(p) for p in case.scenario.behaviors] or [behaviors_path()]
    for f in sb_files:
        shutil.copyfile(f, folder / "behaviors" / f.name)
    scn = case.scenario
    r = scn.robot
    doc: dict[str, Any] = {
        "name": scn.name, "description": scn.description,
        "map": f"maps/campaign_{case.seed}.geojson", "behaviors": [f"behaviors/{f.name}" for f in sb_files],
        "priority": list(scn.priority),
        "robot": {"start": list(r.start), "radius": r.radius, "limits": [r.v_max, r.omega_max],
                  "kinematics": r.kinematics},
        "goals": list(scn.goals), "duration": scn.duration, "dt": scn.dt,
        "laser": {"beams": scn.laser.beams, "fov_deg": scn.laser.fov_deg, "range_max": scn.laser.range_max,
                  "range_min": scn.laser.range_min, "noise_std": scn.laser.noise_std, "seed": scn.laser.seed},
    }
    events = []
    for ev in scn.events:
        if isinstance(ev, AddBehaviorArea):
            e: dict[str, Any] = {"at": ev.at, "frame": ev.frame, "add_behavior_area": dict(ev.area)}
            if ev.duration is not None:
                e["duration"] = ev.duration
            events.append(e)
        elif isinstance(ev, LaserDropout):
            events.append({"at": ev.at, "laser_dropout": {"duration": ev.duration}})
        elif isinstance(ev, SetPriority):
            events.append({"at": ev.at, "set_priority": list(ev.priority)})
    if events:
        doc["events"] = events
    if scn.humans:
        doc["humans"] = [{"id": h.id, "path": [list(q) for q in h.path], "speed": h.speed, "start": h.start,
                          "radius": h.radius, "present_before_start": h.present_before_start,
                          **({"waits": list(h.waits)} if h.waits else {})} for h in scn.humans]
    if scn.obstacles:
        doc["obstacles"] = [{"id": o.id, "kind": o.kind,
                             "polygon": [list(q) for q in list(o.polygon.exterior.coords)[:-1]]}
                            for o in scn.obstacles]
    p = folder / f"campaign_{case.seed}.yaml"
    p.write_text(f"# kgcop campaign case {case.seed} ({case.kind}); generator version {case.info.get('generator', 1)}\n"
                 + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120))
    return p
