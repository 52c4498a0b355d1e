"""Structural checks of an application graph that ``kgcop validate`` reports and the loaders enforce.

Each check returns :class:`Finding` values (node, message, fix); :mod:`kgcop.knowledge.validate` turns them
into report problems with file and line, and the loaders refuse the first one (:func:`refuse`,
:func:`check_filter_expression`), so that a file ``validate`` rejects cannot reach the controller:

* :func:`areal_geometry` — a physical SA (``kg:Wall``, ``kg:Pillar`` and their subclasses) needs an area:
  the controller keeps the robot out of areas, so a wall drawn as a line or a point would be ignored; and
  an SB whose TSQ keeps the SA's own area (``SQ_EqualArea``) yields nothing for an SA without area.
* :func:`filter_expressions` — the filtered-SA expression of an SB (``first_argument`` /
  ``second_argument`` under ``execute_transformation_on``) must be a small tree: at most
  :data:`MAX_FILTER_DEPTH` levels and :data:`MAX_FILTER_NODES` nodes once expanded (a filtered SA named
  twice counts twice, so a 40-level "diamond" would expand to 2^40 nodes).

The checks follow ``rdf:type`` / ``rdfs:subClassOf`` themselves (bounded, cycle-safe) so that they work
with or without inference. They never parse geometry they cannot parse safely (that is reported by the
geometry checks of :mod:`kgcop.knowledge.validate`).
"""
from __future__ import annotations

import re
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from rdflib import Graph, Literal
from rdflib.namespace import RDF, RDFS

from kgcop import units
from kgcop.errors import InvalidInput
from kgcop.knowledge import io
from kgcop.knowledge.io import short
from kgcop.knowledge.vocab import GEO, KG, PHYSICAL_CLASSES

#: Most levels of a filtered-SA expression (the paper's deepest has 2: lane ∩ robot, containing the goal).
MAX_FILTER_DEPTH = 32
#: Most nodes of a filtered-SA expression once expanded into a tree (a filtered SA named twice counts twice).
MAX_FILTER_NODES = 256


@dataclass(frozen=True)
class Finding:
    """One problem: the node it is about, what is wrong and how to fix it (and the file, when the node is a
    map SA of a layer, which no graph holds)."""

    node: Any
    message: str
    fix: str
    file: str | None = None
    #: the id of the map SA the finding is about (its geometry), when the node is another one (an SB)
    subject: str | None = None


# ------------------------------------------------------------------------------------------------------
# Classes, without relying on inference
# ------------------------------------------------------------------------------------------------------

def subclasses(g: Graph, classes: Iterable[Any]) -> set[Any]:
    """``classes`` and every class below them through ``rdfs:subClassOf`` / ``owl:equivalentClass``."""
    from rdflib.namespace import OWL

    out = set(classes)
    todo = list(out)
    while todo:
        c = todo.pop()
        below = set(g.subjects(RDFS.subClassOf, c)) | set(g.subjects(OWL.equivalentClass, c)) | \
            set(g.objects(c, OWL.equivalentClass))
        for sub in below - out:
            out.add(sub)
            todo.append(sub)
    return out


def _arealess(g: Graph) -> dict[Any, Any]:
    """Map SAs (nodes with one WKT geometry) whose geometry parses and has no area, with that geometry.
    One vectorised parse of all geometries; what cannot be parsed safely is left to validate's checks."""
    wkts: dict[Any, list[str]] = {}
    for sa, geom in g.subject_objects(GEO.hasGeometry):
        for w in g.objects(geom, GEO.asWKT):
            wkts.setdefault(sa, []).append(str(w).strip())
    candidates = [(sa, ws[0]) for sa, ws in wkts.items() if len(ws) == 1 and io.wkt_nesting(ws[0]) <= 3
                  and not ws[0].startswith("<") and not re.search(r"(?i)\b(nan|inf|infinity)\b", ws[0])]
    if not candidates:
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        geoms = shapely.from_wkt([w for _, w in candidates], on_invalid="ignore")
    out = {}
    for (sa, _), geom in zip(candidates, geoms):
        if geom is None or geom.is_empty or not np.isfinite(shapely.get_coordinates(geom)).all():
            continue
        if not _has_area(geom):
            out[sa] = geom
    return out


