"""The campaign's case generator, version 1, frozen (``generate_case(seed, version=1)``).

Kept verbatim so that the case seeds found with it (the regression tests of
tests/test_campaign_regressions.py that name version 1) still name the same cases; a test pins its output.
Version 2 (:mod:`kgcop.tools.worlds`) is the campaign's default. Do not change this module: a case seed of
version 1 would then name another case.
"""
from __future__ import annotations

import itertools
import math
import random
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import Point, Polygon

from kgcop.sim.laser import LaserConfig
from kgcop.sim.scenario import AddBehaviorArea, Event, LaserDropout, RobotSpec, Scenario, SetPriority
from kgcop.sim.world import KIND_UNKNOWN, Obstacle, ScriptedHuman
from kgcop.tools.campaign import (
    DIRECTION,
    DT,
    ROTATIONAL,
    TRANSLATIONAL,
    WALL_THICKNESS,
    Case,
    _Frame,
    _rect,
    _ring,
    _wall_rects,
    behaviors_path,
    paper_priority,
)

MAP_KINDS_V1 = ("corridor", "l_corridor", "room")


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


def generate_case_v1(seed: int, index: int | None = None, profile: str = "full") -> Case:
    """The closed-loop case of ``seed`` (deterministic). ``profile`` ``"quick"`` makes smaller maps and
    shorter runs (the test-suite profile); ``"full"`` is the campaign's."""
    g = _Gen(seed, profile)
    rng = g.rng
    tscale = 1.0 if profile == "full" else 0.5       # times of humans and events
    kind = MAP_KINDS_V1[rng.randrange(len(MAP_KINDS_V1))]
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
