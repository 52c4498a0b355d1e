"""Randomized closed-loop safety campaign (``kgcop campaign``; ``docs/reliability.md``).

**Cases.** :func:`generate_case` makes one closed-loop case from a seed alone (``random.Random(seed)``,
nothing else): a corridor, an L-shaped corridor or a room (walls as simple rectangles around the free
space, plus wall stubs in rooms), lanes with driving directions and goals spanning them, 0-4 pillars
(against walls, intruding into the lane, or free-standing), 0-2 functional areas, 0-2 unknown obstacles
(not in the map: only the laser sees them), 0-3 scripted humans (walking toward the robot, crossing
through doors in the walls, standing in the lane for a while), 0-3 injected BAs in the paper's structure
(random EB type, intention, parameters, polygon, map or robot frame, lifetime), sometimes a laser dropout
or a change of priority, a random priority order, a random robot (radius, limits, unicycle or
holonomic), and the whole map rotated and shifted. The SBs are always the 13 of Table 1. Run ``i`` of
campaign ``S`` has the case seed :func:`case_seed(S, i) <case_seed>`; :data:`GENERATOR_VERSION` names the
generator a seed refers to.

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
  oscillates.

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
import random
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box

from kgcop import jsonout
from kgcop.resources import data_dir
from kgcop.sim.laser import LaserConfig
from kgcop.sim.scenario import (
    AddBehaviorArea,
    Event,
    LaserDropout,
    RobotSpec,
    Scenario,
    SetPriority,
)
from kgcop.sim.world import KIND_UNKNOWN, Obstacle, ScriptedHuman

FORMAT = "kgcop-campaign/1"
#: version of :func:`generate_case`: a case seed names the same case only for the same version (bump it
#: whenever the generator changes, and re-derive the regression seeds of tests/test_campaign_regressions.py)
GENERATOR_VERSION = 1


def paper_priority() -> tuple[str, ...]:
    """The bundled control knowledge's default priority (highest first): the paper's four intentions,
    which the generated worlds' Table-1 SBs use."""
    from kgcop.knowledge.control import default_spec
    return tuple(default_spec().default_priority)

MAP_KINDS = ("corridor", "l_corridor", "room")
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


class _Gen:
    """Builds one case in a local frame (the robot drives along +x first), then maps it to the map frame."""

    def __init__(self, seed: int, profile: str):
        self.rng = random.Random(seed)
        self.seed = seed
        self.profile = profile
        self.features: list[dict[str, Any]] = []
        self.counts: Counter[str] = Counter()
        self.local_obstacles: list[Polygon] = []     # walls, pillars, unknown obstacles (local frame)

    def u(self, a: float, b: float) -> float:
        return self.rng.uniform(a, b)

    def chance(self, p: float) -> bool:
        return self.rng.random() < p

    def add(self, prefix: str, sa_type: str, poly: Polygon, **props: Any) -> str:
        self.counts[prefix] += 1
        fid = f"{prefix}{self.counts[prefix]}"
        self.features.append({"type": "Feature", "properties": {"id": fid, "SA_type": sa_type, **props},
                              "local": poly})
        if sa_type in ("Wall", "Pillar"):
            self.local_obstacles.append(poly)
        return fid


def _size(profile: str, quick: tuple[float, float], full: tuple[float, float]) -> tuple[float, float]:
    return quick if profile == "quick" else full


def _straight_lane(g: _Gen, x0: float, x1: float, y0: float, lw: float, start_x: tuple[float, float],
                   start_spread: float) -> tuple[str, Polygon, str, Polygon, tuple[float, float]]:
    """A lane from x0 to x1 (local frame, driving direction +x, width lw from y0), a goal spanning it that
    ends 0.5 m before the lane does, and a start near the lane's beginning (x drawn from ``start_x``,
    y the lane's middle plus up to ``start_spread`` x 0.3 m). Returns (lane id, lane, goal id, goal, start)."""
    lane = _rect(x0, y0, x1, y0 + lw)
    lane_id = g.add("L", "Lane", lane, direction=[1, 0])
    gl = g.u(1.0, 1.5)
    gp = _rect(x1 - 0.5 - gl, y0 + 0.05, x1 - 0.5, y0 + lw - 0.05)
    goal_id = g.add("G", "Goal", gp)
    start = (g.u(*start_x), y0 + lw / 2 + g.u(-0.3, 0.3) * start_spread)
    return lane_id, lane, goal_id, gp, start


