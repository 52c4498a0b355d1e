"""The behavior map engine: Algorithms 1 and 2 of the paper (§4.2.1), incremental.

A :class:`BehaviorMap` is built from an application graph (ontology + control knowledge + map + SB files,
see :func:`kgcop.knowledge.graph.load_application`). At construction it

1. reads the tables it needs on the per-tick path (SA class closure with displaceable defaults,
   parameter types, elementary behaviors, intentions) and the semantic map into a
   :class:`kgcop.runtime.spatial.SpatialStore`;
2. compiles every semantic behavior (SB) once into a *plan*: EB type, parameter types and SI values,
   intention, TSQ and SI parameters, the filtered-SA expression tree, and whether the SB is continuous
   (Algorithm 1). All graph access is prepared SPARQL (``kgcop/queries/*.rq``) with bound variables.

From then on it evaluates plans with geometry only (Algorithm 2):

* the first use (``bas``, :meth:`tick` or :meth:`generate`) generates every BA;
* :meth:`tick` re-evaluates only the continuous SBs (their ``remove_at_every_loop`` BAs are dropped and
  regenerated) when a displaceable SA changed, and drops expired injected BAs. Static BAs stay the same
  Python objects;
* the whole map is regenerated, without being asked, when SBs are added or removed or when a
  non-displaceable SA's geometry, classes or annotations change (which includes moving the destination,
  :meth:`set_destination`). The engine detects it from the store's change counters.

No SPARQL, rdflib, file I/O or plotting runs on the per-tick path: :meth:`update_displaceable`,
:meth:`add_displaceable`, :meth:`remove_displaceable`, :meth:`set_robot_pose` and :meth:`tick` only touch
shapely geometry and numbers. ``stats["sparql_queries"]`` counts every query ever run, so tests can
check it.

Units and frame: coordinates in metres in the map frame; parameter values in SI (m/s, rad/s, m, rad);
directions as unit 2-tuples in the map frame.
"""
from __future__ import annotations

import math
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from decimal import Decimal
from functools import cache
from typing import Any

import shapely
from rdflib import BNode, Graph, Literal, URIRef
from rdflib.namespace import RDF
from rdflib.plugins.sparql import prepareQuery
from rdflib.plugins.sparql.sparql import Query
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from kgcop.knowledge import checks, io

from kgcop import resources

from kgcop.runtime import spatial
from kgcop.runtime.behavior_area import EB_TYPES, BehaviorArea
from kgcop.errors import InvalidInput
from kgcop.units import MAX_COORDINATE, to_si
from kgcop.knowledge.vocab import APP, KG

__all__ = ["DEFAULT_ROBOT_ID", "BehaviorMap", "BehaviorMapWarning", "bas_to_geojson", "short_id"]

#: id of the robot SA created by :meth:`BehaviorMap.set_robot_pose` when the map has none.
DEFAULT_ROBOT_ID = "robot"
#: default robot footprint radius (m).
DEFAULT_ROBOT_RADIUS = 0.3
#: the token a direction parameter may carry instead of two numbers (see design.md, "Values and units").
TOWARD_DESTINATION = "toward_destination"

_KG = str(KG)
_APP = str(APP)


class BehaviorMapWarning(UserWarning):
    """Something in the application yields no behavior area, but is not an error (e.g. an SB whose filter
    names a map SA that does not exist, or ``toward_destination`` without a destination)."""


def short_id(term: Any) -> str:
    """The id kgcop shows for an RDF term: the local part of an application IRI (``APP`` namespace) or of a
    kgcop IRI (``kg:``), otherwise the full IRI; blank nodes as ``_:id``."""
    if isinstance(term, BNode):
        return f"_:{term}"
    s = str(term)
    if s.startswith(_APP):
        return s[len(_APP):]
    if s.startswith(_KG):
        return s[len(_KG):]
    return s


# ---------------------------------------------------------------------------------------------------
# Prepared queries
# ---------------------------------------------------------------------------------------------------

@cache
def _prepared(name: str) -> Query:
    """The bundled query ``queries/<name>.rq``, parsed and algebra-translated once per process."""
    return prepareQuery(resources.query_path(name).read_text(encoding="utf-8"))


# ---------------------------------------------------------------------------------------------------
# Tables and plans
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _ParamType:
    iri: str
    label: str
    kind: str | None
    min_inclusive: float | None
    min_exclusive: float | None
    tokens: frozenset[str]


@dataclass(frozen=True)
class _Token:
    """A symbolic parameter value resolved per SA at evaluation time (``toward_destination``)."""

    name: str


@dataclass(eq=False)
class _ClassLeaf:
    """An SA entity of a behavior file: all map SAs of ``cls`` (subclasses included)."""

    cls: str
    node: str


@dataclass(eq=False)
class _SALeaf:
    """A map SA named directly."""

    sa_id: str
    node: str


@dataclass(eq=False)
class _FilterNode:
    """A filtered SA: ``fsq(first, second)``."""

    fsq: str
    first: _ClassLeaf | _SALeaf | _FilterNode
    second: _ClassLeaf | _SALeaf | _FilterNode
    node: str


_Node = _ClassLeaf | _SALeaf | _FilterNode


@dataclass(eq=False)
class _Plan:
    """A compiled SB: everything Algorithm 2 needs, with no reference to the graph."""

    sb: str
    eb_type: str
    eb_parameter_type: tuple[str, ...]
    eb_parameter_value: tuple[Any, ...]  # SI values, unit tuples, or _Token
    intention: str
    tsq: str
    tsq_parameters: tuple[Any, ...]  # SI values, unit tuples, or _Token
    tree: _Node
    continuous: bool
    first_sa_entity: str
    has_tokens: bool = False


# ---------------------------------------------------------------------------------------------------
# The engine
# ---------------------------------------------------------------------------------------------------

