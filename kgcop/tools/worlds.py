"""Worlds of the campaign generator, version 2 (:func:`kgcop.tools.campaign.generate_case`).

A case is built in a local frame — the robot starts on a lane that runs along +x — from
``random.Random(seed)`` and nothing else, then mirrored (sometimes), rotated and shifted into the map
frame. The layouts (:data:`KINDS`, drawn with the weights of :data:`KIND_WEIGHTS`):

* ``corridor``, ``l_corridor``, ``room`` — version 1's worlds: a straight corridor, an L (two lanes, a
  goal at the corner and one at the end), a room with a lane through it and wall stubs;
* ``t_junction`` — a corridor with a side corridor; three variants: *into the branch* (start on the
  through lane, goal on the branch lane), *from the stem* (start on the stem, goal on one arm of the
  through lane) and *straight on* (the through corridor split into a west and an east lane that meet at
  the junction; start on the west lane, goal on the east lane);
* ``crossing`` — two corridors crossing; start on the west arm, goal on the crossing lane (or, with the
  through corridor split, on the east lane);
* ``doorway`` — a corridor or two rooms with a partition wall across the lane and a door gap in it (a
  ``Door`` SA), sometimes a pillar in the lane before the door; most doors leave room for the footprint,
  some are snug, a few are narrower than it;
* ``pallet_lane`` — a corridor whose lane has 1–3 pallets or bins standing in it (``Pillar`` SAs with a
  label ``pallet`` / ``bin``: physical bodies, which Table 1's SB4/6/10 and the user set treat), with
  ≥ 1.2 m free beside some, less beside others, and (rarely) less than the footprint on both sides;
* ``one_way_pair`` — a wide corridor with two one-way lanes side by side in opposite directions; goals
  ahead on the start lane, on the other lane (a U-turn through the lane change) or both in turn.

In the junction kinds the lanes *overlap* at the junction (the branch lane reaches into the through
lane) or only *touch* (it ends at the through lane's edge). A lane with a ``direction`` is one-way; one
without is two-way (the route's lanes are one-way along the route or two-way; other lanes may point any
way). Every kind also gets, by chance: pillars against a wall intruding into the lane, in the lane, or on
**both sides** at one place (a narrowing), pallets or bins, functional areas, unknown obstacles, people,
injected BAs, laser dropouts, priority changes, and a random robot.

**SB sets.** Most worlds use the 13 SBs of Table 1 (with a random priority order, as in version 1); some
(:data:`USER_SHARE`) use ``campaign_user.ttl``, a minimal set as a new user writes it (stop at the goal,
drive on the lane toward the goal, slow near pallets, no-enter pallets and walls, no stay-in-lane), in one
of two priority orders: Safety above Progress or Progress above Safety. Those worlds have no people and
no unknown obstacles (the set has no SB for them).
"""
from __future__ import annotations

import itertools
import math
import random
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import Point, Polygon, box

from kgcop.resources import data_dir
from kgcop.sim.laser import LaserConfig
from kgcop.sim.scenario import AddBehaviorArea, Event, LaserDropout, RobotSpec, Scenario, SetPriority
from kgcop.sim.world import KIND_UNKNOWN, Obstacle, ScriptedHuman

KINDS = ("corridor", "l_corridor", "room", "t_junction", "crossing", "doorway", "pallet_lane", "one_way_pair")
#: relative weights of the kinds (the same order as :data:`KINDS`)
KIND_WEIGHTS = (9, 8, 9, 18, 12, 16, 18, 10)
#: share of the worlds that use the minimal user SB set instead of Table 1
USER_SHARE = 0.3
SB_SETS = ("table1", "user")
USER_PRIORITIES = {
    "safety_first": ("NoDamage", "CompleteTask", "Safety", "Progress"),
    "progress_first": ("NoDamage", "CompleteTask", "Progress", "Safety"),
}
WALL_THICKNESS = 0.2
DT = 0.1
TRANSLATIONAL = "translational speed limit"
ROTATIONAL = "rotational speed limit"
DIRECTION = "direction array"
#: free width beside a pallet that counts as "room beside it" (m)
WIDE_GAP = 1.2


def user_behaviors_path() -> Path:
    """The minimal user-style SB set (bundled)."""
    return data_dir() / "behaviors" / "campaign_user.ttl"


def table1_path() -> Path:
    return data_dir() / "behaviors" / "paper_table1.ttl"


def _rect(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    return box(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))


# ------------------------------------------------------------------------------------------------ frames
class Frame:
    """Local construction frame -> map frame: a mirror (y -> -y) if ``mirror``, a rotation by ``phi``
    about the origin, then a shift."""

    def __init__(self, phi: float, dx: float, dy: float, mirror: bool = False):
        self.phi, self.dx, self.dy, self.m = phi, dx, dy, -1.0 if mirror else 1.0
        self.c, self.s = math.cos(phi), math.sin(phi)

    def point(self, x: float, y: float) -> tuple[float, float]:
        y = self.m * y
        return (round(self.c * x - self.s * y + self.dx, 6), round(self.s * x + self.c * y + self.dy, 6))

    def vector(self, x: float, y: float) -> tuple[float, float]:
        y = self.m * y
        return (round(self.c * x - self.s * y, 9), round(self.s * x + self.c * y, 9))

    def polygon(self, poly: Polygon) -> Polygon:
        ring = [self.point(x, y) for x, y in list(poly.exterior.coords)[:-1]]
        return Polygon(ring if self.m > 0 else ring[::-1])

    def heading(self, theta: float) -> float:
        theta = self.m * theta
        return math.atan2(math.sin(theta + self.phi), math.cos(theta + self.phi))