def generate_case(seed: int, index: int | None = None, profile: str = "full") -> Case:
    """The closed-loop case of ``seed`` (deterministic). ``profile`` ``"quick"`` makes smaller maps and
    shorter runs (the test-suite profile); ``"full"`` is the campaign's."""
    g = _Gen(seed, profile)
    rng = g.rng
    tscale = 1.0 if profile == "full" else 0.5       # times of humans and events
    kind = MAP_KINDS[rng.randrange(len(MAP_KINDS))]
    radius = round(g.u(0.2, 0.35), 3)
    holonomic = g.chance(0.25)
    v_max = round(g.u(0.5, 1.2), 3)
    omega_max = round(g.u(1.0, 2.0), 3)

    # --- free space, lanes, goals (local frame) ---------------------------------------------------------
    lanes: list[tuple[str, Polygon]] = []
    goals: list[str] = []
    goal_polys: list[Polygon] = []
    route: list[tuple[float, float]] = []            # local waypoints start -> goals (for humans, BAs)
    if kind == "corridor":
        L = g.u(*_size(profile, (5.0, 7.5), (9.0, 16.0)))
        W = g.u(2.4, 3.6)
        free = _rect(0, 0, L, W)
        lw = min(W - 0.1, g.u(2.0, 2.6))
        y0 = g.u(0.05, W - lw - 0.05) if W - lw > 0.1 else (W - lw) / 2
        straight = _straight_lane(g, 0.1, L - 0.1, y0, lw, (0.8, 1.8), (lw / 2 - radius - 0.1) / 0.3)
    elif kind == "l_corridor":
        La = g.u(*_size(profile, (5.0, 6.5), (7.0, 12.0)))
        Lb = g.u(*_size(profile, (4.5, 6.0), (6.0, 10.0)))
        W = g.u(2.6, 3.4)
        left = g.chance(0.5)
        if left:   # second leg goes +y from the end of the first
            free = shapely.union(_rect(0, 0, La, W), _rect(La - W, 0, La, Lb)).normalize()
        else:
            free = shapely.union(_rect(0, 0, La, W), _rect(La - W, W - Lb, La, W)).normalize()
        free = Polygon(free.exterior.coords)
        free = shapely.simplify(free, 0.0)
        lw = min(W - 0.1, g.u(2.2, 2.6))
        y0 = (W - lw) / 2
        x0 = La - W + (W - lw) / 2
        lane_a = _rect(0.1, y0, La - 0.05, y0 + lw)
        lanes.append((g.add("L", "Lane", lane_a, direction=[1, 0]), lane_a))
        if left:
            lane_b = _rect(x0, 0.05, x0 + lw, Lb - 0.1)
            dir_b = [0, 1]
        else:
            lane_b = _rect(x0, W - Lb + 0.1, x0 + lw, W - 0.05)
            dir_b = [0, -1]
        lanes.append((g.add("L", "Lane", lane_b, direction=dir_b), lane_b))
        corner = lane_a.intersection(lane_b)
        g1 = _rect(corner.bounds[0] + 0.05, corner.bounds[1] + 0.05, corner.bounds[2] - 0.05, corner.bounds[3] - 0.05)
        gl = g.u(1.0, 1.5)
        if left:
            g2 = _rect(x0 + 0.05, Lb - 0.6 - gl, x0 + lw - 0.05, Lb - 0.6)
        else:
            g2 = _rect(x0 + 0.05, W - Lb + 0.6, x0 + lw - 0.05, W - Lb + 0.6 + gl)
        goals.append(g.add("G", "Goal", g1))
        goals.append(g.add("G", "Goal", g2))
        goal_polys += [g1, g2]
        start = (g.u(0.8, 1.8), W / 2 + g.u(-0.3, 0.3))
        route = [start, (g1.centroid.x, g1.centroid.y), (g2.centroid.x, g2.centroid.y)]
        lane_axis = [(lane_a, (1.0, 0.0), y0, y0 + lw)]
    else:  # room
        Wr = g.u(*_size(profile, (6.0, 8.0), (8.0, 14.0)))
        Hr = g.u(5.0, 9.0)
        free = _rect(0, 0, Wr, Hr)
        lw = g.u(2.0, 2.6)
        y0 = g.u(0.4, Hr - lw - 0.4)
        straight = _straight_lane(g, 0.4, Wr - 0.4, y0, lw, (1.2, 2.0), 1.0)

    if kind != "l_corridor":   # one straight lane along +x, its goal near the far end
        lane_id, lane, goal_id, gp, start = straight
        lanes.append((lane_id, lane))
        goals.append(goal_id)
        goal_polys.append(gp)
        route = [start, (gp.centroid.x, gp.centroid.y)]
        lane_axis = [(lane, (1.0, 0.0), y0, y0 + lw)]
    for w in _wall_rects(free, WALL_THICKNESS):
        g.add("W", "Wall", w)
    start_disc = Point(start).buffer(radius + 0.4)
    keep_clear = [start_disc, *[p.buffer(0.05) for p in goal_polys]]

    def clear_of(poly: Polygon, extra: Iterable[Polygon] = ()) -> bool:
        return not any(poly.intersects(k) for k in (*keep_clear, *extra))

    # --- pillars ----------------------------------------------------------------------------------------
    first_lane, _, ly0, ly1 = lane_axis[0]
    x_lo, x_hi = first_lane.bounds[0] + 2.5, first_lane.bounds[2] - 2.5
    n_pillars = rng.choice([0, 1, 1, 2, 3] if kind != "room" else [0, 1, 2, 3, 4])
    placed_pillars: list[Polygon] = []
    for _ in range(n_pillars):
        for _try in range(10):
            s = g.u(0.3, 0.6)
            x = g.u(x_lo, max(x_lo, x_hi))
            if kind == "room" and g.chance(0.4):       # free-standing anywhere in the room
                y = g.u(0.3, free.bounds[3] - 0.3 - s)
                p = _rect(x, y, x + s, y + s)
            elif kind != "room" and g.chance(0.7):    # against a corridor wall, intruding into the lane
                depth = g.u(0.1, 0.7)
                if g.chance(0.5):
                    p = _rect(x, -0.05, x + s, max(ly0 + depth, 0.3))
                else:
                    p = _rect(x, min(ly1 - depth, W - 0.3), x + s, W + 0.05)
            else:                                      # in the lane, leaving a gap on one side
                y = g.u(ly0 - s / 2, ly1 - s / 2)
                p = _rect(x, y, x + s, y + s)
            if clear_of(p, placed_pillars) and p.intersection(free).area > 0.01:
                placed_pillars.append(p)
                g.add("P", "Pillar", p)
                break
    # --- interior wall stubs (rooms): from the top or bottom wall toward the lane, ending short of it or
    # intruding up to 0.6 m into it
    if kind == "room":
        for _ in range(rng.choice([0, 0, 1, 2])):
            for _try in range(10):
                x = g.u(x_lo, max(x_lo, x_hi))
                th = g.u(0.1, 0.25)
                if g.chance(0.5):
                    p = _rect(x, -0.05, x + th, ly0 + g.u(-0.6, 0.6))
                else:
                    p = _rect(x, ly1 - g.u(-0.6, 0.6), x + th, free.bounds[3] + 0.05)
                if p.area > 0 and clear_of(p, placed_pillars):
                    placed_pillars.append(p)
                    g.add("W", "Wall", p)
                    break
    # --- functional areas -------------------------------------------------------------------------------
    for _ in range(rng.randint(0, 2)):
        w, h = g.u(0.8, 2.5), g.u(0.5, 1.5)
        x = g.u(x_lo - 1.5, max(x_lo, x_hi))
        y = g.u(ly0 - h + 0.2, ly1 - 0.2)
        fa = _rect(x, y, x + w, y + h).intersection(free)
        if fa.area > 0.2 and isinstance(fa, Polygon):
            g.add("FA", "FunctionalArea", fa, label=rng.choice(["table", "bench", "couch", "shelf"]))

    # --- unknown obstacles (not in the map) --------------------------------------------------------------
    obstacles_local: list[tuple[str, Polygon]] = []
    for i in range(rng.choice([0, 0, 1, 1, 2])):
        for _try in range(10):
            w, h = g.u(0.25, 0.7), g.u(0.25, 0.7)
            x = g.u(x_lo - 1.0, max(x_lo, x_hi) + 1.0)
            y = g.u(ly0 - h / 2, ly1 - h / 2)
            p = _rect(x, y, x + w, y + h)
            if clear_of(p, [*placed_pillars, *(o for _, o in obstacles_local)]) and free.contains(p):
                obstacles_local.append((f"box{i + 1}", p))
                break

    # --- humans -----------------------------------------------------------------------------------------
    humans_local: list[dict[str, Any]] = []
    leg_y = (0.0, free.bounds[3] if kind == "room" else W)   # free space across the first leg
    length = first_lane.bounds[2] - first_lane.bounds[0]
    for i in range(rng.choice([0, 1, 1, 2, 3])):
        hid = f"human{i + 1}"
        mode = rng.choice(["oncoming", "crossing", "standing"])
        hr = round(g.u(0.2, 0.3), 3)
        mid = (ly0 + ly1) / 2
        out_lo, out_hi = leg_y[0] - 0.8, leg_y[1] + 0.8    # beyond the walls: doors humans use
        if mode == "oncoming":      # walks toward the start and leaves through the end wall
            off = g.u(-0.9, 0.9)
            xa = first_lane.bounds[0] + g.u(0.6, 1.0) * length
            xb = first_lane.bounds[0] + g.u(0.0, 0.3) * length
            path = [(xa, mid + off), (xb, mid + off + g.u(-0.3, 0.3)), (-0.8, mid + off)]
            waits = [0.0, g.u(0.0, 5.0) if g.chance(0.3) else 0.0, 0.0]
        elif mode == "crossing":    # comes through a door in one wall and leaves through the other
            x = g.u(x_lo - 1.0, max(x_lo, x_hi) + 1.0)
            a, b = (out_lo, out_hi) if g.chance(0.5) else (out_hi, out_lo)
            path = [(x, a), (x, mid + g.u(-0.5, 0.5)), (x + g.u(-1.0, 1.0), b)]
            waits = [0.0, g.u(0.0, 8.0) if g.chance(0.4) else 0.0, 0.0]
        else:                       # stands in the lane for a while, then leaves through a side door
            x = g.u(x_lo, max(x_lo, x_hi) + 1.0)
            path = [(x, mid + g.u(-0.6, 0.6)), (x + g.u(-0.5, 0.5), out_lo if g.chance(0.5) else out_hi)]
            waits = [g.u(2.0, 20.0) * tscale, 0.0]
        humans_local.append({"id": hid, "mode": mode, "path": path, "waits": waits, "radius": hr,
                             "speed": round(g.u(0.4, 1.2), 3), "start": round(g.u(0.0, 12.0) * tscale, 2),
                             "present_before_start": g.chance(0.7)})

    # --- injected BAs, laser dropouts, priority changes ---------------------------------------------------
    events_local: list[dict[str, Any]] = []
    intentions = paper_priority()
    for i in range(rng.choice([0, 1, 1, 2, 2, 3])):
        eb = rng.choice(["stop", "avoid", "avoid", "no_enter", "no_enter", "drive"])
        intention = rng.choice(intentions)
        if eb == "stop":
            types: tuple[str, ...] = ()
            values: tuple[Any, ...] = ()
        elif eb == "no_enter":
            types, values = (), ()
        elif eb == "avoid":
            types = (TRANSLATIONAL, ROTATIONAL)
            values = (round(g.u(0.05, 0.6), 3), round(g.u(0.2, 1.2), 3))
        else:
            types = (TRANSLATIONAL, ROTATIONAL, DIRECTION)
            ang = g.u(-math.pi, math.pi)
            direction: Any = "toward_destination" if g.chance(0.5) else (math.cos(ang), math.sin(ang))
            values = (round(g.u(0.2, 1.5), 3), round(g.u(0.3, 1.5), 3), direction)
        at = round(g.u(0.0, 25.0) * tscale, 1)
        duration = None if g.chance(0.3) else round(g.u(1.0, 12.0) * tscale, 1)
        robot_frame = g.chance(0.5)
        n = rng.choice([4, 4, 5, 6])
        if robot_frame:      # ahead of (or on) the robot, in its frame
            cx = g.u(-0.3, 3.5) if eb != "stop" else g.u(-0.3, 1.5)
            cy = g.u(-1.0, 1.0)
        else:                # somewhere along the route, map (local) frame
            cx = g.u(x_lo - 1.5, max(x_lo, x_hi) + 1.5)
            cy = g.u(ly0, ly1)
        rx, ry = g.u(0.3, 1.2), g.u(0.3, 1.2)
        rot = g.u(0, math.pi)
        angles = sorted(g.u(0, 2 * math.pi) for _ in range(n)) if n > 4 else \
            [k * math.pi / 2 + math.pi / 4 for k in range(4)]
        pts = [(cx + rx * math.cos(a) * math.cos(rot) - ry * math.sin(a) * math.sin(rot),
                cy + rx * math.cos(a) * math.sin(rot) + ry * math.sin(a) * math.cos(rot)) for a in angles]
        if not Polygon(pts).is_valid or Polygon(pts).area < 0.05:
            continue
        events_local.append({"kind": "add", "id": f"BA_{i + 1}", "EB_type": eb, "types": types,
                             "values": values, "intention": intention, "points": pts, "at": at,
                             "duration": duration, "frame": "robot" if robot_frame else "map",
                             "remove_at_every_loop": g.chance(0.05)})
    if g.chance(0.2):
        events_local.append({"kind": "dropout", "at": round(g.u(1.0, 20.0) * tscale, 1), "duration": round(g.u(0.2, 2.0), 1)})
    priority = intentions if g.chance(0.4) else tuple(rng.sample(intentions, 4))
    if g.chance(0.15):
        events_local.append({"kind": "priority", "at": round(g.u(2.0, 20.0) * tscale, 1),
                             "priority": tuple(rng.sample(intentions, 4))})

    # --- to the map frame ---------------------------------------------------------------------------------
    phi = 0.0 if g.chance(0.4) else g.u(-math.pi, math.pi)
    if g.chance(0.3):
        phi = rng.choice([0.5, 1.0, -0.5]) * math.pi
    frame = _Frame(phi, round(g.u(-30, 30), 3), round(g.u(-30, 30), 3))
    features = []
    for f in g.features:
        props = dict(f["properties"])
        if "direction" in props:
            props["direction"] = list(frame.vector(*props["direction"]))
        poly = frame.polygon(f["local"])
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": "Polygon", "coordinates": [_ring(poly)]}})
    geojson = {"type": "FeatureCollection", "name": f"campaign_{seed}", "features": features}
    heading0 = g.u(-0.6, 0.6) if g.chance(0.8) else g.u(-math.pi, math.pi)
    sx, sy = frame.point(*start)
    robot = RobotSpec(start=(sx, sy, round(frame.heading(heading0), 6)), radius=radius, v_max=v_max,
                      omega_max=omega_max, kinematics="holonomic" if holonomic else "unicycle")
    obstacles = tuple(Obstacle(id=oid, kind=KIND_UNKNOWN, polygon=frame.polygon(p)) for oid, p in obstacles_local)
    humans = tuple(ScriptedHuman(id=h["id"], path=tuple(frame.point(*q) for q in h["path"]), speed=h["speed"],
                                 start=h["start"], radius=h["radius"],
                                 present_before_start=h["present_before_start"], waits=tuple(h["waits"]))
                   for h in humans_local)
    events: list[Event] = []
    for k, e in enumerate(events_local):
        if e["kind"] == "add":
            if e["frame"] == "map":
                pts = [frame.point(*q) for q in e["points"]]
                vals = tuple(frame.vector(*v) if isinstance(v, tuple) else v for v in e["values"])
            else:
                pts, vals = e["points"], e["values"]
            area = {"id": e["id"], "EB_type": e["EB_type"], "EB_parameter_type": list(e["types"]),
                    "EB_parameter_value": [list(v) if isinstance(v, tuple) else v for v in vals],
                    "intention_type": e["intention"],
                    "coordinates_x": [round(p[0], 6) for p in pts], "coordinates_y": [round(p[1], 6) for p in pts],
                    "remove_at_every_loop": e["remove_at_every_loop"]}
            events.append(AddBehaviorArea(e["at"], k, area, e["duration"], e["frame"]))
        elif e["kind"] == "dropout":
            events.append(LaserDropout(e["at"], k, e["duration"]))
        else:
            events.append(SetPriority(e["at"], k, e["priority"]))
    events.sort(key=lambda ev: (ev.at, ev.index))

    # duration: the route at a slow 0.25 m/s, plus the latest human / event activity, plus a margin
    route_len = sum(math.dist(a, b) for a, b in itertools.pairwise(route))
    last_activity = max([0.0, *(h.end_time for h in humans), *(ev.at + (getattr(ev, "duration", 0.0) or 0.0)
                                                                for ev in events)])
    duration = min(route_len / 0.25 + 15.0 * tscale + 0.5 * last_activity, 90.0 if profile == "full" else 35.0)
    duration = round(max(duration, 25.0 * tscale), 1)
    laser = LaserConfig(range_max=8.0, noise_std=rng.choice([0.0, 0.0, 0.003, 0.01]), seed=seed % (2 ** 31))
    name = f"campaign case {seed}" + (f" (run {index})" if index is not None else "")
    scn = Scenario(name=name, path=Path(f"campaign_{seed}.yaml"), map=Path(f"campaign_{seed}.geojson"),
                   behaviors=(behaviors_path(),), priority=tuple(priority), robot=robot, goals=tuple(goals),
                   duration=duration, dt=DT, events=tuple(events), humans=humans, obstacles=obstacles,
                   laser=laser, description=f"generated by kgcop.tools.campaign, kind {kind}")
    info = {"kind": kind, "rotation_deg": round(math.degrees(phi), 1), "kinematics": robot.kinematics,
            "radius": radius, "limits": [v_max, omega_max], "priority": list(priority),
            "pillars": g.counts["P"], "functional_areas": g.counts["FA"], "obstacles": len(obstacles),
            "humans": [h["mode"] for h in humans_local],
            "injected": [f"{e['EB_type']}/{e['intention']}/{e['frame']}" for e in events_local if e["kind"] == "add"],
            "laser_dropouts": sum(1 for e in events_local if e["kind"] == "dropout"),
            "duration": duration}
    return Case(seed=seed, index=index, kind=kind, geojson=geojson, scenario=scn, info=info)


