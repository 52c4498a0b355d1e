"""The behavior map engine (kgcop.runtime.behavior_map): Algorithms 1-2 on the paper's data, incremental updates,
injected BAs, inheritance, and the graph side (prepared, anchored SPARQL)."""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import pytest
from rdflib import Graph, Variable
from rdflib.paths import Path as RDFPath
from rdflib.plugins.sparql.parserutils import CompValue
from rdflib.term import BNode
from shapely.geometry import MultiPoint, Point, box

from kgcop import resources
from kgcop.errors import InvalidInput
from kgcop.knowledge.compiler import _prepared, add_behaviors, compile_knowledge
from kgcop.knowledge.graph import load_application
from kgcop.runtime.behavior_map import BehaviorMap, bas_to_geojson

DATA = resources.data_dir()
LAB = DATA / "maps" / "paper_lab.geojson"
TABLE1 = DATA / "behaviors" / "paper_table1.ttl"
S = (2.5, 11.25, 0.0)  # start of the simulations on paper_lab (lane L1)


@pytest.fixture(scope="module")
def lab_graph() -> Graph:
    return load_application([LAB, TABLE1])


def behavior_map(graph: Graph, **kwargs) -> BehaviorMap:
    """The behavior map of an application graph (knowledge compiled first)."""
    return BehaviorMap(compile_knowledge(graph), **kwargs)


def from_files(paths, infer: bool = True, **kwargs) -> BehaviorMap:
    return behavior_map(load_application(paths, infer=infer), **kwargs)


@pytest.fixture(scope="module")
def lab_knowledge(lab_graph):
    return compile_knowledge(lab_graph)


@pytest.fixture
def lab(lab_knowledge) -> BehaviorMap:
    """Table 1 on paper_lab, destination G1, robot at S."""
    bm = BehaviorMap(lab_knowledge)
    bm.set_destination("G1")
    bm.set_robot_pose(*S)
    return bm


def by_sb(bm: BehaviorMap) -> dict[str, list[tuple[str, str]]]:
    out: dict[str, list[tuple[str, str]]] = {}
    for ba in bm.bas:
        out.setdefault(ba.semantic_behavior or "injected", []).append((ba.EB_type, ba.source_sas[0] if ba.source_sas else ""))
    return {k: sorted(v) for k, v in out.items()}


# --- graph side -----------------------------------------------------------------------------------------

#: variables each bundled query is run with (initBindings); all others are unanchored listing queries
BOUND = {"list_items": {"list"}, "alg1_continuous": {"sb"}, "alg2_sb": {"sb"}, "alg2_filter_tree": {"target"},
         "map_sa_annotations": {"p"}, "map_sa_list_annotations": {"p"}}


def _unanchored_paths(node, bound: set) -> list:
    """Property-path triples that rdflib would evaluate with both ends unbound (a scan of the whole graph).

    Mirrors rdflib's evaluation: BGP triples in their (reordered) order; LeftJoin and lazy Join evaluate
    their right part with the bindings of the left part; a non-lazy Join evaluates both parts apart.
    """
    problems: list = []

    def isvar(x) -> bool:
        return isinstance(x, (Variable, BNode))

    def walk(n, b: set) -> set:
        if isinstance(n, CompValue):
            if n.name == "BGP":
                b = set(b)
                for s, p, o in n.triples:
                    if isinstance(p, RDFPath) and isvar(s) and s not in b and isvar(o) and o not in b:
                        problems.append((s, p, o))
                    b |= {x for x in (s, p, o) if isvar(x)}
                return b
            if n.name in ("Join", "LeftJoin"):
                b1 = walk(n.p1, b)
                b2 = walk(n.p2, b1 if (n.name == "LeftJoin" or n.get("lazy")) else b)
                return b1 | b2
            out = set(b)
            for k, v in n.items():
                if k not in ("_vars", "PV"):
                    out |= walk(v, b)
            return out
        if isinstance(n, (list, tuple)):
            out = set(b)
            for x in n:
                out |= walk(x, b)
            return out
        return set(b)

    walk(node, bound)
    return problems