@dataclass
class Leg:
    """A straight stretch of corridor in the local frame: along-axis coordinate ``s`` on ``axis`` ("x" or
    "y"), across coordinate ``t``; the free space spans ``t0..t1`` (walls beyond unless ``open``), the lane
    ``lt0..lt1``; clutter may stand at ``lo..hi`` along it; ``sign`` is the way the route travels."""

    axis: str
    sign: int
    t0: float
    t1: float
    lt0: float
    lt1: float
    lo: float
    hi: float
    open: bool = False       # no walls at t0 / t1 (a room)

    def pt(self, s: float, t: float) -> tuple[float, float]:
        return (s, t) if self.axis == "x" else (t, s)

    def rect(self, s0: float, s1: float, t0: float, t1: float) -> Polygon:
        a, b = self.pt(s0, t0), self.pt(s1, t1)
        return _rect(a[0], a[1], b[0], b[1])

    @property
    def width(self) -> float:
        return self.t1 - self.t0


@dataclass
class Layout:
    free: Polygon
    legs: list[Leg]
    start: tuple[float, float]
    goal_polys: list[Polygon]
    route: list[tuple[float, float]]
    heading: float = 0.0
    keep_clear: list[Polygon] = field(default_factory=list)   # junctions, doors: no clutter there
    extra: dict[str, Any] = field(default_factory=dict)       # variant, lane contact, door, pallets ...


def _wall_rects(free: Polygon, t: float) -> list[Polygon]:
    from kgcop.tools.campaign import _wall_rects as walls
    return walls(free, t)


# ------------------------------------------------------------------------------------------------ builder
class Gen:
    """The generator's state for one case: its random stream, the features (local frame) and counts."""

    def __init__(self, seed: int, profile: str):
        self.rng = random.Random(seed)
        self.seed = seed
        self.profile = profile
        self.full = profile == "full"
        self.features: list[dict[str, Any]] = []
        self.counts: Counter[str] = Counter()
        self.bodies: list[Polygon] = []           # walls, pillars, pallets (local frame)

    def u(self, a: float, b: float) -> float:
        return self.rng.uniform(a, b)

    def chance(self, p: float) -> bool:
        return self.rng.random() < p

    def size(self, quick: tuple[float, float], full: tuple[float, float]) -> float:
        return self.u(*(full if self.full else quick))

    def add(self, prefix: str, sa_type: str, poly: Polygon, **props: Any) -> str:
        self.counts[prefix] += 1
        fid = f"{prefix}{self.counts[prefix]}"
        self.features.append({"type": "Feature", "properties": {"id": fid, "SA_type": sa_type, **props},
                              "local": poly})
        if sa_type in ("Wall", "Pillar"):
            self.bodies.append(poly)
        return fid

    def lane(self, poly: Polygon, direction: tuple[float, float] | None) -> str:
        props = {} if direction is None else {"direction": [float(direction[0]), float(direction[1])]}
        return self.add("L", "Lane", poly, **props)

    def one_way(self, p: float = 0.6) -> bool:
        return self.chance(p)

    def route_dir(self, d: tuple[float, float], p: float = 0.6) -> tuple[float, float] | None:
        """A route lane's direction: one-way along the route (``d``) with probability ``p``, else two-way."""
        return d if self.one_way(p) else None

    def other_dir(self, axis_dirs: tuple[tuple[float, float], tuple[float, float]]) -> tuple[float, float] | None:
        """A lane off the route: two-way, or one-way either way."""
        k = self.rng.randrange(3)
        return None if k == 0 else axis_dirs[k - 1]


def _goal_on(g: Gen, leg: Leg, s_end: float, sign: int) -> Polygon:
    """A goal spanning ``leg``'s lane, ending 0.5-0.8 m before ``s_end`` (seen in the travel direction
    ``sign``), 1.0-1.5 m long."""
    gl = g.u(1.0, 1.5)
    back = g.u(0.5, 0.8)
    a = s_end - sign * back
    b = a - sign * gl
    return leg.rect(min(a, b), max(a, b), leg.lt0 + 0.05, leg.lt1 - 0.05)


def _lane_band(g: Gen, width: float, lo: float = 2.0, hi: float = 2.8, margin: float = 0.05) -> tuple[float, float]:
    """A lane across a corridor of ``width``: (t0, t1) centred, as wide as the corridor allows."""
    lw = min(width - 2 * margin, g.u(lo, hi))
    m = (width - lw) / 2
    return m, m + lw


# --- the layouts ---------------------------------------------------------------------------------------------
def _corridor(g: Gen) -> Layout:
    L = g.size((5.0, 7.5), (9.0, 16.0))
    W = g.u(2.4, 3.6)
    lw = min(W - 0.1, g.u(2.0, 2.6))
    y0 = g.u(0.05, W - lw - 0.05) if W - lw > 0.1 else (W - lw) / 2
    lane = _rect(0.1, y0, L - 0.1, y0 + lw)
    g.lane(lane, g.route_dir((1.0, 0.0)))
    leg = Leg("x", 1, 0.0, W, y0, y0 + lw, 2.5, L - 2.5)
    gp = _goal_on(g, leg, L - 0.1, 1)
    start = (g.u(0.8, 1.8), y0 + lw / 2 + g.u(-0.3, 0.3) * max(0.0, (lw / 2 - 0.45) / 0.3))
    return Layout(_rect(0, 0, L, W), [leg], start, [gp], [start, _c(gp)])


def _l_corridor(g: Gen) -> Layout:
    La = g.size((5.0, 6.5), (7.0, 12.0))
    Lb = g.size((4.5, 6.0), (6.0, 10.0))
    W = g.u(2.6, 3.4)
    free = Polygon(shapely.union(_rect(0, 0, La, W), _rect(La - W, 0, La, Lb)).normalize().exterior.coords)
    free = shapely.simplify(free, 0.0)
    lw = min(W - 0.1, g.u(2.2, 2.6))
    y0 = (W - lw) / 2
    x0 = La - W + (W - lw) / 2
    lane_a = _rect(0.1, y0, La - 0.05, y0 + lw)
    lane_b = _rect(x0, 0.05, x0 + lw, Lb - 0.1)
    g.lane(lane_a, g.route_dir((1.0, 0.0)))
    g.lane(lane_b, g.route_dir((0.0, 1.0)))
    corner = lane_a.intersection(lane_b)
    b = corner.bounds
    g1 = _rect(b[0] + 0.05, b[1] + 0.05, b[2] - 0.05, b[3] - 0.05)
    leg_b = Leg("y", 1, La - W, La, x0, x0 + lw, W + 1.0, Lb - 2.5)
    g2 = _goal_on(g, leg_b, Lb - 0.1, 1)
    start = (g.u(0.8, 1.8), W / 2 + g.u(-0.3, 0.3))
    leg_a = Leg("x", 1, 0.0, W, y0, y0 + lw, 2.5, La - W - 0.3)
    return Layout(free, [leg_a, leg_b], start, [g1, g2], [start, _c(g1), _c(g2)], extra={"corner": True})


