"""Behavior maps as RDF (issue 15): the round trip, SPARQL questions over map + SBs + behavior map, GeoSPARQL
filter functions, and Algorithm 2 written as one GeoSPARQL query per SB against the compiled plans."""
from __future__ import annotations

import datetime as dt

import pytest
import shapely
from rdflib import BNode, Graph
from rdflib.namespace import RDF
from shapely.geometry import Point

from kgcop.assembly import build_behavior_map
from kgcop.cli import main
from kgcop.errors import InvalidInput
from kgcop.knowledge import compile_knowledge, load_application
from kgcop.knowledge import geosparql as gs
from kgcop.knowledge.rdf_out import behavior_map_graph, read_behavior_map
from kgcop.knowledge.vocab import APP, GEO, KG
from kgcop.runtime.behavior_map import BehaviorMap
from kgcop.testing import MapBuilder, paper_files, rect

SBS = """\
@prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .

:SA_lane kg:SA_type kg:Lane ; kg:displaceable false .
:SA_robot kg:SA_type kg:Robot ; kg:displaceable true .
:SA_destination kg:SA_type kg:Destination ; kg:displaceable false .
:SA_pillar kg:SA_type kg:Pillar ; kg:displaceable false .
:SA_fa kg:SA_type kg:FunctionalArea ; kg:displaceable false .
:SA_wall kg:SA_type kg:Wall ; kg:displaceable false .
:own_lane kg:filter_SQ kg:Contains ; kg:first_argument :lane_to_goal ; kg:second_argument :SA_robot .
:lane_to_goal kg:filter_SQ kg:Contains ; kg:first_argument :SA_lane ; kg:second_argument :SA_destination .
:pillars_in_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_pillar ; kg:second_argument :SA_lane .
:fas_in_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_fa ; kg:second_argument :SA_lane .

:SB_drive rdfs:label "drive on the lane to the goal" ; kg:execute_EB kg:EB_drive ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "1.0 m/s" "40 deg/s" "toward_destination" ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :own_lane ; kg:transformation_parameter_value () ] .
:SB_stay rdfs:label "stay in the lane" ; kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( 0.5 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_AroundArea ;
        kg:execute_transformation_on :own_lane ; kg:transformation_parameter_value ( "50 cm" ) ] .
:SB_pillar rdfs:label "slow down in front of pillars" ; kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ;
    kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_AreaInDirection ;
        kg:execute_transformation_on :pillars_in_lanes ; kg:transformation_parameter_value ( ( -1 0 ) 1.5 1.0 ) ] .
:SB_table rdfs:label "slow down at tables" ; kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ;
    kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ;
        kg:execute_transformation_on :fas_in_lanes ; kg:transformation_parameter_value ( 0.2 ) ] .
:SB_walls rdfs:label "never touch walls" ; kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ;
    kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_wall ; kg:transformation_parameter_value () ] .
:SB_goal rdfs:label "stop at the goal" ; kg:execute_EB kg:EB_stop ; kg:intention_type kg:CompleteTask ;
    kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_destination ; kg:transformation_parameter_value () ] .
"""


def two_lanes(tmp_path):
    """Lanes L1 (y 0-2.5) and L3 (y 5-7.5) with a wall between them, a pillar in L3, a table in L1, G3 in L3."""
    m = MapBuilder()
    m.lane("L1", rect(0, 0, 20, 2.5), direction=(1, 0)).lane("L3", rect(0, 5, 20, 7.5), direction=(1, 0))
    m.wall("W_mid", rect(0, 3.5, 20, 4.0)).pillar("P1", rect(10, 7.0, 10.6, 7.6))
    m.functional_area("FA_table", rect(6, 2.2, 8, 2.8)).goal("G3", rect(17, 5, 18.5, 7.5))
    m.walls_around(rect(0, 0, 20, 7.5))
    mp = m.write(tmp_path / "two_lanes.geojson")
    sb = tmp_path / "sbs.ttl"
    sb.write_text(SBS)
    return [str(mp), str(sb)]