class BehaviorMap:
    """The behavior map of a semantic map and a set of semantic behaviors, kept current incrementally.

    ``graph`` is the application graph (normally from :func:`kgcop.knowledge.graph.load_application`, with OWL-RL
    inference; the engine also works on a graph without inference because it follows ``rdfs:subClassOf``
    and ``owl:hasValue`` itself). The graph is read at construction and by :meth:`add_behaviors`, never
    on the per-tick path, and never modified: from construction on, :attr:`store` is the live semantic
    map.

    Raises :class:`kgcop.errors.InvalidInput` (naming the node and how to fix it) for an SB that cannot be
    compiled, and for a map SA with an unreadable or invalid geometry.

    Decisions where the paper is silent:

    * Algorithm 1 is applied literally: an SB is continuous iff the end of its ``first_argument`` chain is
      displaceable. A non-continuous SB whose *second* argument is displaceable (Table 1 SB2, "lane that
      contains goal and robot") is evaluated with the robot pose of the last full regeneration; the first
      placement of the robot (:meth:`set_robot_pose`) counts as initialisation and regenerates.
    * Injected BAs (§5.2.2) are not SB output, so a full regeneration keeps them; they go when removed,
      when their lifetime ends, or at the next tick if ``remove_at_every_loop`` is true.
    * A static sub-expression of a continuous SB's filter (one that depends on no displaceable SA) is
      evaluated once per full regeneration and reused, with its STRtree, on every tick.
    """

    def __init__(self, graph: Graph, *, robot_radius: float = DEFAULT_ROBOT_RADIUS):
        self._graph = graph
        self.robot_radius = float(robot_radius)
        self.stats: dict[str, int] = {
            "regenerations": 0,            # full regenerations (Algorithm 2 lines 2-6)
            "continuous_evaluations": 0,   # evaluations of one continuous SB outside a full regeneration
            "ticks": 0,
            "last_tick_reevaluated_sbs": 0,
            "sparql_queries": 0,
            "compiled_sbs": 0,
        }
        self._read_tables()
        self.store = spatial.SpatialStore()
        for sa in self._read_map_sas():
            self.store.add(sa)
        self._plans: dict[str, _Plan] = {}
        self._removed_sbs: set[str] = set()
        for sb in self._sb_list():
            self._plans[short_id(sb)] = self._compile(sb)
        self._check_leaf_references()
        self.robot_id: str | None = next(
            (sa.id for sa in self.store.displaceable_by_class(_KG + "Robot")), None)
        # generated state
        self._static_bas: dict[str, list[BehaviorArea]] = {}
        self._continuous_bas: dict[str, list[BehaviorArea]] = {}
        self._injected: dict[str, BehaviorArea] = {}
        self._injected_counter = 0
        self._generated = False
        self._full_dirty = True
        self._seen_static = -1
        self._seen_dynamic = -1
        self._node_static: dict[int, bool] = {}
        self._static_values: dict[int, spatial.SASet] = {}
        self._static_leaf_classes: set[str] = set()
        self._static_leaf_ids: set[str] = set()
        self._direction_cache: dict[str, tuple[float, float] | None] = {}
        #: per lane resolved for ``toward_destination``: (destination id, unit axis, extent of the
        #: destination along it (min, max), sign chosen); survives regenerations (hysteresis)
        self._direction_refs: dict[str, tuple[str, tuple[float, float], float, float, float]] = {}
        self._bas_cache: list[BehaviorArea] | None = None
        #: per continuous SB, the change counters of its inputs when its BAs were last made
        self._continuous_inputs: dict[str, tuple[Any, ...]] = {}
        #: STRtree over the BAs of non-continuous SBs, for bas_near(): (the dict it indexes, tree, entries)
        self._static_index: tuple[Any, Any, list[tuple[tuple[int, int, int], BehaviorArea]]] | None = None

    @classmethod
    def from_files(cls, paths: Sequence[str], *, infer: bool = True, **kwargs: Any) -> BehaviorMap:
        """Load application files with :func:`kgcop.knowledge.graph.load_application` and build the behavior map."""
        from kgcop.knowledge.graph import load_application
        return cls(load_application(list(paths), infer=infer), **kwargs)

    # -- graph side (construction only) ---------------------------------------------------------------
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

    def _read_tables(self) -> None:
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
        self._class_supers: dict[str, frozenset[str]] = {
            c: frozenset(s for s in ss if s in supers) for c, ss in supers.items()}
        self._class_displaceable = disp
        self._ptypes: dict[str, _ParamType] = {}
        tokens: dict[str, set[str]] = {}
        raw: dict[str, Any] = {}
        for r in self._query("parameter_types"):
            iri = str(r.pt)
            raw[iri] = r
            if r.token is not None:
                tokens.setdefault(iri, set()).add(str(r.token))
        for iri, r in raw.items():
            self._ptypes[iri] = _ParamType(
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
        if not self._class_supers or not self._ptypes:
            raise InvalidInput(
                "the graph has no kgcop ontology (no SA classes or parameter types)",
                fix="load the application with kgcop.knowledge.graph.load_application, which adds the ontology")

    def _ptype(self, term: Any, where: str) -> _ParamType:
        p = self._ptypes.get(str(term))
        if p is None:
            raise InvalidInput(f"{where}: {short_id(term)} is not a kg:ParameterType with an rdfs:label",
                               node=where, fix="use the parameter types of the ontology, e.g. kg:Width")
        return p

    def _closure(self, cls: str) -> frozenset[str]:
        return self._class_supers.get(cls, frozenset({cls}))

    def resolve_class(self, name: str) -> str:
        """The IRI of an SA class given as IRI, ``kg:Name`` or a local name (``"Human"``).

        Raises InvalidInput for a name that is no subclass of kg:SemanticAnnotation.
        """
        candidates = [name]
        if name.startswith("kg:"):
            candidates = [_KG + name[3:]]
        elif "://" not in name:
            candidates = [_KG + name, _APP + name]
        for c in candidates:
            if c in self._class_supers:
                return c
        known = ", ".join(sorted(short_id(c) for c in self._class_supers))
        raise InvalidInput(f"{name!r} is not a semantic annotation class", node=name,
                           fix=f"use one of {known}, or declare it rdfs:subClassOf one of them")

    def _read_map_sas(self) -> list[spatial.SA]:
        """The map SAs of the graph (nodes with a WKT geometry and an SA class), sorted by id."""
        wkts: dict[Any, set[str]] = {}
        for r in self._query("map_sas"):
            wkts.setdefault(r.sa, set()).add(str(r.wkt))
        types: dict[Any, set[str]] = {}
        for r in self._query("map_sa_types"):
            types.setdefault(r.sa, set()).add(str(r.cls))
        own: dict[Any, set[bool]] = {}
        for r in self._query("map_sa_displaceable"):
            own.setdefault(r.sa, set()).add(bool(r.own.toPython()))
        annotations = self._read_annotations(set(wkts))
        out: list[spatial.SA] = []
        for term, geoms in wkts.items():
            sa_id = short_id(term)
            all_types = types.get(term, set())
            sa_classes = [t for t in all_types if t in self._class_supers]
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
            geometry = _parse_wkt(next(iter(geoms)), sa_id)
            stated = own.get(term, set())
            if len(stated) > 1:
                raise InvalidInput(f"map SA {sa_id} is both displaceable and not", node=sa_id,
                                   fix="give kg:displaceable one value (or none: the class decides)")
            if stated:
                displaceable = next(iter(stated))
            else:
                displaceable = any(self._class_displaceable.get(c, False) for c in classes)
            out.append(spatial.SA(sa_id, classes, geometry, displaceable, annotations.get(term, {})))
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

    def _sb_list(self) -> list[Any]:
        return [r.sb for r in self._query("sb_list")]

    # -- compiling one SB ---------------------------------------------------------------------------------
    def _compile(self, sb: Any) -> _Plan:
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
        if eb_type not in EB_TYPES:
            raise InvalidInput(f"SB {sid}: EB_type {eb_type!r} is not one of {EB_TYPES}", node=sid)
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
        probe = tuple((1.0, 0.0) if isinstance(v, _Token) else v for v in tvalues)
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
        return _Plan(sb=sid, eb_type=eb_type, eb_parameter_type=tuple(p.label for p in ptypes),
                     eb_parameter_value=tuple(eb_values), intention=intention, tsq=tsq,
                     tsq_parameters=tuple(tvalues), tree=tree, continuous=continuous,
                     first_sa_entity=first_entity,
                     has_tokens=any(isinstance(v, _Token) for v in (*eb_values, *tvalues)))

    def _values(self, head: Any, ptypes: list[_ParamType], where: str, node: str) -> list[Any]:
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
            members = [m for m, _ in self._list(item, where)] if is_list else None
            out.append(_convert(item.toPython() if isinstance(item, Literal) else item, members, p,
                                f"{where} {p.label!r}", node))
        return out

    def _tree(self, target: Any, ae: str) -> _Node:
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

        def build(term: Any, stack: tuple[Any, ...]) -> _Node:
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
                return _FilterNode(fsq, build(next(iter(e["first"])), (*stack, term)),
                                   build(next(iter(e["second"])), (*stack, term)), nid)
            if e["first"] or e["second"]:
                raise InvalidInput(f"filtered SA {nid} has arguments but no filter_SQ", node=nid,
                                   fix="add filter_SQ: Contains, ContainedIn or Intersects")
            if e["sa_type"]:
                if len(e["sa_type"]) > 1:
                    raise InvalidInput(f"SA entity {nid} has {len(e['sa_type'])} SA_type values", node=nid,
                                       fix="give one SA_type; use an FSQ to combine classes")
                cls = str(next(iter(e["sa_type"])))
                if cls not in self._class_supers:
                    raise InvalidInput(f"SA entity {nid}: SA_type {short_id(cls)} is not a semantic annotation "
                                       "class", node=nid,
                                       fix="use kg:Wall, kg:Lane, ... or declare the class rdfs:subClassOf one")
                return _ClassLeaf(cls, nid)
            if e["map"]:
                return _SALeaf(nid, nid)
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
        return displaceable, short_id(entity)

    def _check_leaf_references(self) -> None:
        for plan in self._plans.values():
            for leaf in _leaves(plan.tree):
                if isinstance(leaf, _SALeaf) and leaf.sa_id not in self.store:
                    warnings.warn(f"SB {plan.sb} names map SA {leaf.sa_id}, which is not in the map",
                                  BehaviorMapWarning, stacklevel=3)

    # -- SBs at runtime ---------------------------------------------------------------------------------
    @property
    def semantic_behaviors(self) -> list[str]:
        """Ids of the compiled SBs, in evaluation order."""
        return sorted(self._plans)

    def is_continuous(self, sb_id: str) -> bool:
        """Algorithm 1's verdict for SB ``sb_id``."""
        return self._plan(sb_id).continuous

    def _plan(self, sb_id: str) -> _Plan:
        key = short_id(sb_id) if "://" in sb_id else sb_id
        try:
            return self._plans[key]
        except KeyError:
            raise InvalidInput(f"no semantic behavior {sb_id!r}", node=sb_id,
                               fix=f"known SBs: {', '.join(sorted(self._plans))}") from None

    def add_behaviors(self, graph: Graph) -> list[str]:
        """Add the SBs (and any new map SAs or classes) of ``graph``; the map regenerates by itself.

        The engine's graph becomes a copy of the union (the caller's graphs are not modified). SBs that
        already exist and are mentioned as subjects in ``graph`` are recompiled. Returns the ids of the new
        or recompiled SBs. If an SB cannot be compiled, InvalidInput is raised and nothing changes.
        """
        subjects = {s for s in graph.subjects()}
        old_graph = self._graph
        self._graph = old_graph + graph
        try:
            self._read_tables()
            new_plans: dict[str, _Plan] = {}
            for sb in self._sb_list():
                sid = short_id(sb)
                if sid not in self._plans or sb in subjects or sid in self._removed_sbs:
                    if sid in self._removed_sbs and sb not in subjects:
                        continue
                    new_plans[sid] = self._compile(sb)
            new_sas = [sa for sa in self._read_map_sas() if sa.id not in self.store]
        except Exception:
            self._graph = old_graph
            self._read_tables()
            raise
        for sa in new_sas:
            self.store.add(sa)
        self._plans.update(new_plans)
        self._removed_sbs -= set(new_plans)
        self._check_leaf_references()
        self._full_dirty = True
        return sorted(new_plans)

    def remove_behavior(self, sb_id: str) -> None:
        """Remove SB ``sb_id`` (id or IRI) and its BAs; the map regenerates by itself."""
        plan = self._plan(sb_id)
        del self._plans[plan.sb]
        self._removed_sbs.add(plan.sb)
        self._full_dirty = True

    # -- the semantic map at runtime ------------------------------------------------------------------
    def update_displaceable(self, sa_id: str, geometry: BaseGeometry) -> None:
        """Move displaceable SA ``sa_id`` (robot, human, laser points) to ``geometry`` (m, map frame).

        Cheap: no SPARQL, no index rebuild; continuous SBs are re-evaluated at the next :meth:`tick` (or
        read of :attr:`bas`). InvalidInput for an unknown or non-displaceable SA or an unusable geometry.
        """
        sa = self._sa(sa_id)
        if not sa.displaceable:
            raise InvalidInput(f"SA {sa_id} is not displaceable", node=sa_id,
                               fix="change non-displaceable SAs with update_sa (it regenerates the map)")
        self.store.update(sa_id, _check_geometry(geometry, sa_id))
        self._bas_cache = None

    def add_displaceable(self, sa_id: str, sa_class: str, geometry: BaseGeometry,
                         annotations: Mapping[str, Any] | None = None) -> None:
        """Add a displaceable SA created by perception (a new human, unclassified laser points).

        ``sa_class`` is a class IRI, ``kg:Name`` or a local name such as ``"Human"``; its superclasses come
        from the class table read at construction (no SPARQL).
        """
        if sa_id in self.store:
            raise InvalidInput(f"an SA with id {sa_id!r} already exists", node=sa_id,
                               fix="use update_displaceable to move it, or another id")
        cls = self.resolve_class(sa_class)
        sa = spatial.SA(sa_id, self._closure(cls), _check_geometry(geometry, sa_id), True, dict(annotations or {}))
        self.store.add(sa)
        # A static leaf that now gets a moving member can no longer be cached: regenerate once.
        if (self._static_leaf_classes & sa.classes) or sa_id in self._static_leaf_ids:
            self._full_dirty = True
        self._bas_cache = None

    def remove_displaceable(self, sa_id: str) -> None:
        """Remove a displaceable SA (a human that left, laser points that are gone)."""
        sa = self._sa(sa_id)
        if not sa.displaceable:
            raise InvalidInput(f"SA {sa_id} is not displaceable", node=sa_id,
                               fix="remove non-displaceable SAs with remove_sa")
        self.store.remove(sa_id)
        if sa_id == self.robot_id:
            self.robot_id = None
        self._bas_cache = None

    def update_sa(self, sa_id: str, geometry: BaseGeometry | str | None = None,
                  annotations: Mapping[str, Any] | None = None) -> None:
        """Change an SA's geometry (shapely or WKT, m) and/or annotations (merged).

        For a non-displaceable SA the behavior map regenerates by itself; for a displaceable one this is
        the same as :meth:`update_displaceable`.
        """
        sa = self._sa(sa_id)
        geom = None
        if geometry is not None:
            geom = _parse_wkt(geometry, sa_id) if isinstance(geometry, str) else _check_geometry(geometry, sa_id)
        if sa.displaceable:
            if annotations:
                sa.annotations.update(annotations)
            if geom is not None:
                self.store.update(sa_id, geom)
            else:
                self.store.touch(sa_id)
        else:
            self.store.replace(sa_id, geometry=geom, annotations=dict(annotations or {}))
        self._bas_cache = None

    def add_sa(self, sa_id: str, sa_class: str, geometry: BaseGeometry | str,
               annotations: Mapping[str, Any] | None = None, *, displaceable: bool | None = None) -> None:
        """Add an SA of class ``sa_class``; displaceable defaults to the class's value.

        Adding a non-displaceable SA regenerates the map.
        """
        if sa_id in self.store:
            raise InvalidInput(f"an SA with id {sa_id!r} already exists", node=sa_id, fix="use another id")
        cls = self.resolve_class(sa_class)
        classes = self._closure(cls)
        if displaceable is None:
            displaceable = any(self._class_displaceable.get(c, False) for c in classes)
        if displaceable:
            self.add_displaceable(sa_id, cls, geometry if not isinstance(geometry, str) else
                                  _parse_wkt(geometry, sa_id), annotations)
            return
        geom = _parse_wkt(geometry, sa_id) if isinstance(geometry, str) else _check_geometry(geometry, sa_id)
        self.store.add(spatial.SA(sa_id, classes, geom, False, dict(annotations or {})))
        self._bas_cache = None

    def remove_sa(self, sa_id: str) -> None:
        """Remove any SA; removing a non-displaceable one regenerates the map."""
        self._sa(sa_id)
        self.store.remove(sa_id)
        if sa_id == self.robot_id:
            self.robot_id = None
        self._bas_cache = None

    def set_destination(self, goal_id: str) -> None:
        """Make Goal SA ``goal_id`` the current destination: ``kg:Destination`` moves to it from the goal(s)
        that had it. This changes annotations of non-displaceable SAs, so the map regenerates (§5.2.3)."""
        sa = self._sa(goal_id)
        dest = _KG + "Destination"
        if _KG + "Goal" not in sa.classes:
            raise InvalidInput(f"SA {goal_id} is not a Goal", node=goal_id, fix="name a kg:Goal SA")
        current = [s.id for s in self.store.by_class(dest)]
        if current == [goal_id]:
            return
        for other in current:
            if other != goal_id:
                o = self.store.get(other)
                self.store.replace(other, classes=o.classes - {dest})
        if goal_id not in current:
            self.store.replace(goal_id, classes=sa.classes | self._closure(dest))
        self._direction_cache.clear()
        self._bas_cache = None

    @property
    def destination(self) -> str | None:
        """Id of the current destination (the first SA of class kg:Destination), or None."""
        dests = self.store.by_class(_KG + "Destination")
        return dests[0].id if dests else None

    def set_robot_pose(self, x: float, y: float, theta: float, radius: float | None = None) -> None:
        """Place the robot: its SA becomes the footprint disc of ``radius`` m (default :attr:`robot_radius`)
        around ``(x, y)`` m, heading ``theta`` rad (kept in the SA's annotations), map frame.

        The first call creates the robot SA (id :data:`DEFAULT_ROBOT_ID`) if the map has none; since
        non-continuous SBs may filter on the robot (Table 1 SB2, "lane that contains goal and robot"), that
        first placement counts as the initialisation of Algorithm 2 and regenerates the map. Later calls are
        cheap displaceable updates.
        """
        vals = (x, y, theta, self.robot_radius if radius is None else radius)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals) or vals[3] <= 0:
            raise InvalidInput(f"robot pose {vals} must be finite numbers with radius > 0", node="robot",
                               fix="pass x, y (m), theta (rad) and a positive radius (m)")
        disc = Point(float(x), float(y)).buffer(float(vals[3]), quad_segs=8)
        if self.robot_id is None or self.robot_id not in self.store:
            self.robot_id = DEFAULT_ROBOT_ID
            self.add_displaceable(DEFAULT_ROBOT_ID, _KG + "Robot", disc, {"theta": float(theta)})
            self._full_dirty = True
            return
        sa = self.store.get(self.robot_id)
        sa.annotations["theta"] = float(theta)
        self.store.update(self.robot_id, disc)
        self._bas_cache = None

    def _sa(self, sa_id: str) -> spatial.SA:
        try:
            return self.store.get(sa_id)
        except KeyError:
            raise InvalidInput(f"no SA with id {sa_id!r} in the map", node=sa_id,
                               fix="use the id of a map feature (e.g. L1, G2) or of an SA added at runtime") from None

    # -- injected BAs (§5.2.2) ----------------------------------------------------------------------------
    def inject(self, ba: Mapping[str, Any], lifetime: float | None = None, now: float | None = None) -> str:
        """Add a BA given in the paper's data structure (``BA_1`` / ``BA_2`` of §5.2.2); return its id.

        Keys: ``EB_type`` (stop|drive|avoid|no_enter), ``EB_parameter_type`` (labels; default: the EB's
        list), ``EB_parameter_value`` (numbers in SI or strings with units such as ``"0.2 m/s"``),
        ``intention_type``, ``coordinates_x``/``coordinates_y`` (m, map frame, one simple ring),
        ``remove_at_every_loop`` (default false: true means it is dropped at the next tick), optional ``id``.
        ``lifetime`` (s) makes it disappear at the first tick with ``now >= now_at_injection + lifetime``;
        ``now`` defaults to ``time.monotonic()`` — use the same clock as for :meth:`tick`.

        Raises InvalidInput, leaving the map unchanged, for an unknown EB_type or intention, NaN or
        non-numeric coordinates, fewer than 3 vertices, a self-intersecting ring or bad parameter values.
        """
        where = "injected BA"
        if not isinstance(ba, Mapping):
            raise InvalidInput(f"{where} must be a mapping in the paper's BA structure, got {type(ba).__name__}")
        eb_type = ba.get("EB_type")
        known_ebs = tuple(self._eb_ptypes) or EB_TYPES
        if eb_type not in known_ebs or eb_type not in EB_TYPES:
            raise InvalidInput(f"{where}: EB_type {eb_type!r} is unknown", node=str(ba.get("id", where)),
                               fix=f"use one of {', '.join(EB_TYPES)}")
        intention = ba.get("intention_type")
        if not isinstance(intention, str) or (self._intentions and intention not in self._intentions):
            raise InvalidInput(f"{where}: intention_type {intention!r} is unknown", node=where,
                               fix=f"use one of {', '.join(sorted(self._intentions))}")
        labels = ba.get("EB_parameter_type", self._eb_ptypes.get(eb_type, ()))
        values = ba.get("EB_parameter_value", ())
        if isinstance(labels, str) or not isinstance(labels, Sequence) or \
                isinstance(values, str) or not isinstance(values, Sequence):
            raise InvalidInput(f"{where}: EB_parameter_type and EB_parameter_value must be lists", node=where)
        if len(labels) != len(values):
            raise InvalidInput(f"{where}: {len(values)} EB_parameter_value(s) for {len(labels)} EB_parameter_type(s)",
                               node=where, fix="give one value per parameter type")
        xs, ys = ba.get("coordinates_x"), ba.get("coordinates_y")
        polygon = _ring(xs, ys, where)
        converted: list[Any] = []
        for label, value in zip(labels, values):
            p = self._ptype_by_label.get(label) if isinstance(label, str) else None
            if p is None:
                raise InvalidInput(f"{where}: parameter type {label!r} is unknown", node=where,
                                   fix=f"use labels such as {', '.join(sorted(self._ptype_by_label))}")
            members = list(value) if isinstance(value, (list, tuple)) else None
            v = _convert(value, members, p, f"{where} {label!r}", where)
            if isinstance(v, _Token):
                d = self._toward_destination_of(polygon, {})
                if d is None:
                    raise InvalidInput(f"{where}: {TOWARD_DESTINATION!r} needs a destination", node=where,
                                       fix="set a destination first or give the direction as two numbers")
                v = d
            converted.append(v)
        remove = ba.get("remove_at_every_loop", False)
        if not isinstance(remove, bool):
            raise InvalidInput(f"{where}: remove_at_every_loop must be true or false", node=where)
        if lifetime is not None and not (isinstance(lifetime, (int, float)) and math.isfinite(lifetime)
                                         and lifetime > 0):
            raise InvalidInput(f"{where}: lifetime {lifetime!r} must be a positive number of seconds", node=where)
        ba_id = ba.get("id")
        if ba_id is None:
            self._injected_counter += 1
            ba_id = f"injected/{self._injected_counter}"
        elif not isinstance(ba_id, str) or ba_id in self._injected:
            raise InvalidInput(f"{where}: id {ba_id!r} is not a new string id", node=str(ba_id))
        now = time.monotonic() if now is None else float(now)
        area = _new_ba(
            ba_id, polygon, EB_type=eb_type, EB_parameter_type=tuple(labels),
            EB_parameter_value=tuple(converted), intention_type=intention, remove_at_every_loop=remove,
            semantic_behavior=None, source_sas=(), expires_at=None if lifetime is None else now + lifetime)
        self._injected[ba_id] = area
        self._bas_cache = None
        return ba_id

    def remove_injected(self, ba_id: str) -> None:
        """Remove injected BA ``ba_id``."""
        if self._injected.pop(ba_id, None) is None:
            raise InvalidInput(f"no injected BA with id {ba_id!r}", node=ba_id,
                               fix=f"injected BAs: {', '.join(self._injected) or 'none'}")
        self._bas_cache = None

    # -- Algorithm 2 --------------------------------------------------------------------------------------
    def generate(self) -> list[BehaviorArea]:
        """Generate every BA from scratch (Algorithm 2 initialisation) and return :attr:`bas`."""
        self._regenerate()
        return self.bas

    def tick(self, now: float | None = None) -> list[BehaviorArea]:
        """One program loop of Algorithm 2 at time ``now`` (s; default ``time.monotonic()``).

        Drops injected BAs that expired or are ``remove_at_every_loop``; regenerates everything if SBs or
        non-displaceable SAs changed; otherwise, if a displaceable SA changed, drops the BAs of continuous
        SBs and regenerates only those. Returns :attr:`bas`.
        """
        now = time.monotonic() if now is None else float(now)
        self.stats["ticks"] += 1
        self.stats["last_tick_reevaluated_sbs"] = 0
        gone = [k for k, b in self._injected.items()
                if b.remove_at_every_loop or (b.expires_at is not None and now >= b.expires_at)]
        for k in gone:
            del self._injected[k]
        if gone:
            self._bas_cache = None
        if self._direction_passed():
            self._full_dirty = True
        self._ensure_current()
        return self.bas

    def _direction_passed(self) -> bool:
        """Whether the robot has passed the destination along a lane whose ``toward_destination``
        direction was resolved before, so that the direction now points the other way."""
        xy = self._robot_xy()
        if xy is None or not self._direction_cache:
            return False
        dest = self.destination
        for sa_id in self._direction_cache:
            ref = self._direction_refs.get(sa_id)
            if ref is None or ref[0] != dest:
                continue
            _, u, lo, hi, sign = ref
            p = _dot(u, xy)
            if (p < lo and sign < 0) or (p > hi and sign > 0):
                return True
        return False

    @property
    def generation(self) -> int:
        """The number of full regenerations so far, after bringing the map up to date: the BAs of
        non-continuous SBs change only when this number does."""
        self._ensure_current()
        return self.stats["regenerations"]

    @property
    def injected_ids(self) -> frozenset[str]:
        """The ids of the injected BAs the map holds now (expired ones are dropped at :meth:`tick`)."""
        return frozenset(self._injected)

    @property
    def bas(self) -> list[BehaviorArea]:
        """All current BAs: per SB in id order, then the injected ones. Brought up to date first."""
        self._ensure_current()
        if self._bas_cache is None:
            out: list[BehaviorArea] = []
            for sid in sorted(self._plans):
                out.extend(self._static_bas.get(sid, ()))
                out.extend(self._continuous_bas.get(sid, ()))
            out.extend(self._injected.values())
            self._bas_cache = out
        return list(self._bas_cache)

    def bas_near(self, geometry: BaseGeometry) -> list[BehaviorArea]:
        """The current BAs whose polygon intersects ``geometry`` (m, map frame), in :attr:`bas` order.

        For the per-tick path (monitors look only at BAs the robot can reach within its horizon; laser
        points are classified against the no-enter areas around them): the BAs of non-continuous SBs are
        found through an STRtree built once per full regeneration, continuous and injected BAs (few) are
        tested one by one, so the cost does not grow with the size of the map.
        """
        self._ensure_current()
        ranks = {sid: r for r, sid in enumerate(sorted(self._plans))}
        if self._static_index is None or self._static_index[0] is not self._static_bas:
            entries = [((ranks[sid], 0, i), ba) for sid in sorted(self._static_bas)
                       for i, ba in enumerate(self._static_bas[sid])]
            tree = shapely.STRtree([ba.polygon for _, ba in entries])
            self._static_index = (self._static_bas, tree, entries)
        _, tree, entries = self._static_index
        found = [entries[j] for j in tree.query(geometry, predicate="intersects")]
        shapely.prepare(geometry)
        for sid, bas in self._continuous_bas.items():
            found += [((ranks[sid], 1, i), ba) for i, ba in enumerate(bas) if geometry.intersects(ba.polygon)]
        found += [((len(ranks), 2, i), ba) for i, ba in enumerate(self._injected.values())
                  if geometry.intersects(ba.polygon)]
        found.sort(key=lambda e: e[0])
        return [ba for _, ba in found]

    def bas_of(self, sb_id: str) -> list[BehaviorArea]:
        """The current BAs of SB ``sb_id``."""
        plan = self._plan(sb_id)
        self._ensure_current()
        return list(self._static_bas.get(plan.sb, ())) + list(self._continuous_bas.get(plan.sb, ()))

    def _ensure_current(self) -> None:
        if self._full_dirty or not self._generated or self.store.static_version != self._seen_static:
            self._regenerate()
        elif self.store.dynamic_version != self._seen_dynamic:
            self._reevaluate_continuous()

    def _regenerate(self) -> None:
        """Algorithm 2 lines 2-6 and 13-38 for every SB: clear all BAs and generate them again."""
        self._node_static.clear()
        self._static_values.clear()
        self._direction_cache.clear()
        self._static_leaf_classes = set()
        self._static_leaf_ids = set()
        if self.robot_id is not None and self.robot_id not in self.store:
            self.robot_id = None
        if self.robot_id is None:
            self.robot_id = next((sa.id for sa in self.store.by_class(_KG + "Robot")), None)
        static: dict[str, list[BehaviorArea]] = {}
        continuous: dict[str, list[BehaviorArea]] = {}
        self._continuous_inputs = {}
        for sid in sorted(self._plans):
            plan = self._plans[sid]
            self._mark_static(plan.tree)
            if plan.continuous:
                self._continuous_inputs[sid] = self._inputs_version(plan)
            (continuous if plan.continuous else static)[sid] = self._evaluate(plan)
        self._static_bas, self._continuous_bas = static, continuous
        self._static_index = None
        self._generated = True
        self._full_dirty = False
        self._seen_static = self.store.static_version
        self._seen_dynamic = self.store.dynamic_version
        self._bas_cache = None
        self.stats["regenerations"] += 1

    def _reevaluate_continuous(self) -> None:
        """Algorithm 2 lines 7-11 and 13-38 for continuous SBs only.

        A continuous SB whose inputs (the displaceable SAs of its leaves' classes, and the robot when its
        TSQ points toward it) did not change since its BAs were made keeps them: they would come out the
        same. So the SBs on humans are not redone when only the laser points moved, and vice versa.
        """
        n = 0
        for sid, plan in self._plans.items():
            if plan.continuous:
                inputs = self._inputs_version(plan)
                if self._continuous_inputs.get(sid) == inputs and sid in self._continuous_bas:
                    continue
                self._continuous_bas[sid] = self._evaluate(plan)
                self._continuous_inputs[sid] = inputs
                n += 1
        self._seen_dynamic = self.store.dynamic_version
        self._bas_cache = None
        self.stats["continuous_evaluations"] += n
        self.stats["last_tick_reevaluated_sbs"] = n

    def _inputs_version(self, plan: _Plan) -> tuple[Any, ...]:
        """Change counters of everything displaceable that ``plan``'s result depends on."""
        store = self.store
        out: list[Any] = []
        for leaf in _leaves(plan.tree):
            if isinstance(leaf, _ClassLeaf):
                out.append(store.class_version(leaf.cls))
            elif leaf.sa_id in store:
                out.append(tuple(store.class_version(c) for c in sorted(store.get(leaf.sa_id).classes)))
            else:
                out.append(None)
        if spatial.TSQS[plan.tsq].needs_robot:
            out += [self.robot_id, store.class_version(_KG + "Robot")]
        return tuple(out)

    # geometry evaluation -----------------------------------------------------------------------------------
    def _mark_static(self, node: _Node) -> bool:
        """Whether ``node``'s value depends on no displaceable SA (cached until the next regeneration)."""
        key = id(node)
        if key in self._node_static:
            return self._node_static[key]
        if isinstance(node, _ClassLeaf):
            result = not self._class_displaceable.get(node.cls, False) and \
                not self.store.displaceable_by_class(node.cls)
            if result:
                self._static_leaf_classes.add(node.cls)
        elif isinstance(node, _SALeaf):
            result = node.sa_id not in self.store or not self.store.get(node.sa_id).displaceable
            if result:
                self._static_leaf_ids.add(node.sa_id)
        else:
            a, b = self._mark_static(node.first), self._mark_static(node.second)
            result = a and b
        self._node_static[key] = result
        return result

    def _eval(self, node: _Node) -> spatial.SASet:
        if isinstance(node, _ClassLeaf):
            return self.store.by_class(node.cls)
        if isinstance(node, _SALeaf):
            return spatial.SASet([self.store.get(node.sa_id)]) if node.sa_id in self.store else spatial.SASet()
        key = id(node)
        hit = self._static_values.get(key)
        if hit is not None:
            return hit
        value = spatial.FSQS[node.fsq](self._eval(node.first), self._eval(node.second))
        if self._node_static.get(key, False):
            self._static_values[key] = value
        return value

    def _robot_xy(self) -> tuple[float, float] | None:
        if self.robot_id is None or self.robot_id not in self.store:
            return None
        c = self.store.get(self.robot_id).geometry.centroid
        return (c.x, c.y)

    def _evaluate(self, plan: _Plan) -> list[BehaviorArea]:
        """Lines 14-36 of Algorithm 2 for one SB: its BAs from the current semantic map."""
        sas = self._eval(plan.tree)
        if not sas:
            return []
        toward = self._robot_xy() if spatial.TSQS[plan.tsq].needs_robot else None
        out: list[BehaviorArea] = []
        for sa in sas:
            tparams, ebvalues = plan.tsq_parameters, plan.eb_parameter_value
            if plan.has_tokens:
                resolved = self._resolve_tokens(plan, sa)
                if resolved is None:
                    continue
                tparams, ebvalues = resolved
            try:
                polys = spatial.apply_tsq(plan.tsq, sa.geometry, tparams, toward)
            except (shapely.errors.GEOSException, ValueError, FloatingPointError, OverflowError) as exc:
                raise InvalidInput(f"SB {plan.sb}: its transformation of SA {sa.id} failed ({exc})", node=plan.sb,
                                   fix="check the SB's transformation parameters and the SA's geometry "
                                       "(kgcop validate names the value)") from None
            for k, poly in enumerate(polys):
                out.append(_new_ba(
                    f"{plan.sb}/{sa.id}/{k}", poly, EB_type=plan.eb_type,
                    EB_parameter_type=plan.eb_parameter_type, EB_parameter_value=ebvalues,
                    intention_type=plan.intention, remove_at_every_loop=plan.continuous,
                    semantic_behavior=plan.sb, source_sas=(sa.id,)))
        return out

    def _resolve_tokens(self, plan: _Plan, sa: spatial.SA) -> tuple[tuple[Any, ...], tuple[Any, ...]] | None:
        if sa.displaceable:
            d = self._toward_destination_of(sa.geometry, sa.annotations)
        else:
            if sa.id not in self._direction_cache:
                self._direction_cache[sa.id] = self._toward_destination_of(sa.geometry, sa.annotations, sa.id)
            d = self._direction_cache[sa.id]
        if d is None:
            warnings.warn(f"SB {plan.sb}: {TOWARD_DESTINATION!r} on {sa.id} cannot be resolved (no destination "
                          "and no lane direction); no BA", BehaviorMapWarning, stacklevel=4)
            return None
        sub = (lambda vals: tuple(d if isinstance(v, _Token) else v for v in vals))
        return sub(plan.tsq_parameters), sub(plan.eb_parameter_value)

    def _toward_destination_of(self, geometry: BaseGeometry, annotations: Mapping[str, Any],
                               sa_id: str | None = None) -> tuple[float, float] | None:
        """``toward_destination``: the unit vector along the long axis of ``geometry``'s minimum rotated
        rectangle (a lane) that points toward the current destination, seen from the robot.

        With the robot placed, the sign is that of the way from the robot to the destination along the
        axis: a robot that has passed its destination (a detour around a person took it by) is sent
        back. While the robot is level with the destination (within its extent along the axis) the sign
        of the previous resolution for this lane (``sa_id``) is kept, so that the direction does not flip
        back and forth; :meth:`tick` regenerates when the robot has passed it. Without a robot, or level
        with the destination the first time, the sign is that of the way from the lane's centre to the
        destination. Without a destination, the SA's own ``direction`` annotation is used if it has one.
        When the destination is level with the lane's centre, the sign follows the ``direction``
        annotation.
        """
        lane_dir = annotations.get("direction")
        dests = self.store.by_class(_KG + "Destination")
        if not dests:
            return tuple(lane_dir) if lane_dir is not None else None  # type: ignore[return-value]
        inside = [d for d in dests if geometry.intersects(d.geometry)]
        dest = (inside or list(dests))[0]
        rect = geometry.minimum_rotated_rectangle
        if not isinstance(rect, Polygon):
            return tuple(lane_dir) if lane_dir is not None else None  # type: ignore[return-value]
        (x0, y0), (x1, y1), (x2, y2) = list(rect.exterior.coords)[:3]
        e1, e2 = (x1 - x0, y1 - y0), (x2 - x1, y2 - y1)
        c, g = geometry.centroid, dest.geometry.centroid
        to_dest = (g.x - c.x, g.y - c.y)
        l1, l2 = math.hypot(*e1), math.hypot(*e2)
        if abs(l1 - l2) <= 0.01 * max(l1, l2):  # square: take the axis that points more at the destination
            axis = e1 if abs(_dot(e1, to_dest)) / l1 >= abs(_dot(e2, to_dest)) / l2 else e2
        else:
            axis = e1 if l1 > l2 else e2
        u = spatial.unit_vector(axis)
        s = _dot(u, to_dest)
        if abs(s) < 1e-9:
            if lane_dir is not None and _dot(u, lane_dir) < 0:
                s = -1.0
            else:
                s = 1.0
        proj = [_dot(u, q) for q in dest.geometry.exterior.coords] if isinstance(dest.geometry, Polygon) \
            else [_dot(u, (g.x, g.y))]
        lo, hi = min(proj), max(proj)
        robot = self._robot_xy()
        if robot is not None:
            p = _dot(u, robot)
            prev = self._direction_refs.get(sa_id) if sa_id is not None else None
            if p < lo:
                s = 1.0
            elif p > hi:
                s = -1.0
            elif prev is not None and prev[0] == dest.id and prev[1] == u:
                s = prev[4]
        sign = 1.0 if s > 0 else -1.0
        if sa_id is not None:
            self._direction_refs[sa_id] = (dest.id, u, lo, hi, sign)
        return (u[0] + 0.0, u[1] + 0.0) if sign > 0 else (0.0 - u[0], 0.0 - u[1])

    # -- output ---------------------------------------------------------------------------------------
    def to_geojson(self) -> dict[str, Any]:
        """The current BAs as a GeoJSON FeatureCollection (see :func:`bas_to_geojson`)."""
        return bas_to_geojson(self.bas)