def _room(g: Gen) -> Layout:
    Wr = g.size((6.0, 8.0), (8.0, 14.0))
    Hr = g.u(5.0, 9.0)
    lw = g.u(2.0, 2.6)
    y0 = g.u(0.4, Hr - lw - 0.4)
    lane = _rect(0.4, y0, Wr - 0.4, y0 + lw)
    g.lane(lane, g.route_dir((1.0, 0.0)))
    leg = Leg("x", 1, 0.0, Hr, y0, y0 + lw, 2.5, Wr - 2.5, open=True)
    gp = _goal_on(g, leg, Wr - 0.4, 1)
    start = (g.u(1.2, 2.0), y0 + lw / 2 + g.u(-0.3, 0.3))
    lay = Layout(_rect(0, 0, Wr, Hr), [leg], start, [gp], [start, _c(gp)])
    lay.extra["room"] = (Wr, Hr)
    return lay


def _contact(g: Gen) -> str:
    return "overlap" if g.chance(0.65) else "touch"


def _t_junction(g: Gen) -> Layout:
    variant = g.rng.choice(["into_branch", "into_branch", "from_stem", "straight_on"])
    contact = _contact(g)
    W = g.u(2.5, 3.6)            # through corridor
    Wb = g.u(2.4, 3.4)           # side corridor
    m0, m1 = _lane_band(g, W)
    n0, n1 = _lane_band(g, Wb)
    if variant == "from_stem":
        # the stem runs along +x and meets a through corridor (along y) at x = Ls
        Ls = g.size((4.0, 6.0), (5.0, 10.0))
        down = g.size((2.5, 4.0), (3.0, 6.0))        # the arm away from the goal
        up = g.size((4.0, 5.5), (5.0, 9.0))          # the goal's arm
        free = _union(_rect(0, 0, Ls + 0.01, Wb), _rect(Ls, -down, Ls + W, Wb + up))
        stem = _rect(0.1, n0, Ls + (m1 if contact == "overlap" else m0), n1)
        through = _rect(Ls + m0, -down + 0.1, Ls + m1, Wb + up - 0.1)
        g.lane(stem, g.route_dir((1.0, 0.0)))
        g.lane(through, g.route_dir((0.0, 1.0)))
        leg0 = Leg("x", 1, 0.0, Wb, n0, n1, 2.5, Ls - 0.6)
        leg1 = Leg("y", 1, Ls, Ls + W, Ls + m0, Ls + m1, Wb + 0.8, Wb + up - 2.5)
        gp = _goal_on(g, leg1, Wb + up - 0.1, 1)
        start = (g.u(0.8, 1.8), (n0 + n1) / 2 + g.u(-0.25, 0.25))
        junction = _rect(Ls, 0, Ls + W, Wb)
        route = [start, (Ls + W / 2, Wb / 2), _c(gp)]
    else:
        xj = g.size((3.5, 5.0), (4.5, 9.0))          # where the side corridor leaves
        east = g.size((2.5, 4.0), (3.0, 7.0)) if variant == "into_branch" else g.size((4.0, 5.0), (5.0, 9.0))
        L = xj + Wb + east
        Lb = g.size((4.0, 5.5), (5.0, 9.0)) if variant == "into_branch" else g.size((2.5, 4.0), (3.0, 6.0))
        free = _union(_rect(0, 0, L, W), _rect(xj, W - 0.01, xj + Wb, W + Lb))
        junction = _rect(xj, 0, xj + Wb, W)
        branch = _rect(xj + n0, m0 if contact == "overlap" else m1, xj + n1, W + Lb - 0.1)
        leg0 = Leg("x", 1, 0.0, W, m0, m1, 2.5, xj - 0.6)
        start = (g.u(0.8, 1.8), (m0 + m1) / 2 + g.u(-0.25, 0.25))
        if variant == "into_branch":
            g.lane(_rect(0.1, m0, L - 0.1, m1), g.route_dir((1.0, 0.0)))
            g.lane(branch, g.route_dir((0.0, 1.0)))
            leg1 = Leg("y", 1, xj, xj + Wb, xj + n0, xj + n1, W + 0.8, W + Lb - 2.5)
            gp = _goal_on(g, leg1, W + Lb - 0.1, 1)
            route = [start, (xj + Wb / 2, W / 2), _c(gp)]
        else:   # straight on: west and east lanes meet at the junction
            if contact == "overlap":
                west, east_lane = _rect(0.1, m0, xj + Wb, m1), _rect(xj, m0, L - 0.1, m1)
            else:
                xm = xj + Wb / 2
                west, east_lane = _rect(0.1, m0, xm, m1), _rect(xm, m0, L - 0.1, m1)
            g.lane(west, g.route_dir((1.0, 0.0)))
            g.lane(east_lane, g.route_dir((1.0, 0.0)))
            g.lane(branch, g.other_dir(((0.0, 1.0), (0.0, -1.0))))
            leg1 = Leg("x", 1, 0.0, W, m0, m1, xj + Wb + 0.8, L - 2.5)
            gp = _goal_on(g, leg1, L - 0.1, 1)
            route = [start, _c(gp)]
    lay = Layout(free, [leg0, leg1], start, [gp], route, keep_clear=[junction.buffer(0.3)])
    lay.extra.update({"variant": variant, "contact": contact})
    return lay


