"""JSON-LD as the paper writes it (§4.1): the bundled context, Table 1 in JSON-LD and Turtle, GeoJSON maps."""
from __future__ import annotations

import json

import pytest
from rdflib import Graph, Literal
from rdflib.collection import Collection
from rdflib.compare import isomorphic, to_isomorphic
from rdflib.namespace import RDF, RDFS

from kgcop import resources
from kgcop.knowledge import graph as kgraph
from kgcop.knowledge import io
from kgcop.knowledge.validate import validate
from kgcop.knowledge.vocab import APP, GEO, KG, OWL

BEHAVIORS = resources.data_dir() / "behaviors"
MAPS = resources.data_dir() / "maps"

#: §4.1 / §4.1.2 / §4.1.3 of the paper, transcribed as written (keys, entity names, lower-case SA types,
#: "40" for 40 deg/s, and the AE's transformation_parameter_type), with "@id" naming each entity.
PAPER_EXAMPLE = {
    "@context": "https://w3id.org/kgcop/context.jsonld",
    "@graph": [
        {"@id": "SB_drive_forward_in_traffic_lane_to_destination",
         "properties": {"EB_parameter_value": [2, 40, [1, 0]], "intention_type": "Progress"},
         "relations": {"execute_EB": "EB_drive", "description_geometry_BA": "AE_traffic_lane"}},
        {"@id": "AE_traffic_lane",
         "properties": {"transformation_parameter_type": []},
         "relations": {"transformation_query": "SQ_EqualArea", "execute_transformation_on": "filtered_SA_1"}},
        {"@id": "filtered_SA_1",
         "properties": {"filter_SQ": "Contains"},
         "relations": {"first_argument": "filtered_SA_2", "second_argument": "SA_robot"}},
        {"@id": "filtered_SA_2",
         "properties": {"filter_SQ": "Contains"},
         "relations": {"first_argument": "SA_lane", "second_argument": "SA_destination"}},
        {"@id": "SA_robot", "properties": {"SA_type": "Robot", "displaceable": True}, "relations": {}},
        {"@id": "SA_destination", "properties": {"SA_type": "destination", "displaceable": False}, "relations": {}},
        {"@id": "SA_lane", "properties": {"SA_type": "lane", "displaceable": False}, "relations": {}},
    ],
}


def _items(g: Graph, head) -> list:
    return [_items(g, x) if (x, RDF.first, None) in g or x == RDF.nil else x.toPython()
            for x in Collection(g, head)]


def test_paper_example_loads_as_written(tmp_path):
    f = tmp_path / "paper_example.jsonld"
    f.write_text(json.dumps(PAPER_EXAMPLE, indent=1))
    g = io.load_file(f)
    sb = APP.SB_drive_forward_in_traffic_lane_to_destination
    assert g.value(sb, KG.execute_EB) == KG.EB_drive
    assert g.value(sb, KG.intention_type) == KG.Progress
    assert g.value(sb, KG.description_geometry_BA) == APP.AE_traffic_lane
    assert _items(g, g.value(sb, KG.EB_parameter_value)) == [2, 40, [1, 0]]   # nested list kept
    assert g.value(APP.filtered_SA_1, KG.first_argument) == APP.filtered_SA_2
    assert g.value(APP.filtered_SA_2, KG.filter_SQ) == KG.Contains
    assert g.value(APP.SA_lane, KG.SA_type) == KG.Lane                 # "lane" as the paper writes it
    assert g.value(APP.SA_destination, KG.SA_type) == KG.Destination
    assert g.value(APP.SA_robot, KG.displaceable) == Literal(True)
    assert not any(g.triples((None, RDF.type, None)))                  # no type tags in the input ...
    full = kgraph.load_application([f])                                # ... the kinds are inferred
    assert (sb, RDF.type, KG.SemanticBehavior) in full
    assert (APP.AE_traffic_lane, RDF.type, KG.AreaOfExecution) in full
    assert (APP.filtered_SA_2, RDF.type, KG.FilteredSA) in full
    assert (APP.SA_lane, RDF.type, KG.SemanticAnnotation) in full
    report = validate([f])
    assert report.conforms, report.to_text()
    # the paper's own quirks are pointed out, not fatal
    warnings = " ".join(p.message for p in report.warnings)
    assert "transformation_parameter_type" in warnings and "40 deg/s" in " ".join(p.fix for p in report.warnings)


def test_nested_list_values_with_units():
    g = io.load_file(BEHAVIORS / "paper_table1.jsonld")
    assert _items(g, g.value(APP.SB_2, KG.EB_parameter_value)) == [2, "40 deg/s", "toward_destination"]
    assert _items(g, g.value(APP.AE_6, KG.transformation_parameter_value)) == ["against_lane_direction", 1.5, 1.0]


def test_table1_jsonld_and_turtle_are_isomorphic():
    a = io.load_file(BEHAVIORS / "paper_table1.jsonld")
    b = io.load_file(BEHAVIORS / "paper_table1.ttl")
    assert len(a) == len(b) > 200
    assert isomorphic(a, b), sorted(set(to_isomorphic(a)) ^ set(to_isomorphic(b)))[:5]