def test_behavior_map_round_trip_keeps_every_field_and_the_provenance(tmp_path):
    files = two_lanes(tmp_path)
    bm = build_behavior_map(files, goal="G3")
    bm.set_robot_pose(3.0, 6.25, 0.0)
    bas = bm.bas
    assert {b.EB_type for b in bas} == {"drive", "avoid", "no_enter", "stop"}
    when = dt.datetime(2024, 5, 1, 10, 0, tzinfo=dt.UTC)
    g = behavior_map_graph(bas, bm.knowledge, generated_at=when, files=files, destination="G3", robot=(3, 6.25, 0))
    for fmt in ("turtle", "json-ld", "nt"):
        back = read_behavior_map(Graph().parse(data=g.serialize(format=fmt), format=fmt))
        assert [b.to_dict() for b in back] == [b.to_dict() for b in sorted(bas, key=lambda b: b.id)], fmt
    # PROV and GeoSPARQL on every BA
    q = """PREFIX kg: <https://w3id.org/kgcop#> PREFIX prov: <http://www.w3.org/ns/prov#>
           PREFIX geo: <http://www.opengis.net/ont/geosparql#>
           SELECT ?ba ?sb ?t ?w WHERE { ?ba a kg:BehaviorArea ; kg:semantic_behavior ?sb ; prov:wasDerivedFrom ?sb ;
               prov:generatedAtTime ?t ; geo:hasGeometry/geo:asWKT ?w ; prov:wasGeneratedBy ?act .
               ?act a prov:Activity ; kg:destination_goal <https://w3id.org/kgcop/app/G3> . }"""
    rows = list(g.query(q))
    assert len(rows) == len(bas)
    for r in rows:
        assert r.t.toPython() == when and r.w.datatype == GEO.wktLiteral
        ba = next(b for b in bas if str(r.ba).endswith(b.id))
        assert gs.to_geometry(r.w).equals_exact(ba.polygon, 1e-9)


def test_which_sbs_put_a_speed_limit_on_lane_L3(tmp_path):
    """Load map + SBs + behavior map into one graph and ask, spatially, which SBs limit the speed on L3."""
    files = two_lanes(tmp_path)
    out = tmp_path / "bm.ttl"
    assert main(["behavior-map", "--map", files[0], "--behaviors", files[1], "--goal", "G3",
                 "--robot", "3,6.25,0", "--out", str(out)]) == 0
    graph = load_application([*files, str(out)])     # one graph: ontology, map, SBs, behavior map
    question = """
        PREFIX kg: <https://w3id.org/kgcop#>   PREFIX prov: <http://www.w3.org/ns/prov#>
        PREFIX geo: <http://www.opengis.net/ont/geosparql#> PREFIX geof: <http://www.opengis.net/def/function/geosparql/>
        PREFIX rdf: <http://www.w3.org/1999/02/22-rdf-syntax-ns#> PREFIX app: <https://w3id.org/kgcop/app/>
        PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
        SELECT DISTINCT ?sb ?label WHERE {
            ?ba a kg:BehaviorArea ; prov:wasDerivedFrom ?sb ;
                kg:EB_parameter_type/rdf:rest*/rdf:first kg:TranslationalSpeedLimit ;
                geo:hasGeometry/geo:asWKT ?area .
            ?sb a kg:SemanticBehavior ; rdfs:label ?label .
            app:L3 geo:hasGeometry/geo:asWKT ?lane .
            FILTER(geof:sfIntersects(?area, ?lane) && !geof:sfTouches(?area, ?lane))
        } ORDER BY ?sb"""
    answer = {str(r.sb).rsplit("/", 1)[-1] for r in graph.query(question)}
    # the drive area on L3 and the pillar's avoid area in L3 limit the speed there; the band around L3
    # (SB_stay) only touches it, the table's avoid area is on L1, the walls carry no speed limit
    assert answer == {"SB_drive", "SB_pillar"}
    # the compiled knowledge still reads the same SBs from that graph (the BAs are not mistaken for SBs/EBs)
    k = compile_knowledge(graph)
    assert set(k.plans) == {"SB_drive", "SB_stay", "SB_pillar", "SB_table", "SB_walls", "SB_goal"}
    assert k.vocabulary.elementary_behaviors["avoid"] == ("translational speed limit", "rotational speed limit")