def _crossing(g: Gen) -> Layout:
    contact = _contact(g)
    split = g.chance(0.3)
    W = g.u(2.5, 3.6)
    Wv = g.u(2.5, 3.6)
    m0, m1 = _lane_band(g, W)
    n0, n1 = _lane_band(g, Wv)
    xc = g.size((3.5, 5.0), (4.5, 9.0))
    east = g.size((2.5, 4.0), (3.0, 7.0)) if not split else g.size((4.0, 5.0), (5.0, 9.0))
    L = xc + Wv + east
    up = g.size((4.0, 5.5), (5.0, 9.0)) if not split else g.size((2.5, 4.0), (3.0, 6.0))
    down = g.size((2.5, 4.0), (3.0, 6.0))
    free = _union(_rect(0, 0, L, W), _rect(xc, -down, xc + Wv, W + up))
    junction = _rect(xc, 0, xc + Wv, W)
    start = (g.u(0.8, 1.8), (m0 + m1) / 2 + g.u(-0.25, 0.25))
    leg0 = Leg("x", 1, 0.0, W, m0, m1, 2.5, xc - 0.6)
    if contact == "overlap":
        vert = _rect(xc + n0, -down + 0.1, xc + n1, W + up - 0.1)
    else:   # the crossing lane stops at the through lane's edges: two arms
        vert = None
    if not split:
        g.lane(_rect(0.1, m0, L - 0.1, m1), g.route_dir((1.0, 0.0)))
        if vert is not None:
            g.lane(vert, g.route_dir((0.0, 1.0)))
        else:
            g.lane(_rect(xc + n0, -down + 0.1, xc + n1, m0), g.other_dir(((0.0, 1.0), (0.0, -1.0))))
            g.lane(_rect(xc + n0, m1, xc + n1, W + up - 0.1), g.route_dir((0.0, 1.0)))
        leg1 = Leg("y", 1, xc, xc + Wv, xc + n0, xc + n1, W + 0.8, W + up - 2.5)
        gp = _goal_on(g, leg1, W + up - 0.1, 1)
        route = [start, (xc + Wv / 2, W / 2), _c(gp)]
    else:
        if contact == "overlap":
            west, east_lane = _rect(0.1, m0, xc + Wv, m1), _rect(xc, m0, L - 0.1, m1)
        else:
            xm = xc + Wv / 2
            west, east_lane = _rect(0.1, m0, xm, m1), _rect(xm, m0, L - 0.1, m1)
        g.lane(west, g.route_dir((1.0, 0.0)))
        g.lane(east_lane, g.route_dir((1.0, 0.0)))
        g.lane(_rect(xc + n0, -down + 0.1, xc + n1, W + up - 0.1), g.other_dir(((0.0, 1.0), (0.0, -1.0))))
        leg1 = Leg("x", 1, 0.0, W, m0, m1, xc + Wv + 0.8, L - 2.5)
        gp = _goal_on(g, leg1, L - 0.1, 1)
        route = [start, _c(gp)]
    lay = Layout(free, [leg0, leg1], start, [gp], route, keep_clear=[junction.buffer(0.3)])
    lay.extra.update({"variant": "straight_on" if split else "turn", "contact": contact})
    return lay


def _doorway(g: Gen, radius: float) -> Layout:
    rooms = g.chance(0.35)
    L = g.size((6.0, 8.0), (9.0, 15.0))
    if rooms:
        W = g.u(4.5, 8.0)
        lw = g.u(2.0, 2.6)
        y0 = g.u(0.4, W - lw - 0.4)
        y1 = y0 + lw
    else:
        W = g.u(2.4, 3.6)
        y0, y1 = _lane_band(g, W, 2.2, 3.4)
    lane = _rect(0.1 if not rooms else 0.4, y0, L - (0.1 if not rooms else 0.4), y1)
    g.lane(lane, g.route_dir((1.0, 0.0)))
    xd = g.u(0.45, 0.6) * L
    t = g.u(0.1, 0.25)
    k = g.rng.random()
    if k < 0.05:
        fit = "too_narrow"
        dw = 2 * radius - g.u(0.02, 0.12)
    elif k < 0.35:
        fit = "snug"
        dw = 2 * radius + g.u(0.08, 0.35)
    else:
        fit = "wide"
        dw = 2 * radius + g.u(0.35, 1.2)
    dw = round(min(dw, y1 - y0 - 0.1), 3)
    mid = (y0 + y1) / 2
    yd = min(max(mid - dw / 2 + g.u(-0.5, 0.5) * max(0.0, (y1 - y0 - dw) / 2 - 0.05), y0 + 0.05), y1 - 0.05 - dw)
    g.add("DW", "Wall", _rect(xd, -0.05, xd + t, yd))
    g.add("DW", "Wall", _rect(xd, yd + dw, xd + t, W + 0.05))
    door = _rect(xd, yd, xd + t, yd + dw)
    g.add("D", "Door", door, label="door")
    leg0 = Leg("x", 1, 0.0, W, y0, y1, 2.5, xd - 0.8, open=rooms)
    leg1 = Leg("x", 1, 0.0, W, y0, y1, xd + t + 1.5, L - 2.5, open=rooms)
    gp = _goal_on(g, leg1, lane.bounds[2], 1)
    start = (g.u(0.8, 1.8) + (0.4 if rooms else 0.0), mid + g.u(-0.25, 0.25))
    keep = [door.buffer(0.6)]
    pillar = None
    if g.chance(0.5) and xd - 3.2 > start[0] + radius + 1.0:
        # a pillar in the lane 1.5-3 m before the door, on one side: the robot swerves, then lines up
        s = g.u(0.3, 0.6)
        x = xd - g.u(1.5, 3.0) - s
        side_low = g.chance(0.5)
        gap = g.u(2 * radius + 0.25, 2 * radius + 0.8)
        if side_low:      # the pillar on the low side, the way past it above
            py1 = min(y1 - gap, y1 - 0.1)
            p = _rect(x, max(py1 - s, y0 - 0.05), x + s, py1)
        else:
            py0 = max(y0 + gap, y0 + 0.1)
            p = _rect(x, py0, x + s, min(py0 + s, y1 + 0.05))
        if p.area > 0.02 and not p.intersects(Point(start).buffer(radius + 0.4)):
            pillar = g.add("P", "Pillar", p)
    lay = Layout(_rect(0, 0, L, W), [leg0, leg1], start, [gp], [start, (xd + t / 2, yd + dw / 2), _c(gp)],
                 keep_clear=keep)
    if rooms:
        lay.extra["room"] = (L, W)
    lay.extra.update({"variant": "rooms" if rooms else "corridor", "door_width": dw,
                      "door_clearance": round(dw - 2 * radius, 3), "door_fit": fit,
                      "pillar_before_door": pillar is not None})
    return lay