def _has_area(geom: Any) -> bool:
    return geom.geom_type in ("Polygon", "MultiPolygon") and geom.area >= units.MIN_AREA


def _drawn_as(geom: Any) -> str:
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return f"a {geom.geom_type} of {geom.area:.2g} m²"
    return f"a {geom.geom_type}"


# ------------------------------------------------------------------------------------------------------
# Geometry that yields no area
# ------------------------------------------------------------------------------------------------------

def _sb_targets(g: Graph) -> Iterator[tuple[Any, Any, Any]]:
    """``(sb, tsq, leaf)`` per SB: its TSQ and the entity at the end of the first_argument chain of the
    entity the TSQ is executed on (the SAs the TSQ is applied to come from there)."""
    for sb in sorted(set(g.subjects(KG.execute_EB, None)), key=str):
        for ae in g.objects(sb, KG.description_geometry_BA):
            tsq = next(iter(g.objects(ae, KG.transformation_query)), None)
            for target in g.objects(ae, KG.execute_transformation_on):
                leaf, seen = target, set()
                while leaf not in seen and len(seen) <= MAX_FILTER_DEPTH:
                    seen.add(leaf)
                    nxt = next(iter(g.objects(leaf, KG.first_argument)), None)
                    if nxt is None:
                        break
                    leaf = nxt
                else:
                    continue  # a cycle or too deep: reported by filter_expressions / validate
                yield sb, tsq, leaf


def areal_geometry(g: Graph) -> list[Finding]:
    """Physical SAs without an area, and SAs that an area-preserving TSQ (``SQ_EqualArea``) would turn
    into nothing for an SB that targets them."""
    arealess = _arealess(g)
    if not arealess:
        return []
    types = {sa: set(g.objects(sa, RDF.type)) for sa in arealess}
    out: list[Finding] = []
    physical = subclasses(g, PHYSICAL_CLASSES)
    for sa in sorted(arealess, key=str):
        # the user's own subclass if there is one (GlassWall rather than kg:Wall)
        cls = next((t for t in sorted(types[sa], key=lambda t: (t in PHYSICAL_CLASSES, str(t))) if t in physical),
                   None)
        if cls is None:
            continue
        out.append(Finding(
            sa, f"{short(sa)} is a {short(cls)} (a physical body) drawn as {_drawn_as(arealess[sa])}, which has "
                "no area: the controller keeps the robot out of areas only, so it would drive through it",
            "draw it as a polygon (its footprint), e.g. buffer the line or point by half the body's thickness "
            "(shapely: geom.buffer(0.1); QGIS: Vector > Geoprocessing > Buffer)"))
    reported = {f.node for f in out}
    goals = subclasses(g, [KG.Goal])
    destination = subclasses(g, [KG.Destination])
    for sb, tsq, leaf in _sb_targets(g):
        if tsq is None or str(g.value(tsq, KG.transformation_type) or "") != "EqualArea":
            continue
        if leaf in arealess:
            targets = {leaf}
        else:
            classes = set(g.objects(leaf, KG.SA_type))
            if not classes:
                continue
            # the Destination is whichever Goal is driven to: every Goal may become it
            wanted = subclasses(g, classes) | (goals if classes & destination else set())
            targets = {sa for sa, ts in types.items() if ts & wanted}
        for sa in sorted(targets - reported, key=str):
            out.append(Finding(
                sb, f"{short(sb)} executes {short(tsq)} on {short(sa)}, drawn as {_drawn_as(arealess[sa])}, which "
                    f"has no area: {short(sb)} would yield no behavior area for it",
                f"draw {short(sa)} as a polygon, or give it an area with SQ_BufferArea", subject=short(sa)))
    return out