def test_every_bundled_query_is_prepared_and_anchored():
    names = sorted(p.stem for p in Path(resources.query_path("sb_list")).parent.glob("*.rq"))
    assert {"alg1_continuous", "alg2_sb", "alg2_filter_tree", "list_items", "map_sas"} <= set(names)
    for name in names:
        q = _prepared(name)
        assert _unanchored_paths(q.algebra, {Variable(v) for v in BOUND.get(name, ())}) == [], name


def test_algorithm1_matches_table1_continuous_column(lab):
    assert {sb for sb in lab.semantic_behaviors if lab.is_continuous(sb)} == {"SB_11", "SB_12", "SB_13"}
    assert len(lab.semantic_behaviors) == 13


def test_rdf_lists_are_read_in_order(lab):
    (drive,) = lab.bas_of("SB_2")
    assert drive.EB_parameter_type == ("translational speed limit", "rotational speed limit", "direction array")
    assert drive.EB_parameter_value[:2] == pytest.approx((2.0, math.radians(40)))
    assert drive.EB_parameter_value[2] == (1.0, 0.0)
    (front,) = [b for b in lab.bas_of("SB_6") if b.source_sas == ("P_B",)]
    # AreaInDirection((-1, 0), 1.5, 1.0) on the pillar at B (x 8.7-9.3, y 10.15-10.75)
    assert front.polygon.bounds == pytest.approx((7.2, 9.95, 8.7, 10.95))


# --- Table 1 on paper_lab -------------------------------------------------------------------------------

def test_table1_on_paper_lab_gives_the_expected_bas(lab):
    got = by_sb(lab)
    assert got["SB_1"] == [("stop", "G1")]
    assert got["SB_2"] == [("drive", "L1")]
    assert got["SB_3"] == [("avoid", "W_inner")]                   # the wall along L1
    assert got["SB_4"] == [("avoid", "P2"), ("avoid", "P_B")]       # pillars intruding into L1
    assert got["SB_5"] == [("avoid", "FA_bench")]                  # functional area on L1
    assert got["SB_6"] == [("avoid", "P2"), ("avoid", "P4"), ("avoid", "P_B")]    # every pillar on a lane
    assert got["SB_7"] == [("avoid", "FA_bench"), ("avoid", "FA_couches"), ("avoid", "FA_table")]
    assert got["SB_8"] == [("avoid", "L1"), ("avoid", "L1")]       # the ring around L1, cut in two
    assert got["SB_9"] == [("no_enter", w) for w in ("W_bottom", "W_inner", "W_left", "W_right", "W_top")]
    assert got["SB_10"] == [("no_enter", p) for p in ("P2", "P3", "P4", "P_B")]
    assert not any(sb in got for sb in ("SB_11", "SB_12", "SB_13"))  # no human, no laser point yet
    assert Counter(b.EB_type for b in lab.bas) == {"avoid": 12, "no_enter": 9, "stop": 1, "drive": 1}
    ring = [b.polygon for b in lab.bas_of("SB_8")]
    assert all(not p.interiors for p in ring)
    assert sum(p.area for p in ring) == pytest.approx(box(1, 10, 22, 12.5).buffer(0.5, quad_segs=8).area - 21 * 2.5)
    assert all(b.remove_at_every_loop is False for b in lab.bas)
    assert {b.intention_type for b in lab.bas} == {"CompleteTask", "Progress", "Safety", "NoDamage"}


def test_destination_change_regenerates_by_itself(lab):
    assert lab.bas
    regen = lab.stats["regenerations"]
    lab.set_robot_pose(20.5, 11.25, -math.pi / 2)  # the robot has reached G1
    lab.set_destination("G2")                     # §5.2.3: the goal moves from G1 to G2
    got = by_sb(lab)
    assert lab.stats["regenerations"] == regen + 1   # plans are compiled once: no SPARQL (runtime has no graph)
    assert got["SB_1"] == [("stop", "G2")]
    assert got["SB_2"] == [("drive", "L2")]
    assert got["SB_3"] == [("avoid", "W_bottom")]  # "additional orange avoid areas at the bottom of G2"
    (drive,) = lab.bas_of("SB_2")
    assert drive.parameter("direction array") == (0.0, -1.0)  # "the robot now moves downward"
    # and on to G6 along L7
    lab.set_robot_pose(20.5, 2.0, math.pi)
    lab.set_destination("G6")
    (drive,) = lab.bas_of("SB_2")
    assert drive.source_sas == ("L7",) and drive.parameter("direction array") == (-1.0, 0.0)
    assert lab.destination == "G6"
    assert [s.id for s in lab.store.by_class("https://w3id.org/kgcop#Destination")] == ["G6"]


