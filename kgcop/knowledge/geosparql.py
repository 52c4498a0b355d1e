"""GeoSPARQL filter functions for rdflib, backed by shapely, and Algorithm 2 written as GeoSPARQL.

Importing this module registers, process-wide, SPARQL extension functions under the GeoSPARQL function
namespace ``geof:`` = ``http://www.opengis.net/def/function/geosparql/`` (OGC GeoSPARQL 1.1) so that
questions about a semantic map, its SBs and a behavior map written as RDF
(:mod:`kgcop.knowledge.rdf_out`) can be spatial:

* topology (``xsd:boolean``): ``geof:sfEquals``, ``sfDisjoint``, ``sfIntersects``, ``sfTouches``,
  ``sfCrosses``, ``sfWithin``, ``sfContains``, ``sfOverlaps``, ``geof:relate(g1, g2, "DE-9IM pattern")``;
* measures (``xsd:double``, metres / m²): ``geof:distance(g1, g2[, units])``, ``geof:area(g)``,
  ``geof:length(g[, units])``;
* constructions (``geo:wktLiteral``): ``geof:buffer(g, radius[, units])``, ``intersection``, ``union``,
  ``difference``, ``symDifference``, ``envelope``, ``convexHull``, ``boundary``.

Geometry arguments are ``geo:wktLiteral`` values (an optional leading ``<CRS IRI>`` is ignored: kgcop maps
are planar, in metres). Units arguments must be ``uom:metre`` (``http://www.opengis.net/def/uom/OGC/1.0/metre``)
or absent. Buffers use 8 segments per quarter circle, like kgcop's TSQs
(:data:`kgcop.runtime.spatial.QUAD_SEGS`), so that a query reproduces the behavior map exactly. kgcop's own
transformative spatial queries that GeoSPARQL has no function for are registered under ``kgf:`` =
``https://w3id.org/kgcop/function#``: ``kgf:aroundArea(g, width)``, ``kgf:areaInDirection(g, dx, dy, length,
width)`` and ``kgf:humanInDirection(g, radius, length[, toward])`` (:mod:`kgcop.runtime.spatial`).

:func:`algorithm2_query` writes Algorithm 2 for one SB as one GeoSPARQL query — its filtered-SA tree as
nested ``FILTER EXISTS`` patterns over ``geof:sf*`` relations, its TSQ as a ``BIND`` of a geometry function —
and :func:`evaluate_sb` runs it. This is the reference reading of "SPARQL implements Algorithm 2"; the
compiled plans (:mod:`kgcop.knowledge.compiler` + :class:`kgcop.runtime.behavior_map.BehaviorMap`) stay the
per-tick path, and ``tests/test_geosparql.py`` checks on the paper map that both give the same BAs.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import shapely
from rdflib import Graph, Literal, Namespace, URIRef
from rdflib.collection import Collection
from rdflib.namespace import RDF, RDFS, XSD
from rdflib.plugins.sparql.operators import register_custom_function
from rdflib.plugins.sparql.sparql import SPARQLError
from shapely.geometry.base import BaseGeometry

from kgcop.errors import InvalidInput
from kgcop.knowledge.names import short_id
from kgcop.knowledge.vocab import GEO, KG
from kgcop.runtime import spatial
from kgcop.units import to_si

GEOF = Namespace("http://www.opengis.net/def/function/geosparql/")
KGF = Namespace("https://w3id.org/kgcop/function#")
UOM = Namespace("http://www.opengis.net/def/uom/OGC/1.0/")
WKT = GEO.wktLiteral

__all__ = ["GEOF", "KGF", "UOM", "SBGeometry", "algorithm2_query", "evaluate_sb", "register_functions",
           "to_geometry", "wkt_literal"]

_CACHE: OrderedDict[str, BaseGeometry] = OrderedDict()


def to_geometry(term: Any) -> BaseGeometry:
    """The shapely geometry of a ``geo:wktLiteral`` (or a plain string holding WKT); cached by text."""
    text = str(term).strip()
    hit = _CACHE.get(text)
    if hit is not None:
        return hit
    body = text
    if body.startswith("<"):
        end = body.find(">")
        body = body[end + 1:].strip() if end > 0 else body
    try:
        geom = shapely.from_wkt(body)
    except shapely.errors.GEOSException as exc:
        raise SPARQLError(f"not a WKT geometry: {text[:60]!r} ({exc})") from None
    if geom is None:
        raise SPARQLError(f"not a WKT geometry: {text[:60]!r}")
    _CACHE[text] = geom
    if len(_CACHE) > 4096:
        _CACHE.popitem(last=False)
    return geom


def wkt_literal(geom: BaseGeometry) -> Literal:
    """``geom`` as a ``geo:wktLiteral`` at full precision."""
    return Literal(shapely.to_wkt(geom, rounding_precision=-1, trim=True), datatype=WKT)


def _number(term: Any, what: str) -> float:
    try:
        v = float(term.toPython() if hasattr(term, "toPython") else term)
    except (TypeError, ValueError):
        raise SPARQLError(f"{what} must be a number, got {term!r}") from None
    if not math.isfinite(v):
        raise SPARQLError(f"{what} must be finite, got {term!r}")
    return v


def _metres(units: Any) -> None:
    if units is not None and URIRef(str(units)) != UOM.metre:
        raise SPARQLError(f"only uom:metre is supported as units (maps are in metres), got {units}")


def _boolean(pred: Callable[[BaseGeometry, BaseGeometry], bool]) -> Callable[..., Literal]:
    def fn(a: Any, b: Any) -> Literal:
        return Literal(bool(pred(to_geometry(a), to_geometry(b))))
    return fn


def _construct(op: Callable[[BaseGeometry, BaseGeometry], BaseGeometry]) -> Callable[..., Literal]:
    def fn(a: Any, b: Any) -> Literal:
        return wkt_literal(op(to_geometry(a), to_geometry(b)))
    return fn


def _unary(op: Callable[[BaseGeometry], BaseGeometry]) -> Callable[..., Literal]:
    def fn(a: Any) -> Literal:
        return wkt_literal(op(to_geometry(a)))
    return fn


def _buffer(g: Any, radius: Any, units: Any = None) -> Literal:
    _metres(units)
    r = _number(radius, "geof:buffer radius")
    return wkt_literal(to_geometry(g).buffer(r, quad_segs=spatial.QUAD_SEGS))


def _distance(a: Any, b: Any, units: Any = None) -> Literal:
    _metres(units)
    return Literal(float(to_geometry(a).distance(to_geometry(b))), datatype=XSD.double)


def _area(g: Any, units: Any = None) -> Literal:
    return Literal(float(to_geometry(g).area), datatype=XSD.double)


def _length(g: Any, units: Any = None) -> Literal:
    _metres(units)
    return Literal(float(to_geometry(g).length), datatype=XSD.double)


def _relate(a: Any, b: Any, pattern: Any) -> Literal:
    return Literal(bool(to_geometry(a).relate_pattern(to_geometry(b), str(pattern))))


def _tsq(fn: Callable[..., BaseGeometry]) -> Callable[..., Literal]:
    def wrapped(*args: Any) -> Literal:
        try:
            return wkt_literal(fn(*args))
        except (ValueError, shapely.errors.GEOSException) as exc:
            raise SPARQLError(str(exc)) from None
    return wrapped


def _around(g: Any, width: Any) -> BaseGeometry:
    return spatial.around_area(to_geometry(g), _number(width, "kgf:aroundArea width"))


def _in_direction(g: Any, dx: Any, dy: Any, length: Any, width: Any) -> BaseGeometry:
    return spatial.area_in_direction(to_geometry(g), (_number(dx, "dx"), _number(dy, "dy")),
                                     _number(length, "length"), _number(width, "width"))


def _human(g: Any, radius: Any, length: Any, toward: Any = None) -> BaseGeometry:
    t = None
    if toward is not None:
        c = to_geometry(toward).centroid
        t = (c.x, c.y)
    return spatial.human_in_direction(to_geometry(g), _number(radius, "radius"), _number(length, "length"), t)


_FUNCTIONS: dict[URIRef, Callable[..., Literal]] = {
    GEOF.sfEquals: _boolean(shapely.equals), GEOF.sfDisjoint: _boolean(shapely.disjoint),
    GEOF.sfIntersects: _boolean(shapely.intersects), GEOF.sfTouches: _boolean(shapely.touches),
    GEOF.sfCrosses: _boolean(shapely.crosses), GEOF.sfWithin: _boolean(shapely.within),
    GEOF.sfContains: _boolean(shapely.contains), GEOF.sfOverlaps: _boolean(shapely.overlaps),
    GEOF.relate: _relate, GEOF.distance: _distance, GEOF.area: _area, GEOF.length: _length,
    GEOF.buffer: _buffer,
    GEOF.intersection: _construct(shapely.intersection), GEOF.union: _construct(shapely.union),
    GEOF.difference: _construct(shapely.difference), GEOF.symDifference: _construct(shapely.symmetric_difference),
    GEOF.envelope: _unary(shapely.envelope), GEOF.convexHull: _unary(shapely.convex_hull),
    GEOF.boundary: _unary(shapely.boundary),
    KGF.aroundArea: _tsq(_around), KGF.areaInDirection: _tsq(_in_direction),
    KGF.humanInDirection: _tsq(_human),
}


def register_functions() -> None:
    """Register the functions with rdflib's SPARQL engine (idempotent; done when this module is imported)."""
    for uri, fn in _FUNCTIONS.items():
        register_custom_function(uri, fn, override=True)