def layer_areal_geometry(g: Graph, sas: Sequence[Any], files: Sequence[str],
                         classes: Sequence[str] | None = None) -> list[Finding]:
    """:func:`areal_geometry` for the SAs of map layers (:class:`kgcop.runtime.spatial.SA` values, the file of
    each in ``files``, the class each was declared with in ``classes``): physical SAs without an area, and
    SAs that an ``SQ_EqualArea`` SB of the graph targets without an area. The node of a finding about an SA
    is its IRI; its file is set."""
    if not sas:
        return []
    from rdflib import URIRef

    from kgcop.knowledge.names import short_id
    from kgcop.knowledge.vocab import APP

    geoms = np.array([sa.geometry for sa in sas], dtype=object)
    areal = np.isin(shapely.get_type_id(geoms), (3, 6)) & (shapely.area(geoms) >= units.MIN_AREA)
    physical = {str(c) for c in PHYSICAL_CLASSES}
    out: list[Finding] = []
    reported: set[int] = set()

    def iri(sa: Any) -> Any:
        return URIRef(str(APP) + sa.id)

    for k, sa in enumerate(sas):
        if areal[k] or not (sa.classes & physical):
            continue
        own = classes[k] if classes is not None else next(c for c in sorted(physical) if c in sa.classes)
        reported.add(k)
        out.append(Finding(
            iri(sa), f"{sa.id} is a {short(URIRef(own))} (a physical body) drawn as {_drawn_as(sa.geometry)}, which "
                     "has no area: the controller keeps the robot out of areas only, so it would drive through it",
            "draw it as a polygon (its footprint), e.g. buffer the line or point by half the body's thickness "
            "(shapely: geom.buffer(0.1); QGIS: Vector > Geoprocessing > Buffer)", files[k]))
    index = {sa.id: k for k, sa in enumerate(sas)}
    goal = str(KG.Goal)
    destination = {str(c) for c in subclasses(g, [KG.Destination])}
    for sb, tsq, leaf in _sb_targets(g):
        if tsq is None or str(g.value(tsq, KG.transformation_type) or "") != "EqualArea":
            continue
        if isinstance(leaf, URIRef) and short_id(leaf) in index and (leaf, GEO.hasGeometry, None) not in g:
            targets = [index[short_id(leaf)]]
        else:
            wanted = {str(c) for c in g.objects(leaf, KG.SA_type)}
            if not wanted:
                continue
            if wanted & destination:   # the Destination is whichever Goal is driven to
                wanted.add(goal)
            targets = [k for k, sa in enumerate(sas) if not areal[k] and sa.classes & wanted]
        for k in sorted((k for k in targets if not areal[k] and k not in reported), key=lambda k: sas[k].id):
            sa = sas[k]
            out.append(Finding(
                sb, f"{short(sb)} executes {short(tsq)} on {sa.id}, drawn as {_drawn_as(sa.geometry)}, which has no "
                    f"area: {short(sb)} would yield no behavior area for it",
                f"draw {sa.id} as a polygon, or give it an area with SQ_BufferArea", subject=sa.id))
    return out


def refuse_layers(g: Graph, sas: Sequence[Any], files: Sequence[str], classes: Sequence[str] | None = None) -> None:
    """Raise the first finding of :func:`layer_areal_geometry` as :class:`InvalidInput` naming its file."""
    for f in layer_areal_geometry(g, sas, files, classes):
        raise InvalidInput(f.message, node=short(f.node), fix=f.fix, file=f.file)


# ------------------------------------------------------------------------------------------------------
# Filtered-SA expressions: small trees
# ------------------------------------------------------------------------------------------------------

def _arguments(g: Graph, node: Any) -> list[Any]:
    return [o for p in (KG.first_argument, KG.second_argument) for o in g.objects(node, p)
            if not isinstance(o, Literal)]


def expression_shape(g: Graph, target: Any) -> tuple[str, Any] | tuple[int, int]:
    """``(depth, nodes)`` of the filtered-SA expression under ``target`` (nodes of the expanded tree, capped
    at :data:`MAX_FILTER_NODES` + 1), or ``("cycle", node)`` when it refers to itself. Iterative, so that
    chains of any length cannot exhaust the stack."""
    depth: dict[Any, int] = {}
    size: dict[Any, int] = {}
    on_path: set[Any] = set()
    stack: list[tuple[Any, Iterator[Any]]] = [(target, iter(_arguments(g, target)))]
    on_path.add(target)
    while stack:
        node, it = stack[-1]
        child = next(it, None)
        if child is None:
            stack.pop()
            on_path.discard(node)
            kids = _arguments(g, node)
            depth[node] = 1 + max((depth[k] for k in kids), default=-1)
            size[node] = min(1 + sum(size[k] for k in kids), MAX_FILTER_NODES + 1)
            continue
        if child in on_path:
            return ("cycle", child)
        if child not in depth:
            on_path.add(child)
            stack.append((child, iter(_arguments(g, child))))
    return depth[target], size[target]