def test_geosparql_functions_are_backed_by_shapely():
    g = Graph()
    q = """PREFIX geof: <http://www.opengis.net/def/function/geosparql/>
           PREFIX geo: <http://www.opengis.net/ont/geosparql#> PREFIX uom: <http://www.opengis.net/def/uom/OGC/1.0/>
           PREFIX kgf: <https://w3id.org/kgcop/function#>
           SELECT ?i ?c ?w ?d ?a ?buf ?ring WHERE {
             BIND("POLYGON ((0 0, 4 0, 4 4, 0 4, 0 0))"^^geo:wktLiteral AS ?sq)
             BIND("<http://www.opengis.net/def/crs/OGC/1.3/CRS84> POINT (1 1)"^^geo:wktLiteral AS ?p)
             BIND(geof:sfIntersects(?sq, ?p) AS ?i) BIND(geof:sfContains(?sq, ?p) AS ?c) BIND(geof:sfWithin(?sq, ?p) AS ?w)
             BIND(geof:distance(?p, "POINT (1 5)"^^geo:wktLiteral, uom:metre) AS ?d)
             BIND(geof:area(geof:buffer(?sq, 1, uom:metre)) AS ?a)
             BIND(geof:buffer(?p, 0.5) AS ?buf) BIND(kgf:aroundArea(?sq, 1.0) AS ?ring) }"""
    (r,) = list(g.query(q))
    assert (r.i.toPython(), r.c.toPython(), r.w.toPython()) == (True, True, False)
    assert r.d.toPython() == pytest.approx(4.0)
    assert r.a.toPython() == pytest.approx(16 + 16 + 3.1214, abs=0.01)   # 8 segments per quarter circle
    assert gs.to_geometry(r.buf).area == pytest.approx(Point(1, 1).buffer(0.5, quad_segs=8).area)
    assert gs.to_geometry(r.ring).area == pytest.approx(r.a.toPython() - 16)


def _with_robot_and_destination(graph: Graph, pose, goal: str, humans=()) -> Graph:
    g = Graph()
    g += graph
    for sa_id, cls, geom in (("robot", KG.Robot, Point(pose[0], pose[1]).buffer(0.3, quad_segs=8)), *humans):
        node, gnode = APP[sa_id], BNode()
        g.add((node, RDF.type, cls))
        g.add((node, GEO.hasGeometry, gnode))
        g.add((gnode, GEO.asWKT, gs.wkt_literal(geom)))
    g.add((APP[goal], RDF.type, KG.Destination))
    return g


@pytest.mark.slow
@pytest.mark.parametrize("pose, goal", [((20.5, 6.0, 1.57), "G1"), ((2.5, 11.25, 0.0), "G1"),
                                        ((10.0, 2.25, 3.14), "G2"), ((12.25, 6.0, 1.57), "G5")])
def test_algorithm2_as_one_geosparql_query_per_sb_gives_the_compiled_plans_bas(pose, goal):
    """The reference reading of "SPARQL implements Algorithm 2", on the paper map with Table 1: one GeoSPARQL
    query per SB (FSQs as FILTER EXISTS over geof:sf*, the TSQ as a BIND) yields exactly the BAs of the
    compiled plans — same SBs, same SAs, same EB type and intention, same areas."""
    files = [str(p) for p in paper_files()]
    graph = load_application(files)
    k = compile_knowledge(graph, files=files)
    human = ("human_1", KG.Human, Point(pose[0] + 1.5, pose[1] + 0.4).buffer(0.25, quad_segs=8))
    bm = BehaviorMap(k)
    bm.set_destination(goal)
    bm.set_robot_pose(*pose)
    bm.add_displaceable(human[0], "Human", human[2])
    bas = bm.generate()
    g = _with_robot_and_destination(graph, pose, goal, humans=[human])
    compared = 0
    lane_relative = set()
    for sb in gs.sb_nodes(g):
        sid = str(sb).rsplit("/", 1)[-1]
        got = {r.sa: r for r in gs.evaluate_sb(g, sb)}
        if got and "?lane_dx" in gs.algorithm2_query(g, sb):
            lane_relative.add(sid)      # "in front of" = against the direction of the SA's lane
        mine: dict[str, list] = {}
        for b in bas:
            if b.semantic_behavior == sid:
                mine.setdefault(b.source_sas[0], []).append(b)
        assert set(got) == set(mine), sid
        for sa, parts in mine.items():
            union = shapely.union_all([b.polygon for b in parts])
            assert union.symmetric_difference(got[sa].area).area < 1e-6, (sid, sa)
            assert {(b.EB_type, b.intention_type) for b in parts} == {(got[sa].eb_type, got[sa].intention)}
            compared += 1
    assert compared >= 15
    assert lane_relative == {"SB_6", "SB_7"}     # their TSQs were compared with lane-relative directions
    assert any(b.semantic_behavior in ("SB_11", "SB_12") for b in bas)   # HumanInDirection was compared too


def test_a_symbolic_tsq_parameter_has_no_query_form(tmp_path):
    ttl = SBS.replace("( ( -1 0 ) 1.5 1.0 )", '( "toward_destination" 1.5 1.0 )')
    files = two_lanes(tmp_path)
    (tmp_path / "sbs.ttl").write_text(ttl)
    graph = load_application(files)
    with pytest.raises(InvalidInput, match="symbolic"):
        gs.algorithm2_query(graph, APP["SB_pillar"])
