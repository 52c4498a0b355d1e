"""The pure parts of the liveness layer: the lane graph (kgcop.routing) and the cost-to-go field
(kgcop.guidance), on plain shapely geometry."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from shapely.geometry import Point, box, shape

from kgcop.resources import data_dir
from kgcop.runtime.guidance import arrival_region, build_field, cost_to_go, is_arrived, keep_halfplanes
from kgcop.runtime.routing import Lane, LaneGraph, NoRoute


def paper_lanes() -> tuple[list[Lane], dict]:
    doc = json.loads((data_dir() / "maps" / "paper_lab.geojson").read_text())
    lanes, goals = [], {}
    for f in doc["features"]:
        p = f["properties"]
        if p["SA_type"] == "Lane":
            lanes.append(Lane(p["id"], shape(f["geometry"]), tuple(p["direction"])))
        elif p["SA_type"] == "Goal":
            goals[p["id"]] = shape(f["geometry"])
    return lanes, goals


def test_routes_on_the_paper_map_follow_the_lane_directions():
    lanes, goals = paper_lanes()
    g = LaneGraph(lanes, radius=0.3)
    start = (2.5, 11.25)            # on L1, heading east
    assert g.route(start, goals["G1"]).lanes == ("L1",)
    assert g.route(start, goals["G2"]).lanes == ("L1", "L2")
    assert g.route(start, goals["G6"]).lanes == ("L1", "L2", "L7")
    # L3 runs north and L6 north: G3 (on L4, eastbound) is reached round the loop, not down L3 or L6
    assert g.route(start, goals["G3"]).lanes == ("L1", "L2", "L5", "L3", "L4")
    leg = g.route(start, goals["G2"]).legs[0]
    assert leg.portal is not None and leg.next_lane == "L2" and lanes[0].polygon.covers(leg.target)


def test_portals_need_room_for_the_footprint_and_blocked_lanes_are_avoided():
    a = Lane("A", box(0, 0, 10, 2))
    b = Lane("B", box(10, 0, 20, 2))
    narrow = Lane("N", box(10, 2, 10.4, 8))         # touches A and B over 0.4 m only
    c = Lane("C", box(9, 1.5, 11, 8))
    g = LaneGraph([a, b, narrow], radius=0.3)
    assert all("N" not in (p.a, p.b) for p in g.portals.values())
    assert g.route((1, 1), box(18, 0.5, 19, 1.5)).lanes == ("A", "B")
    g2 = LaneGraph([a, b, c], radius=0.3)
    with pytest.raises(NoRoute):
        g2.route((1, 1), box(18, 0.5, 19, 1.5), blocked_portals=[p.id for p in g2.portals.values() if "B" in (p.a, p.b)])


def test_cost_to_go_is_close_to_the_euclidean_distance_in_open_space():
    n, h = 81, 0.1
    cost = np.ones((n, n))
    start = np.full((n, n), np.inf)
    start[40, 40] = 0.0
    V, passes = cost_to_go(cost, start, h)
    jj, ii = np.meshgrid(np.arange(n), np.arange(n))
    d = np.hypot(jj - 40, ii - 40) * h
    ratio = V[d > 0.5] / d[d > 0.5]
    assert ratio.min() >= 1.0 - 1e-9 and ratio.max() <= 1.0825      # the 8-neighbour metric
    assert passes <= 3


def test_field_goes_round_an_obstacle_and_slopes_back_into_the_free_region():
    lane = box(0, 0, 12, 3)
    wall = box(5, 0.8, 5.4, 3.2)                       # leaves a 0.8 m gap at the bottom
    f = build_field(lane, arrival_region(box(10, 0.5, 11.5, 2.5), 0.3), v_max=1.0, radius=0.3, blocked=[wall],
                    h=0.1, angle=0.0)
    assert f.reachable(2.0, 1.5)
    assert f.value(2.0, 1.5) > (10.3 - 2.0)            # longer than the straight line
    d = f.direction(4.2, 1.8, lookahead=1.0)
    assert d is not None and d[1] < -0.3                # heads down toward the gap
    # next to the grown wall the field rises into it
    assert f.value(4.9, 2.0) > f.value(4.5, 2.0) - 0.1
    assert f.in_target(10.7, 1.5) and f.value(10.7, 1.5) == pytest.approx(0.0, abs=1e-6)


def test_arrival_centre_inside_counts_only_for_goals_smaller_than_the_footprint():
    big, small = box(0, 0, 2, 2), box(0, 0, 0.4, 0.5)
    assert is_arrived(big, 1.0, 1.0, 0.3) and not is_arrived(big, 0.2, 1.0, 0.3)
    assert is_arrived(small, 0.2, 0.25, 0.3) and not is_arrived(small, 0.6, 0.25, 0.3)
    assert arrival_region(small, 0.3).equals(small)
    assert arrival_region(big, 0.3).area == pytest.approx(1.4 * 1.4, rel=0.02)


def test_keep_halfplanes_contain_the_area():
    area = box(0, 0, 4, 2).buffer(0.25, join_style="mitre")
    n, c = keep_halfplanes(area)
    for p in ((0, 0), (4, 2), (-0.2, 1.0), (2, 2.2)):
        assert np.all(n @ np.asarray(p, dtype=float) <= c + 1e-9)
    assert np.any(n @ np.array([2.0, 3.0]) > c)
    assert math.isclose(float(np.max(n @ np.array([2.0, 2.25]) - c)), 0.0, abs_tol=1e-9)
    assert Point(2, 1).within(area)


@pytest.mark.slow
def test_the_field_reads_only_the_behavior_areas_that_reach_its_grid(tmp_path, monkeypatch):
    """On a big map the navigator hands the field only the BAs near its grid (the behavior map's index),
    not every BA of the map: the field is the same as from all BAs, and its inputs do not grow with the map."""
    import kgcop
    from kgcop.runtime.guidance import field_extent
    from kgcop.runtime.navigation import Navigator
    from kgcop.tools.synthetic import WAREHOUSE_BEHAVIORS_TTL, first_goal_and_start, make_warehouse

    b = tmp_path / "wh.ttl"
    b.write_text(WAREHOUSE_BEHAVIORS_TTL)
    original = Navigator._inputs
    counts = []
    for n in (300, 3000):
        wh = make_warehouse(n, seed=1)
        m = tmp_path / f"wh{n}.geojson"
        m.write_text(json.dumps(wh))
        goal, (x, y, th) = first_goal_and_start(wh)
        loop = kgcop.assemble([str(m), str(b)], kgcop.RobotDescription(radius=0.3), goal=goal, wall_clock=False)
        loop.tick(kgcop.RobotState(x=x, y=y, theta=th, stamp=0.0),
                  kgcop.Perception(stamp=0.0, scan=np.empty((0, 2))), now=0.0)
        nav, bm = loop.navigator, loop.behavior_map
        extents = []
        monkeypatch.setattr(Navigator, "_inputs", lambda self, bm_, now, extent=None, seen=extents:
                            seen.append(extent) or original(self, bm_, now, extent))
        nav._refresh_field(bm, nav._lane_graph(bm), x, y, 0.0, force=True)     # as on every tick
        monkeypatch.undo()
        assert extents and all(e is not None for e in extents)
        restricted = nav.field.V.copy()
        monkeypatch.setattr(Navigator, "_inputs", lambda self, bm_, now, extent=None: original(self, bm_, now))
        nav._refresh_field(bm, nav._lane_graph(bm), x, y, 0.0, force=True)     # from every BA of the map
        monkeypatch.undo()
        assert np.array_equal(nav.field.V, restricted), n
        region = nav._region(nav._lane_graph(bm), bm, x, y)[0]
        extent = field_extent(region, nav.settings.cell, nav.settings.max_cells).buffer(nav._reach())
        counts.append((len(bm.bas_near(extent)), len(bm.bas)))
    (near_small, all_small), (near_big, all_big) = counts
    assert all_big > 5 * all_small and near_big <= 2 * near_small and near_big < all_big / 10, counts


def test_lanes_side_by_side_can_be_changed_anywhere_along_their_overlap():
    """Two one-way lanes side by side (westbound A, eastbound B, overlapping along 10 m): a robot at the
    west end of A reaches a goal at the east end of B through the piece of the overlap beside it (one
    portal node at the middle of the overlap would lie behind it: no route)."""
    a = Lane("A", box(0, 0, 10, 2.5), (-1.0, 0.0))
    b = Lane("B", box(0, 2.35, 10, 4.85), (1.0, 0.0))
    g = LaneGraph([a, b], radius=0.3)
    pieces = [p for p in g.portals.values() if {p.a, p.b} == {"A", "B"}]
    assert len(pieces) >= 4 and all(p.width >= 0.6 for p in pieces)
    route = g.route((1.0, 1.2), box(8.5, 3.0, 9.8, 4.5))
    assert route.lanes == ("A", "B")
    assert route.legs[0].portal.centre[0] < 1.0 + 0.05     # the piece at (or behind) the robot's x
    back = g.route((9.0, 3.8), box(0.2, 0.3, 1.5, 2.0), start_lanes=["B"])   # west: over into A at once
    assert back.lanes == ("B", "A") and back.legs[0].portal.centre[0] > 9.0 - 0.05 - 2.0


def test_the_field_follows_one_way_lanes():
    """Moving against a one-way lane costs ``wrong_way_factor`` times more: on the pair of lanes above,
    the field from the west end of A to the east end of B leads across into B at once instead of along A
    the wrong way; without directions it takes the straight way along A."""
    a_area, b_area = box(0, 0, 10, 2.5), box(0, 2.35, 10, 4.85)
    region = a_area.union(b_area)
    target = box(8.5, 3.0, 9.8, 4.5)
    dirs = [(a_area, (-1.0, 0.0)), (b_area, (1.0, 0.0))]
    one_way = build_field(region, target, v_max=1.0, radius=0.3, directions=dirs, wrong_way_factor=5.0)
    free = build_field(region, target, v_max=1.0, radius=0.3)
    d_one = one_way.direction(1.0, 1.2, lookahead=1.0)
    d_free = free.direction(1.0, 1.2, lookahead=1.0)
    assert d_one[1] > 0.7, d_one          # north, into B
    assert d_free[0] > 0.7, d_free        # east, along A
    # along A the wrong way costs 5x: from the east end of A back to a target at its west end
    west = box(0.2, 0.5, 1.2, 2.0)
    a_only = build_field(a_area, west, v_max=1.0, radius=0.3, directions=[(a_area, (1.0, 0.0))],
                         wrong_way_factor=5.0)
    a_free = build_field(a_area, west, v_max=1.0, radius=0.3)
    assert a_only.value(9.0, 1.25) == pytest.approx(5.0 * a_free.value(9.0, 1.25), rel=0.05)


@pytest.mark.parametrize("angle", [0.0, 35.0, 120.0])
@pytest.mark.parametrize("turn", [False, True], ids=["straight_on", "turning"])
@pytest.mark.parametrize("radius", [0.2, 0.35])
def test_the_keep_area_admits_the_next_lane_only_near_the_portal(angle, turn, radius):
    """Lane A (10 x 2.2 m) and lane B touch: B continues A at its end, or leaves its side at the far end
    (a turn); the whole map turned by ``angle``. Far from the portal the MPC's keep area is A grown by
    r - 5 cm; within ``keep_reach`` (1.5 m) of the portal it also holds B's first metre and a half, so the
    plan can get into B (where the leg ends) before the last step of its horizon — but not B's far part."""
    from shapely import affinity

    from kgcop.runtime.navigation import Navigator

    def rot(g):
        return affinity.rotate(g, angle, origin=(0, 0))

    def xy(x, y):
        p = rot(Point(x, y))
        return p.x, p.y

    a = box(0, 0, 10, 2.2)
    b = box(10, 0, 20, 2.2) if not turn else box(7.8, 2.2, 10, 14)
    into_b = (lambda d: (10.0 + d, 1.1)) if not turn else (lambda d: (8.9, 2.2 + d))
    goal = box(17, 0.3, 18.5, 1.9) if not turn else box(8.0, 11, 9.8, 12.5)
    graph = LaneGraph([Lane("A", rot(a)), Lane("B", rot(b))], radius=radius, v_max=1.0)
    nav = Navigator(radius, 1.0)
    nav.state.route = graph.route(xy(1.0, 1.1), rot(goal))
    assert nav.state.route.lanes == ("A", "B")

    def inside(keep, p):
        n, c = keep
        return bool(np.all(n @ np.asarray(p) <= c + 1e-9))

    near_pos = xy(9.0, 1.1) if not turn else xy(8.9, 1.1)
    far = nav._keep_area(graph, *xy(1.0, 1.1))
    near = nav._keep_area(graph, *near_pos)
    assert inside(far, xy(1.0, 1.1)) and inside(near, near_pos)
    assert not inside(far, xy(*into_b(0.6)))          # far away: A only (grown by r - 5 cm < 0.6 m)
    assert inside(near, xy(*into_b(0.6)))             # near the portal: into B
    assert not inside(near, xy(*into_b(4.0)))         # but not B's far part


def _descent(field, start, goal, step=0.1, n=400):
    """Positions along the field's descent from ``start`` (steps of ``step`` m) until the goal is reached."""
    p = np.asarray(start, dtype=float)
    path = [p.copy()]
    for _ in range(n):
        if goal.contains(Point(*p)):
            break
        g = np.asarray(field.gradient(float(p[0]), float(p[1])), dtype=float)
        norm = float(np.hypot(*g))
        if norm < 1e-12:
            break
        p = p - step * g / norm
        path.append(p.copy())
    return np.array(path)


@pytest.mark.parametrize("angle", [0.0, 30.0, 135.0])
@pytest.mark.parametrize("radius", [0.25, 0.35])
@pytest.mark.parametrize("start_x", [8.0, 9.3])
@pytest.mark.parametrize("one_way", [True, False], ids=["one_way", "two_way"])
def test_the_field_changes_lanes_where_the_route_does(angle, radius, start_x, one_way):
    """Two lanes side by side (L1 above L2, 14 m, touching along their long side; one-way: L1 westward and
    L2 eastward), the robot in L1 and its goal in L2 east of it; the whole map turned by ``angle``. The
    union of the two lanes lets the field cross anywhere along the shared side (its strip is in both
    lanes, so two-way): before, its way led down to the side and along it, on a one-way pair backwards
    with respect to L1, to a crossing the route, the keep area and the legs never take (campaign seed
    1673321372456352718 drove 3.6 m the wrong way and stood at L1's side above its goal). Now the way
    enters L2 within the route's piece (measured: at most 0.2 m beyond its ends; with the plain union of
    the lanes, ``_closed_sides`` returning None, 1.4-2.0 m beyond the piece in every one-way case).
    Two-way lanes: the route's piece is the one nearest the goal, and the way crosses there either way."""
    from shapely import affinity

    from kgcop.runtime.navigation import Navigator

    def rot(g):
        return affinity.rotate(g, angle, origin=(0, 0))

    def back(p):        # map frame -> the lanes' frame (x along the lanes, y across)
        q = affinity.rotate(Point(*p), -angle, origin=(0, 0))
        return q.x, q.y

    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    l1, l2 = box(0, 2.5, 14, 5.0), box(0, 0, 14, 2.5)
    goal = box(12.0, 0.4, 13.4, 2.1)
    start = rot(Point(start_x, 3.75))
    graph = LaneGraph([Lane("L1", rot(l1), direction=(-c, -s) if one_way else None),
                       Lane("L2", rot(l2), direction=(c, s) if one_way else None)], radius=radius, v_max=1.0)
    nav = Navigator(radius, 1.0)
    nav.state.route = graph.route((start.x, start.y), rot(goal))
    assert nav.state.route.lanes == ("L1", "L2")
    portal = nav.state.route.legs[0].portal
    region, _, directions = nav._region(graph, None, start.x, start.y)   # with a route it needs no map
    assert region.contains(start) and region.contains(portal.region.centroid)
    field = build_field(region, arrival_region(rot(goal), radius), v_max=1.0, radius=radius,
                        directions=directions, wrong_way_factor=5.0)
    path = np.array([back(p) for p in _descent(field, (start.x, start.y), arrival_region(rot(goal), radius))])
    assert goal.buffer(0.2).contains(Point(*path[-1]))                 # the way leads to the goal
    k = int(np.argmax(path[:, 1] < 2.5))                               # first position in L2
    x0, _, x1, _ = affinity.rotate(portal.region, -angle, origin=(0, 0)).bounds
    assert x0 - 0.25 <= path[k, 0] <= x1 + 0.25                        # through the route's piece
