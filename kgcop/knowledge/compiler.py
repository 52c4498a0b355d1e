"""The SB compiler: an application graph in, :class:`~kgcop.runtime.compiled.Knowledge` out.

This is the knowledge side of Algorithms 1 and 2 (paper §4.2.1). :func:`compile_knowledge` reads, with
prepared SPARQL (``kgcop/queries/*.rq``, bound variables, anchored paths), once per graph:

1. the vocabulary: SA class closure with displaceable defaults, parameter types, elementary behaviors,
   intentions (:class:`~kgcop.runtime.compiled.Vocabulary`);
2. the semantic map: every node with a WKT geometry and an SA class becomes a
   :class:`~kgcop.runtime.spatial.SA` (geometry parsed and checked, annotations as Python values);
3. every semantic behavior, compiled into a :class:`~kgcop.runtime.compiled.Plan`: EB type, parameter
   types and SI values, intention, TSQ and SI parameters, the filtered-SA expression tree, and whether the
   SB is continuous (Algorithm 1);
4. the control specification (:func:`kgcop.knowledge.control.load_control_spec`) and the priority between
   intentions (:func:`kgcop.knowledge.graph.priority_order`), both from the same graph, so that control
   knowledge written in an application file is honoured wherever the knowledge is used.

The runtime (:mod:`kgcop.runtime`) evaluates the result per tick and never sees the graph.
:func:`add_behaviors` extends a running :class:`~kgcop.runtime.behavior_map.BehaviorMap` with the SBs of
another graph.
"""
from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from functools import cache
from typing import Any

from rdflib import BNode, Graph, Literal, URIRef
from rdflib.namespace import RDF
from rdflib.plugins.sparql import prepareQuery
from rdflib.plugins.sparql.sparql import Query

from kgcop import resources
from kgcop.errors import InvalidInput
from kgcop.knowledge import checks
from kgcop.knowledge.maps import MapLayer, common_frame, layer_sas
from kgcop.knowledge.names import short_id
from kgcop.knowledge.vocab import KG
from kgcop.perf import paused_gc
from kgcop.runtime import spatial
from kgcop.runtime.behavior_map import BehaviorMap, BehaviorMapWarning
from kgcop.runtime.compiled import (
    ClassLeaf,
    FilterNode,
    Knowledge,
    Node,
    ParamType,
    Plan,
    SALeaf,
    Token,
    Vocabulary,
)
from kgcop.runtime.spatial import SA
from kgcop.runtime.values import convert_value, parse_wkt

_KG = str(KG)

__all__ = ["Compiler", "add_behaviors", "compile_knowledge"]


@cache
def _prepared(name: str) -> Query:
    """The bundled query ``queries/<name>.rq``, parsed and algebra-translated once per process."""
    return prepareQuery(resources.query_path(name).read_text(encoding="utf-8"))


