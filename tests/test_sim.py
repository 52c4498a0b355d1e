"""Simulator: kinematics, humans, geometric truth queries, laser, run metrics."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon, box

from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.sim.laser import LaserConfig, LaserScanner, cast_rays, polygon_edges
from kgcop.sim.metrics import RunMetrics
from kgcop.sim.world import (
    KIND_HUMAN,
    KIND_PILLAR,
    KIND_UNKNOWN,
    KIND_WALL,
    Obstacle,
    ScriptedHuman,
    World,
    integrate_pose,
    wrap_angle,
)


def room(half_x: float = 5.0, half_y: float = 3.0, thickness: float = 0.2) -> Obstacle:
    """A closed room: walls of the given thickness around the free interior [-hx, hx] x [-hy, hy]."""
    outer = box(-half_x - thickness, -half_y - thickness, half_x + thickness, half_y + thickness)
    return Obstacle("room", KIND_WALL, outer.difference(box(-half_x, -half_y, half_x, half_y)))


# ---------------------------------------------------------------------------------------------- kinematics
@pytest.mark.parametrize("v, omega", [(1.0, 0.5), (0.7, -2.0), (0.5, 1e-9), (-0.4, 0.3), (0.0, 1.0)])
def test_unicycle_is_the_exact_arc(v: float, omega: float) -> None:
    x0, y0, th0 = 1.0, 2.0, 0.3
    w = World(start=(x0, y0, th0), dt=0.1)
    for _ in range(37):
        w.step((v, omega))
    t = 3.7
    assert w.t == pytest.approx(t, abs=1e-12)
    if abs(omega) > 1e-6:
        x = x0 + v / omega * (math.sin(th0 + omega * t) - math.sin(th0))
        y = y0 - v / omega * (math.cos(th0 + omega * t) - math.cos(th0))
    else:  # the closed form cancels catastrophically: compare with the straight line (deviation ~ v t^2 omega)
        x, y = x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0)
    s = w.state
    assert (s.x, s.y) == pytest.approx((x, y), abs=1e-9 if abs(omega) > 1e-6 else 1e-8)
    assert wrap_angle(s.theta - (th0 + omega * t)) == pytest.approx(0.0, abs=1e-12)
    assert (s.v, s.omega) == (v, omega)


def test_unicycle_full_circle_returns_to_start() -> None:
    # 2*pi/omega = 4 s: after 40 steps of 0.1 s the robot is back where it started (an Euler scheme drifts out)
    w = World(start=(0.0, 0.0, 0.0), dt=0.1)
    for _ in range(40):
        w.step((1.0, math.pi / 2))
    assert (w.state.x, w.state.y, wrap_angle(w.state.theta)) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("vx, vy, omega", [(0.3, 0.4, 0.0), (0.5, -0.2, 0.8), (0.0, 1.0, -1.5)])
def test_holonomic_matches_closed_form(vx: float, vy: float, omega: float) -> None:
    x0, y0, th0 = -1.0, 0.5, 1.2
    w = World(start=(x0, y0, th0), kinematics="holonomic", dt=0.05)
    for _ in range(60):
        w.step((vx, vy, omega))
    t = 3.0
    if omega:
        s1, s0 = math.sin(th0 + omega * t), math.sin(th0)
        c1, c0 = math.cos(th0 + omega * t), math.cos(th0)
        x = x0 + (vx * (s1 - s0) + vy * (c1 - c0)) / omega
        y = y0 + (-vx * (c1 - c0) + vy * (s1 - s0)) / omega
    else:
        x = x0 + t * (vx * math.cos(th0) - vy * math.sin(th0))
        y = y0 + t * (vx * math.sin(th0) + vy * math.cos(th0))
    assert (w.state.x, w.state.y) == pytest.approx((x, y), abs=1e-9)
    assert w.state.speed == pytest.approx(math.hypot(vx, vy))


def test_commands_forms_limits_and_refusals() -> None:
    class Cmd:
        v, omega = 2.0, -5.0

    w = World(limits=(0.5, 1.0))
    s = w.step(Cmd())
    assert (s.v, s.omega) == (0.5, -1.0)           # saturated at the drive limits
    h = World(kinematics="holonomic", limits=(0.5, 1.0))
    s = h.step((0.6, 0.8, 0.0))
    assert (s.v, s.vy) == pytest.approx((0.3, 0.4))  # |(vx, vy)| scaled to v_max, direction kept
    with pytest.raises(ValueError, match="unicycle command"):
        w.step((1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="holonomic command"):
        h.step((1.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        w.step((math.nan, 0.0))
    with pytest.raises(ValueError, match="dt"):
        w.step((0.1, 0.0), dt=0.0)
    assert integrate_pose(0, 0, 0, 1.0, 0.0, 0.0, 2.0) == (2.0, 0.0, 0.0)


def test_simulator_does_not_import_the_controller() -> None:
    code = ("import sys, kgcop.sim.world, kgcop.sim.laser, kgcop.sim.metrics, kgcop.sim.scenario; "
            "bad = [m for m in sys.modules if m.startswith(('kgcop.runtime.loop', 'kgcop.control', 'kgcop.runtime.behavior_map'))];"
            "print(bad); sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, check=False).returncode == 0


# ---------------------------------------------------------------------------------------------- humans
def test_human_follows_path_with_speed_and_start() -> None:
    h = ScriptedHuman("h", ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0)), speed=2.0, start=1.0)
    assert h.length == 7.0 and h.end_time == 4.5
    assert h.position(0.5) == (0.0, 0.0)                    # waits at the first point
    assert h.position(2.0) == pytest.approx((2.0, 0.0))
    st4 = h.state(4.0)                                       # 6 m walked: 2 m up the second leg
    assert (st4.x, st4.y, st4.vx, st4.vy) == pytest.approx((4.0, 2.0, 0.0, 2.0))
    st9 = h.state(9.0)                                       # done: stays at the end, standing still
    assert (st9.x, st9.y, st9.vx, st9.vy) == (4.0, 3.0, 0.0, 0.0)
    late = ScriptedHuman("l", ((1.0, 1.0), (2.0, 1.0)), start=3.0, present_before_start=False)
    w = World(humans=[h, late], dt=0.5)
    assert [s.id for s in w.human_states()] == ["h"]
    for _ in range(6):
        w.step((0.0, 0.0))
    assert w.t == 3.0
    assert {s.id: (s.x, s.y) for s in w.human_states()} == {"h": pytest.approx((4.0, 0.0)), "l": (1.0, 1.0)}
    assert ScriptedHuman("still", ((1.0, 2.0),)).state(5.0).x == 1.0


# ---------------------------------------------------------------------------------------------- geometry truth
def test_collisions_and_clearance_against_hand_geometry() -> None:
    wall = Obstacle("W1", KIND_WALL, box(1.0, -1.0, 2.0, 1.0))
    pillar = Obstacle("P1", KIND_PILLAR, Point(0.0, -2.0).buffer(0.5, quad_segs=64))
    human = ScriptedHuman("H1", ((0.0, 1.0),))
    w = World([wall, pillar], [human], radius=0.3)
    c = w.clearance()
    assert c[KIND_WALL] == pytest.approx(0.7)
    assert c[KIND_PILLAR] == pytest.approx(2.0 - 0.5 - 0.3, abs=1e-3)
    assert c[KIND_HUMAN] == pytest.approx(1.0 - 0.25 - 0.3)
    assert w.footprint_collisions() == []
    w.set_pose(0.8, 0.0, 0.0)                              # 0.1 m into the wall
    (contact,) = w.footprint_collisions()
    assert (contact.id, contact.kind, contact.depth) == ("W1", KIND_WALL, pytest.approx(0.1))
    assert w.footprint_collisions(tolerance=0.2) == []
    w.set_pose(1.5, 0.2, 0.0)                              # centre inside the wall: 0.5 m from its nearest side
    assert w.clearance([KIND_WALL]) == {KIND_WALL: pytest.approx(-0.8)}
    w.set_pose(0.0, 0.6, 0.0)                              # 0.4 m from the human's centre: overlap 0.15 m
    assert {(x.id, round(x.depth, 9)) for x in w.footprint_collisions()} == {("H1", 0.15)}


def test_inside_and_overlaps() -> None:
    sq = box(-1.0, -1.0, 1.0, 1.0)
    w = World(radius=0.3)
    assert w.inside(sq) and w.inside(sq, centre_only=True)
    w.set_pose(0.8, 0.0, 0.0)
    assert not w.inside(sq) and w.inside(sq, centre_only=True)
    w.set_pose(1.25, 0.0, 0.0)                              # 0.05 m of overlap
    assert not w.inside(sq, centre_only=True) and w.overlaps(sq) and not w.overlaps(sq, tolerance=0.1)
    w.set_pose(1.31, 0.0, 0.0)
    assert not w.overlaps(sq)
    assert w.footprint().area == pytest.approx(math.pi * 0.09, rel=1e-2)


def test_visible_humans_respects_range_fov_and_occlusion() -> None:
    wall = Obstacle("W", KIND_WALL, box(2.0, 1.0, 2.2, 3.0))
    hs = [ScriptedHuman("front", ((3.0, 0.0),)), ScriptedHuman("behind", ((-3.0, 0.0),)),
          ScriptedHuman("hidden", ((4.0, 2.0),)), ScriptedHuman("far", ((20.0, 0.0),))]
    w = World([wall], hs)
    assert [h.id for h in w.visible_humans(max_range=8.0, fov=math.radians(270))] == ["front"]
    assert {h.id for h in w.visible_humans(max_range=8.0, occlusion=False)} == {"front", "behind", "hidden"}


# ---------------------------------------------------------------------------------------------- laser
def test_laser_ranges_against_a_known_wall() -> None:
    w = World([room(5.0, 3.0)])
    cfg = LaserConfig(range_max=30.0)
    scan = LaserScanner(cfg).scan(w)
    assert scan is not None and len(scan.angles) == 541
    assert scan.angles[270] == pytest.approx(0.0) and scan.angles[450] == pytest.approx(math.pi / 2)
    assert scan.ranges[270] == pytest.approx(5.0, abs=1e-12)           # straight ahead to x = 5
    assert scan.ranges[450] == pytest.approx(3.0, abs=1e-12)           # left to y = 3
    assert scan.ranges[360] == pytest.approx(3.0 * math.sqrt(2), abs=1e-12)  # 45 deg: corner line y = 3
    assert scan.ranges[0] == pytest.approx(3.0 * math.sqrt(2), abs=1e-12)    # -135 deg
    assert len(scan.points) == 541 and set(scan.source) == {"room"}
    w.set_pose(1.0, 0.0, math.pi / 2)                                   # heading up: beam 0 deg hits y = 3
    scan = LaserScanner(cfg).scan(w)
    assert scan.ranges[270] == pytest.approx(3.0, abs=1e-12)
    assert scan.points[270] == pytest.approx((1.0, 3.0), abs=1e-12)   # map frame


def test_laser_max_range_and_fewer_beams() -> None:
    w = World([room(5.0, 3.0)])
    scan = LaserScanner(LaserConfig(beams=5, fov_deg=360.0, range_max=4.0)).scan(w)
    assert scan is not None
    # 360 deg, 5 beams from -180 deg: -180, -108, -36, 36, 108 deg; only +-108 deg reach a wall within 4 m
    assert scan.angles == pytest.approx(np.radians([-180, -108, -36, 36, 108]))
    assert scan.ranges[1] == scan.ranges[4] == pytest.approx(3.0 / math.sin(math.radians(72)))
    assert np.isinf(scan.ranges[[0, 2, 3]]).all()
    assert list(scan.beam_index) == [1, 4] and scan.points.shape == (2, 2)


def test_unknown_obstacle_and_human_are_seen() -> None:
    bin_ = Obstacle("bin", KIND_UNKNOWN, box(2.0, -0.2, 2.4, 0.2))
    human = ScriptedHuman("H", ((0.0, 1.5),))
    w = World([room(), bin_], [human])
    scan = LaserScanner(LaserConfig()).scan(w)
    assert scan.ranges[270] == pytest.approx(2.0)
    assert scan.ranges[450] == pytest.approx(1.25)
    ids = set(scan.source)
    assert {"bin", "H", "room"} <= ids
    w.remove_obstacle("bin")                     # the scanner notices geometry changes
    assert LaserScanner(LaserConfig()).scan(w).ranges[270] == pytest.approx(5.0)


def test_laser_dropout_and_noise() -> None:
    w = World([room()], dt=0.1)
    sc = LaserScanner(LaserConfig(noise_std=0.01, seed=3))
    assert sc.scan(w, dropout=True) is None
    sc.drop(0.2, 0.3)
    got = []
    for _ in range(7):
        got.append(sc.scan(w) is None)
        w.step((0.0, 0.0))
    assert got == [False, False, True, True, True, False, False]   # t = 0.2, 0.3, 0.4 dropped
    a = LaserScanner(LaserConfig(noise_std=0.01, seed=3)).scan(w).ranges
    b = LaserScanner(LaserConfig(noise_std=0.01, seed=3)).scan(w).ranges
    exact = LaserScanner(LaserConfig()).scan(w).ranges
    assert np.array_equal(a, b)                                      # seeded: reproducible
    assert 0.005 < float(np.std(a - exact)) < 0.015


def test_mounted_sensor_pose() -> None:
    w = World([room(5.0, 3.0)])
    scan = LaserScanner(LaserConfig(), mount=(0.5, 0.0, 0.0)).scan(w)
    assert scan.origin.x == 0.5 and scan.ranges[270] == pytest.approx(4.5)


def _coord(lo: float, hi: float) -> st.SearchStrategy[float]:
    # millimetre grid: keeps the shapely oracle clear of the subnormal/near-degenerate cases GEOS mis-nodes
    return st.integers(int(lo * 1000), int(hi * 1000)).map(lambda k: k / 1000)


def _random_polygon(draw: st.DrawFn) -> Polygon:
    cx, cy = draw(_coord(-6, 6)), draw(_coord(-6, 6))
    if draw(st.booleans()):
        return box(cx, cy, cx + draw(_coord(0.05, 3)), cy + draw(_coord(0.05, 3)))
    n = draw(st.integers(3, 9))
    radii = draw(st.lists(_coord(0.1, 1.5), min_size=n, max_size=n))
    return Polygon([(cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n))
                    for k, r in enumerate(radii)])


@st.composite
def laser_worlds(draw: st.DrawFn) -> tuple[list[Polygon], np.ndarray, tuple[float, float, float], LaserConfig]:
    polys = [_random_polygon(draw) for _ in range(draw(st.integers(0, 6)))]
    polys = [p for p in polys if p.is_valid and p.area > 1e-4]
    discs = np.array([(draw(_coord(-6, 6)), draw(_coord(-6, 6)), draw(_coord(0.1, 1.0)))
                      for _ in range(draw(st.integers(0, 3)))]).reshape(-1, 3)
    pose = (draw(_coord(-7, 7)), draw(_coord(-7, 7)), draw(st.floats(-math.pi, math.pi)))
    cfg = LaserConfig(beams=draw(st.integers(1, 90)), fov_deg=draw(st.sampled_from([90.0, 270.0, 360.0])),
                      range_max=draw(_coord(1.0, 15.0)))
    return polys, discs, pose, cfg


def _ray_circle(x: float, y: float, ux: float, uy: float, c: np.ndarray) -> float:
    """Distance along the unit ray to the first crossing of circle c = (cx, cy, r), inf if none."""
    mx, my, r = c[0] - x, c[1] - y, c[2]
    b = ux * mx + uy * my
    disc = b * b - (mx * mx + my * my - r * r)
    return b - math.sqrt(disc) if disc >= 0 and b - math.sqrt(disc) >= 0 else math.inf


@settings(max_examples=150, deadline=None)
@given(laser_worlds())
def test_every_laser_point_is_on_an_obstacle_boundary_and_is_the_first_hit(world) -> None:
    polys, discs, (x, y, th), cfg = world
    origin = Point(x, y)
    assume(polys or len(discs))
    assume(min((p.distance(origin) for p in polys), default=1.0) > 1e-6)         # sensor outside obstacles
    assume(all(math.hypot(c[0] - x, c[1] - y) > c[2] + 1e-6 for c in discs))     # and outside humans
    ranges, which = cast_rays(x, y, th, cfg, polygon_edges(polys)[0], discs)
    assert np.array_equal(which >= 0, np.isfinite(ranges))
    for a, r in zip(cfg.angles(), ranges):
        ux, uy = math.cos(th + a), math.sin(th + a)
        ray = LineString([(x, y), (x + cfg.range_max * ux, y + cfg.range_max * uy)])
        cuts = [ray.intersection(p) for p in polys]
        first = min([c.distance(origin) for c in cuts if not c.is_empty]
                    + [_ray_circle(x, y, ux, uy, c) for c in discs], default=math.inf)
        if math.isfinite(r):
            hit = Point(x + r * ux, y + r * uy)
            on_poly = min((p.boundary.distance(hit) for p in polys), default=math.inf)
            on_disc = min((abs(math.hypot(c[0] - hit.x, c[1] - hit.y) - c[2]) for c in discs), default=math.inf)
            assert min(on_poly, on_disc) < 1e-7                    # on an obstacle boundary or a human's circle
            assert first == pytest.approx(r, abs=1e-7)             # and nothing is closer
        else:
            assert first > cfg.range_max - 1e-7                    # nothing within range


# ---------------------------------------------------------------------------------------------- metrics
def _ba(id_: str, eb: str, poly: Polygon, *, v: float | None = None, w: float | None = None) -> BehaviorArea:
    types = ("translational speed limit", "rotational speed limit") if v is not None else ()
    values = (v, w) if v is not None else ()
    return BehaviorArea.from_polygon(id_, poly, EB_type=eb, EB_parameter_type=types, EB_parameter_value=values,
                                     intention_type="Safety", remove_at_every_loop=False)


def test_metrics_collisions_clearance_and_goals() -> None:
    w = World([Obstacle("W1", KIND_WALL, box(1.0, -1.0, 2.0, 1.0))], radius=0.3, dt=0.1)
    m = RunMetrics()
    for _ in range(10):                            # 1 m/s toward the wall: touches at x = 0.7, t = 0.7
        w.step((1.0, 0.0))
        m.record_tick(w, tick_time=0.002, stage_times={"mpc": 0.001}, solver_ok=True, solver_status="ok")
    m.record_goal("G1", 1.0)
    s = m.summary()
    json.dumps(s, allow_nan=False)
    assert s["ticks"] == 10 and s["sim_time"] == pytest.approx(1.0) and s["distance"] == pytest.approx(1.0)
    assert s["collisions"]["ticks"] == 3 and s["collisions"]["first_time"] == pytest.approx(0.8)
    assert s["collisions"]["by_kind"]["wall"]["max_depth"] == pytest.approx(0.3)
    assert s["min_clearance"]["wall"] == pytest.approx(-0.3) and s["min_clearance_time"]["wall"] == 1.0
    assert s["tick_time_ms"]["median"] == pytest.approx(2.0) and s["stage_time_ms"]["mpc"]["max"] == 1.0
    assert s["goals_reached"] == [{"id": "G1", "t": 1.0}]
    assert s["solver"]["solves"] == 10 and s["solver"]["failures"] == 0


def test_metrics_no_enter_entries_only_when_the_robot_moves_in() -> None:
    area = _ba("NE", "no_enter", box(1.0, -1.0, 2.0, 1.0))
    w = World(radius=0.3, dt=0.1)
    m = RunMetrics()
    rec = []
    for _ in range(12):                             # enters at t = 0.8 (x = 0.8), stays inside
        w.step((1.0, 0.0))
        rec.append(m.record_tick(w, behavior_areas=[area]).no_enter_entries)
    s = m.summary()["no_enter"]
    assert s["entries"] == 1 and s["first_time"] == pytest.approx(0.8) and s["ticks_inside"] == 5
    assert rec[7] == ("NE",) and rec[8] == ()
    # an area that appears on a standing robot is not an entry
    w2, m2 = World(dt=0.1), RunMetrics()
    w2.step((0.0, 0.0))
    m2.record_tick(w2, behavior_areas=[])
    w2.step((0.0, 0.0))
    m2.record_tick(w2, behavior_areas=[_ba("HUMAN", "no_enter", box(0.0, 0.0, 1.0, 1.0))])
    s2 = m2.summary()["no_enter"]
    assert s2["entries"] == 0 and s2["appeared_on_robot"] == 1 and s2["events"][0]["what"] == "appeared_on_robot"


def test_metrics_speed_limit_excess_inside_avoid_and_drive() -> None:
    avoid = _ba("A1", "avoid", box(-1.0, -1.0, 1.0, 1.0), v=0.2, w=0.35)
    drive = _ba("D1", "drive", box(-10.0, -10.0, 10.0, 10.0), v=1.0, w=1.0)
    w, m = World(dt=0.1), RunMetrics()
    w.step((0.5, 0.1))                               # inside A1 at 0.5 m/s > 0.2 m/s
    m.record_tick(w, behavior_areas=[avoid, drive], command=(0.5, 0.1), solver_ok=False,
                  solver_status="Infeasible_Problem_Detected", fallback="solver_failed")
    w.set_pose(3.0, 0.0, 0.0)
    w.step((0.5, 0.1))                               # outside A1, inside D1 within its limits
    m.record_tick(w, behavior_areas=[avoid, drive], command=(0.5, 0.1))
    s = m.summary()
    ex = s["speed_limit_excess"]
    assert ex["avoid"]["ticks"] == 1 and ex["avoid"]["max_excess_v"] == pytest.approx(0.3)
    assert ex["avoid"]["commanded_ticks"] == 1 and ex["avoid"]["by_area"] == {"A1": 1}
    assert ex["drive"]["ticks"] == 0
    assert s["solver"]["failures_by_status"] == {"Infeasible_Problem_Detected": 1}
    assert s["solver"]["fallbacks_by_cause"] == {"solver_failed": 1}
    assert m.summary()["tick_time_ms"]["median"] is None
