"""The kgcop ontology: complete vocabulary, documented terms, and inference (owlrl) as the design needs."""
from __future__ import annotations

import time

import pytest
from rdflib import BNode, Graph, Literal, URIRef
from rdflib.collection import Collection
from rdflib.namespace import RDF, RDFS

from kgcop import resources
from kgcop.errors import InvalidInput
from kgcop.knowledge import graph as kgraph
from kgcop.knowledge import io
from kgcop.knowledge.vocab import APP, GEO, KG, OWL

XSD_NS = "http://www.w3.org/2001/XMLSchema#"

CLASSES = [
    "SemanticBehavior", "ElementaryBehavior", "AreaOfExecution", "FilteredSA", "SemanticAnnotation",
    "SpatialQuery", "TransformativeSpatialQuery", "FilteringSpatialQuery", "Intention", "BehaviorArea",
    "BehaviorAreaType", "Monitor", "MonitorRegion", "PriorityBetweenIntentions", "ParameterType",
    "EBControl", "ControlFunction", "Objective", "Constraint", "InputType", "Robot", "Wall", "Pillar",
    "Lane", "Goal", "Destination", "FunctionalArea", "Human", "UnclassifiedLaserpoint", "StopMarking",
    "Door", "OtherRobot",
]
PROPERTIES = [
    "execute_EB", "description_geometry_BA", "intention_type", "EB_parameter_value", "EB_type",
    "EB_parameter_type", "transformation_query", "execute_transformation_on",
    "transformation_parameter_value", "transformation_type", "transformation_parameter_type", "filter_SQ",
    "first_argument", "second_argument", "SA_type", "displaceable", "priority_order", "direction",
    "quantity_kind", "controls", "objectives", "constraints", "function_id", "parameter_type",
    "parameter_value", "constraint_replacement_fid", "constraint_replacement_par_type",
    "constraint_replacement_par_value", "input_type", "FSQ", "of_EB", "coordinates_x", "coordinates_y",
    "remove_at_every_loop", "semantic_behavior", "source_SA",
]
INDIVIDUALS = {
    KG.ElementaryBehavior: "EB_stop EB_drive EB_avoid EB_no_enter",
    KG.TransformativeSpatialQuery: "SQ_EqualArea SQ_BufferArea SQ_AroundArea SQ_AreaInDirection SQ_HumanInDirection",
    KG.FilteringSpatialQuery: "Contains ContainedIn Intersects",
    KG.Intention: "Progress Safety NoDamage CompleteTask",
    KG.InputType: "TranslationalVelocity RotationalVelocity",
    KG.BehaviorAreaType: "BA_stop BA_drive BA_avoid BA_no_enter",
    KG.MonitorRegion: "SA_robot LookAheadRegion",
    KG.ParameterType: "TranslationalSpeedLimit RotationalSpeedLimit DirectionArray BufferValue Width Direction "
                      "Length Radius AngleDiff DirectionVector",
}


@pytest.fixture(scope="module")
def onto() -> Graph:
    return io.load_bundled(resources.ontology_path())


@pytest.fixture(scope="module")
def bundled() -> Graph:
    return kgraph.merge(kgraph.bundled_parts())


def _list(g: Graph, head) -> list:
    return list(Collection(g, head))


def test_every_class_and_property_has_label_and_definition(bundled):
    """SPARQL invariant over the ontology and control.ttl: no kg: class or property without both."""
    q = """
    PREFIX owl: <http://www.w3.org/2002/07/owl#>
    PREFIX rdf: <http://www.w3.org/1999/02/22-rdf-syntax-ns#>
    PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
    PREFIX skos: <http://www.w3.org/2004/02/skos/core#>
    SELECT DISTINCT ?term ?missing WHERE {
      VALUES ?kind { owl:Class owl:Restriction owl:ObjectProperty owl:DatatypeProperty owl:AnnotationProperty
                     rdf:Property rdfs:Class }
      ?term a ?kind .
      FILTER(isIRI(?term) && STRSTARTS(STR(?term), "https://w3id.org/kgcop#"))
      { FILTER NOT EXISTS { ?term rdfs:label ?l } BIND("rdfs:label" AS ?missing) }
      UNION
      { FILTER NOT EXISTS { ?term skos:definition ?d } BIND("skos:definition" AS ?missing) }
    }"""
    missing = [(str(r.term), str(r.missing)) for r in bundled.query(q)]
    assert missing == []
    # and the invariant is not vacuous
    declared = set(bundled.subjects(RDF.type, OWL.Class)) | set(bundled.subjects(RDF.type, OWL.ObjectProperty))
    assert len(declared) > 60