# ---------------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------------

def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1]


def _leaves(node: _Node) -> Iterable[_ClassLeaf | _SALeaf]:
    if isinstance(node, _FilterNode):
        yield from _leaves(node.first)
        yield from _leaves(node.second)
    else:
        yield node


def _plain(term: Any) -> Any:
    if isinstance(term, Literal):
        return term.toPython()
    if isinstance(term, URIRef):
        return short_id(term)
    return str(term)


def _parse_wkt(wkt: str, sa_id: str) -> BaseGeometry:
    text = wkt.strip()
    if text.startswith("<"):  # GeoSPARQL: optional "<crs-iri> " before the WKT
        text = text[text.find(">") + 1:].strip()
    if io.wkt_nesting(text) > io.MAX_WKT_NESTING:   # GEOS parses nesting recursively and can crash on it
        raise InvalidInput(f"map SA {sa_id}: WKT nested more than {io.MAX_WKT_NESTING} levels deep", node=sa_id,
                           fix="write a POLYGON, LINESTRING or POINT (a MULTIPOLYGON at most)")
    try:
        geom = shapely.from_wkt(text)
    except (shapely.errors.GEOSException, ValueError, TypeError) as exc:
        raise InvalidInput(f"map SA {sa_id}: geometry is not readable WKT ({exc})", node=sa_id,
                           fix="write e.g. POLYGON ((0 0, 1 0, 1 1, 0 1, 0 0)) in metres") from None
    return _check_geometry(geom, sa_id)