# ------------------------------------------------------------------------------------------------ the driver
_CACHE: dict[str, Any] = {}


def _application_graph(case: Case) -> Any:
    """Ontology + control knowledge + Table 1 + the case's map, closed under inference, built in memory.

    The bundled parts and the behaviors file are read once per process; the map goes through the same
    GeoJSON -> JSON-LD -> RDF translation and checks as a ``.geojson`` file given to ``kgcop simulate``.
    """
    from kgcop.knowledge import io
    from kgcop.knowledge.graph import expand, load_parts, merge
    from kgcop.knowledge.vocab import APP

    if "parts" not in _CACHE:
        _CACHE["parts"] = load_parts([behaviors_path()])
    name = f"campaign_{case.seed}.geojson"
    g = io._parse_jsonld(io._geojson_to_jsonld(case.geojson, name), name, str(APP))
    io._check_graph(g, name)
    graph = merge([*_CACHE["parts"], (name, g)])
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
    """Why the robot stands at the end of a run, from the loop's own diagnostics of its last tick."""
    last = result.records[-1]
    if last.fallback:
        return f"safe stop: {last.fallback}"
    fids = set(last.function_ids)
    rel = list(last.relevant_bas)
    bm = result.behavior_map
    spec = bm.knowledge.control
    bas = {b.id: b for b in bm.bas}
    if "Standstill" in fids:
        stop = [b for b in rel if b in bas and bas[b].EB_type in spec.stop_types]
        return f"stop area {', '.join(stop) or '?'}"
    if "MaximizeTranslationalSpeed" not in fids and "AlignDirection" not in fids:
        return (f"no drive area: the robot is not on a lane to its destination {last.destination}"
                if last.destination else "no destination")
    here = Point(last.x, last.y).buffer(result.scenario.robot.radius + BLOCKING_DISTANCE)
    against = [b for b in rel if b in bas and bas[b].EB_type in spec.keep_out_types
               and bas[b].polygon.intersects(here)]
    if against:
        kinds = sorted({_ba_source(bas[b]) for b in against})
        return f"against no-enter areas ({', '.join(kinds)}): {', '.join(against[:4])}"
    avoid = [b for b in rel if b in bas and "AvoidArea" in _functions(spec, bas[b].EB_type)]
    if avoid:
        kinds = sorted({_ba_source(bas[b]) for b in avoid})
        return f"stalled at avoid areas ({', '.join(kinds)}): {', '.join(avoid[:4])} (local minimum)"
    return "stalled with a drive area and nothing in the way (local minimum)"