def test_moving_a_human_moves_its_bas_and_leaves_static_bas_untouched(lab):
    lab.add_displaceable("human_1", "Human", Point(12.0, 11.25).buffer(0.25))
    lab.tick(0.0)
    static = {b.id: b for b in lab.bas if not b.remove_at_every_loop}
    before = {b.id: b.polygon.centroid.x for b in lab.bas if b.remove_at_every_loop}
    assert sorted(b.semantic_behavior for b in lab.bas if b.remove_at_every_loop) == ["SB_11", "SB_12"]
    regen, evals = (lab.stats[k] for k in ("regenerations", "continuous_evaluations"))

    lab.update_displaceable("human_1", Point(10.0, 11.25).buffer(0.25))
    lab.tick(0.1)
    moved = {b.id: b for b in lab.bas if b.remove_at_every_loop}
    assert set(moved) == set(before)
    for i, b in moved.items():
        assert b.polygon.centroid.x < before[i] - 1.0  # followed the human 2 m to the left
        assert b.remove_at_every_loop and b.source_sas == ("human_1",)
    now_static = {b.id: b for b in lab.bas if not b.remove_at_every_loop}
    assert now_static.keys() == static.keys()
    assert all(now_static[k] is static[k] for k in static)  # the very same objects
    assert lab.stats["regenerations"] == regen
    # SB_11 and SB_12 (on humans); SB_13 (on laser points, none of which moved) keeps its BAs
    assert lab.stats["continuous_evaluations"] == evals + 2
    assert lab.stats["last_tick_reevaluated_sbs"] == 2
    lab.tick(0.2)  # nothing moved: nothing re-evaluated
    assert lab.stats["last_tick_reevaluated_sbs"] == 0
    lab.set_robot_pose(3.0, 11.25, 0.0)   # the comfort zones point toward the robot: SB_11, SB_12 again
    lab.tick(0.3)
    assert lab.stats["last_tick_reevaluated_sbs"] == 2


def test_only_continuous_sbs_whose_inputs_moved_are_reevaluated(lab):
    from shapely.geometry import MultiPoint
    lab.add_displaceable("human_1", "Human", Point(12.0, 11.25).buffer(0.25))
    lab.add_displaceable("laser", "UnclassifiedLaserpoint", MultiPoint([(9.0, 12.0), (9.1, 12.0)]))
    lab.tick(0.0)
    human_bas = {b.id: b for b in lab.bas if b.semantic_behavior in ("SB_11", "SB_12")}
    lab.update_displaceable("laser", MultiPoint([(9.0, 12.2), (9.1, 12.2)]))
    lab.tick(0.1)
    assert lab.stats["last_tick_reevaluated_sbs"] == 1  # SB_13 only
    assert all(human_bas[b.id] is b for b in lab.bas if b.semantic_behavior in ("SB_11", "SB_12"))
    (laser_ba,) = lab.bas_of("SB_13")
    assert laser_ba.polygon.bounds[1] == pytest.approx(12.1, abs=1e-6)  # follows the points (buffer 0.1)
    lab.update_sa("human_1", annotations={"label": "visitor"})   # an in-place change counts as a change
    lab.tick(0.2)
    assert lab.stats["last_tick_reevaluated_sbs"] == 2
    lab.remove_displaceable("human_1")
    lab.tick(0.3)
    assert not lab.bas_of("SB_11") and not lab.bas_of("SB_12")