def _pallet_shape(g: Gen) -> tuple[str, float, float]:
    """(label, along size, across size) of a pallet or bin."""
    if g.chance(0.7):
        a, b = g.rng.choice([(1.2, 0.8), (0.8, 0.6), (1.2, 1.0)])
        return ("pallet", a, b) if g.chance(0.5) else ("pallet", b, a)
    s = g.u(0.4, 0.7)
    return "bin", s, s


def _place_pallet(g: Gen, leg: Leg, s: float, radius: float, fit: str) -> tuple[Polygon, dict[str, Any]] | None:
    """A pallet or bin at ``s`` along ``leg``, its lateral place chosen so that the larger free gap beside
    it (to the corridor's walls) is of category ``fit``: ``wide`` (>= WIDE_GAP), ``medium`` (footprint +
    0.2 m .. WIDE_GAP), ``tight`` (footprint + 0.03 .. 0.2 m), ``centre`` (room on both sides) or
    ``blocked`` (less than the footprint on both sides)."""
    label, a, b = _pallet_shape(g)
    W = leg.width
    d = 2 * radius
    if fit == "blocked":
        g1 = g.u(d - 0.15, d - 0.03)
        g2 = g.u(0.0, d - 0.05)
        b = W - g1 - g2
        label = "pallets" if b > 1.3 else label
    elif fit == "centre":      # room on both sides: each at least the footprint + 0.1 m
        b = min(b, W - 2 * (d + 0.3))
        if b < 0.4:
            return None
        g1 = (W - b) / 2 + g.u(-0.2, 0.2)
    else:
        lo, hi = {"wide": (WIDE_GAP, WIDE_GAP + 0.5), "medium": (d + 0.2, WIDE_GAP),
                  "tight": (d + 0.03, d + 0.2)}[fit]
        if W - b < lo:        # this corridor has not that much room beside a pallet this wide
            b = max(0.4, W - lo - 0.05)
            if W - b < lo:
                return None
        g1 = g.u(lo, min(hi, W - b))
    if g.chance(0.5):           # the gap on the high side instead
        t0 = leg.t1 - g1 - b
    else:
        t0 = leg.t0 + g1
    poly = leg.rect(s, s + a, t0, t0 + b)
    gaps = sorted([round(t0 - leg.t0, 3), round(leg.t1 - t0 - b, 3)], reverse=True)
    return poly, {"label": label, "fit": fit, "free_beside": gaps}


def _pallet_lane(g: Gen, radius: float) -> Layout:
    L = g.size((7.0, 9.0), (11.0, 18.0))
    W = g.u(2.4, 3.8)
    y0, y1 = _lane_band(g, W, 2.2, 3.6)
    lane = _rect(0.1, y0, L - 0.1, y1)
    g.lane(lane, g.route_dir((1.0, 0.0)))
    leg = Leg("x", 1, 0.0, W, y0, y1, 3.0, L - 3.2)
    gp = _goal_on(g, leg, L - 0.1, 1)
    start = (g.u(0.8, 1.8), (y0 + y1) / 2 + g.u(-0.25, 0.25))
    lay = Layout(_rect(0, 0, L, W), [leg], start, [gp], [start, _c(gp)])
    n = g.rng.choice([1, 1, 2, 2, 3]) if g.full else g.rng.choice([1, 1, 2])
    pallets = []
    s = start[0] + g.u(2.2, 3.5)
    for _ in range(n):
        if s > gp.bounds[0] - 2.0:
            break
        k = g.rng.random()
        fit = "blocked" if k < 0.04 else "wide" if k < 0.45 else "medium" if k < 0.75 else \
            "tight" if k < 0.87 else "centre"
        placed = _place_pallet(g, leg, s, radius, fit)
        if placed is not None:
            poly, info = placed
            fid = g.add("PAL" if info["label"] != "bin" else "BIN", "Pillar", poly, label=info["label"])
            pallets.append({"id": fid, **info})
            s = poly.bounds[2] + g.u(2.5, 4.5)
    lay.extra["pallet_details"] = pallets
    return lay


def _one_way_pair(g: Gen) -> Layout:
    L = g.size((7.0, 9.0), (10.0, 16.0))
    la, lb = g.u(2.0, 2.6), g.u(2.0, 2.6)
    overlap = g.rng.choice([0.0, 0.0, g.u(0.05, 0.3)])
    W = la + lb - overlap + 0.1 + g.u(0.0, 0.6)
    ya0 = 0.05 + g.u(0.0, W - 0.1 - (la + lb - overlap))
    lane_a = _rect(0.1, ya0, L - 0.1, ya0 + la)
    lane_b = _rect(0.1, ya0 + la - overlap, L - 0.1, ya0 + la - overlap + lb)
    g.lane(lane_a, (1.0, 0.0))
    g.lane(lane_b, (-1.0, 0.0))
    leg_a = Leg("x", 1, 0.0, W, ya0, ya0 + la, 2.5, L - 2.5)
    leg_b = Leg("x", -1, 0.0, W, ya0 + la - overlap, ya0 + la - overlap + lb, 2.5, L - 2.5)
    which = g.rng.choice(["ahead", "other_lane", "other_lane", "loop"])
    if which == "ahead":
        start = (g.u(0.8, 1.8), ya0 + la / 2 + g.u(-0.2, 0.2))
        goals = [_goal_on(g, leg_a, L - 0.1, 1)]
    elif which == "other_lane":   # the goal on the other lane, behind or beside: a U-turn
        start = (g.u(0.35, 0.6) * L, ya0 + la / 2 + g.u(-0.2, 0.2))
        goals = [_goal_on(g, leg_b, 0.1, -1)]
    else:                         # ahead on the own lane, then back on the other
        start = (g.u(0.8, 1.8), ya0 + la / 2 + g.u(-0.2, 0.2))
        goals = [_goal_on(g, leg_a, L - 0.1, 1), _goal_on(g, leg_b, 0.1, -1)]
    route = [start, *(_c(p) for p in goals)]
    lay = Layout(_rect(0, 0, L, W), [leg_a, leg_b], start, goals, route)
    lay.extra.update({"variant": which, "lane_overlap": round(overlap, 3)})
    return lay