class Compiler:
    """Reads one application graph (see the module docstring); ``stats`` counts the SPARQL queries run
    (``sparql_queries``) and the SBs compiled (``compiled_sbs``).

    ``maps`` are GeoJSON map layers read beside the graph (:func:`kgcop.knowledge.maps.read_geojson`): their
    SAs join the graph's map SAs, and an SB file may name them directly (``execute_transformation_on: P_B``).
    ``known_sas`` are further SAs by id that SB files may name (those of a running behavior map, for
    :func:`add_behaviors`)."""

    def __init__(self, graph: Graph, *, maps: Sequence[MapLayer] = (), known_sas: Mapping[str, SA] | None = None):
        self._graph = graph
        self._layers = tuple(maps)
        self._known: dict[str, SA] = dict(known_sas or {})
        self._layer_sas: list[SA] | None = None
        self.stats: dict[str, int] = {"sparql_queries": 0, "compiled_sbs": 0}
        self.read_vocabulary()

    def _query(self, name: str, **bindings: Any) -> list[Any]:
        self.stats["sparql_queries"] += 1
        return list(self._graph.query(_prepared(name), initBindings=bindings))

    def _list(self, head: Any, where: str) -> list[tuple[Any, bool]]:
        """Members of the RDF list ``head`` in order, each with whether it is itself a list."""
        if head is None or head == RDF.nil:
            return []
        rows = self._query("list_items", list=head)
        if not rows and not (isinstance(head, (BNode, URIRef))):
            raise InvalidInput(f"{where} must be an RDF list, got {head!r}", node=where,
                               fix="write the value as a list, e.g. ( 1 0 ) in Turtle or [1, 0] in JSON-LD")
        rows.sort(key=lambda r: int(r.pos))
        positions = [int(r.pos) for r in rows]
        if positions != list(range(1, len(rows) + 1)):
            raise InvalidInput(f"{where} is not a well-formed RDF list", node=where,
                               fix="write it as a plain list; do not share or branch list nodes")
        return [(r.item, bool(r.is_list.toPython()) if r.is_list is not None else False) for r in rows]

    def read_vocabulary(self) -> Vocabulary:
        """The SA classes, parameter types, elementary behaviors and intentions of the graph."""
        supers: dict[str, set[str]] = {}
        disp: dict[str, bool] = {}
        for r in self._query("class_closure"):
            cls = str(r.cls)
            supers.setdefault(cls, {cls})
            if isinstance(r.super, URIRef):
                supers[cls].add(str(r.super))
            if r.displaceable is not None:
                value = bool(r.displaceable.toPython())
                if cls in disp and disp[cls] != value:
                    raise InvalidInput(f"class {short_id(cls)} inherits both displaceable true and false",
                                       node=short_id(cls), fix="make it a subclass of only one of them")
                disp[cls] = value
        # keep only superclasses that are SA classes (drops owl:Thing, restriction nodes)
        self.class_supers: dict[str, frozenset[str]] = {
            c: frozenset(s for s in ss if s in supers) for c, ss in supers.items()}
        self._class_displaceable = disp
        self._ptypes: dict[str, ParamType] = {}
        tokens: dict[str, set[str]] = {}
        raw: dict[str, Any] = {}
        for r in self._query("parameter_types"):
            iri = str(r.pt)
            raw[iri] = r
            if r.token is not None:
                tokens.setdefault(iri, set()).add(str(r.token))
        for iri, r in raw.items():
            self._ptypes[iri] = ParamType(
                iri=iri, label=str(r.label), kind=str(r.kind) if r.kind is not None else None,
                min_inclusive=float(r.min_incl) if r.min_incl is not None else None,
                min_exclusive=float(r.min_excl) if r.min_excl is not None else None,
                tokens=frozenset(tokens.get(iri, ())))
        self._ptype_by_label = {p.label: p for p in self._ptypes.values()}
        self._eb_ptypes: dict[str, tuple[str, ...]] = {}
        for r in self._query("elementary_behaviors"):
            labels = tuple(self._ptype(item, f"{short_id(r.eb)} EB_parameter_type").label
                           for item, _ in self._list(r.eb_ptypes, f"{short_id(r.eb)} EB_parameter_type"))
            self._eb_ptypes[str(r.eb_type)] = labels
        self._intentions = {short_id(r.intention) for r in self._query("intentions")}
        if not self.class_supers or not self._ptypes:
            raise InvalidInput(
                "the graph has no kgcop ontology (no SA classes or parameter types)",
                fix="load the application with kgcop.knowledge.graph.load_application, which adds the ontology")
        self.vocabulary = Vocabulary(classes=self.class_supers, class_displaceable=self._class_displaceable,
                                     parameter_types=self._ptypes, elementary_behaviors=self._eb_ptypes,
                                     intentions=tuple(sorted(self._intentions)))
        return self.vocabulary

    def _ptype(self, term: Any, where: str) -> ParamType:
        p = self._ptypes.get(str(term))
        if p is None:
            raise InvalidInput(f"{where}: {short_id(term)} is not a kg:ParameterType with an rdfs:label",
                               node=where, fix="use the parameter types of the ontology, e.g. kg:Width")
        return p

    def _closure(self, cls: str) -> frozenset[str]:
        return self.class_supers.get(cls, frozenset({cls}))


    def map_sas(self) -> list[SA]:
        """The map SAs: those of the graph (nodes with a WKT geometry and an SA class) and those of the map
        layers, sorted by id. An id defined twice (in two map files) is an error, as is a layer SA that
        ``kgcop validate`` would reject (an unknown class, an unusable geometry, a wall without area, ...)."""
        out = self._graph_map_sas()
        layered = self.layer_sas()
        if layered:
            where = {sa.id: "the graph" for sa in out}
            for layer in self._layers:
                for sid in layer.ids:
                    other = where.get(sid)
                    if other is not None:
                        raise InvalidInput(f"map SA {sid} has 2 geometries ({'two map files define it' if other != layer.file else 'it is defined twice'})",
                                           file=layer.file, node=sid,
                                           fix="give each SA exactly one geometry: every map feature needs its own id")
                    where[sid] = layer.file
            out = out + layered
            out.sort(key=lambda s: s.id)
        return out

    def layer_sas(self) -> list[SA]:
        """The SAs of the map layers, in file and feature order (resolved with the vocabulary, checked like the
        map SAs of the graph: :func:`kgcop.knowledge.checks.refuse_layers`)."""
        if self._layer_sas is None:
            sas: list[SA] = []
            files: list[str] = []
            classes: list[str] = []
            for layer in self._layers:
                with paused_gc():
                    got = layer_sas(layer, self.vocabulary, resolved=classes)
                sas.extend(got)
                files.extend([layer.file] * len(got))
            checks.refuse_layers(self._graph, sas, files, classes)
            self._layer_sas = sas
            self._known.update((sa.id, sa) for sa in sas)
        return self._layer_sas

    def _graph_map_sas(self) -> list[SA]:
        wkts: dict[Any, set[str]] = {}
        for r in self._query("map_sas"):
            wkts.setdefault(r.sa, set()).add(str(r.wkt))
        if not wkts:   # no map in the graph (the maps are layers): nothing more to read
            return []
        types: dict[Any, set[str]] = {}
        for r in self._query("map_sa_types"):
            types.setdefault(r.sa, set()).add(str(r.cls))
        own: dict[Any, set[bool]] = {}
        for r in self._query("map_sa_displaceable"):
            own.setdefault(r.sa, set()).add(bool(r.own.toPython()))
        annotations = self._read_annotations(set(wkts))
        out: list[SA] = []
        for term, geoms in wkts.items():
            sa_id = short_id(term)
            all_types = types.get(term, set())
            sa_classes = [t for t in all_types if t in self.class_supers]
            if not sa_classes:
                if _KG + "BehaviorArea" not in all_types:
                    warnings.warn(f"map node {sa_id} has a geometry but no semantic annotation class; ignored "
                                  "(type it with kg:Wall, kg:Lane, ... or a subclass of one)",
                                  BehaviorMapWarning, stacklevel=3)
                continue
            classes = frozenset().union(*(self._closure(c) for c in sa_classes))
            if len(geoms) != 1:
                raise InvalidInput(f"map SA {sa_id} has {len(geoms)} geometries", node=sa_id,
                                   fix="give each SA exactly one geo:hasGeometry/geo:asWKT")
            geometry = parse_wkt(next(iter(geoms)), sa_id)
            stated = own.get(term, set())
            if len(stated) > 1:
                raise InvalidInput(f"map SA {sa_id} is both displaceable and not", node=sa_id,
                                   fix="give kg:displaceable one value (or none: the class decides)")
            if stated:
                displaceable = next(iter(stated))
            else:
                displaceable = any(self._class_displaceable.get(c, False) for c in classes)
            out.append(SA(sa_id, classes, geometry, displaceable, annotations.get(term, {})))
        out.sort(key=lambda s: s.id)
        return out

    def _read_annotations(self, sa_terms: set[Any]) -> dict[Any, dict[str, Any]]:
        """Annotations of the map SAs ``sa_terms`` by local property name (rdfs:label as ``"label"``);
        list values such as kg:direction as tuples (a direction normalised to a unit vector)."""
        out: dict[Any, dict[str, Any]] = {}
        for prow in self._query("annotation_properties"):
            prop = prow.p
            key = short_id(prop) if str(prop).startswith(_KG) else "label"
            has_lists = False
            for r in self._query("map_sa_annotations", p=prop):
                if r.sa not in sa_terms:
                    continue
                if r.is_list is not None and r.is_list.toPython():
                    has_lists = True
                    out.setdefault(r.sa, {})[key] = ()
                else:
                    out.setdefault(r.sa, {})[key] = _plain(r.o)
            if not has_lists:
                continue
            lists: dict[Any, list[tuple[int, Any]]] = {}
            for r in self._query("map_sa_list_annotations", p=prop):
                if r.sa in sa_terms:
                    lists.setdefault(r.sa, []).append((int(r.pos), _plain(r.item)))
            for sa, items in lists.items():
                value: Any = tuple(v for _, v in sorted(items, key=lambda t: t[0]))
                if key == "direction":
                    try:
                        value = spatial.unit_vector(value)
                    except (ValueError, TypeError):
                        raise InvalidInput(f"map SA {short_id(sa)}: direction {list(value)!r} is not a 2-vector",
                                           node=short_id(sa), fix="write \"direction\": [1, 0]") from None
                out[sa][key] = value
        return out

    def sb_list(self) -> list[Any]:
        """The SB nodes of the graph, in a stable order."""
        return [r.sb for r in self._query("sb_list")]

    # -- compiling one SB ---------------------------------------------------------------------------------
    def compile(self, sb: Any) -> Plan:
        """Compile SB node ``sb`` into a :class:`~kgcop.runtime.compiled.Plan` (InvalidInput naming the node)."""
        sid = short_id(sb)
        rows = self._query("alg2_sb", sb=sb)
        for key in ("eb", "eb_type", "eb_ptypes", "eb_values", "intention", "ae", "tsq", "tsq_type",
                    "tsq_ptypes", "ae_tvalues", "sb_tvalues", "target"):
            values = {getattr(r, key) for r in rows} - {None}
            if len(values) > 1:
                raise InvalidInput(f"SB {sid}: {key} has {len(values)} values", node=sid,
                                   fix=f"give {key} exactly one value")
        r = rows[0]
        if r.eb is None:
            raise InvalidInput(f"SB {sid} has no execute_EB", node=sid,
                               fix="add execute_EB: EB_stop, EB_drive, EB_avoid or EB_no_enter")
        if r.eb_type is None:
            raise InvalidInput(f"SB {sid}: {short_id(r.eb)} is not an elementary behavior (no EB_type)",
                               node=sid, fix="use EB_stop, EB_drive, EB_avoid or EB_no_enter")
        eb_type = str(r.eb_type)
        if eb_type not in self._eb_ptypes:
            raise InvalidInput(f"SB {sid}: EB_type {eb_type!r} of {short_id(r.eb)} is not an elementary behavior "
                               "with a kg:EB_parameter_type list", node=sid,
                               fix=f"use one of {', '.join(sorted(self._eb_ptypes))}")
        if r.intention is None:
            raise InvalidInput(f"SB {sid} has no intention_type", node=sid,
                               fix="add intention_type: Progress, Safety, NoDamage or CompleteTask")
        intention = short_id(r.intention) if not isinstance(r.intention, Literal) else str(r.intention)
        if self._intentions and intention not in self._intentions:
            raise InvalidInput(f"SB {sid}: intention {intention!r} is not a kg:Intention", node=sid,
                               fix=f"use one of {', '.join(sorted(self._intentions))}")
        ptypes = [self._ptype(t, f"{short_id(r.eb)} EB_parameter_type")
                  for t, _ in self._list(r.eb_ptypes, f"{short_id(r.eb)} EB_parameter_type")]
        eb_values = self._values(r.eb_values, ptypes, f"SB {sid} EB_parameter_value", sid)
        # area of execution
        if r.ae is None:
            raise InvalidInput(f"SB {sid} has no description_geometry_BA", node=sid,
                               fix="link it to an area of execution (AE)")
        ae = short_id(r.ae)
        if r.tsq is None:
            raise InvalidInput(f"AE {ae} has no transformation_query", node=ae,
                               fix="add transformation_query: SQ_EqualArea (or another TSQ)")
        if r.tsq_type is None:
            raise InvalidInput(f"AE {ae}: {short_id(r.tsq)} is not a transformative spatial query", node=ae,
                               fix="use SQ_EqualArea, SQ_BufferArea, SQ_AroundArea, SQ_AreaInDirection or "
                                   "SQ_HumanInDirection")
        tsq = str(r.tsq_type)
        spec = spatial.TSQS.get(tsq)
        if spec is None:
            raise InvalidInput(f"AE {ae}: TSQ {tsq!r} is not implemented", node=ae,
                               fix=f"use one of {', '.join(spatial.TSQS)}")
        if r.ae_tvalues is not None and r.sb_tvalues is not None:
            raise InvalidInput(f"SB {sid}: transformation_parameter_value is given on both the SB and its AE",
                               node=sid, fix="keep it on the AE only")
        tptypes = [self._ptype(t, f"{short_id(r.tsq)} transformation_parameter_type")
                   for t, _ in self._list(r.tsq_ptypes, f"{short_id(r.tsq)} transformation_parameter_type")]
        if tuple(p.label for p in tptypes) != spec.parameters:
            raise InvalidInput(f"{short_id(r.tsq)}: parameter types {[p.label for p in tptypes]} do not match "
                               f"the {tsq} implementation {list(spec.parameters)}", node=short_id(r.tsq),
                               fix="use the bundled ontology's definition of the TSQ")
        tvalues_node = r.ae_tvalues if r.ae_tvalues is not None else r.sb_tvalues
        tvalues = self._values(tvalues_node, tptypes, f"AE {ae} transformation_parameter_value", ae)
        probe = tuple((1.0, 0.0) if isinstance(v, Token) else v for v in tvalues)
        try:
            spatial.check_tsq_parameters(tsq, probe)
        except ValueError as exc:
            raise InvalidInput(f"AE {ae}: {exc}", node=ae, fix=f"fix the {tsq} parameter values") from None
        # the filtered-SA expression tree
        if r.target is None:
            raise InvalidInput(f"AE {ae} has no execute_transformation_on", node=ae,
                               fix="name the SA entity, filtered SA or map SA the TSQ is executed on")
        checks.check_filter_expression(self._graph, r.target, sb)  # bounded before any path query or build
        tree = self._tree(r.target, ae)
        continuous, first_entity = self._algorithm1(sb, sid)
        self.stats["compiled_sbs"] += 1
        return Plan(sb=sid, eb_type=eb_type, eb_parameter_type=tuple(p.label for p in ptypes),
                     eb_parameter_value=tuple(eb_values), intention=intention, tsq=tsq,
                     tsq_parameters=tuple(tvalues), tree=tree, continuous=continuous,
                     first_sa_entity=first_entity,
                     has_tokens=any(isinstance(v, Token) for v in (*eb_values, *tvalues)))

    def _values(self, head: Any, ptypes: list[ParamType], where: str, node: str) -> list[Any]:
        """Parameter values of list ``head`` converted to SI following ``ptypes`` position by position."""
        if head is None:
            if ptypes:
                raise InvalidInput(f"{where} is missing; expected {len(ptypes)} value(s) for "
                                   f"{[p.label for p in ptypes]}", node=node,
                                   fix="add the list of values in that order")
            return []
        items = self._list(head, where)
        if len(items) != len(ptypes):
            raise InvalidInput(f"{where} has {len(items)} value(s) but {len(ptypes)} are expected "
                               f"({[p.label for p in ptypes]})", node=node,
                               fix="give one value per parameter type, in that order")
        out = []
        for (item, is_list), p in zip(items, ptypes):
            members = [m.toPython() if isinstance(m, Literal) else m for m, _ in self._list(item, where)] \
                if is_list else None
            out.append(convert_value(item.toPython() if isinstance(item, Literal) else item, members, p,
                                f"{where} {p.label!r}", node))
        return out

    def _tree(self, target: Any, ae: str) -> Node:
        rows = self._query("alg2_filter_tree", target=target)
        info: dict[Any, dict[str, set[Any]]] = {}
        for r in rows:
            e = info.setdefault(r.node, {"fsq": set(), "first": set(), "second": set(), "sa_type": set(),
                                         "map": set()})
            for key, val in (("fsq", r.fsq), ("first", r.first), ("second", r.second), ("sa_type", r.sa_type)):
                if val is not None:
                    e[key].add(val)
            if r.is_map_sa is not None and r.is_map_sa.toPython():
                e["map"].add(True)
            elif isinstance(r.node, URIRef) and short_id(r.node) in self._known:
                e["map"].add(True)     # a map SA of a layer (GeoJSON map), named directly

        def build(term: Any, stack: tuple[Any, ...]) -> Node:
            nid = short_id(term)
            if term in stack:
                raise InvalidInput(f"filtered SA {nid} refers to itself through first/second_argument",
                                   node=nid, fix="break the cycle")
            e = info.get(term)
            if e is None:  # a literal or an unknown node
                raise InvalidInput(f"AE {ae}: {term!r} is not an entity", node=ae,
                                   fix="name an SA entity, a filtered SA or a map SA")
            if e["fsq"]:
                if len(e["fsq"]) > 1 or len(e["first"]) != 1 or len(e["second"]) != 1:
                    raise InvalidInput(f"filtered SA {nid} needs exactly one filter_SQ, first_argument and "
                                       "second_argument", node=nid, fix="give each of them once")
                fsq = short_id(next(iter(e["fsq"])))
                if fsq not in spatial.FSQS:
                    raise InvalidInput(f"filtered SA {nid}: filter_SQ {fsq!r} is not an FSQ", node=nid,
                                       fix=f"use one of {', '.join(spatial.FSQS)}")
                return FilterNode(fsq, build(next(iter(e["first"])), (*stack, term)),
                                   build(next(iter(e["second"])), (*stack, term)), nid)
            if e["first"] or e["second"]:
                raise InvalidInput(f"filtered SA {nid} has arguments but no filter_SQ", node=nid,
                                   fix="add filter_SQ: Contains, ContainedIn or Intersects")
            if e["sa_type"]:
                if len(e["sa_type"]) > 1:
                    raise InvalidInput(f"SA entity {nid} has {len(e['sa_type'])} SA_type values", node=nid,
                                       fix="give one SA_type; use an FSQ to combine classes")
                cls = str(next(iter(e["sa_type"])))
                if cls not in self.class_supers:
                    raise InvalidInput(f"SA entity {nid}: SA_type {short_id(cls)} is not a semantic annotation "
                                       "class", node=nid,
                                       fix="use kg:Wall, kg:Lane, ... or declare the class rdfs:subClassOf one")
                return ClassLeaf(cls, nid)
            if e["map"]:
                return SALeaf(nid, nid)
            raise InvalidInput(f"{nid} is neither a filtered SA (filter_SQ), an SA entity (SA_type) nor a map SA "
                               "(with a geometry)", node=nid,
                               fix="give it filter_SQ + first/second_argument, or SA_type, or a geometry")

        return build(target, ())

    def _algorithm1(self, sb: Any, sid: str) -> tuple[bool, str]:
        rows = self._query("alg1_continuous", sb=sb)
        ends = {(r.sa, bool(r.displaceable.toPython())) for r in rows}
        entities = {e for e, _ in ends}
        if not entities:
            raise InvalidInput(f"SB {sid}: following first_argument from its AE reaches no SA entity", node=sid,
                               fix="end every first_argument chain at an SA entity or map SA (no cycles)")
        if len(entities) > 1:
            raise InvalidInput(f"SB {sid}: first_argument leads to {len(entities)} entities "
                               f"({', '.join(sorted(short_id(e) for e in entities))})", node=sid,
                               fix="give every filtered SA exactly one first_argument")
        if len(ends) > 1:
            ent = short_id(next(iter(entities)))
            raise InvalidInput(f"SA entity {ent} is both displaceable and not", node=ent,
                               fix="give it one displaceable value")
        entity, displaceable = next(iter(ends))
        sa = self._known.get(short_id(entity)) if isinstance(entity, URIRef) else None
        if sa is not None and (entity, None, None) not in self._graph:
            displaceable = sa.displaceable   # a map SA of a layer: its graph node holds nothing
        return displaceable, short_id(entity)