def test_vocabulary_of_design_md_is_declared(onto):
    for c in CLASSES:
        assert (KG[c], RDF.type, OWL.Class) in onto, c
    for p in PROPERTIES:
        assert (KG[p], RDF.type, OWL.ObjectProperty) in onto or (KG[p], RDF.type, OWL.DatatypeProperty) in onto, p
    for cls, names in INDIVIDUALS.items():
        for n in names.split():
            assert (KG[n], RDF.type, cls) in onto, n
    assert (KG.TransformativeSpatialQuery, RDFS.subClassOf, KG.SpatialQuery) in onto
    assert (KG.FilteringSpatialQuery, RDFS.subClassOf, KG.SpatialQuery) in onto
    assert (KG.Objective, RDFS.subClassOf, KG.ControlFunction) in onto
    assert (KG.Constraint, RDFS.subClassOf, KG.ControlFunction) in onto
    assert (KG.Destination, RDFS.subClassOf, KG.Goal) in onto


def test_no_dangling_kg_terms(bundled):
    """Every kg: IRI used anywhere in the bundled knowledge is defined (is a subject) there."""
    defined = set(bundled.subjects())
    used = {t for triple in bundled for t in triple if isinstance(t, URIRef) and str(t).startswith(str(KG))}
    assert used - defined == set()


def test_elementary_behaviors_as_in_section_4_1_1(onto):
    expected = {
        "EB_stop": ("stop", []),
        "EB_drive": ("drive", ["translational speed limit", "rotational speed limit", "direction array"]),
        "EB_avoid": ("avoid", ["translational speed limit", "rotational speed limit"]),
        "EB_no_enter": ("no_enter", []),
    }
    for name, (eb_type, labels) in expected.items():
        eb = KG[name]
        assert str(onto.value(eb, KG.EB_type)) == eb_type
        types = _list(onto, onto.value(eb, KG.EB_parameter_type))
        assert [str(onto.value(t, RDFS.label)) for t in types] == labels


def test_spatial_queries_and_parameter_kinds(onto):
    expected = {
        "SQ_EqualArea": [], "SQ_BufferArea": ["buffer value"], "SQ_AroundArea": ["width"],
        "SQ_AreaInDirection": ["direction", "length", "width"], "SQ_HumanInDirection": ["radius", "length"],
    }
    for name, labels in expected.items():
        sq = KG[name]
        assert str(onto.value(sq, KG.transformation_type)) == name[3:]
        types = _list(onto, onto.value(sq, KG.transformation_parameter_type))
        assert [str(onto.value(t, RDFS.label)) for t in types] == labels
    kinds = {str(onto.value(p, RDFS.label)): str(onto.value(p, KG.quantity_kind))
             for p in onto.subjects(RDF.type, KG.ParameterType)}
    assert kinds == {
        "translational speed limit": "speed", "rotational speed limit": "angular_speed",
        "direction array": "vector2", "buffer value": "length", "width": "length", "direction": "vector2",
        "length": "length", "radius": "length", "angle_diff": "angle", "direction vector": "vector2",
    }
    assert float(onto.value(KG.BufferValue, KG.minimum_inclusive)) == 0.0   # negative buffers are wrong
    assert (KG.DirectionArray, KG.accepted_token, Literal("toward_destination")) in onto


def test_ba_types_name_their_eb(onto):
    for eb in ("stop", "drive", "avoid", "no_enter"):
        assert onto.value(KG[f"BA_{eb}"], KG.of_EB) == KG[f"EB_{eb}"]


WOODEN = """
@prefix : <https://w3id.org/kgcop/app/> .
@prefix kg: <https://w3id.org/kgcop#> .
@prefix geo: <http://www.opengis.net/ont/geosparql#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
:WoodenWall rdfs:subClassOf kg:Wall .
:OakWall rdfs:subClassOf :WoodenWall .
:Child rdfs:subClassOf kg:Human .
:W1 a :WoodenWall ; geo:hasGeometry [ geo:asWKT "POLYGON ((0 0, 1 0, 1 1, 0 1, 0 0))"^^geo:wktLiteral ] .
:W2 a :OakWall ; geo:hasGeometry [ geo:asWKT "POLYGON ((2 0, 3 0, 3 1, 2 1, 2 0))"^^geo:wktLiteral ] .
:C1 a :Child ; geo:hasGeometry [ geo:asWKT "POINT (5 5)"^^geo:wktLiteral ] .
"""