def test_bas_near_is_bas_filtered_by_intersection_in_order(lab):
    lab.add_displaceable("human_1", "Human", Point(12.0, 11.25).buffer(0.25))
    lab.inject({"EB_type": "stop", "intention_type": "NoDamage", "coordinates_x": [11, 13, 13, 11],
                "coordinates_y": [10, 10, 12, 12]}, now=0.0)
    for region in (Point(12.0, 11.25).buffer(2.0), Point(3.0, 11.0).buffer(1.0), Point(-50, -50).buffer(1.0),
                   Point(10.0, 8.0).buffer(30.0)):
        assert [b.id for b in lab.bas_near(region)] == [b.id for b in lab.bas if b.polygon.intersects(region)]
    lab.set_destination("G2")  # a regeneration rebuilds the index
    region = Point(12.0, 11.25).buffer(3.0)
    assert [b.id for b in lab.bas_near(region)] == [b.id for b in lab.bas if b.polygon.intersects(region)]


def test_comfort_zone_is_elongated_toward_the_robot(lab):
    lab.add_displaceable("h", "Human", Point(8.0, 11.25).buffer(0.25))
    (zone,) = [b.polygon for b in lab.bas_of("SB_11")]   # radius 1.0, length 2.0, robot at x = 2.5
    assert zone.bounds[0] == pytest.approx(8.0 - 3.0, abs=1e-6)
    assert zone.bounds[2] == pytest.approx(8.0 + 1.0, abs=1e-6)
    lab.set_robot_pose(14.0, 11.25, math.pi)
    (zone,) = [b.polygon for b in lab.bas_of("SB_11")]
    assert zone.bounds[2] == pytest.approx(8.0 + 3.0, abs=1e-6)


def test_unclassified_laser_points_become_no_enter_areas(lab):
    pts = MultiPoint([(15.0, 11.0), (15.05, 11.0), (16.0, 10.5)])
    lab.add_displaceable("laser", "UnclassifiedLaserpoint", pts)
    areas = lab.bas_of("SB_13")
    assert len(areas) == 2  # two nearby points merge into one buffer, the far one is separate
    assert all(a.EB_type == "no_enter" and a.remove_at_every_loop for a in areas)
    regen = lab.stats["regenerations"]
    lab.remove_displaceable("laser")
    assert lab.bas_of("SB_13") == [] and lab.stats["regenerations"] == regen


def test_per_tick_path_runs_no_sparql(lab, monkeypatch):
    lab.add_displaceable("h", "Human", Point(8.0, 11.25).buffer(0.25))
    lab.tick(0.0)

    def refuse(*a, **k):
        raise AssertionError("SPARQL on the per-tick path")
    monkeypatch.setattr(Graph, "query", refuse)
    monkeypatch.setattr("kgcop.knowledge.compiler.prepareQuery", refuse)
    for i in range(5):
        lab.set_robot_pose(3.0 + 0.1 * i, 11.25, 0.0)
        lab.update_displaceable("h", Point(8.0 - 0.1 * i, 11.25).buffer(0.25))
        lab.tick(0.1 * i)
    lab.add_displaceable("h2", "Human", Point(5.0, 11.0).buffer(0.25))
    lab.add_displaceable("pts", "UnclassifiedLaserpoint", MultiPoint([(6, 11)]))
    lab.remove_displaceable("h2")
    lab.tick(1.0)
    lab.set_destination("G2")  # a full regeneration re-runs geometry only
    assert lab.bas


def test_update_sa_of_a_static_sa_regenerates_by_itself(lab):
    assert lab.bas
    regen = lab.stats["regenerations"]
    lab.update_sa("P_B", box(8.7, 10.25, 9.3, 10.85))  # the pillar moves up by 0.1 m (a map edit)
    (front,) = [b for b in lab.bas_of("SB_6") if b.source_sas == ("P_B",)]
    assert lab.stats["regenerations"] == regen + 1
    assert front.polygon.bounds[1] == pytest.approx(10.05)
    lab.update_sa("L1", annotations={"direction": (1.0, 0.0)})
    assert lab.bas
    assert lab.stats["regenerations"] == regen + 2


def test_update_displaceable_refuses_static_sas(lab):
    with pytest.raises(InvalidInput, match="not displaceable"):
        lab.update_displaceable("P_B", box(0, 0, 1, 1))
    with pytest.raises(InvalidInput, match="no SA"):
        lab.update_displaceable("nobody", Point(0, 0))
    with pytest.raises(InvalidInput, match="not a semantic annotation class"):
        lab.add_displaceable("x", "Trashbin", Point(0, 0).buffer(0.2))
    with pytest.raises(InvalidInput, match="not a Goal"):
        lab.set_destination("L1")