register_functions()


# --------------------------------------------------------------------------------------------------------
# Algorithm 2 as GeoSPARQL
# --------------------------------------------------------------------------------------------------------
_RELATION = {"Contains": "sfContains", "ContainedIn": "sfWithin", "Intersects": "sfIntersects"}
_PREFIXES = f"""PREFIX kg: <{KG}>
PREFIX geo: <{GEO}>
PREFIX geof: <{GEOF}>
PREFIX kgf: <{KGF}>
PREFIX uom: <{UOM}>
PREFIX rdfs: <{RDFS}>
PREFIX rdf: <{RDF}>
"""


@dataclass(frozen=True)
class SBGeometry:
    """One row of :func:`evaluate_sb`: the SB, the map SA the TSQ ran on, the area (shapely), EB type and
    intention (short ids)."""

    sb: str
    sa: str
    area: BaseGeometry
    eb_type: str
    intention: str


def _one(graph: Graph, s: Any, p: Any, what: str) -> Any:
    values = list(graph.objects(s, p))
    if len(values) != 1:
        raise InvalidInput(f"{short_id(s)}: expected one {what}, found {len(values)}", node=short_id(s))
    return values[0]


def _values(graph: Graph, head: Any, kinds: Sequence[str | None]) -> list[Any]:
    """The items of RDF list ``head`` in SI (lists as tuples of floats)."""
    items = list(Collection(graph, head)) if head is not None and head != RDF.nil else []
    out: list[Any] = []
    for item, kind in zip(items, kinds):
        if isinstance(item, Literal):
            v = item.toPython()
            out.append(v if isinstance(v, str) and kind in (None, "vector2") else to_si(v, kind) if kind else v)
        else:
            out.append(tuple(float(m.toPython()) for m in Collection(graph, item)))
    return out