@pytest.mark.parametrize("fast", [True, False])
def test_user_subclass_inherits_type_and_displaceable(tmp_path, fast):
    f = tmp_path / "wooden.ttl"
    f.write_text(WOODEN)
    g = kgraph.load_application([f], infer=False)
    kgraph.expand(g, fast=fast)
    for w in (APP.W1, APP.W2):
        assert (w, RDF.type, KG.Wall) in g
        assert (w, RDF.type, KG.SemanticAnnotation) in g
        assert list(g.objects(w, KG.displaceable)) == [Literal(False)]
    assert (APP.C1, RDF.type, KG.Human) in g
    assert list(g.objects(APP.C1, KG.displaceable)) == [Literal(True)]
    assert (APP.OakWall, RDFS.subClassOf, KG.SemanticAnnotation) in g


def test_domains_type_the_papers_untyped_json(tmp_path):
    f = tmp_path / "sb.jsonld"
    f.write_text("""{"@context": "https://w3id.org/kgcop/context.jsonld", "@graph": [
      {"@id": "SB", "relations": {"execute_EB": "EB_stop", "description_geometry_BA": "AE"}},
      {"@id": "AE", "relations": {"transformation_query": "SQ_EqualArea", "execute_transformation_on": "F"}},
      {"@id": "F", "properties": {"filter_SQ": "Contains"}, "relations": {"first_argument": "S", "second_argument": "S"}},
      {"@id": "S", "properties": {"SA_type": "Goal"}}]}""")
    g = kgraph.load_application([f])
    assert (APP.SB, RDF.type, KG.SemanticBehavior) in g
    assert (APP.AE, RDF.type, KG.AreaOfExecution) in g
    assert (APP.F, RDF.type, KG.FilteredSA) in g
    assert (APP.S, RDF.type, KG.SemanticAnnotation) in g


def _synthetic_map(n: int) -> Graph:
    g = kgraph.merge(kgraph.bundled_parts())
    g.add((APP.WoodenWall, RDFS.subClassOf, KG.Wall))
    g.add((APP.width_m, RDFS.subPropertyOf, KG.direction))  # exercises prp-spo1 in the fast path
    g.add((APP.width_m, RDFS.domain, KG.Lane))               # and prp-dom
    classes = [KG.Wall, KG.Pillar, KG.Lane, KG.Goal, KG.Human, APP.WoodenWall, KG.Robot]
    for i in range(n):
        sa, geom = APP[f"SA{i}"], BNode()
        g.add((sa, RDF.type, classes[i % len(classes)]))
        g.add((sa, GEO.hasGeometry, geom))
        g.add((geom, GEO.asWKT, Literal(f"POLYGON (({i} 0, {i + 1} 0, {i + 1} 1, {i} 0))", datatype=GEO.wktLiteral)))
        if i % 7 == 2:
            head = BNode()
            Collection(g, head, [Literal(1), Literal(0)])
            g.add((sa, KG.direction, head))
        if i % 11 == 3:
            g.add((sa, APP.width_m, Literal(3)))
        if i % 13 == 5:
            g.add((sa, KG.displaceable, Literal(True)))      # cls-hv2 in the fast path
    return g


def _entailments(g: Graph) -> set:
    """Type and property triples, without owlrl's bookkeeping (x owl:sameAs x, x a owl:Thing, literals typed
    with their datatype as generalized-RDF subjects, disjointness between XSD datatypes)."""
    return {(s, p, o) for s, p, o in g
            if p != OWL.sameAs and not isinstance(s, Literal) and not str(s).startswith(XSD_NS) and o not in (OWL.Thing, RDFS.Resource, OWL.NamedIndividual)
            and not (p == RDF.type and o in (RDF.List, RDFS.Literal))}


def test_fast_inference_equals_full_owlrl_closure(tmp_path):
    f = tmp_path / "wooden.ttl"
    f.write_text(WOODEN)
    table1 = resources.data_dir() / "behaviors" / "paper_table1.jsonld"
    base = _synthetic_map(150)
    for _, part in kgraph.load_parts([f, table1])[2:]:
        base += part
    fast, full = Graph(), Graph()
    fast += base   # same blank nodes in both copies
    full += base
    kgraph.expand(fast, fast=True)
    kgraph.expand(full, fast=False)
    a, b = _entailments(fast), _entailments(full)
    assert a - b == set()
    assert b - a == set()
    assert (APP.SA5, RDF.type, KG.NonDisplaceable) in a and (APP.SA5, KG.displaceable, Literal(False)) in a
    assert (APP.SA3, KG.direction, Literal(3)) in a and (APP.SA3, RDF.type, KG.Lane) in a
    assert (APP.SB_1, RDF.type, KG.SemanticBehavior) in a
    assert (APP.WoodenWall, RDFS.subClassOf, KG.SemanticAnnotation) in a