#: a no-enter area closer than this (m) to the standing robot's footprint is what it stands against
BLOCKING_DISTANCE = 0.15
#: what the BAs of Table 1's SBs stand for, in standstill reasons
_SOURCES = {"SB_3": "wall", "SB_4": "pillar", "SB_5": "functional area", "SB_6": "pillar", "SB_7": "functional area",
            "SB_8": "lane border", "SB_9": "wall", "SB_10": "pillar", "SB_11": "human", "SB_12": "human",
            "SB_13": "unknown laser points"}


def _functions(spec: Any, eb_type: str) -> set[str]:
    c = spec.controls.get(eb_type)
    return set() if c is None else {f.function_id for f in (*c.objectives, *c.constraints)}


def _ba_source(ba: Any) -> str:
    sb = ba.semantic_behavior
    return _SOURCES.get(sb, "injected" if sb is None else str(sb))


def path_exists(result: Any) -> bool:
    """Whether the robot's disc could have reached every goal of the run at all, ignoring people, injected
    BAs and the MPC: a path for its centre from the start to a pose with the disc inside each goal, that
    keeps the footprint on a lane (the drive area of SB2 exists only there) and out of every no-enter area
    that does not move — walls, pillars, the no-enter BAs of non-continuous SBs and the unknown obstacles
    grown by SB13's buffer. A standstill without such a path is a blocked world, one with it a robot that
    got stuck (a local minimum of the short-horizon MPC, or people and injected areas in the way)."""
    from kgcop.sim.runner import map_obstacles

    scn, bm = result.scenario, result.behavior_map
    r = scn.robot.radius
    lanes = [sa.geometry for sa in bm.store.static if any(c.endswith("#Lane") for c in sa.classes)]
    if not lanes or not scn.goals:
        return False
    keep_out = bm.knowledge.control.keep_out_types
    blocked = [ba.polygon for ba in bm.bas if ba.EB_type in keep_out and ba.semantic_behavior is not None
               and not bm.is_continuous(ba.semantic_behavior)]
    blocked += [o.polygon for o in map_obstacles(bm)]
    blocked += [o.polygon.buffer(0.1, quad_segs=4) for o in scn.obstacles]
    space = shapely.union_all(lanes).buffer(r - 1e-3, quad_segs=4)
    if blocked:
        space = space.difference(shapely.union_all(blocked).buffer(r, quad_segs=4))
    start = Point(scn.robot.start[0], scn.robot.start[1])
    parts = [g for g in getattr(space, "geoms", [space]) if g.distance(start) < 1e-6]
    if not parts:
        return False
    component = parts[0]
    return all(component.intersects(bm.store.get(g).geometry.buffer(-r)) for g in scn.goals)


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
                    "path_exists": path_exists(result)})
        if keep:
            rec["_result"] = result
    except Exception as exc:  # noqa: BLE001 - a crash is a failing run, reported with its traceback
        rec.update({"outcome": "error", "reason": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc(limit=8), "collisions": 0, "no_enter_entries": 0,
                    "out_of_limit_commands": 0, "fallbacks": {}, "ticks": 0})
    rec["wall_time"] = time.perf_counter() - t0
    rec["failed"] = is_failure(rec)
    return rec


