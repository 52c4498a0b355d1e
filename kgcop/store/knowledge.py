"""Compiled knowledge whose semantic map is the database: SB files + the database's classes and SAs.

The SB files (and any control files) are loaded and compiled as usual
(:func:`kgcop.knowledge.graph.load_parts` + :func:`kgcop.knowledge.compile_knowledge`); the SA classes the
map was pushed with that the bundled ontology does not define (an application's ``:WoodenWall
rdfs:subClassOf kg:Wall``) are added to the graph first, as ``rdfs:subClassOf`` axioms from
``kgcop.sa_class``, so that an SB may name them; the SAs come from ``kgcop.sa`` (checked like a map
file's). The result is an ordinary :class:`~kgcop.runtime.compiled.Knowledge`: everything downstream
(:func:`kgcop.assembly.assemble`, the behavior map, the controller) works on it unchanged.

Knowledge side (uses rdflib); the runtime never imports this module.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from kgcop.errors import InvalidInput
from kgcop.runtime.compiled import KG, FilterNode, Knowledge, SALeaf
from kgcop.runtime.spatial import SA
from kgcop.store.postgis import PostGISMap, drawn_as, has_area

__all__ = ["compile_with_store", "scenario_knowledge"]


def class_axioms(classes: dict[str, tuple[frozenset[str], bool | None]]):  # -> rdflib.Graph
    """``rdfs:subClassOf`` axioms for the classes of the class table outside the kgcop namespace."""
    from rdflib import Graph, URIRef
    from rdflib.namespace import RDFS

    g = Graph()
    for iri, (supers, displaceable) in sorted(classes.items()):
        if iri.startswith(KG):
            continue   # the bundled ontology defines it
        for s in sorted(supers):
            if s != iri:
                g.add((URIRef(iri), RDFS.subClassOf, URIRef(s)))
        if not any(s != iri for s in supers):
            g.add((URIRef(iri), RDFS.subClassOf, URIRef(KG + "SemanticAnnotation")))
        if displaceable is not None:
            g.add((URIRef(iri), RDFS.subClassOf, URIRef(KG + ("Displaceable" if displaceable else "NonDisplaceable"))))
    return g


def compile_with_store(files: Sequence[str], db: PostGISMap) -> Knowledge:
    """Knowledge of the SB/control ``files`` with the semantic map of ``db`` (see the module docstring).

    Errors in the files name the file (as for ``kgcop behavior-map --map``); errors in the database name
    the redacted URL and table.
    """
    from kgcop.assembly import _located
    from kgcop.knowledge.compiler import compile_knowledge
    from kgcop.knowledge.graph import expand, load_parts, merge

    files = [str(f) for f in files]
    classes = db.load_classes()

    def build() -> Knowledge:
        parts = load_parts(files)
        axioms = class_axioms(classes)
        if len(axioms):
            parts.append((db.where("sa_class"), axioms))
        graph = merge(parts)
        expand(graph)
        return compile_knowledge(graph, files=files)

    knowledge = _located(build, files)
    sas = tuple(db.load_sas(knowledge.vocabulary))
    _check_equal_area(knowledge, sas, db)
    return dataclasses.replace(knowledge, sas=sas)


def _check_equal_area(knowledge: Knowledge, sas: Sequence[SA], db: PostGISMap) -> None:
    """An SB whose TSQ keeps the SA's own area (EqualArea) on an SA that has none yields nothing: refused,
    as the file loaders refuse it (:func:`kgcop.knowledge.checks.areal_geometry`)."""
    arealess = [sa for sa in sas if not has_area(sa.geometry)]
    if not arealess:
        return
    goal, dest = KG + "Goal", KG + "Destination"
    for plan in sorted(knowledge.plans.values(), key=lambda p: p.sb):
        if plan.tsq != "EqualArea":
            continue
        leaf = plan.tree
        while isinstance(leaf, FilterNode):
            leaf = leaf.first
        for sa in arealess:
            if isinstance(leaf, SALeaf):
                hit = sa.id == leaf.sa_id
            else:
                hit = leaf.cls in sa.classes or (leaf.cls == dest and goal in sa.classes)
            if hit:
                raise InvalidInput(
                    f"{plan.sb} executes kg:SQ_EqualArea on {sa.id}, drawn as {drawn_as(sa.geometry)}, which has no area: "
                    f"{plan.sb} would yield no behavior area for it", file=db.where("sa"), node=sa.id,
                    fix=f"draw {sa.id} as a polygon, or give it an area with SQ_BufferArea")


def scenario_knowledge(scn: Any, store: Any) -> Knowledge:
    """Knowledge of a scenario's SB files with the map of its store (a
    :class:`~kgcop.sim.scenario.StoreSpec`); errors in the database name the URL, password elided."""
    db = PostGISMap(store.url, purpose=f"kgcop-load-{store.robot_id}")
    try:
        return compile_with_store([str(b) for b in scn.behaviors], db)
    finally:
        db.close()