#: AreaInDirection's lane-relative direction tokens (kg:accepted_token of kg:DirectionArray)
_LANE_TOKENS = ("against_lane_direction", "along_lane_direction")

#: the lane ?sa overlaps most and its direction (?lane_dx, ?lane_dy), as
#: :func:`kgcop.runtime.spatial.lane_of` chooses it: the largest area of the intersection, then its length,
#: then the smallest IRI (both rounded to 1e-9, so that equal overlaps compare equal)
_LANE_OF_SA = """  ?lane a/rdfs:subClassOf* kg:Lane ; geo:hasGeometry/geo:asWKT ?lane_g .
  FILTER(geof:sfIntersects(?sa_g, ?lane_g))
  BIND(ROUND(geof:area(geof:intersection(?sa_g, ?lane_g)) * 1e9) AS ?lane_a)
  BIND(ROUND(geof:length(geof:intersection(?sa_g, ?lane_g)) * 1e9) AS ?lane_l)
  FILTER NOT EXISTS {
    ?other a/rdfs:subClassOf* kg:Lane ; geo:hasGeometry/geo:asWKT ?other_g .
    FILTER(?other != ?lane && geof:sfIntersects(?sa_g, ?other_g))
    BIND(ROUND(geof:area(geof:intersection(?sa_g, ?other_g)) * 1e9) AS ?other_a)
    BIND(ROUND(geof:length(geof:intersection(?sa_g, ?other_g)) * 1e9) AS ?other_l)
    FILTER(?other_a > ?lane_a || (?other_a = ?lane_a && (?other_l > ?lane_l ||
                                                         (?other_l = ?lane_l && STR(?other) < STR(?lane)))))
  }
  ?lane kg:direction ?lane_d . ?lane_d rdf:first ?lane_dx ; rdf:rest/rdf:first ?lane_dy .
"""