def test_adding_and_removing_behaviors_regenerates(lab):
    assert lab.bas
    regen = lab.stats["regenerations"]
    extra = Graph().parse(data="""
        @prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
        :SB_goals kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( "1 km/h" 0.2 ) ;
            kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ;
                kg:execute_transformation_on [ kg:SA_type kg:Goal ] ; kg:transformation_parameter_value ( "20 cm" ) ] .
    """, format="turtle")
    assert add_behaviors(lab, extra) == ["SB_goals"]
    goals = lab.bas_of("SB_goals")
    assert lab.stats["regenerations"] == regen + 1
    assert sorted(b.source_sas[0] for b in goals) == ["G1", "G2", "G3", "G4", "G5", "G6"]
    assert goals[0].EB_parameter_value == pytest.approx((1 / 3.6, 0.2))
    assert goals[0].polygon.bounds == pytest.approx((19.8, 9.85, 21.2, 12.65))
    lab.remove_behavior("SB_goals")
    assert not any(b.semantic_behavior == "SB_goals" for b in lab.bas)
    assert lab.stats["regenerations"] == regen + 2
    lab.remove_behavior("SB_9")
    assert not any(b.semantic_behavior == "SB_9" for b in lab.bas)


def test_bad_behaviors_are_refused_with_the_node_named(lab_graph):
    base = Graph() + lab_graph
    bad = Graph().parse(data="""
        @prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
        :SB_bad kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( "2 m" 0.2 ) ;
            kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
                kg:execute_transformation_on [ kg:SA_type kg:Wall ] ; kg:transformation_parameter_value () ] .
    """, format="turtle")
    with pytest.raises(InvalidInput, match="SB_bad") as exc:
        behavior_map(base + bad)
    assert "speed" in str(exc.value)
    bm = behavior_map(lab_graph)
    before = bm.semantic_behaviors
    with pytest.raises(InvalidInput):
        add_behaviors(bm, bad)
    assert bm.semantic_behaviors == before and bm.bas  # nothing changed


# --- Figure 2 ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("variant", ["A", "B"])
def test_figure2_the_stop_marking_decides_which_bas_exist(variant):
    bm = from_files([DATA / "maps" / f"figure2_{variant}.geojson", DATA / "behaviors" / "figure2.ttl"])
    got = by_sb(bm)
    assert got["SB_fig2_drive"] == [("drive", "L1")]
    assert got["SB_fig2_avoid_other_robot"] == [("avoid", "R2")]
    if variant == "A":
        assert got["SB_fig2_stop_at_marking"] == [("stop", "SM1")]
    else:  # the marking is in the other robot's lane: SB "stop at the marking in our lane" is not relevant
        assert "SB_fig2_stop_at_marking" not in got


def test_figure2_moving_the_marking_at_runtime():
    bm = from_files([DATA / "maps" / "figure2_A.geojson", DATA / "behaviors" / "figure2.ttl"])
    assert [b.source_sas for b in bm.bas_of("SB_fig2_stop_at_marking")] == [("SM1",)]
    regen = bm.stats["regenerations"]
    bm.update_sa("SM1", "POLYGON ((0 -6, 3 -6, 3 -4.5, 0 -4.5, 0 -6))")  # where map B has it
    assert bm.bas_of("SB_fig2_stop_at_marking") == []
    assert bm.stats["regenerations"] == regen + 1


# --- inheritance ---------------------------------------------------------------------------------------