def is_failure(rec: dict[str, Any]) -> bool:
    """A run fails on a collision, a no-enter entry, an out-of-limit command, an oscillation, an error, or
    a standstill in the stop area of its destination that did not count as reaching it (the monitors and
    the goal test disagree). Any other standstill with a reason, and a run still making progress when it
    ended, are not failures."""
    stuck_in_goal = rec.get("outcome") == "standstill" and rec.get("reason", "").startswith("stop area SB_1/")
    return bool(rec.get("collisions") or rec.get("no_enter_entries") or rec.get("out_of_limit_commands")
                or rec.get("outcome") in ("oscillation", "error") or stuck_in_goal)


def _work(args: tuple[int, int | None, str, str, bool]) -> dict[str, Any]:
    seed, index, profile, solver, wall_clock = args
    case = generate_case(seed, index, profile)
    return run_case(case, solver=solver, wall_clock=wall_clock)


def _init_worker() -> None:
    # one BLAS / OpenMP thread per worker process: the workers already use every core
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def run_campaign(runs: int, seed: int, *, workers: int | None = None, profile: str = "full",
                 solver: str = "ipopt", progress: Callable[[int, int, dict[str, Any]], None] | None = None,
                 seeds: Sequence[int] | None = None, wall_clock: bool = True) -> dict[str, Any]:
    """Run ``runs`` cases of campaign ``seed`` on ``workers`` processes (default: the CPU count, at most
    ``runs``) and return the summary (:func:`summarize`). ``seeds`` runs exactly these case seeds instead
    (reproducing failing runs). ``progress(done, total, record)`` is called after each run.
    ``wall_clock=False`` runs every case without the per-tick deadline and the solver's time limit, so that
    the totals do not depend on the machine's load (for comparing two versions)."""
    jobs: list[tuple[int, int | None, str, str, bool]]
    if seeds is not None:
        jobs = [(int(s), None, profile, solver, wall_clock) for s in seeds]
    else:
        jobs = [(case_seed(seed, i), i, profile, solver, wall_clock) for i in range(runs)]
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
    for r in records:
        for c, k in r.get("fallbacks", {}).items():
            fallbacks[c] += k
            fallback_runs[c] += 1
        outcomes[r["outcome"]] += 1
        if r["outcome"] == "standstill":
            reasons[_reason_class(r["reason"])] += 1
            stuck["with_path" if r.get("path_exists") else "without_path"] += 1
        kc = by_kind.setdefault(r["kind"], Counter())
        kc["runs"] += 1
        kc[r["outcome"]] += 1
        kc["failed"] += int(r["failed"])
    medians = [r["tick_ms_median"] for r in records if r.get("tick_ms_median") is not None]
    p95s = [r["tick_ms_p95"] for r in records if r.get("tick_ms_p95") is not None]
    failing = [_failure_record(r) for r in records if r["failed"]]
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
        "ticks": sum(int(r.get("ticks", 0)) for r in records),
        "sim_time_s": round(sum(float(r.get("sim_time", 0.0)) for r in records), 1),
        "tick_time_ms": {"median_of_run_medians": float(np.median(medians)) if medians else None,
                         "max_of_run_p95": float(np.max(p95s)) if p95s else None},
        "wall_time_s": round(wall_time, 1),
        "workers": workers,
        "failing_runs": failing,
        #: every run with its case seed, so that any of them can be rerun or exported with --case SEED
        "run_list": [{"index": r["index"], "seed": r["seed"], "kind": r["kind"], "outcome": r["outcome"],
                      "reason": r.get("reason", "")} for r in records],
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
            ("goals reached", s["goals_reached"]), ("standstills", s["standstills"]),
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
    lines += ["", "  by map kind     runs   goal  standstill  failed"]
    for k, c in s["by_kind"].items():
        lines.append(f"    {k:<12}{c.get('runs', 0):>6}{c.get('goal', 0):>7}{c.get('standstill', 0):>12}"
                     f"{c.get('failed', 0):>8}")
    tt = s["tick_time_ms"]
    if tt["median_of_run_medians"] is not None:
        lines += ["", (f"  tick time: median {tt['median_of_run_medians']:.1f} ms, worst run p95 "
                       f"{tt['max_of_run_p95']:.1f} ms;  {s['ticks']} ticks, {s['sim_time_s']:.0f} s simulated, "
                       f"wall time {s['wall_time_s']:.0f} s on {s['workers']} worker(s)")]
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
    ``maps/campaign_SEED.geojson`` and ``behaviors/paper_table1.ttl`` below it; returns the YAML.
    (The simulate path has no early stop and reports through ``summary.json`` / ``trajectory.png``.)"""
    import shutil

    import yaml

    folder = Path(folder)
    for sub in ("maps", "behaviors"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    (folder / "maps" / f"campaign_{case.seed}.geojson").write_text(json.dumps(case.geojson, indent=1) + "\n")
    shutil.copyfile(behaviors_path(), folder / "behaviors" / behaviors_path().name)
    scn = case.scenario
    r = scn.robot
    doc: dict[str, Any] = {
        "name": scn.name, "description": scn.description,
        "map": f"maps/campaign_{case.seed}.geojson", "behaviors": [f"behaviors/{behaviors_path().name}"],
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
    p.write_text(f"# kgcop campaign case {case.seed} ({case.kind}); generator version {GENERATOR_VERSION}\n"
                 + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120))
    return p
