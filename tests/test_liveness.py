"""Liveness: the robot gets where it is sent (routing, guidance, arrival; kgcop.navigation).

Each test builds its world the way a new user would — a GeoJSON map, a Turtle file with a handful of plain
SBs and a scenario YAML, written to ``tmp_path`` — and runs it in closed loop through
:func:`kgcop.sim.runner.run_scenario`, exactly as ``kgcop simulate`` would. The worlds are those of the
liveness issue: a pallet in the middle of a 2.7 m lane with 1.3 m free beside it (both priority orders),
a T-junction with the goal on the crossing lane, a doorway behind a pillar, and a goal smaller than the
footprint.
"""
from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest
import yaml
from shapely.geometry import Point, box

from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario

#: closed-loop runs: left out of the quick subset (-m "not slow"); CI runs everything
pytestmark = pytest.mark.slow

SAFETY_FIRST = ["NoDamage", "CompleteTask", "Safety", "Progress"]
PROGRESS_FIRST = ["NoDamage", "CompleteTask", "Progress", "Safety"]

#: five plain SBs a new user writes (no stay-in-lane SB): stop at the goal, drive on the lane toward the
#: goal, slow down within 1 m of a pallet, never enter a pallet, never enter a wall (+ never a pillar)
USER_SBS = """
@prefix :     <https://w3id.org/kgcop/app/> .
@prefix kg:   <https://w3id.org/kgcop#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .

:Pallet rdfs:subClassOf kg:SemanticAnnotation, kg:NonDisplaceable ; rdfs:label "pallet" .

:SB_stop kg:execute_EB kg:EB_stop ; kg:EB_parameter_value () ; kg:intention_type kg:CompleteTask ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_destination ; kg:transformation_parameter_value () ] .
:SB_drive kg:execute_EB kg:EB_drive ; kg:EB_parameter_value ( "1.2 m/s" "60 deg/s" "toward_destination" ) ;
    kg:intention_type kg:Progress ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :lane_robot_destination ; kg:transformation_parameter_value () ] .
:SB_slow_pallet kg:execute_EB kg:EB_avoid ; kg:EB_parameter_value ( "0.3 m/s" "30 deg/s" ) ;
    kg:intention_type kg:Safety ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ;
        kg:execute_transformation_on :SA_pallet ; kg:transformation_parameter_value ( "1 m" ) ] .
:SB_no_pallet kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_pallet ; kg:transformation_parameter_value () ] .
:SB_no_wall kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_wall ; kg:transformation_parameter_value () ] .
:SB_no_pillar kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_pillar ; kg:transformation_parameter_value () ] .

:lane_robot kg:filter_SQ kg:Intersects ; kg:first_argument :SA_lane ; kg:second_argument :SA_robot .
:lane_robot_destination kg:filter_SQ kg:Contains ; kg:first_argument :lane_robot ;
    kg:second_argument :SA_destination .

:SA_robot kg:SA_type kg:Robot ; kg:displaceable true .
:SA_destination kg:SA_type kg:Destination ; kg:displaceable false .
:SA_lane kg:SA_type kg:Lane ; kg:displaceable false .
:SA_wall kg:SA_type kg:Wall ; kg:displaceable false .
:SA_pillar kg:SA_type kg:Pillar ; kg:displaceable false .
:SA_pallet kg:SA_type :Pallet ; kg:displaceable false .
"""


# ------------------------------------------------------------------------------------------------ worlds
def _feature(fid: str, sa_type: str, poly, **props) -> dict:
    ring = [[round(x, 6), round(y, 6)] for x, y in poly.exterior.coords]
    return {"type": "Feature", "properties": {"id": fid, "SA_type": sa_type, **props},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}


def _walls_around(free, t: float = 0.2) -> list:
    """Wall rectangles around the bounding box of ``free`` minus ``free`` itself (simple pieces)."""
    minx, miny, maxx, maxy = free.bounds
    return _split_simple(box(minx - t, miny - t, maxx + t, maxy + t).difference(free))