def test_wooden_wall_is_matched_by_sbs_written_for_wall(tmp_path):
    (tmp_path / "map.ttl").write_text("""
        @prefix kg: <https://w3id.org/kgcop#> . @prefix geo: <http://www.opengis.net/ont/geosparql#> .
        @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> . @prefix : <https://w3id.org/kgcop/app/> .
        :WoodenWall rdfs:subClassOf kg:Wall .
        :W1 a :WoodenWall ; geo:hasGeometry [ geo:asWKT "POLYGON ((0 0, 4 0, 4 0.2, 0 0.2, 0 0))"^^geo:wktLiteral ] .
        :W2 a kg:Wall ; geo:hasGeometry [ geo:asWKT "POLYGON ((0 5, 4 5, 4 5.2, 0 5.2, 0 5))"^^geo:wktLiteral ] .
    """)
    (tmp_path / "sb.ttl").write_text("""
        @prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
        :SB_walls kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
            kg:description_geometry_BA :AE . :AE kg:transformation_query kg:SQ_EqualArea ;
            kg:execute_transformation_on :SA_wall ; kg:transformation_parameter_value () .
        :SA_wall kg:SA_type kg:Wall ; kg:displaceable false .
    """)
    for infer in (True, False):  # the engine follows rdfs:subClassOf itself
        bm = from_files([tmp_path / "map.ttl", tmp_path / "sb.ttl"], infer=infer)
        assert sorted(b.source_sas[0] for b in bm.bas) == ["W1", "W2"]
        assert not bm.store.get("W1").displaceable
    # a perception-created SA of the subclass is matched too (class closure from the load-time table)
    bm.add_sa("W3", "WoodenWall", box(10, 0, 11, 1))
    assert sorted(b.source_sas[0] for b in bm.bas) == ["W1", "W2", "W3"]


# --- injected BAs (§5.2.2) ------------------------------------------------------------------------------

BA_1 = {"EB_type": "avoid", "EB_parameter_type": ["translational speed limit", "rotational speed limit"],
        "EB_parameter_value": ["0.2 m/s", "0.35 rad/s"], "intention_type": "Safety",
        "coordinates_x": [6.0, 7.0, 7.0, 6.0], "coordinates_y": [10.5, 10.5, 11.5, 11.5],
        "remove_at_every_loop": False}
BA_2 = {"EB_type": "stop", "EB_parameter_type": [], "EB_parameter_value": [], "intention_type": "NoDamage",
        "coordinates_x": [2.0, 3.0, 3.0, 2.0], "coordinates_y": [10.75, 10.75, 11.75, 11.75],
        "remove_at_every_loop": False}


def test_injected_bas_with_and_without_lifetime(lab):
    lab.tick(10.0)
    a = lab.inject(BA_1, now=10.0)
    b = lab.inject(BA_2, lifetime=4.0, now=10.0)
    ids = {x.id: x for x in lab.bas}
    assert ids[a].EB_parameter_value == pytest.approx((0.2, 0.35)) and ids[a].semantic_behavior is None
    assert ids[b].expires_at == pytest.approx(14.0)
    regen = lab.stats["regenerations"]
    lab.tick(13.9)
    assert b in {x.id for x in lab.bas}
    lab.tick(14.0)
    assert b not in {x.id for x in lab.bas} and a in {x.id for x in lab.bas}
    assert lab.stats["regenerations"] == regen
    lab.remove_injected(a)
    assert a not in {x.id for x in lab.bas}
    with pytest.raises(InvalidInput):
        lab.remove_injected(a)
    once = lab.inject({**BA_2, "remove_at_every_loop": True}, now=20.0)
    assert once in {x.id for x in lab.bas}
    lab.tick(20.1)
    assert once not in {x.id for x in lab.bas}


@pytest.mark.parametrize("change", [
    {"coordinates_x": [6.0, float("nan"), 7.0, 6.0]},
    {"coordinates_x": [6.0, 7.0], "coordinates_y": [10.5, 10.5]},
    {"coordinates_x": [6.0, 7.0, 6.0, 7.0]},                       # a bow tie
    {"coordinates_x": [6.0, 7.0, 7.0]},                            # lengths differ
    {"coordinates_x": "6 7 7 6"},
    {"EB_type": "drive forward"},
    {"intention_type": "Hurry"},
    {"EB_parameter_value": ["0.2 m", "0.35 rad/s"]},               # wrong kind of unit
    {"EB_parameter_value": ["0.2 m/s"]},                           # one value missing
    {"EB_parameter_type": ["speed", "rotational speed limit"]},    # unknown parameter type
    {"remove_at_every_loop": "no"},
])
def test_invalid_injected_ba_leaves_the_map_intact(lab, change):
    before = [(b.id, b.coordinates_x) for b in lab.bas]
    with pytest.raises(InvalidInput):
        lab.inject({**BA_1, **change}, now=0.0)
    assert [(b.id, b.coordinates_x) for b in lab.bas] == before
    with pytest.raises(InvalidInput):
        lab.inject(BA_1, lifetime=float("nan"), now=0.0)


