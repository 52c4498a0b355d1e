"""Behavior maps as RDF: each BA a ``kg:BehaviorArea`` with its paper fields, GeoSPARQL geometry and PROV.

:func:`behavior_map_graph` writes the BAs of a behavior map (``kgcop behavior-map --out BM.ttl``) so that a
user can load the semantic map, the SBs and the behavior map into one graph and ask SPARQL questions about
all three — spatial ones too, with the GeoSPARQL functions of :mod:`kgcop.knowledge.geosparql`::

    app:ba/SB_2/L1/0 a kg:BehaviorArea ;
        dcterms:identifier "SB_2/L1/0" ;
        kg:EB_type "drive" ;
        kg:EB_parameter_type ( kg:TranslationalSpeedLimit kg:RotationalSpeedLimit kg:DirectionArray ) ;
        kg:EB_parameter_value ( 2.0 0.6981317007977318 ( 1.0 0.0 ) ) ;   # SI: m/s, rad/s, unit vector
        kg:intention_type kg:Progress ;
        kg:coordinates_x ( 1.0 22.0 22.0 1.0 ) ; kg:coordinates_y ( ... ) ;   # m, map frame
        kg:remove_at_every_loop false ;
        kg:semantic_behavior app:SB_2 ; kg:source_SA app:L1 ;
        geo:hasGeometry [ a geo:Geometry ; geo:asWKT "POLYGON ((1 10, 22 10, ...))"^^geo:wktLiteral ] ;
        prov:wasDerivedFrom app:SB_2, app:L1 ;
        prov:generatedAtTime "2024-05-01T10:00:00+00:00"^^xsd:dateTime ;
        prov:wasGeneratedBy app:ba/generation .

    app:ba/generation a prov:Activity ; rdfs:label "kgcop behavior-map" ;
        prov:used <file:///.../paper_lab.geojson>, ... ; kg:destination_goal app:G1 ;
        prov:endedAtTime "..."^^xsd:dateTime .

The BA's fields are the paper's (§4.2.1) under the property names of the kgcop ontology; parameter values
are SI numbers (``xsd:decimal`` with every digit of the float, since Turtle writers shorten
``xsd:double``; a direction a nested list). :func:`read_behavior_map` reads them back into
:class:`~kgcop.runtime.behavior_area.BehaviorArea` values (the round trip keeps every field and the
provenance). :func:`sb_labels` gives the ``rdfs:label`` of each SB of compiled knowledge (for messages).
"""
from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable, Mapping, Sequence
from decimal import Decimal
from functools import cache
from pathlib import Path
from typing import Any
from urllib.parse import quote, unquote

from rdflib import BNode, Graph, Literal, Namespace, URIRef
from rdflib.collection import Collection
from rdflib.namespace import DCTERMS, PROV, RDF, RDFS, XSD

from kgcop.errors import InvalidInput
from kgcop.knowledge.geosparql import wkt_literal
from kgcop.knowledge.names import namespace_manager, short_id
from kgcop.knowledge.vocab import APP, GEO, KG
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.compiled import Knowledge

#: namespace of the behavior areas written by kgcop (``app:ba/<BA id>``)
BA = Namespace(str(APP) + "ba/")
#: the PROV activity that generated a behavior map written by :func:`behavior_map_graph`
GENERATION = BA["generation"]

__all__ = ["BA", "behavior_map_graph", "read_behavior_map", "sb_labels", "write_behavior_map"]

#: serialisation formats by file extension
FORMATS = {".ttl": "turtle", ".nt": "nt", ".jsonld": "json-ld", ".rdf": "xml", ".xml": "xml", ".n3": "n3"}


def ba_iri(ba_id: str) -> URIRef:
    """The IRI of the BA with id ``ba_id`` (``app:ba/`` + the id, percent-encoded but for ``/``)."""
    return URIRef(str(BA) + quote(ba_id, safe="/-_.~"))


def _iri_index(knowledge: Knowledge | None) -> dict[str, URIRef]:
    """short id -> IRI for the nodes of the knowledge's graph (SBs, SAs, intentions, parameter types)."""
    out: dict[str, URIRef] = {}
    graph = getattr(knowledge, "source", None) if knowledge is not None else None
    if isinstance(graph, Graph):
        for s in set(graph.subjects()):
            if isinstance(s, URIRef):
                out.setdefault(short_id(s), s)
    return out