def _check_geometry(geom: Any, sa_id: str) -> BaseGeometry:
    if not isinstance(geom, BaseGeometry):
        raise InvalidInput(f"SA {sa_id}: geometry must be a shapely geometry, got {type(geom).__name__}", node=sa_id)
    if geom.is_empty:
        raise InvalidInput(f"SA {sa_id}: geometry is empty", node=sa_id, fix="give it at least one point")
    coords = shapely.get_coordinates(geom)
    if not (coords.size and bool(shapely.is_valid(geom)) and bool((abs(coords) < MAX_COORDINATE).all())):
        reason = shapely.is_valid_reason(geom) if coords.size else "no coordinates"
        raise InvalidInput(f"SA {sa_id}: geometry is not valid ({reason})", node=sa_id,
                           fix="use finite coordinates in metres and rings that do not cross themselves")
    return geom


def _convert(value: Any, members: list[Any] | None, p: _ParamType, where: str, node: str) -> Any:
    """One parameter value in SI following parameter type ``p`` (raises InvalidInput)."""
    if p.kind == "vector2":
        if isinstance(value, str) and members is None:
            if value in p.tokens:
                return _Token(value)
            accepted = f" or one of {sorted(p.tokens)}" if p.tokens else ""
            raise InvalidInput(f"{where}: {value!r} is not a direction", node=node,
                               fix=f"write two numbers in the map frame such as [1, 0]{accepted}")
        if members is None or len(members) != 2:
            raise InvalidInput(f"{where}: {value!r} is not a 2-vector", node=node,
                               fix="write two numbers in the map frame such as [1, 0]")
        nums = [m.toPython() if isinstance(m, Literal) else m for m in members]
        try:
            if any(isinstance(n, bool) or not isinstance(n, (int, float, Decimal)) for n in nums):
                raise TypeError("not numbers")
            return spatial.unit_vector([float(n) for n in nums])
        except (ValueError, TypeError):
            raise InvalidInput(f"{where}: {nums!r} is not a non-zero 2-vector", node=node,
                               fix="write two finite numbers, not both zero") from None
    if members is not None:
        raise InvalidInput(f"{where}: a list is not a single value", node=node, fix="write one number")
    if p.kind is None:
        raise InvalidInput(f"{where}: parameter type {p.label!r} has no quantity kind", node=node)
    try:
        v = to_si(value, p.kind)
    except InvalidInput as exc:
        raise InvalidInput(f"{where}: {exc.problem.message}", node=node, fix=exc.problem.fix) from None
    if p.kind == "length" and abs(v) >= MAX_COORDINATE:   # areas that large overflow the geometry
        raise InvalidInput(f"{where}: {v:g} m is beyond the map bound of {MAX_COORDINATE:g} m", node=node,
                           fix="write the length in metres (plain numbers are SI)")
    if p.min_inclusive is not None and v < p.min_inclusive:
        raise InvalidInput(f"{where}: {value!r} is below the minimum {p.min_inclusive}", node=node,
                           fix=f"use a value >= {p.min_inclusive}")
    if p.min_exclusive is not None and v <= p.min_exclusive:
        raise InvalidInput(f"{where}: {value!r} must be greater than {p.min_exclusive}", node=node,
                           fix=f"use a value > {p.min_exclusive}")
    return v