def test_table1_jsonld_is_paper_json_without_type_tags():
    doc = json.loads((BEHAVIORS / "paper_table1.jsonld").read_text())
    assert doc["@context"] == resources.CONTEXT_IRI
    assert "@type" not in json.dumps(doc)
    for entity in doc["@graph"]:
        assert set(entity) <= {"@id", "properties", "relations"}


TABLE1 = {  # n: (EB, EB_parameter_value, TSQ, transformation_parameter_value, target, intention)
    1: ("EB_stop", [], "SQ_EqualArea", [], "SA_destination", "CompleteTask"),
    2: ("EB_drive", [2, "40 deg/s", "toward_destination"], "SQ_EqualArea", [], "filtered_SA_lane_robot_destination",
        "Progress"),
    3: ("EB_avoid", [0.4, "30 deg/s"], "SQ_EqualArea", [], "filtered_SA_wall_on_lane_to_destination", "Safety"),
    4: ("EB_avoid", [0.4, "30 deg/s"], "SQ_EqualArea", [], "filtered_SA_pillar_on_lane_to_destination", "Safety"),
    5: ("EB_avoid", [0.4, "30 deg/s"], "SQ_EqualArea", [], "filtered_SA_functional_area_on_lane_to_destination",
        "Safety"),
    6: ("EB_avoid", [0.4, "30 deg/s"], "SQ_AreaInDirection", ["against_lane_direction", 1.5, 1.0],
        "filtered_SA_pillar_on_lane", "Safety"),
    7: ("EB_avoid", [0.4, "30 deg/s"], "SQ_AreaInDirection", ["against_lane_direction", 1.5, 1.0],
        "filtered_SA_functional_area_on_lane", "Safety"),
    8: ("EB_avoid", [2, "40 deg/s"], "SQ_AroundArea", [0.5], "filtered_SA_lane_robot_destination", "Progress"),
    9: ("EB_no_enter", [], "SQ_EqualArea", [], "SA_wall", "NoDamage"),
    10: ("EB_no_enter", [], "SQ_EqualArea", [], "SA_pillar", "NoDamage"),
    11: ("EB_avoid", [0.3, "30 deg/s"], "SQ_HumanInDirection", [1.0, 2.0], "SA_human", "Safety"),
    12: ("EB_no_enter", [], "SQ_HumanInDirection", [0.5, 0.8], "SA_human", "NoDamage"),
    13: ("EB_no_enter", [], "SQ_BufferArea", [0.1], "SA_unclassified_laserpoint", "NoDamage"),
}

#: filtered SA -> (FSQ, first_argument, second_argument)
FILTERS = {
    "filtered_SA_lane_robot": ("Intersects", "SA_lane", "SA_robot"),
    "filtered_SA_lane_robot_destination": ("Contains", "filtered_SA_lane_robot", "SA_destination"),
    "filtered_SA_wall_on_lane_to_destination": ("Intersects", "SA_wall", "filtered_SA_lane_robot_destination"),
    "filtered_SA_pillar_on_lane_to_destination": ("Intersects", "SA_pillar", "filtered_SA_lane_robot_destination"),
    "filtered_SA_functional_area_on_lane_to_destination": ("Intersects", "SA_functional_area",
                                                           "filtered_SA_lane_robot_destination"),
    "filtered_SA_pillar_on_lane": ("Intersects", "SA_pillar", "SA_lane"),
    "filtered_SA_functional_area_on_lane": ("Intersects", "SA_functional_area", "SA_lane"),
}


@pytest.mark.parametrize("name", ["paper_table1.jsonld", "paper_table1.ttl"])
def test_table1_content(name):
    g = io.load_file(BEHAVIORS / name)
    for n, (eb, ebp, tsq, tsqp, target, intention) in TABLE1.items():
        sb, ae = APP[f"SB_{n}"], APP[f"AE_{n}"]
        assert g.value(sb, KG.execute_EB) == KG[eb], n
        assert _items(g, g.value(sb, KG.EB_parameter_value)) == ebp, n
        assert g.value(sb, KG.intention_type) == KG[intention], n
        assert g.value(sb, KG.description_geometry_BA) == ae, n
        assert g.value(ae, KG.transformation_query) == KG[tsq], n
        assert _items(g, g.value(ae, KG.transformation_parameter_value)) == tsqp, n
        assert g.value(ae, KG.execute_transformation_on) == APP[target], n
    for f, (fsq, a1, a2) in FILTERS.items():
        assert g.value(APP[f], KG.filter_SQ) == KG[fsq]
        assert g.value(APP[f], KG.first_argument) == APP[a1]
        assert g.value(APP[f], KG.second_argument) == APP[a2]
    displaceable = {str(s)[len(str(APP)):]: o.toPython() for s, o in g.subject_objects(KG.displaceable)}
    assert displaceable == {"SA_robot": True, "SA_destination": False, "SA_lane": False, "SA_wall": False,
                            "SA_pillar": False, "SA_functional_area": False, "SA_human": True,
                            "SA_unclassified_laserpoint": True}