def _iri(short: str, index: Mapping[str, URIRef], default_ns: Any = APP) -> URIRef:
    if short in index:
        return index[short]
    if "://" in short:
        return URIRef(short)
    return URIRef(str(default_ns) + short)


def _number(v: float) -> Literal:
    """A float as an ``xsd:decimal`` literal that keeps every digit (Turtle writers shorten doubles)."""
    return Literal(format(Decimal(repr(float(v))), "f"), datatype=XSD.decimal)


def _value(graph: Graph, v: Any) -> Any:
    if isinstance(v, (tuple, list)):
        head = BNode()
        Collection(graph, head, [_value(graph, x) for x in v])
        return head
    if isinstance(v, bool):
        return Literal(v)
    if isinstance(v, (int, float)):
        return _number(v)
    return Literal(str(v))


def _list(graph: Graph, items: Sequence[Any]) -> Any:
    if not items:
        return RDF.nil
    head = BNode()
    Collection(graph, head, list(items))
    return head


def behavior_map_graph(bas: Iterable[BehaviorArea], knowledge: Knowledge | None = None, *,
                       generated_at: _dt.datetime | None = None, files: Sequence[str] = (),
                       destination: str | None = None, robot: Sequence[float] | None = None) -> Graph:
    """The behavior areas ``bas`` as an RDF graph (see the module docstring).

    ``knowledge`` (from which the BAs were generated) gives the IRIs of SBs, SAs, intentions and parameter
    types; without it, application names are ``app:`` IRIs and kgcop's are ``kg:``. ``generated_at``
    defaults to now (UTC); ``files`` are the application files used, ``destination`` the goal that was the
    destination and ``robot`` the robot pose (x, y, θ) the map was generated for.
    """
    when = Literal((generated_at or _dt.datetime.now(_dt.UTC)).isoformat(), datatype=XSD.dateTime)
    g = Graph(bind_namespaces="none")
    g.namespace_manager = namespace_manager()
    g.bind("app", APP)
    g.bind("dcterms", DCTERMS)
    g.bind("ba", BA)
    index = _iri_index(knowledge)
    vocab = knowledge.vocabulary if knowledge is not None else None
    g.add((GENERATION, RDF.type, PROV.Activity))
    g.add((GENERATION, RDFS.label, Literal("kgcop behavior-map")))
    g.add((GENERATION, PROV.endedAtTime, when))
    for f in files:
        g.add((GENERATION, PROV.used, URIRef(Path(f).resolve().as_uri())))
    if destination:
        g.add((GENERATION, KG.destination_goal, _iri(destination, index)))
    if robot is not None:
        g.add((GENERATION, KG.robot_pose, _list(g, [_number(c) for c in robot])))
    for ba in bas:
        node = ba_iri(ba.id)
        g.add((node, RDF.type, KG.BehaviorArea))
        g.add((node, DCTERMS.identifier, Literal(ba.id)))
        g.add((node, KG.EB_type, Literal(ba.EB_type)))
        ptypes = []
        for label in ba.EB_parameter_type:
            p = vocab.parameter_type(label) if vocab is not None else None
            ptypes.append(URIRef(p.iri) if p is not None else _bundled_parameter(label))
        g.add((node, KG.EB_parameter_type, _list(g, ptypes)))
        g.add((node, KG.EB_parameter_value, _list(g, [_value(g, v) for v in ba.EB_parameter_value])))
        g.add((node, KG.intention_type, _iri(ba.intention_type, index, KG)))
        g.add((node, KG.coordinates_x, _list(g, [_number(v) for v in ba.coordinates_x])))
        g.add((node, KG.coordinates_y, _list(g, [_number(v) for v in ba.coordinates_y])))
        g.add((node, KG.remove_at_every_loop, Literal(bool(ba.remove_at_every_loop))))
        geom = BNode()
        g.add((node, GEO.hasGeometry, geom))
        g.add((geom, RDF.type, GEO.Geometry))
        g.add((geom, GEO.asWKT, wkt_literal(ba.polygon)))
        if ba.semantic_behavior is not None:
            sb = _iri(ba.semantic_behavior, index)
            g.add((node, KG.semantic_behavior, sb))
            g.add((node, PROV.wasDerivedFrom, sb))
        for sa in ba.source_sas:
            sa_iri = _iri(sa, index)
            g.add((node, KG.source_SA, sa_iri))
            g.add((node, PROV.wasDerivedFrom, sa_iri))
        if ba.expires_at is not None:
            g.add((node, KG.expires_at, _number(ba.expires_at)))
        g.add((node, PROV.generatedAtTime, when))
        g.add((node, PROV.wasGeneratedBy, GENERATION))
    return g