def _plain(term: Any) -> Any:
    if isinstance(term, Literal):
        return term.toPython()
    if isinstance(term, URIRef):
        return short_id(term)
    return str(term)


def compile_knowledge(graph: Graph, *, maps: Sequence[MapLayer] = (), files: Sequence[str] = (),
                      compiler: type[Compiler] | None = None) -> Knowledge:
    """Compile an application graph (from :func:`kgcop.knowledge.graph.load_sources` with its map layers
    ``maps``, or from :func:`kgcop.knowledge.graph.load_application`) into
    :class:`~kgcop.runtime.compiled.Knowledge`. Raises :class:`~kgcop.errors.InvalidInput` naming the node
    and the fix for an SB that cannot be compiled, a map SA with an unusable geometry, or inconsistent
    control knowledge. ``files`` are recorded as the knowledge's sources (for messages); ``compiler`` is
    a :class:`Compiler` subclass to use (the benchmarks record the queries with one)."""
    from kgcop.knowledge.control import load_control_spec
    from kgcop.knowledge.graph import priority_order

    c = (compiler or Compiler)(graph, maps=maps)
    sas = tuple(c.map_sas())
    plans = {short_id(sb): c.compile(sb) for sb in c.sb_list()}
    control = load_control_spec(graph)
    for plan in plans.values():
        if plan.eb_type not in control.controls:
            raise InvalidInput(f"SB {plan.sb}: elementary behavior {plan.eb_type!r} has no control specification",
                               node=plan.sb, fix=f"add a kg:EBControl with kg:controls for it, or use one of "
                                                 f"{', '.join(sorted(control.controls))}")
    priority = tuple(priority_order(graph))
    return Knowledge(vocabulary=c.vocabulary, sas=sas, plans=plans, control=control, priority=priority,
                     files=tuple(str(f) for f in files), source=graph, stats=dict(c.stats),
                     frame=common_frame(maps))