def _c(p: Polygon) -> tuple[float, float]:
    c = p.centroid
    return (c.x, c.y)


def _union(*polys: Polygon) -> Polygon:
    u = shapely.union_all(list(polys)).normalize()
    out = Polygon(u.exterior.coords)
    return shapely.simplify(out, 1e-9)


# ------------------------------------------------------------------------------------------------ clutter
def _spacing(body: Polygon, radius: float) -> Polygon:
    """The zone no other clutter may touch: ``body`` grown by the robot's diameter plus 0.2 m, so that two
    pieces of clutter never close the way between them by accident (one alone may, by design)."""
    return body.buffer(2 * radius + 0.2, quad_segs=2)


def _full_width(leg: Leg) -> bool:
    """Whether the leg's lane spans its corridor (wall to wall, within 0.6 m on each side)."""
    return leg.lt0 - leg.t0 <= 0.6 and leg.t1 - leg.lt1 <= 0.6


def _pillars(g: Gen, lay: Layout, radius: float, keep: list[Polygon], kind: str) -> None:
    """0-4 pillars along the legs: against a wall intruding into the lane, in the lane leaving a gap on
    one side, free-standing (rooms), or a pair on both sides at one place (a narrowing)."""
    n = g.rng.choice([0, 1, 2, 3, 4] if kind == "room" else [0, 1, 1, 2, 3])
    for _ in range(n):
        for _try in range(10):
            leg = lay.legs[g.rng.randrange(len(lay.legs))]
            if leg.hi <= leg.lo:
                break
            s = g.u(leg.lo, leg.hi)
            size = g.u(0.3, 0.6)
            mode = g.rng.random()
            polys: list[Polygon] = []
            if leg.open and mode < 0.4:                   # free-standing in the room
                t = g.u(leg.t0 + 0.3, leg.t1 - 0.3 - size)
                polys = [leg.rect(s, s + size, t, t + size)]
            elif not leg.open and mode < 0.55:            # against a wall, intruding into the lane
                depth = g.u(0.1, 0.7)
                low = g.chance(0.5)
                if leg.lt0 - leg.t0 > 0.6 or leg.t1 - leg.lt1 > 0.6:   # the lane runs along one wall only
                    low = leg.lt0 - leg.t0 <= leg.t1 - leg.lt1
                if low:
                    polys = [leg.rect(s, s + size, leg.t0 - 0.05, max(leg.lt0 + depth, leg.t0 + 0.3))]
                else:
                    polys = [leg.rect(s, s + size, min(leg.lt1 - depth, leg.t1 - 0.3), leg.t1 + 0.05)]
            elif not leg.open and mode < 0.75 and _full_width(leg):   # on both sides at one place: a narrowing
                gap = g.u(2 * radius + 0.2, max(2 * radius + 0.25, min(leg.width - 0.4, 2 * radius + 1.4)))
                c = (leg.lt0 + leg.lt1) / 2 + g.u(-0.3, 0.3)
                lo_t, hi_t = max(c - gap / 2, leg.t0 + 0.15), min(c + gap / 2, leg.t1 - 0.15)
                polys = [leg.rect(s, s + size, leg.t0 - 0.05, lo_t), leg.rect(s, s + size, hi_t, leg.t1 + 0.05)]
            else:                                         # in the lane, leaving a gap on one side
                t = g.u(leg.lt0 - size / 2, leg.lt1 - size / 2)
                polys = [leg.rect(s, s + size, t, t + size)]
            if all(p.area > 0.01 and not any(p.intersects(k) for k in keep) and p.intersection(lay.free).area > 0.01
                   for p in polys):
                for p in polys:
                    g.add("P", "Pillar", p)
                    keep.append(_spacing(p, radius))
                if len(polys) == 2:
                    g.counts["pillar_pairs"] += 1
                break


def _stray_pallet(g: Gen, lay: Layout, radius: float, keep: list[Polygon]) -> None:
    """A pallet or bin standing in a lane of a world that is not a pallet lane (never blocking by design)."""
    legs = [leg for leg in lay.legs if not leg.open and leg.hi - leg.lo > 1.5]
    if not legs:
        return
    for _try in range(6):
        leg = legs[g.rng.randrange(len(legs))]
        s = g.u(leg.lo, leg.hi - 1.2)
        placed = _place_pallet(g, leg, s, radius, g.rng.choice(["wide", "medium", "centre"]))
        if placed is None:
            continue
        poly, info = placed
        if not any(poly.intersects(k) for k in keep) and lay.free.contains(poly):
            fid = g.add("PAL" if info["label"] != "bin" else "BIN", "Pillar", poly, label=info["label"])
            keep.append(_spacing(poly, radius))
            lay.extra.setdefault("pallet_details", []).append({"id": fid, **info})
            return


def _room_stubs(g: Gen, lay: Layout, keep: list[Polygon]) -> None:
    """Interior wall stubs in rooms: from the top or bottom wall toward the lane, ending short of it or
    intruding up to 0.6 m into it."""
    leg = lay.legs[0]
    for _ in range(g.rng.choice([0, 0, 1, 2])):
        for _try in range(10):
            x = g.u(leg.lo, max(leg.lo, leg.hi))
            th = g.u(0.1, 0.25)
            if g.chance(0.5):
                p = _rect(x, -0.05, x + th, leg.lt0 + g.u(-0.6, 0.6))
            else:
                p = _rect(x, leg.lt1 - g.u(-0.6, 0.6), x + th, leg.t1 + 0.05)
            if p.area > 0 and not any(p.intersects(k) for k in keep):
                keep.append(p)
                g.add("W", "Wall", p)
                break