def _ring(xs: Any, ys: Any, where: str) -> Polygon:
    """The simple polygon of an injected BA's coordinates (raises InvalidInput)."""
    def numbers(v: Any, name: str) -> list[float]:
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence):
            raise InvalidInput(f"{where}: {name} must be a list of numbers", node=where)
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise InvalidInput(f"{where}: {name} contains {x!r}, not a finite number", node=where,
                                   fix="give finite coordinates in metres")
            out.append(float(x))
        return out
    x, y = numbers(xs, "coordinates_x"), numbers(ys, "coordinates_y")
    if len(x) != len(y):
        raise InvalidInput(f"{where}: coordinates_x has {len(x)} values, coordinates_y {len(y)}", node=where,
                           fix="give one x and one y per vertex")
    pts = list(zip(x, y))
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    if len(set(pts)) < 3:
        raise InvalidInput(f"{where}: a BA needs at least 3 distinct vertices, got {len(set(pts))}", node=where)
    poly = Polygon(pts)
    if not poly.is_valid or poly.area <= 0:
        raise InvalidInput(f"{where}: the ring is not a simple polygon ({shapely.is_valid_reason(poly)})",
                           node=where, fix="list the vertices in order around the area, without crossings")
    return poly


def _new_ba(ba_id: str, polygon: Polygon, **fields: Any) -> BehaviorArea:
    """:meth:`BehaviorArea.from_polygon`, reading the ring with numpy (shapely's ``coords.xy`` loops in Python)."""
    xy = shapely.get_coordinates(polygon.exterior)[:-1]
    ba = BehaviorArea(id=ba_id, coordinates_x=tuple(xy[:, 0].tolist()), coordinates_y=tuple(xy[:, 1].tolist()),
                      **fields)
    ba._polygon = polygon
    return ba


def bas_to_geojson(bas: Iterable[BehaviorArea]) -> dict[str, Any]:
    """A GeoJSON FeatureCollection with one Feature per BA: the BA polygon (closed ring, m, map frame) and
    its fields as properties (the paper's BA fields, ``semantic_behavior``, ``source_sas``, ``id``)."""
    features = []
    for ba in bas:
        ring = [[x, y] for x, y in zip(ba.coordinates_x, ba.coordinates_y)]
        ring.append(ring[0])
        features.append({"type": "Feature", "id": ba.id,
                         "geometry": {"type": "Polygon", "coordinates": [ring]},
                         "properties": ba.to_dict()})
    return {"type": "FeatureCollection", "features": features}