def _shape_finding(g: Graph, sb: Any, target: Any) -> Finding | None:
    shape = expression_shape(g, target)
    if shape[0] == "cycle":
        return None  # reported as a cycle by validate; the compiler refuses it itself
    levels, nodes = shape
    shared = _shared_argument(g, target) if nodes > MAX_FILTER_NODES else None
    if shared is not None:
        return Finding(sb, f"the filtered-SA expression of {short(sb)} (under {short(target)}) expands to more than "
                           f"{MAX_FILTER_NODES} filtered SAs ({levels} levels), because filtered SAs are used as "
                           f"arguments several times ({short(shared)} is named more than once)",
                       "let each filtered SA be the argument of one filter only")
    if levels > MAX_FILTER_DEPTH:
        return Finding(sb, f"the filtered-SA expression of {short(sb)} (under {short(target)}) is {levels} levels "
                           f"deep; kgcop allows {MAX_FILTER_DEPTH}",
                       "a filter chain has a few levels: combine the conditions in fewer filtered SAs")
    if nodes > MAX_FILTER_NODES:
        return Finding(sb, f"the filtered-SA expression of {short(sb)} (under {short(target)}) has more than "
                           f"{MAX_FILTER_NODES} filtered SAs; kgcop allows {MAX_FILTER_NODES}",
                       "combine the conditions in fewer filtered SAs")
    return None


def _shared_argument(g: Graph, target: Any) -> Any | None:
    """The first filtered SA (breadth first) that two argument slots name (SA entities, the leaves, may be
    shared: they expand to one node each)."""
    seen: set[Any] = set()
    queue = [target]
    while queue:
        node = queue.pop(0)
        for child in _arguments(g, node):
            if not _arguments(g, child):
                continue
            if child in seen:
                return child
            seen.add(child)
            queue.append(child)
    return None


def filter_expressions(g: Graph) -> list[Finding]:
    """Filtered-SA expressions deeper than :data:`MAX_FILTER_DEPTH` or larger than :data:`MAX_FILTER_NODES`."""
    out = []
    for sb in sorted(set(g.subjects(KG.execute_EB, None)), key=str):
        for ae in g.objects(sb, KG.description_geometry_BA):
            for target in g.objects(ae, KG.execute_transformation_on):
                f = _shape_finding(g, sb, target)
                if f is not None:
                    out.append(f)
    return out


def check_filter_expression(g: Graph, target: Any, sb: Any) -> None:
    """Raise :class:`InvalidInput` when the expression under ``target`` (of SB ``sb``) refers to itself or is
    beyond the bounds. The behavior map's compiler calls it before it queries or builds the tree."""
    shape = expression_shape(g, target)
    if shape[0] == "cycle":
        nid = short(shape[1])
        raise InvalidInput(f"filtered SA {nid} refers to itself through first/second_argument", node=nid,
                           fix="break the cycle")
    f = _shape_finding(g, sb, target)
    if f is not None:
        raise InvalidInput(f.message, node=short(f.node), fix=f.fix)


# ------------------------------------------------------------------------------------------------------
# For the loaders
# ------------------------------------------------------------------------------------------------------

def refuse(g: Graph) -> None:
    """Raise the first finding of :func:`areal_geometry` as :class:`InvalidInput` (the loaders' check)."""
    for f in areal_geometry(g):
        raise InvalidInput(f.message, node=short(f.node), fix=f.fix)


__all__ = ["MAX_FILTER_DEPTH", "MAX_FILTER_NODES", "Finding", "areal_geometry", "check_filter_expression",
           "expression_shape", "filter_expressions", "layer_areal_geometry", "refuse", "refuse_layers", "subclasses"]