# ------------------------------------------------------------------------------------------------ the case
def generate(seed: int, index: int | None = None, profile: str = "full") -> Any:
    """The case of ``seed`` for generator version 2 (see the module docstring). Deterministic: the seed and
    the profile alone decide it."""
    from kgcop.tools.campaign import Case, _ring, paper_priority

    g = Gen(seed, profile)
    rng = g.rng
    tscale = 1.0 if g.full else 0.5
    kind = rng.choices(KINDS, weights=KIND_WEIGHTS)[0]
    sb_set = "user" if g.chance(USER_SHARE) else "table1"
    radius = round(g.u(0.2, 0.35), 3)
    holonomic = g.chance(0.25)
    v_max = round(g.u(0.5, 1.2), 3)
    omega_max = round(g.u(1.0, 2.0), 3)

    if kind == "corridor":
        lay = _corridor(g)
    elif kind == "l_corridor":
        lay = _l_corridor(g)
    elif kind == "room":
        lay = _room(g)
    elif kind == "t_junction":
        lay = _t_junction(g)
    elif kind == "crossing":
        lay = _crossing(g)
    elif kind == "doorway":
        lay = _doorway(g, radius)
    elif kind == "pallet_lane":
        lay = _pallet_lane(g, radius)
    else:
        lay = _one_way_pair(g)
    goal_ids = [g.add("G", "Goal", p) for p in lay.goal_polys]
    for w in _wall_rects(lay.free, WALL_THICKNESS):
        g.add("W", "Wall", w)
    start = lay.start
    keep = [Point(start).buffer(radius + 0.4), *[p.buffer(0.05) for p in lay.goal_polys], *lay.keep_clear,
            *[_spacing(f["local"], radius) for f in g.features if f["properties"]["SA_type"] == "Pillar"]]

    # --- clutter ----------------------------------------------------------------------------------------
    _pillars(g, lay, radius, keep, kind)
    if kind == "room" or lay.extra.get("room"):
        _room_stubs(g, lay, keep)
    if kind != "pallet_lane" and g.chance(0.25):
        _stray_pallet(g, lay, radius, keep)
    leg0 = lay.legs[0]
    if sb_set == "table1":
        for _ in range(rng.randint(0, 2)):
            w, h = g.u(0.8, 2.5), g.u(0.5, 1.5)
            s = g.u(leg0.lo - 1.5, max(leg0.lo, leg0.hi))
            t = g.u(leg0.lt0 - h + 0.2, leg0.lt1 - 0.2)
            fa = leg0.rect(s, s + w, t, t + h).intersection(lay.free)
            if fa.area > 0.2 and isinstance(fa, Polygon):
                g.add("FA", "FunctionalArea", fa, label=rng.choice(["table", "bench", "couch", "shelf"]))

    obstacles_local: list[tuple[str, Polygon]] = []
    if sb_set == "table1":
        for i in range(rng.choice([0, 0, 1, 1, 2])):
            for _try in range(10):
                leg = lay.legs[rng.randrange(len(lay.legs))]
                w, h = g.u(0.25, 0.7), g.u(0.25, 0.7)
                s = g.u(leg.lo - 1.0, max(leg.lo, leg.hi) + 1.0)
                t = g.u(leg.lt0 - h / 2, leg.lt1 - h / 2)
                p = leg.rect(s, s + w, t, t + h)
                if not any(p.intersects(k) for k in keep) and lay.free.contains(p):
                    obstacles_local.append((f"box{i + 1}", p))
                    keep.append(p)
                    break

    # --- people (Table-1 worlds only) ---------------------------------------------------------------------
    humans_local: list[dict[str, Any]] = []
    if sb_set == "table1":
        length = leg0.hi - leg0.lo + 5.0
        for i in range(rng.choice([0, 1, 1, 2, 3])):
            modes = ["oncoming", "crossing", "standing"] + (["junction"] if kind in ("t_junction", "crossing") else [])
            mode = rng.choice(modes)
            hr = round(g.u(0.2, 0.3), 3)
            mid = (leg0.lt0 + leg0.lt1) / 2
            out_lo, out_hi = leg0.t0 - 0.8, leg0.t1 + 0.8
            s_start = start[0]
            if mode == "oncoming":      # walks toward the start and leaves through the end wall
                off = g.u(-0.9, 0.9)
                sa = s_start + g.u(0.5, 1.0) * length
                sb = s_start + g.u(0.0, 0.3) * length
                path = [leg0.pt(sa, mid + off), leg0.pt(sb, mid + off + g.u(-0.3, 0.3)), leg0.pt(-0.8, mid + off)]
                waits = [0.0, g.u(0.0, 5.0) if g.chance(0.3) else 0.0, 0.0]
            elif mode == "crossing":    # comes through a door in one wall and leaves through the other
                s = g.u(leg0.lo - 1.0, max(leg0.lo, leg0.hi) + 1.0)
                a, b = (out_lo, out_hi) if g.chance(0.5) else (out_hi, out_lo)
                path = [leg0.pt(s, a), leg0.pt(s, mid + g.u(-0.5, 0.5)), leg0.pt(s + g.u(-1.0, 1.0), b)]
                waits = [0.0, g.u(0.0, 8.0) if g.chance(0.4) else 0.0, 0.0]
            elif mode == "standing":    # stands in the lane for a while, then leaves through a side door
                s = g.u(leg0.lo, max(leg0.lo, leg0.hi) + 1.0)
                path = [leg0.pt(s, mid + g.u(-0.6, 0.6)), leg0.pt(s + g.u(-0.5, 0.5), out_lo if g.chance(0.5) else out_hi)]
                waits = [g.u(2.0, 20.0) * tscale, 0.0]
            else:                       # comes out of the other corridor through the junction
                leg1 = lay.legs[1]
                far = leg1.hi + 1.0
                m1 = (leg1.lt0 + leg1.lt1) / 2 + g.u(-0.6, 0.6)
                near = leg1.lo - 2.0
                path = [leg1.pt(far, m1), leg1.pt(near, m1 + g.u(-0.4, 0.4)), leg0.pt(-0.8, mid + g.u(-0.8, 0.8))]
                waits = [0.0, g.u(0.0, 4.0) if g.chance(0.3) else 0.0, 0.0]
            humans_local.append({"id": f"human{i + 1}", "mode": mode, "path": path, "waits": waits, "radius": hr,
                                 "speed": round(g.u(0.4, 1.2), 3), "start": round(g.u(0.0, 12.0) * tscale, 2),
                                 "present_before_start": g.chance(0.7)})

    # --- injected BAs, laser dropouts, priority changes ---------------------------------------------------
    events_local: list[dict[str, Any]] = []
    intentions = paper_priority()
    for i in range(rng.choice([0, 1, 1, 2, 2, 3] if sb_set == "table1" else [0, 0, 1, 1, 2])):
        eb = rng.choice(["stop", "avoid", "avoid", "no_enter", "no_enter", "drive"])
        intention = rng.choice(intentions)
        types: tuple[str, ...] = ()
        values: tuple[Any, ...] = ()
        if eb == "avoid":
            types = (TRANSLATIONAL, ROTATIONAL)
            values = (round(g.u(0.05, 0.6), 3), round(g.u(0.2, 1.2), 3))
        elif eb == "drive":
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
            leg = lay.legs[rng.randrange(len(lay.legs))]
            cx, cy = leg.pt(g.u(leg.lo - 1.5, max(leg.lo, leg.hi) + 1.5), g.u(leg.lt0, leg.lt1))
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
        events_local.append({"kind": "dropout", "at": round(g.u(1.0, 20.0) * tscale, 1),
                             "duration": round(g.u(0.2, 2.0), 1)})
    if sb_set == "table1":
        priority = intentions if g.chance(0.4) else tuple(rng.sample(intentions, 4))
        if g.chance(0.15):
            events_local.append({"kind": "priority", "at": round(g.u(2.0, 20.0) * tscale, 1),
                                 "priority": tuple(rng.sample(intentions, 4))})
        order = "safety_first" if priority.index("Safety") < priority.index("Progress") else "progress_first"
        behaviors = (table1_path(),)
    else:
        order = rng.choice(sorted(USER_PRIORITIES))
        priority = USER_PRIORITIES[order]
        behaviors = (user_behaviors_path(),)

    # --- to the map frame ---------------------------------------------------------------------------------
    phi = 0.0 if g.chance(0.4) else g.u(-math.pi, math.pi)
    if g.chance(0.3):
        phi = rng.choice([0.5, 1.0, -0.5]) * math.pi
    frame = Frame(phi, round(g.u(-30, 30), 3), round(g.u(-30, 30), 3), mirror=g.chance(0.5))
    features = []
    for f in g.features:
        props = dict(f["properties"])
        if "direction" in props:
            props["direction"] = list(frame.vector(*props["direction"]))
        poly = frame.polygon(f["local"])
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": "Polygon", "coordinates": [_ring(poly)]}})
    geojson = {"type": "FeatureCollection", "name": f"campaign_{seed}", "features": features}
    heading0 = lay.heading + (g.u(-0.6, 0.6) if g.chance(0.8) else g.u(-math.pi, math.pi))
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
    route_len = sum(math.dist(a, b) for a, b in itertools.pairwise(lay.route))
    last_activity = max([0.0, *(h.end_time for h in humans), *(ev.at + (getattr(ev, "duration", 0.0) or 0.0)
                                                                for ev in events)])
    duration = min(route_len / 0.25 + 15.0 * tscale + 0.5 * last_activity, 120.0 if g.full else 40.0)
    duration = round(max(duration, 25.0 * tscale), 1)
    laser = LaserConfig(range_max=8.0, noise_std=rng.choice([0.0, 0.0, 0.003, 0.01]), seed=seed % (2 ** 31))
    name = f"campaign case {seed}" + (f" (run {index})" if index is not None else "")
    scn = Scenario(name=name, path=Path(f"campaign_{seed}.yaml"), map=Path(f"campaign_{seed}.geojson"),
                   behaviors=behaviors, priority=tuple(priority), robot=robot, goals=tuple(goal_ids),
                   duration=duration, dt=DT, events=tuple(events), humans=humans, obstacles=obstacles,
                   laser=laser, description=f"generated by kgcop.tools.campaign (generator 2), kind {kind}, "
                                            f"SBs {sb_set}")
    info = {"generator": 2, "kind": kind, "sbs": sb_set, "priority_order": order,
            "rotation_deg": round(math.degrees(phi), 1), "mirrored": frame.m < 0,
            "kinematics": robot.kinematics, "radius": radius, "limits": [v_max, omega_max],
            "priority": list(priority), "lanes": g.counts["L"],
            "one_way_lanes": sum(1 for f in g.features if f["properties"].get("SA_type") == "Lane"
                                 and "direction" in f["properties"]),
            "goals": len(goal_ids), "pillars": g.counts["P"], "pillar_pairs": g.counts["pillar_pairs"],
            "pallets": g.counts["PAL"] + g.counts["BIN"], "functional_areas": g.counts["FA"],
            "obstacles": len(obstacles), "humans": [h["mode"] for h in humans_local],
            "injected": [f"{e['EB_type']}/{e['intention']}/{e['frame']}" for e in events_local if e["kind"] == "add"],
            "laser_dropouts": sum(1 for e in events_local if e["kind"] == "dropout"),
            "duration": duration, **{k: v for k, v in lay.extra.items() if k != "room"}}
    return Case(seed=seed, index=index, kind=kind, geojson=geojson, scenario=scn, info=info)