def test_unsupported_owl_falls_back_to_full_closure():
    g = _synthetic_map(20)
    g.add((APP.next_to, RDF.type, OWL.SymmetricProperty))
    g.add((APP.SA1, APP.next_to, APP.SA2))
    assert kgraph._needs_full_closure(g)
    kgraph.expand(g)
    assert (APP.SA2, APP.next_to, APP.SA1) in g


def test_fast_inference_keeps_a_1000_sa_map_fast():
    g = _synthetic_map(1000)
    t0 = time.perf_counter()
    kgraph.expand(g)
    elapsed = time.perf_counter() - t0
    assert (APP.SA999, RDF.type, KG.SemanticAnnotation) in g
    # full owlrl takes ~3.5 s here on the development machine; the fast path ~0.5 s (TBox closure only)
    assert elapsed < 3.0, f"expand took {elapsed:.2f} s on 1000 SAs"


def test_priority_order_default_user_and_conflict(tmp_path):
    g = kgraph.load_application([])
    assert kgraph.priority_order(g) == ["NoDamage", "CompleteTask", "Safety", "Progress"]
    user = tmp_path / "prio.ttl"
    user.write_text("@prefix kg: <https://w3id.org/kgcop#> .\n"
                    "<p> a kg:PriorityBetweenIntentions ; kg:priority_order ( kg:NoDamage kg:Progress kg:Safety "
                    "kg:CompleteTask ) .\n")
    assert kgraph.priority_order(kgraph.load_application([user])) == ["NoDamage", "Progress", "Safety",
                                                                        "CompleteTask"]
    second = tmp_path / "prio2.ttl"
    second.write_text("@prefix kg: <https://w3id.org/kgcop#> .\n"
                      "<q> kg:priority_order ( kg:Safety kg:NoDamage kg:Progress kg:CompleteTask ) .\n")
    with pytest.raises(InvalidInput, match="2 priorities"):
        kgraph.priority_order(kgraph.load_application([user, second]))
    bare = kgraph.merge([("onto", io.load_bundled(resources.ontology_path()))])
    assert kgraph.priority_order(bare) == list(kgraph.FALLBACK_PRIORITY)


@pytest.mark.parametrize("hash_seed", ["1", "2", "3"])
def test_too_many_schema_statements_name_the_users_file_and_node_on_every_hash_seed(tmp_path, hash_seed):
    """The refusal names the application file that holds the statements and its first class, whatever order
    the graph iterates in (CI once got kgcop's own kg:priority_order, in no file, so "<input>")."""
    import os
    import subprocess
    import sys
    big = tmp_path / "wide.ttl"
    big.write_text("@prefix : <http://example.org/app#> .\n@prefix kg: <https://w3id.org/kgcop#> .\n"
                   "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n"
                   + "".join(f":C{i} rdfs:subClassOf kg:Wall .\n" for i in range(kgraph.MAX_SCHEMA_STATEMENTS + 5)))
    small = tmp_path / "small.ttl"
    small.write_text("@prefix : <http://example.org/app#> .\n@prefix kg: <https://w3id.org/kgcop#> .\n"
                     "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n:Oak rdfs:subClassOf kg:Wall .\n")
    env = {**os.environ, "PYTHONHASHSEED": hash_seed}
    r = subprocess.run([sys.executable, "-m", "kgcop", "validate", str(small), str(big)], check=False,
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(f"kgcop validate: {big}, line 4, node <http://example.org/app#C0>:"), r.stderr
    assert f"this file holds {kgraph.MAX_SCHEMA_STATEMENTS + 5}" in r.stderr
    assert "Traceback" not in r.stderr


def test_the_schema_limit_counts_distinct_statements_not_their_copies(tmp_path):
    """Two files that repeat the same 3,000 class definitions merge into 3,000 statements: under the limit,
    so they are not refused for it (counting per file, they were 6,000)."""
    text = ("@prefix : <http://example.org/app#> .\n@prefix kg: <https://w3id.org/kgcop#> .\n"
            "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n"
            + "".join(f":C{i} rdfs:subClassOf kg:Wall .\n" for i in range(3000)))
    a, b = tmp_path / "a.ttl", tmp_path / "b.ttl"
    a.write_text(text)
    b.write_text(text)
    parts = [(str(a), io.load_file(a)), (str(b), io.load_file(b))]
    kgraph.check_schema_size(parts)                          # no refusal
    with pytest.raises(kgraph.InferenceTooLarge) as exc:               # new statements are counted
        kgraph.check_schema_size(parts + [("c.ttl", _classes(kgraph.MAX_SCHEMA_STATEMENTS))])
    assert exc.value.problem.file == "c.ttl"


def _classes(n: int) -> Graph:
    g = Graph()
    for i in range(n):
        g.add((APP[f"D{i}"], RDFS.subClassOf, KG.Wall))
    return g
