"""Spatial queries (kgcop.runtime.spatial) against hand-computed geometry, plus property-based invariants."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, MultiPoint, Point, Polygon, box

from kgcop.runtime import spatial
from kgcop.runtime.spatial import (
    SA,
    DegenerateGeometryWarning,
    SASet,
    SpatialStore,
    apply_tsq,
    area_in_direction,
    around_area,
    buffer_area,
    check_tsq_parameters,
    contained_in,
    contains,
    human_in_direction,
    intersects,
    simple_polygons,
)

KG = "https://w3id.org/kgcop#"


def sa(i: str, cls: str, geom, displaceable: bool = False) -> SA:
    return SA(i, frozenset({KG + cls, KG + "SemanticAnnotation"}), geom, displaceable)


def ids(sas) -> list[str]:
    return [s.id for s in sas]


# --- FSQs (Figure 4, lower part) ------------------------------------------------------------------------

@pytest.fixture
def crossing():
    """Two lanes, a destination in lane A, the robot in lane A, a wall touching lane A, a pillar in lane B."""
    return {
        "laneA": sa("laneA", "Lane", box(0, 0, 10, 3)),
        "laneB": sa("laneB", "Lane", box(20, 0, 30, 3)),
        "dest": sa("dest", "Goal", box(8, 1, 9, 2)),
        "robot": sa("robot", "Robot", Point(1, 1.5).buffer(0.3), True),
        "wall": sa("wall", "Wall", box(0, 3, 10, 3.2)),          # shares lane A's upper edge
        "pillar": sa("pillar", "Pillar", box(24, 2.5, 25, 3.5)),  # half inside lane B
        "far": sa("far", "Wall", box(50, 50, 51, 51)),
    }


def test_contains_keeps_first_argument_members(crossing):
    c = crossing
    assert ids(contains([c["laneA"], c["laneB"]], [c["dest"]])) == ["laneA"]
    assert ids(contains([c["laneA"], c["laneB"]], [c["pillar"]])) == []   # pillar is only half inside B
    assert ids(contains([c["dest"]], [c["laneA"]])) == []                  # the relation is not symmetric


def test_contained_in(crossing):
    c = crossing
    assert ids(contained_in([c["dest"], c["pillar"], c["robot"]], [c["laneA"], c["laneB"]])) == ["dest", "robot"]
    assert ids(contained_in([c["laneA"]], [c["dest"]])) == []


def test_intersects_includes_touching(crossing):
    c = crossing
    walls = [c["wall"], c["far"]]
    assert ids(intersects(walls, [c["laneA"]])) == ["wall"]           # touches the lane's edge
    assert ids(intersects([c["pillar"], c["wall"]], [c["laneB"]])) == ["pillar"]
    assert ids(intersects(walls, [])) == [] and ids(intersects([], walls)) == []


def test_nested_fsq_lane_that_contains_destination_and_robot(crossing):
    c = crossing
    lanes = [c["laneA"], c["laneB"]]
    # Contains(Contains(lane, destination), robot): the robot's lane that holds the destination
    assert ids(contains(contains(lanes, [c["dest"]]), [c["robot"]])) == ["laneA"]
    moved = SA("robot", c["robot"].classes, Point(25, 1.0).buffer(0.3), True)
    assert ids(contains(contains(lanes, [c["dest"]]), [moved])) == []
    assert ids(contains(lanes, [moved])) == ["laneB"]
    # three levels: walls touching (the lane with the destination and the robot)
    assert ids(intersects([c["wall"], c["far"]], contains(contains(lanes, [c["dest"]]), [c["robot"]]))) == ["wall"]


def test_fsq_preserves_order_and_reuses_a_built_tree():
    lanes = SASet(sa(f"L{i}", "Lane", box(i * 5, 0, i * 5 + 4, 3)) for i in range(50))
    assert not lanes.has_tree()
    goals = [sa(f"G{i}", "Goal", box(i * 5 + 1, 1, i * 5 + 2, 2)) for i in (40, 3, 17)]
    assert ids(contains(lanes, goals)) == ["L3", "L17", "L40"]
    assert lanes.has_tree()  # the larger set was indexed ...
    tree = lanes.tree
    assert ids(contains(lanes, goals[:1])) == ["L40"]
    assert lanes.tree is tree  # ... and the index is reused


# --- TSQs (Figure 4, upper part) ------------------------------------------------------------------------

def test_equal_area_is_the_sa_itself():
    g = box(0, 0, 10, 6)
    (p,) = apply_tsq("EqualArea", g, ())
    assert p.equals(g)


def test_equal_area_of_points_and_lines_gives_no_area_and_warns():
    for g in (Point(1, 1), LineString([(0, 0), (1, 1)]), MultiPoint([(0, 0), (1, 0)])):
        with pytest.warns(DegenerateGeometryWarning, match="BufferArea"):
            assert apply_tsq("EqualArea", g, ()) == []


def test_buffer_area_hand_computed():
    g = box(0, 0, 2, 1)
    out = buffer_area(g, 0.5)
    assert out.bounds == pytest.approx((-0.5, -0.5, 2.5, 1.5))
    exact = 2 * 1 + 2 * (2 + 1) * 0.5 + math.pi * 0.5 ** 2
    assert out.area == pytest.approx(exact, rel=5e-3)  # arcs are polygons of 8 segments per quarter
    assert out.contains(g)
    # a point becomes a disc, a line a strip
    assert buffer_area(Point(3, 4), 1.0).area == pytest.approx(math.pi, rel=1e-2)
    assert buffer_area(LineString([(0, 0), (4, 0)]), 0.5).area == pytest.approx(4 + math.pi * 0.25, rel=1e-2)
    assert buffer_area(g, 0.0).equals(g)
    with pytest.raises(ValueError):
        buffer_area(g, -0.1)


def test_around_area_is_a_ring_cut_into_simple_pieces():
    g = box(0, 0, 4, 2)
    ring = around_area(g, 1.0)
    assert len(ring.interiors) == 1
    assert ring.area == pytest.approx(g.buffer(1.0, quad_segs=spatial.QUAD_SEGS).area - 8.0)
    assert ring.intersection(g).area == pytest.approx(0.0, abs=1e-12)
    pieces = apply_tsq("AroundArea", g, (1.0,))
    assert len(pieces) == 2
    assert all(not p.interiors and p.is_valid and p.exterior.is_ccw for p in pieces)
    assert sum(p.area for p in pieces) == pytest.approx(ring.area)
    assert pieces[0].union(pieces[1]).symmetric_difference(ring).area < 1e-9


def test_area_in_direction_hand_computed():
    pillar = box(0, 0, 1, 1)
    # in front along +x: starts at x=1, 2 m long, 0.5 m wide centred on y=0.5
    r = area_in_direction(pillar, (1, 0), 2.0, 0.5)
    assert r.equals(box(1, 0.25, 3, 0.75))
    # against a lane driving in +x ("in front of the pillar" for a robot coming from the left)
    r = area_in_direction(pillar, (-3, 0), 1.0, 0.6)   # direction is normalised
    assert r.equals(box(-1, 0.2, 0, 0.8))
    # downward, wider than the pillar
    r = area_in_direction(pillar, (0, -1), 0.5, 2.0)
    assert r.equals(box(-0.5, -0.5, 1.5, 0))
    # diagonal: the back edge passes through the corner (1, 1); touches without overlap
    r = area_in_direction(pillar, (1, 1), 1.0, 0.4)
    assert r.distance(Point(1, 1)) < 1e-12 and r.intersection(pillar).area < 1e-12
    assert r.area == pytest.approx(0.4)
    with pytest.raises(ValueError):
        area_in_direction(pillar, (0, 0), 1.0, 1.0)


def test_area_in_direction_of_a_round_sa_starts_at_its_boundary():
    disc = Point(0, 0).buffer(1.0)
    r = area_in_direction(disc, (0, 1), 1.0, 0.2)
    x0, y0, x1, y1 = r.bounds
    assert (x0, x1) == pytest.approx((-0.1, 0.1))
    assert y0 == pytest.approx(math.sqrt(1 - 0.1 ** 2), abs=0.02)  # farthest point of the disc inside the band
    assert y1 - y0 == pytest.approx(1.0)


def test_human_in_direction_shape():
    human = Point(5, 5).buffer(0.2)
    zone = human_in_direction(human, 0.5, 1.0, toward=(15, 5))
    x0, y0, x1, y1 = zone.bounds
    assert x1 == pytest.approx(5 + 1.5, abs=1e-6)          # radius + length toward the robot
    assert x0 == pytest.approx(5 - 0.5, abs=1e-6)          # radius behind the person
    assert (y0, y1) == pytest.approx((4.5, 5.5), abs=1e-6)  # radius beside
    assert zone.is_valid and zone.contains(human)
    # toward the robot at 90 degrees
    up = human_in_direction(human, 0.5, 1.0, toward=(5, 9))
    assert up.bounds[3] == pytest.approx(6.5, abs=1e-6)
    # without a robot: the disc of radius 0.5
    disc = human_in_direction(human, 0.5, 1.0, toward=None)
    assert disc.area == pytest.approx(math.pi * 0.25, rel=0.01)
    # the outline is smooth: turning angles between edges stay small everywhere
    xy = np.asarray(zone.exterior.coords)[:-1]
    e = np.roll(xy, -1, axis=0) - xy
    ang = np.abs(np.angle(np.exp(1j * (np.arctan2(e[:, 1], e[:, 0]) - np.arctan2(np.roll(e, 1, 0)[:, 1],
                                                                                   np.roll(e, 1, 0)[:, 0])))))
    assert ang.max() < math.radians(25)


def test_tsq_parameter_check():
    check_tsq_parameters("AreaInDirection", ((1.0, 0.0), 1.0, 0.5))
    for name, params in (("BufferArea", (-1.0,)), ("AroundArea", (0.0,)), ("AroundArea", ()),
                         ("AreaInDirection", ((0, 0), 1.0, 1.0)), ("HumanInDirection", (0.0, 1.0)),
                         ("NoSuchQuery", ())):
        with pytest.raises(ValueError):
            check_tsq_parameters(name, params)


def test_simple_polygons_splits_every_hole():
    outer = box(0, 0, 10, 10)
    holey = Polygon(outer.exterior.coords, [box(2, 2, 3, 3).exterior.coords, box(6, 6, 8, 7).exterior.coords,
                                            box(2, 6, 3, 8).exterior.coords])
    pieces = simple_polygons(holey)
    assert all(not p.interiors for p in pieces) and len(pieces) >= 2
    assert sum(p.area for p in pieces) == pytest.approx(holey.area)
    assert simple_polygons(LineString([(0, 0), (1, 1)])) == []
    assert simple_polygons(Polygon()) == []


# --- the store ------------------------------------------------------------------------------------------

def test_store_class_lookup_update_and_versions():
    wood = SA("w1", frozenset({"app:WoodenWall", KG + "Wall", KG + "SemanticAnnotation"}), box(0, 0, 1, 1))
    store = SpatialStore([wood, sa("w2", "Wall", box(5, 5, 6, 6)), sa("h1", "Human", Point(2, 2).buffer(0.3), True)])
    assert ids(store.by_class(KG + "Wall")) == ["w1", "w2"]
    assert store.static_by_class(KG + "Wall") is store.static_by_class(KG + "Wall")  # cached
    s0, d0 = store.static_version, store.dynamic_version
    store.update("h1", Point(5.5, 5.5).buffer(0.3))
    assert (store.static_version, store.dynamic_version) == (s0, d0 + 1)
    assert ids(store.query(Point(5.5, 5.5), "intersects")) == ["w2", "h1"]
    assert ids(store.query(Point(5.5, 5.5), "intersects", cls=KG + "Human")) == ["h1"]
    with pytest.raises(ValueError):
        store.update("w2", box(0, 0, 2, 2))
    cached = store.static_by_class(KG + "Wall")
    store.replace("w2", geometry=box(7, 7, 8, 8))
    assert store.static_version == s0 + 1
    assert store.static_by_class(KG + "Wall") is not cached
    assert ids(store.query(Point(5.5, 5.5))) == ["h1"]
    store.remove("h1")
    assert not store.has_class(KG + "Human")


# --- property-based invariants ----------------------------------------------------------------------------

coord = st.floats(-20, 20, allow_nan=False, allow_infinity=False)


@st.composite
def convex_polygons(draw):
    pts = draw(st.lists(st.tuples(coord, coord), min_size=3, max_size=10))
    hull = MultiPoint(pts).convex_hull
    if not isinstance(hull, Polygon) or hull.area < 0.05 or min(hull.minimum_rotated_rectangle.bounds[2:]) is None:
        hull = box(0, 0, 1, 1)
    return hull


@st.composite
def rotated_rectangles(draw):
    w = draw(st.floats(0.1, 8))
    h = draw(st.floats(0.1, 8))
    cx, cy = draw(coord), draw(coord)
    ang = draw(st.floats(0, 180))
    return affinity.rotate(box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), ang, origin=(cx, cy))


positive = st.floats(0.05, 5, allow_nan=False)
directions = st.floats(0, 2 * math.pi).map(lambda a: (math.cos(a), math.sin(a)))
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(convex_polygons())
def test_prop_equal_area_equals_its_sa(g):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pieces = apply_tsq("EqualArea", g, ())
    assert len(pieces) == 1 and pieces[0].symmetric_difference(g).area < 1e-9 * max(1.0, g.area)


@SETTINGS
@given(convex_polygons(), positive)
def test_prop_buffer_area_contains_its_sa(g, b):
    out = buffer_area(g, b)
    assert out.contains(g)
    assert out.area >= g.area + b * g.length * 0.999
    assert all(not p.interiors for p in apply_tsq("BufferArea", g, (b,)))


@SETTINGS
@given(convex_polygons(), positive)
def test_prop_around_area_does_not_overlap_its_interior(g, w):
    pieces = apply_tsq("AroundArea", g, (w,))
    assert pieces and all(not p.interiors and p.is_valid for p in pieces)
    for p in pieces:
        assert p.intersection(g).area < 1e-7
    total = sum(p.area for p in pieces)
    assert total == pytest.approx(g.buffer(w, quad_segs=spatial.QUAD_SEGS).area - g.area, rel=1e-6, abs=1e-7)
    assert min(p.distance(g) for p in pieces) < 1e-9  # it lies around the SA, touching it


@SETTINGS
@given(rotated_rectangles(), directions, positive, positive)
def test_prop_area_in_direction_touches_and_lies_on_the_direction_side(g, d, length, width):
    r = area_in_direction(g, d, length, width)
    assert r.is_valid and r.area == pytest.approx(length * width, rel=1e-9)
    assert r.distance(g) < 1e-7                      # touches the SA ...
    assert r.intersection(g).area < 1e-7 * max(1.0, g.area)  # ... without overlapping it
    dvec = np.asarray(d)
    c_sa = np.asarray(g.centroid.coords[0])
    c_r = np.asarray(r.centroid.coords[0])
    assert float((c_r - c_sa) @ dvec) > 0            # on the direction side
    back = (np.asarray(r.exterior.coords) @ dvec).min()
    assert back >= float(c_sa @ dvec) - 1e-9


@SETTINGS
@given(st.tuples(coord, coord), positive, st.floats(0, 3), st.tuples(coord, coord))
def test_prop_human_in_direction_is_simple_and_reaches_toward_the_robot(c, radius, length, robot):
    human = Point(c)
    zone = human_in_direction(human, radius, length, toward=robot)
    assert zone.is_valid and not zone.interiors and zone.contains(human)
    assert zone.contains(Point(c).buffer(radius * 0.99))
    dist = math.dist(c, robot)
    if dist > 1e-6:
        u = ((robot[0] - c[0]) / dist, (robot[1] - c[1]) / dist)
        reach = max((np.asarray(zone.exterior.coords) - np.asarray(c)) @ np.asarray(u))
        assert reach == pytest.approx(radius + length, rel=1e-2, abs=1e-6)


def test_registry_matches_ontology_parameter_labels():
    assert spatial.TSQS["AreaInDirection"].parameters == ("direction", "length", "width")
    assert spatial.TSQS["BufferArea"].parameters == ("buffer value",)
    assert set(spatial.FSQS) == {"Contains", "ContainedIn", "Intersects"}