def algorithm2_query(graph: Graph, sb: Any) -> str:
    """Algorithm 2 (lines 14-35) for SB ``sb`` (an IRI) as one GeoSPARQL SELECT over ``graph``.

    The result rows are ``?sa`` (the map SA the TSQ runs on), ``?area`` (the TSQ result, a
    ``geo:wktLiteral``), ``?eb_type`` and ``?intention``. The filtered-SA tree is read from the graph
    (``kg:filter_SQ``, ``kg:first_argument``, ``kg:second_argument``, ``kg:SA_type``): an FSQ keeps the members
    of its first argument for which ``FILTER EXISTS`` finds a member of its second argument in the relation
    (Contains -> ``geof:sfContains``, ContainedIn -> ``geof:sfWithin``, Intersects -> ``geof:sfIntersects``).
    TSQ parameters are read from the AE (or the SB) and converted to SI. An AreaInDirection written with a
    lane-relative direction (``against_lane_direction``, ``along_lane_direction``) finds the lane the SA
    overlaps most in the query and uses its ``kg:direction`` (negated for "against"); an SA on a lane
    without a direction gets no row (the behavior map follows the way to the destination there, which a
    query cannot know). Raises InvalidInput for other symbolic parameters (``toward_destination``).
    """
    sb = URIRef(str(sb))
    ae = _one(graph, sb, KG.description_geometry_BA, "description_geometry_BA")
    tsq = _one(graph, ae, KG.transformation_query, "transformation_query")
    ttype = str(_one(graph, tsq, KG.transformation_type, "transformation_type"))
    target = _one(graph, ae, KG.execute_transformation_on, "execute_transformation_on")
    ptypes_head = graph.value(tsq, KG.transformation_parameter_type)
    ptypes = list(Collection(graph, ptypes_head)) if ptypes_head is not None else []
    kinds = [str(graph.value(p, KG.quantity_kind)) if graph.value(p, KG.quantity_kind) is not None else None
             for p in ptypes]
    head = graph.value(ae, KG.transformation_parameter_value)
    if head is None:
        head = graph.value(sb, KG.transformation_parameter_value)
    params = _values(graph, head, kinds)
    lane_token = ttype == "AreaInDirection" and params and params[0] in _LANE_TOKENS
    if any(isinstance(v, str) for v in params[1 if lane_token else 0:]):
        raise InvalidInput(f"SB {short_id(sb)}: the {ttype} parameters {params} are symbolic; a query cannot "
                           "resolve them", node=short_id(sb))
    counter = [0]

    def fresh() -> str:
        counter[0] += 1
        return f"v{counter[0]}"

    def member(node: Any, var: str, depth: int) -> str:
        pad = "  " * depth
        fsq = graph.value(node, KG.filter_SQ)
        if fsq is not None:
            first = _one(graph, node, KG.first_argument, "first_argument")
            second = _one(graph, node, KG.second_argument, "second_argument")
            rel = _RELATION.get(short_id(fsq))
            if rel is None:
                raise InvalidInput(f"{short_id(node)}: filter_SQ {short_id(fsq)} is not an FSQ", node=short_id(node))
            other = fresh()
            return (member(first, var, depth)
                    + f"{pad}FILTER EXISTS {{\n{member(second, other, depth + 1)}"
                    + f"{pad}  FILTER(geof:{rel}(?{var}_g, ?{other}_g))\n{pad}}}\n")
        cls = graph.value(node, KG.SA_type)
        if cls is not None:
            return (f"{pad}?{var} a/rdfs:subClassOf* <{cls}> ; geo:hasGeometry/geo:asWKT ?{var}_g .\n")
        if graph.value(node, GEO.hasGeometry) is not None:
            return f"{pad}VALUES ?{var} {{ <{node}> }}\n{pad}?{var} geo:hasGeometry/geo:asWKT ?{var}_g .\n"
        raise InvalidInput(f"{short_id(node)} is neither a filtered SA, an SA entity nor a map SA",
                           node=short_id(node))

    pattern = member(target, "sa", 1)
    g = "?sa_g"
    if ttype == "EqualArea":
        area, extra = g, f"  FILTER(geof:area({g}) > 0)\n"
    elif ttype == "BufferArea":
        area, extra = f"geof:buffer({g}, {float(params[0])!r}, uom:metre)", ""
    elif ttype == "AroundArea":
        area, extra = f"kgf:aroundArea({g}, {float(params[0])!r})", ""
    elif ttype == "AreaInDirection" and lane_token:
        token, length, width = params
        sign = "-" if token == "against_lane_direction" else ""
        area = f"kgf:areaInDirection({g}, {sign}?lane_dx, {sign}?lane_dy, {float(length)!r}, {float(width)!r})"
        extra = _LANE_OF_SA
    elif ttype == "AreaInDirection":
        (dx, dy), length, width = params
        area, extra = f"kgf:areaInDirection({g}, {dx!r}, {dy!r}, {float(length)!r}, {float(width)!r})", ""
    elif ttype == "HumanInDirection":
        area = f"kgf:humanInDirection({g}, {float(params[0])!r}, {float(params[1])!r}, ?robot_g)"
        extra = "  OPTIONAL { ?robot a/rdfs:subClassOf* kg:Robot ; geo:hasGeometry/geo:asWKT ?robot_g . }\n"
    else:
        raise InvalidInput(f"SB {short_id(sb)}: TSQ {ttype!r} has no GeoSPARQL form", node=short_id(sb))
    return (_PREFIXES + "SELECT ?sa ?area ?eb_type ?intention WHERE {\n"
            f"  <{sb}> kg:execute_EB/kg:EB_type ?eb_type ; kg:intention_type ?intention .\n"
            + pattern + extra + f"  BIND({area} AS ?area)\n}}\nORDER BY STR(?sa)\n")


def evaluate_sb(graph: Graph, sb: Any) -> list[SBGeometry]:
    """Run :func:`algorithm2_query` for ``sb`` on ``graph``; one :class:`SBGeometry` per distinct map SA
    (rows with an empty area — EqualArea of a point — are dropped, as Algorithm 2 yields no BA for them)."""
    rows = graph.query(algorithm2_query(graph, sb))
    out: dict[str, SBGeometry] = {}
    for r in rows:
        if r.area is None:
            continue
        geom = to_geometry(r.area)
        if geom.is_empty or geom.area <= 0:
            continue
        sa = short_id(r.sa)
        out.setdefault(sa, SBGeometry(short_id(URIRef(str(sb))), sa, geom, str(r.eb_type), short_id(r.intention)))
    return [out[k] for k in sorted(out)]


def sb_nodes(graph: Graph) -> Iterable[Any]:
    """The SB nodes of ``graph`` (subjects of ``kg:execute_EB``), sorted."""
    return sorted(set(graph.subjects(KG.execute_EB, None)), key=str)