def write_behavior_map(path: str | Path, bas: Iterable[BehaviorArea], knowledge: Knowledge | None = None,
                       **kw: Any) -> Path:
    """Write :func:`behavior_map_graph` to ``path``; the format follows the extension (:data:`FORMATS`)."""
    p = Path(path)
    fmt = FORMATS.get(p.suffix.lower())
    if fmt is None:
        raise InvalidInput(f"{p.name}: no RDF format for the extension {p.suffix!r}", node="--out",
                           fix=f"use one of {', '.join(FORMATS)} (or .geojson for GeoJSON)")
    g = behavior_map_graph(bas, knowledge, **kw)
    p.write_text(g.serialize(format=fmt), encoding="utf-8")
    return p


@cache
def _bundled_labels() -> dict[str, str]:
    """label -> parameter type IRI of the bundled ontology."""
    from kgcop import resources
    from kgcop.knowledge.io import load_bundled
    g = load_bundled(resources.ontology_path())
    return {str(lab): str(s) for s in g.subjects(RDF.type, KG.ParameterType) for lab in g.objects(s, RDFS.label)}


def _bundled_parameter(label: str) -> URIRef:
    iri = _bundled_labels().get(label)
    if iri is None:
        raise InvalidInput(f"no parameter type has the label {label!r}", node=label)
    return URIRef(iri)


def _python(graph: Graph, term: Any) -> Any:
    if isinstance(term, Literal):
        v = term.toPython()
        return float(v) if isinstance(v, Decimal) else v
    if term == RDF.nil or graph.value(term, RDF.first) is not None:
        return tuple(_python(graph, x) for x in Collection(graph, term))
    return term


def read_behavior_map(graph: Graph) -> list[BehaviorArea]:
    """The ``kg:BehaviorArea`` nodes of ``graph`` as BehaviorArea values, sorted by id. Parameter labels are
    the ``rdfs:label`` of the parameter types (from ``graph``, else the bundled ontology); ids, SBs and SAs
    are short ids. InvalidInput names a BA whose fields are missing or malformed."""
    labels = {v: k for k, v in _bundled_labels().items()}
    out = []
    for node in set(graph.subjects(RDF.type, KG.BehaviorArea)):
        ident = graph.value(node, DCTERMS.identifier)
        ba_id = str(ident) if ident is not None else unquote(str(node).removeprefix(str(BA)))

        def one(p: Any, node: Any = node, ba_id: str = ba_id) -> Any:
            v = graph.value(node, p)
            if v is None:
                raise InvalidInput(f"behavior area {ba_id} has no {short_id(p)}", node=ba_id)
            return v
        ptypes = []
        for p in Collection(graph, one(KG.EB_parameter_type)):
            lab = graph.value(p, RDFS.label)
            ptypes.append(str(lab) if lab is not None else labels.get(str(p), short_id(p)))
        values = tuple(_python(graph, v) for v in Collection(graph, one(KG.EB_parameter_value)))
        xs = tuple(float(v) for v in _python(graph, one(KG.coordinates_x)))
        ys = tuple(float(v) for v in _python(graph, one(KG.coordinates_y)))
        sb = graph.value(node, KG.semantic_behavior)
        sas = tuple(sorted(short_id(s) for s in graph.objects(node, KG.source_SA)))
        exp = graph.value(node, KG.expires_at)
        out.append(BehaviorArea(id=ba_id, EB_type=str(one(KG.EB_type)), EB_parameter_type=tuple(ptypes),
                                EB_parameter_value=values, intention_type=short_id(one(KG.intention_type)),
                                coordinates_x=xs, coordinates_y=ys,
                                remove_at_every_loop=bool(one(KG.remove_at_every_loop).toPython()),
                                semantic_behavior=short_id(sb) if sb is not None else None, source_sas=sas,
                                expires_at=float(exp.toPython()) if exp is not None else None))
    out.sort(key=lambda b: b.id)
    return out


def sb_labels(knowledge: Knowledge) -> dict[str, str]:
    """SB id -> its ``rdfs:label`` (empty without a source graph)."""
    graph = knowledge.source
    if not isinstance(graph, Graph):
        return {}
    index = _iri_index(knowledge)
    out = {}
    for sid in knowledge.plans:
        lab = graph.value(index[sid], RDFS.label) if sid in index else None
        if lab is not None:
            out[sid] = str(lab)
    return out