def add_behaviors(bm: BehaviorMap, graph: Graph) -> list[str]:
    """Add the SBs (and any new map SAs or classes) of ``graph`` to the running behavior map ``bm``; the
    map regenerates by itself at its next tick.

    The knowledge becomes that of the union of ``bm``'s graph and ``graph`` (the caller's graphs are not
    modified). SBs that already exist and are mentioned as subjects in ``graph`` are recompiled, as are
    removed SBs that ``graph`` mentions again. Returns the ids of the new or recompiled SBs. If an SB cannot
    be compiled, InvalidInput is raised and ``bm`` is unchanged.
    """
    base = bm.knowledge.source
    if not isinstance(base, Graph):
        raise InvalidInput("this behavior map was not compiled from an RDF graph, so SBs cannot be added to it",
                           fix="compile the knowledge with kgcop.knowledge.compile_knowledge")
    subjects = set(graph.subjects())
    union = base + graph
    c = Compiler(union, known_sas={sa.id: sa for sa in bm.store})
    removed = bm.removed_behaviors
    new_plans: dict[str, Plan] = {}
    for sb in c.sb_list():
        sid = short_id(sb)
        if sid not in bm.plans or sb in subjects or sid in removed:
            if sid in removed and sb not in subjects:
                continue
            new_plans[sid] = c.compile(sb)
    new_sas = [sa for sa in c.map_sas() if sa.id not in bm.store]
    k = bm.knowledge
    knowledge = Knowledge(vocabulary=c.vocabulary, sas=k.sas + tuple(new_sas), plans={**k.plans, **new_plans},
                          control=k.control, priority=k.priority, files=k.files, source=union,
                          stats={key: k.stats.get(key, 0) + v for key, v in c.stats.items()}, frame=k.frame)
    bm.extend(knowledge, plans=new_plans, sas=new_sas)
    return sorted(new_plans)