def test_geojson_of_the_behavior_map(lab):
    fc = bas_to_geojson(lab.bas)
    assert fc["type"] == "FeatureCollection" and len(fc["features"]) == len(lab.bas)
    f = next(f for f in fc["features"] if f["properties"]["semantic_behavior"] == "SB_2")
    ring = f["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and len(ring) == 5
    assert f["properties"]["EB_parameter_value"][2] == [1.0, 0.0]
    assert set(f["properties"]) >= {"EB_type", "EB_parameter_type", "EB_parameter_value", "intention_type",
                                    "coordinates_x", "coordinates_y", "remove_at_every_loop", "semantic_behavior",
                                    "source_sas", "id"}


# --- the bundled map and the synthetic maps ----------------------------------------------------------------

def test_paper_lab_is_a_valid_map_for_the_experiments(lab):
    sas = {s.id: s for s in lab.store}
    assert all(s.geometry.is_valid and s.geometry.geom_type == "Polygon" for s in sas.values())
    lanes = {i: s.geometry for i, s in sas.items() if s.is_a("https://w3id.org/kgcop#Lane")}
    for i, lane in lanes.items():
        rect = lane.minimum_rotated_rectangle
        (x0, y0), (x1, y1), (x2, y2) = list(rect.exterior.coords)[:3]
        assert min(math.dist((x0, y0), (x1, y1)), math.dist((x1, y1), (x2, y2))) >= 2.4, i  # 4 robot radii
        assert "direction" in sas[i].annotations
    home = {"G1": "L1", "G2": "L2", "G3": "L4", "G4": "L5", "G5": "L6", "G6": "L7"}
    for goal, lane in home.items():
        assert lanes[lane].contains(sas[goal].geometry), goal
    assert lanes["L2"].contains(sas["G1"].geometry) and lanes["L7"].contains(sas["G2"].geometry)  # the route
    assert lanes["L2"].intersects(sas["W_bottom"].geometry)   # L2 reaches the bottom wall (§5.2.3)
    assert lanes["L1"].intersection(sas["P_B"].geometry).bounds[3] - 10.0 == pytest.approx(0.75)  # B
    assert lanes["L1"].contains(Point(S[0], S[1]).buffer(0.3))


@pytest.mark.parametrize("n", [8, 100, 1000])
def test_synthetic_warehouse(n):
    from shapely.geometry import shape

    from kgcop.tools.synthetic import first_goal_and_start, make_warehouse
    wh = make_warehouse(n, seed=3)
    assert len(wh["features"]) == n and wh == make_warehouse(n, seed=3)
    geoms = {f["properties"]["id"]: (f["properties"]["SA_type"], shape(f["geometry"])) for f in wh["features"]}
    assert len(geoms) == n and all(g.is_valid for _, g in geoms.values())
    goal, (x, y, _) = first_goal_and_start(wh)
    lane = next(g for t, g in geoms.values() if t == "Lane" and g.contains(geoms[goal][1]))
    assert lane.contains(Point(x, y).buffer(0.3))


def test_wkt_given_at_runtime_gets_the_loaders_checks(lab):
    from kgcop.errors import InvalidInput

    deep = "GEOMETRYCOLLECTION (" * 40 + "POINT (1 1)" + ")" * 40   # GEOS recursion: refused unparsed
    before = lab.bas
    with pytest.raises(InvalidInput, match="nested more than"):
        lab.add_sa("deep", "Pillar", deep)
    with pytest.raises(InvalidInput, match="not valid"):
        lab.update_sa("L1", "POLYGON ((0 0, 1e13 0, 1e13 1, 0 1, 0 0))")
    assert "deep" not in lab.store and [b.id for b in lab.bas] == [b.id for b in before]