def test_context_has_a_term_for_every_kgcop_name():
    ctx = json.loads(resources.context_path().read_text())["@context"]
    assert ctx["properties"] == "@nest" and ctx["relations"] == "@nest"
    onto = kgraph.merge([("o", io.load_bundled(resources.ontology_path()))])
    names = {kgraph.local_name(s) for s in onto.subjects()
             if str(s).startswith(str(KG)) and (s, RDF.type, OWL.Ontology) not in onto}
    assert names - set(ctx) == set()
    # every term points at a name that exists
    expand = {"kg:": str(KG), "geo:": str(GEO), "rdfs:": str(RDFS)}
    for term, definition in ctx.items():
        if term.startswith("@") or term in ("properties", "relations") or definition in expand.values():
            continue
        iri = definition["@id"] if isinstance(definition, dict) else definition
        if iri.startswith("kg:"):
            assert iri[3:] in names, term


@pytest.mark.parametrize(("key", "kind"), [
    ("description_geometry_BA", "@id"), ("execute_transformation_on", "@id"), ("first_argument", "@id"),
    ("second_argument", "@id"), ("execute_EB", "@vocab"), ("transformation_query", "@vocab"),
    ("filter_SQ", "@vocab"), ("intention_type", "@vocab"), ("SA_type", "@vocab"), ("FSQ", "@vocab"),
])
def test_context_key_kinds(key, kind):
    ctx = json.loads(resources.context_path().read_text())["@context"]
    assert ctx[key]["@type"] == kind


@pytest.mark.parametrize("key", ["EB_parameter_value", "EB_parameter_type", "transformation_parameter_value",
                                 "transformation_parameter_type", "priority_order", "direction"])
def test_context_list_keys(key):
    ctx = json.loads(resources.context_path().read_text())["@context"]
    assert ctx[key]["@container"] == "@list"


def test_geojson_map_equals_equivalent_turtle(tmp_path):
    gj = tmp_path / "m.geojson"
    gj.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "L1", "SA_type": "Lane", "direction": [1, 0], "label": "lane 1"},
         "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 2.5], [0, 2.5], [0, 0]]]}},
        {"type": "Feature", "properties": {"id": "R1", "SA_type": "Robot", "displaceable": True},
         "geometry": {"type": "Polygon", "coordinates": [[[1, 1], [1.5, 1], [1.5, 1.5], [1, 1]]]}},
        {"type": "Feature", "properties": {"id": "P1", "SA_type": "Pillar", "displaceable": False},
         "geometry": {"type": "Point", "coordinates": [4, 1.25]}},
    ]}))
    ttl = tmp_path / "m.ttl"
    ttl.write_text("""
@prefix : <https://w3id.org/kgcop/app/> .
@prefix kg: <https://w3id.org/kgcop#> .
@prefix geo: <http://www.opengis.net/ont/geosparql#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
:L1 a kg:Lane ; kg:direction ( 1 0 ) ; rdfs:label "lane 1" ;
    geo:hasGeometry [ geo:asWKT "POLYGON ((0 0, 10 0, 10 2.5, 0 2.5, 0 0))"^^geo:wktLiteral ] .
:R1 a kg:Robot ; kg:displaceable true ;
    geo:hasGeometry [ geo:asWKT "POLYGON ((1 1, 1.5 1, 1.5 1.5, 1 1))"^^geo:wktLiteral ] .
:P1 a kg:Pillar ; kg:displaceable false ; geo:hasGeometry [ geo:asWKT "POINT (4 1.25)"^^geo:wktLiteral ] .
""")
    assert isomorphic(io.load_file(gj), io.load_file(ttl))


@pytest.mark.parametrize("name", ["figure2_A.geojson", "figure2_B.geojson"])
def test_figure2_maps(name):
    g = kgraph.load_application([MAPS / name])
    types = {str(s)[len(str(APP)):]: {kgraph.local_name(o) for o in g.objects(s, RDF.type)}
             for s in g.subjects(GEO.hasGeometry, None)}
    assert {k for k, v in types.items() if "Lane" in v} == {"L1", "L2", "L3", "L4"}
    assert "Robot" in types["R1"] and "OtherRobot" in types["R2"] and "Robot" not in types["R2"]
    assert {"Destination", "Goal"} <= types["G1"] and "StopMarking" in types["SM1"]
    assert g.value(APP.R2, KG.displaceable) == Literal(True)


def test_figure2_stop_marking_moves_out_of_our_lane():
    from shapely import wkt as _wkt

    def geom(path, sa):
        g = io.load_file(path)
        return _wkt.loads(str(g.value(g.value(APP[sa], GEO.hasGeometry), GEO.asWKT)))
    a, b = MAPS / "figure2_A.geojson", MAPS / "figure2_B.geojson"
    own_lane = geom(a, "L1")
    assert own_lane.contains(geom(a, "R1")) and own_lane.contains(geom(a, "G1"))
    assert own_lane.contains(geom(a, "SM1"))
    assert not own_lane.contains(geom(b, "SM1")) and geom(b, "L3").contains(geom(b, "SM1"))
    assert geom(b, "L3").contains(geom(b, "R2"))