def write_world(folder: Path, name: str, features: list, *, start, goals, priority, radius=0.3,
                limits=(1.0, 1.5), duration=90.0, obstacles=(), kinematics="unicycle") -> Path:
    """Write map, SBs and scenario of a world to ``folder``; returns the scenario path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    (folder / "user_sbs.ttl").write_text(USER_SBS)
    scn = {"name": name, "map": f"{name}.geojson", "behaviors": ["user_sbs.ttl"], "priority": list(priority),
           "robot": {"start": list(start), "radius": radius, "limits": list(limits), "kinematics": kinematics},
           "goals": list(goals), "duration": duration, "dt": 0.1, "laser": {"range_max": 8.0}}
    if obstacles:
        scn["obstacles"] = [{"id": oid, "polygon": [list(c) for c in list(p.exterior.coords)[:-1]]}
                            for oid, p in obstacles]
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(scn, sort_keys=False))
    return path


def pallet_lane(folder: Path, priority, *, free_beside: float = 1.3, width: float = 2.7, radius=0.3) -> Path:
    """A straight 16 m lane of ``width`` m between walls; a 1.2 m pallet in its middle leaves
    ``free_beside`` m on one side (the rest on the other); the goal near the far end."""
    lane = box(0.0, 0.0, 16.0, width)
    pallet = box(7.0, width - free_beside - 1.2, 8.2, width - free_beside)
    goal = box(13.5, 0.05, 14.7, width - 0.05)
    feats = [_feature("L1", "Lane", lane, direction=[1, 0]), _feature("G1", "Goal", goal),
             _feature("PAL1", "app:Pallet", pallet)]
    feats += [_feature(f"W{i}", "Wall", w) for i, w in enumerate(_walls_around(lane), 1)]
    return write_world(folder, "pallet_lane", feats, start=(1.5, width / 2, 0.0), goals=["G1"],
                       priority=priority, radius=radius, obstacles=[("pallet_body", pallet)])


def t_junction(folder: Path, priority, *, goal_lane_direction=(0.0, -1.0)) -> Path:
    """Lane A (2.6 m, eastbound) ends in lane B (2.6 m, southbound), which runs across it; the goal is on
    B, 6 m south of the junction. Walls around the T."""
    a = box(0.0, 0.0, 12.6, 2.6)
    b = box(10.0, -9.0, 12.6, 5.0)
    free = a.union(b)
    goal = box(10.05, -7.5, 12.55, -6.3)
    feats = [_feature("LA", "Lane", a, direction=[1, 0]),
             _feature("LB", "Lane", b, direction=list(goal_lane_direction)),
             _feature("G1", "Goal", goal)]
    minx, miny, maxx, maxy = free.bounds
    walls = box(minx - 0.2, miny - 0.2, maxx + 0.2, maxy + 0.2).difference(free)
    feats += [_feature(f"W{i}", "Wall", w) for i, w in enumerate(_split_simple(walls), 1)]
    return write_world(folder, "t_junction", feats, start=(1.5, 1.3, 0.0), goals=["G1"], priority=priority)


def doorway(folder: Path, priority, *, door: float = 1.0) -> Path:
    """A 2.4 m lane crosses a wall through a door ``door`` m wide (off the lane's centre); a pillar stands
    in the middle of the lane 3 m before the wall. The goal is behind the door."""
    lane = box(0.0, 0.0, 15.0, 2.4)
    wall = box(9.0, -0.2, 9.2, 2.6)
    opening = box(9.0, 1.25, 9.2, 1.25 + door)
    pillar = box(5.8, 0.95, 6.3, 1.45)
    goal = box(12.5, 0.05, 13.7, 2.35)
    feats = [_feature("L1", "Lane", lane, direction=[1, 0]), _feature("G1", "Goal", goal),
             _feature("P1", "Pillar", pillar)]
    walls = _split_simple(wall.difference(opening))
    walls += _walls_around(lane)
    feats += [_feature(f"W{i}", "Wall", w) for i, w in enumerate(walls, 1)]
    return write_world(folder, "doorway", feats, start=(1.5, 1.2, 0.0), goals=["G1"], priority=priority)


def one_way_pair(folder: Path, priority) -> Path:
    """Two one-way lanes side by side (A westbound below, B eastbound above, overlapping by 0.15 m along
    12 m): G1 at the west end of A, then G2 at the east end of B — the robot must change lanes beside G1
    and drive back east on B (A does not lead east)."""
    a, b = box(0.0, 0.0, 12.0, 2.5), box(0.0, 2.35, 12.0, 4.85)
    feats = [_feature("LA", "Lane", a, direction=[-1, 0]), _feature("LB", "Lane", b, direction=[1, 0]),
             _feature("G1", "Goal", box(0.8, 0.3, 2.2, 2.2)), _feature("G2", "Goal", box(9.8, 2.7, 11.2, 4.6))]
    feats += [_feature(f"W{i}", "Wall", w) for i, w in enumerate(_walls_around(a.union(b)), 1)]
    return write_world(folder, "one_way_pair", feats, start=(9.0, 1.25, math.pi), goals=["G1", "G2"],
                       priority=priority, duration=80.0)


def ring_of_lanes(folder: Path, priority, *, block_at: float | None = 2.0) -> Path:
    """Four two-way lanes round a block (bottom, right, top, left; 2.6 m wide, 20 x 8.6 m): the robot
    starts on the bottom lane heading east, the goal is at the top of the right lane. At ``block_at`` s a
    no-enter area (NoDamage, map frame) closes the bottom lane ahead of the robot, so the only way left
    is back west, up the left lane and along the top."""
    lanes = {"LB": box(0, 0, 20, 2.6), "LR": box(17.4, 0, 20, 8.6), "LT": box(0, 6, 20, 8.6), "LL": box(0, 0, 2.6, 8.6)}
    free = lanes["LB"].union(lanes["LR"]).union(lanes["LT"]).union(lanes["LL"])
    goal = box(17.45, 5.0, 19.95, 5.9)
    feats = [_feature(k, "Lane", v) for k, v in lanes.items()] + [_feature("G1", "Goal", goal)]
    walls = box(-0.2, -0.2, 20.2, 8.8).difference(free)
    feats += [_feature(f"W{i}", "Wall", w) for i, w in enumerate(_split_simple(walls), 1)]
    path = write_world(folder, "ring", feats, start=(6.0, 1.3, 0.0), goals=["G1"], priority=priority, duration=120.0)
    if block_at is not None:
        scn = yaml.safe_load(path.read_text())
        scn["events"] = [{"at": block_at, "frame": "map", "add_behavior_area": {
            "id": "closed", "EB_type": "no_enter", "EB_parameter_type": [], "EB_parameter_value": [],
            "intention_type": "NoDamage", "coordinates_x": [11.0, 12.0, 12.0, 11.0],
            "coordinates_y": [-0.1, -0.1, 2.7, 2.7], "remove_at_every_loop": False}}]
        path.write_text(yaml.safe_dump(scn, sort_keys=False))
    return path


def _split_simple(geom) -> list:
    """Polygons without holes covering ``geom`` (cut along x at every interior ring's bounds)."""
    parts = list(getattr(geom, "geoms", [geom]))
    out = []
    for p in parts:
        if p.is_empty or p.geom_type != "Polygon":
            continue
        if not p.interiors:
            out.append(p)
            continue
        minx, miny, maxx, maxy = p.bounds
        cuts = sorted({minx, maxx, *[c for r in p.interiors for c in (r.bounds[0], r.bounds[2])]})
        for x0, x1 in itertools.pairwise(cuts):
            out += _split_simple(p.intersection(box(x0, miny - 1, x1, maxy + 1)))
    return [q for q in out if q.area > 1e-6]


def _run(path: Path, **kw):
    # outcomes, not timing: no per-tick deadline (a loaded test machine would trip it)
    return run_scenario(load_scenario(path), progress=False, wall_clock=False, **kw)


def _assert_safe(result) -> None:
    s = result.summary
    assert s["collisions"]["ticks"] == 0, s["collisions"]
    assert s["no_enter"]["entries"] == 0, s["no_enter"]


def _reached(result) -> list[str]:
    return [g["id"] for g in result.summary["goals_reached"]]


# ------------------------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("priority", [SAFETY_FIRST, PROGRESS_FIRST], ids=["safety_first", "progress_first"])
def test_pallet_in_the_middle_of_a_lane_is_passed(tmp_path, priority):
    result = _run(pallet_lane(tmp_path, priority))
    _assert_safe(result)
    assert _reached(result) == ["G1"], result.records[-1]
    near = [r for r in result.records if 6.0 < r.x < 9.2]
    assert near, "the robot drove past the pallet"
    vmax_near = max(abs(r.v) for r in near)
    if priority is SAFETY_FIRST:     # at the avoid area's speed next to the pallet
        assert vmax_near <= 0.3 + 1e-6
    else:                            # faster: the avoid area is dismissed
        assert vmax_near > 0.4


def test_pallet_safety_first_is_slower_than_progress_first(tmp_path):
    safe = _run(pallet_lane(tmp_path / "s", SAFETY_FIRST))
    fast = _run(pallet_lane(tmp_path / "p", PROGRESS_FIRST))
    assert _reached(safe) == _reached(fast) == ["G1"]
    assert safe.summary["goals_reached"][0]["t"] > fast.summary["goals_reached"][0]["t"]


@pytest.mark.parametrize("priority", [SAFETY_FIRST, PROGRESS_FIRST], ids=["safety_first", "progress_first"])
def test_goal_on_another_lane_is_reached_through_the_junction(tmp_path, priority):
    result = _run(t_junction(tmp_path, priority))
    _assert_safe(result)
    assert _reached(result) == ["G1"]
    dests = [r.destination for r in result.records]
    assert any(d and d.startswith("route/LA|LB") for d in dests)      # the first leg's waypoint
    assert dests[-1] == "G1"
    # stop-at-goal never applied at the intermediate waypoint: the robot did not stand before the junction
    before = [r for r in result.records if r.x < 10.0 and r.t > 2.0]
    assert all(abs(r.v) > 0.05 for r in before)


@pytest.mark.parametrize("priority", [SAFETY_FIRST, PROGRESS_FIRST], ids=["safety_first", "progress_first"])
def test_lanes_side_by_side_are_changed_beside_the_robot_and_driven_their_way(tmp_path, priority):
    result = _run(one_way_pair(tmp_path, priority))
    _assert_safe(result)
    assert _reached(result) == ["G1", "G2"], result.ended
    t1 = result.summary["goals_reached"][0]["t"]
    after = [r for r in result.records if r.t > t1]
    # from G1 over into B (north) before driving east: never east along A (the wrong way)
    assert all(r.y > 2.2 - 0.3 or r.x < 3.5 for r in after), "drove east on the westbound lane"


def test_one_way_lane_against_the_goal_has_no_route(tmp_path):
    """Lane B runs north only: the goal to the south is not reachable; the run says so and stays safe."""
    result = _run(t_junction(tmp_path, SAFETY_FIRST, goal_lane_direction=(0.0, 1.0)))
    _assert_safe(result)
    assert _reached(result) == []
    # it says why, and ends early instead of idling to the scenario's duration
    stands = result.summary["standstills"]
    assert stands and "no route" in stands[-1]["reason"] and stands[-1]["duration"] >= 2.0
    assert result.ended.startswith("cannot reach G") and "no route" in result.ended
    assert result.records[-1].t < result.scenario.duration - 1.0


@pytest.mark.parametrize("priority", [SAFETY_FIRST, PROGRESS_FIRST], ids=["safety_first", "progress_first"])
def test_doorway_after_a_pillar_is_passed(tmp_path, priority):
    result = _run(doorway(tmp_path, priority))
    _assert_safe(result)
    assert _reached(result) == ["G1"]


def test_goal_smaller_than_the_footprint_centre_inside_is_arrival(tmp_path):
    lane = box(0.0, 0.0, 12.0, 2.6)
    goal = box(8.0, 1.05, 8.4, 1.55)      # 0.4 x 0.5 m, the footprint is 0.6 m across
    feats = [_feature("L1", "Lane", lane, direction=[1, 0]), _feature("G1", "Goal", goal)]
    feats += [_feature(f"W{i}", "Wall", w) for i, w in enumerate(_walls_around(lane), 1)]
    path = write_world(tmp_path, "small_goal", feats, start=(1.5, 1.3, 0.0), goals=["G1"], priority=SAFETY_FIRST,
                       duration=40.0)
    result = _run(path)
    _assert_safe(result)
    assert _reached(result) == ["G1"]
    # it never drove through the goal: the centre never went more than a few cm past its far edge
    assert max(r.x for r in result.records) < 8.4 + 0.1
    last = result.records[-1]
    assert goal.covers(Point(last.x, last.y)) and math.hypot(last.v, last.omega) < 0.05


def test_route_takes_the_short_way_round_the_block(tmp_path):
    result = _run(ring_of_lanes(tmp_path, SAFETY_FIRST, block_at=None))
    _assert_safe(result)
    assert _reached(result) == ["G1"]
    assert min(r.y for r in result.records if r.t > 1.0) > 0.3 and max(r.y for r in result.records) < 6.2


def test_reroutes_when_a_lane_is_closed(tmp_path):
    """A no-enter area closes the bottom lane at 2 s: the robot turns back and goes round the other way."""
    result = _run(ring_of_lanes(tmp_path, SAFETY_FIRST))
    _assert_safe(result)
    assert _reached(result) == ["G1"]
    assert min(r.x for r in result.records) < 2.6          # it went up the left lane
    assert max(r.y for r in result.records) > 6.0          # and along the top


def test_a_goal_that_no_lane_reaches_is_refused_before_the_run(tmp_path):
    from kgcop.errors import InvalidInput
    lane = box(0.0, 0.0, 12.0, 2.6)
    goal = box(5.0, 4.0, 6.0, 5.0)           # beside the lane, on no lane
    feats = [_feature("L1", "Lane", lane, direction=[1, 0]), _feature("G1", "Goal", goal)]
    path = write_world(tmp_path, "off_lane_goal", feats, start=(1.5, 1.3, 0.0), goals=["G1"], priority=SAFETY_FIRST)
    with pytest.raises(InvalidInput) as exc:
        _run(path)
    assert "G1" in str(exc.value) and "no lane" in str(exc.value)
