"""The application knowledge graph: ontology + control knowledge + application files, with inference.

:func:`load_application` loads the bundled ontology (``ontology/kgcop.ttl``), the bundled control
knowledge (``ontology/control.ttl``, when present) and the application files (each through
:func:`kgcop.knowledge.io.load_file`), then runs :func:`expand`, the single inference entry point.

Inference and its cost
----------------------
:func:`expand` computes the OWL 2 RL closure (owlrl, ``owlrl.DeductiveClosure(owlrl.OWLRL_Semantics)``).
owlrl is pure Python and re-scans the whole graph in every round, so its time grows with the data.
Measured on the development machine (2 cores, Python 3.11, rdflib 7.6, owlrl 7.6) on the bundled knowledge
plus N synthetic SAs with WKT polygons (``tests/test_ontology.py::_synthetic_map``), full owlrl takes
0.43 s / 5.1 s / 22 s for N = 0 / 1000 / 5000, every time a file set is loaded.

The application ABox (maps, behaviors, priorities) only ever meets a TBox made of ``rdfs:subClassOf``,
``rdfs:subPropertyOf``, ``rdfs:domain``, ``rdfs:range``, ``owl:equivalentClass``, ``owl:equivalentProperty``
and ``owl:hasValue`` restrictions. On ABox facts, the OWL-RL rules that can then fire are cax-sco/cax-eqc,
prp-spo1/prp-eqp, prp-dom, prp-rng, cls-hv1 and cls-hv2. So by default :func:`expand`

1. splits the graph into the TBox (RDFS/OWL schema triples) and the ABox (everything else),
2. closes the TBox with owlrl, cached per distinct TBox (the bundled one is the same for every load, so a
   process pays for it once; a user's ``:WoodenWall rdfs:subClassOf kg:Wall`` makes a new cache entry),
3. closes the ABox with exactly those rules, as a worklist over dictionaries built from the closed TBox.

The result has the same ``rdf:type`` and property triples as full owlrl (``tests/test_ontology.py`` compares
them), without owlrl's bookkeeping triples (``x owl:sameAs x``, literals as subjects typed with their
datatype, disjointness axioms between XSD datatypes). If any file uses OWL
outside that set (functional, inverse, transitive or symmetric properties, property chains,
some/allValuesFrom, cardinalities, intersection/union/complement/oneOf, disjointness, keys,
``owl:sameAs``/``owl:differentFrom``), or an ABox fact would derive a schema triple, :func:`expand` runs full
owlrl on everything instead: slower, never wrong. The fast path takes 0.27 s for a new TBox (then cached)
plus 0.08 s / 0.7 s for the ABox of 1000 / 5000 SAs.

Bounded work
------------
The statement limit of :mod:`kgcop.knowledge.io` does not bound inference: 250 classes in one
``rdfs:subClassOf`` chain took 36 s, an ``owl:sameAs`` chain of 100 links 35 s. So before any inference the
schema statements (:data:`MAX_SCHEMA_STATEMENTS`) and the depth of class and property hierarchies
(:data:`MAX_CLASS_DEPTH`) are bounded, every owlrl closure stops after :data:`MAX_INFERENCE_STEPS` rule
applications (deterministic; :data:`INFERENCE_TIME_BUDGET` is a backstop), and the fast ABox closure after
:data:`MAX_DERIVED_TRIPLES` derived statements. Past a bound :class:`InferenceTooLarge` (exit 2) names the
construct and a node; the loaders add the file.
"""
from __future__ import annotations

import os
import time
from collections import defaultdict
from collections.abc import Iterable, Sequence
from functools import lru_cache
from typing import Any, NamedTuple

import owlrl
from rdflib import Graph, Literal, URIRef
from rdflib.collection import Collection
from rdflib.namespace import RDF, RDFS

from kgcop import resources
from kgcop.errors import InvalidInput, KgcopError, UnreadableInput
from kgcop.knowledge import checks, io, maps
from kgcop.knowledge.names import local_name
from kgcop.knowledge.vocab import APP, GEO, KG, OWL
from kgcop.perf import paused_gc

#: Deepest ``rdfs:subClassOf`` / ``rdfs:subPropertyOf`` chain inference accepts (the bundled ontology has 3):
#: owlrl's closure of a chain of n classes costs about n³ rule applications (250 classes took 36 s).
MAX_CLASS_DEPTH = 32
#: Most rule applications (candidate triples and triples scanned) an OWL-RL closure by owlrl may take, about
#: 7 µs each (2 s). Measured: the bundled TBox takes 15,000, the bundled knowledge under full owlrl 37,000,
#: the paper's map and Table 1 57,000, a synthetic map of 150 SAs 81,000 (of 1000 SAs 325,000: such maps
#: stay on the fast path unless they use OWL outside it); an owl:sameAs chain of 100 links or a transitive
#: chain of 200 takes millions. Past the bound the files are refused, naming the construct.
MAX_INFERENCE_STEPS = 300_000
#: Most schema statements (class and property definitions: rdfs:subClassOf, domains, owl: axioms, ...) of all
#: files together; the bundled knowledge has 140. owlrl's rules look up every class's sub- and superclasses,
#: so a wide hierarchy costs more than its rule applications show (5000 classes under kg:Wall: 4 s).
MAX_SCHEMA_STATEMENTS = 5000
#: Backstop (s) on one owlrl closure, should the bounds above not catch a construct: the files are refused.
INFERENCE_TIME_BUDGET = 30.0
#: Most triples the fast ABox closure may derive (a synthetic map of 5000 SAs derives 22,500).
MAX_DERIVED_TRIPLES = 300_000

#: Used when neither the application files nor control.ttl give a kg:PriorityBetweenIntentions.
FALLBACK_PRIORITY: tuple[str, ...] = ("NoDamage", "CompleteTask", "Safety", "Progress")

#: OWL vocabulary whose presence makes :func:`expand` use full owlrl on the whole graph.
_UNSUPPORTED_PREDICATES = frozenset({
    OWL.inverseOf, OWL.propertyChainAxiom, OWL.intersectionOf, OWL.unionOf, OWL.complementOf, OWL.oneOf,
    OWL.someValuesFrom, OWL.allValuesFrom, OWL.hasSelf, OWL.onClass, OWL.maxCardinality, OWL.minCardinality,
    OWL.cardinality, OWL.maxQualifiedCardinality, OWL.minQualifiedCardinality, OWL.qualifiedCardinality,
    OWL.disjointWith, OWL.propertyDisjointWith, OWL.disjointUnionOf, OWL.members, OWL.distinctMembers,
    OWL.hasKey, OWL.sameAs, OWL.differentFrom, OWL.sourceIndividual, OWL.assertionProperty,
    OWL.targetIndividual, OWL.targetValue,
})
_UNSUPPORTED_TYPES = frozenset({
    OWL.FunctionalProperty, OWL.InverseFunctionalProperty, OWL.TransitiveProperty, OWL.SymmetricProperty,
    OWL.AsymmetricProperty, OWL.IrreflexiveProperty, OWL.ReflexiveProperty, OWL.AllDisjointClasses,
    OWL.AllDisjointProperties, OWL.AllDifferent, OWL.NegativePropertyAssertion,
})
#: RDFS/OWL classes whose instances are plain individuals (typing with them is an ABox fact)
_ABOX_CLASSES = frozenset({OWL.Thing, OWL.NamedIndividual, RDFS.Resource})
#: RDFS predicates that make a triple part of the TBox (every owl: predicate does too)
_SCHEMA_PREDICATES = frozenset({RDFS.subClassOf, RDFS.subPropertyOf, RDFS.domain, RDFS.range})
_META_NS = (str(RDF), str(RDFS), str(OWL))



def _is_meta(term: Any) -> bool:
    return isinstance(term, URIRef) and str(term).startswith(_META_NS)


# ------------------------------------------------------------------------------------------------------
# Loading
# ------------------------------------------------------------------------------------------------------

def bundled_parts() -> list[tuple[str, Graph]]:
    """The bundled knowledge as ``(file name, graph)``: the ontology, then control.ttl when it exists.

    Parsed once per process (the graphs are shared: read them, do not change them)."""
    return list(_bundled_parts())


@lru_cache(maxsize=1)
def _bundled_parts() -> tuple[tuple[str, Graph], ...]:
    parts = [(str(resources.ontology_path()), io.load_bundled(resources.ontology_path()))]
    try:
        control = resources.control_path()
    except FileNotFoundError:
        return tuple(parts)
    parts.append((str(control), io.load_bundled(control)))
    return tuple(parts)


def load_parts(paths: Iterable[str | os.PathLike[str]]) -> list[tuple[str, Graph]]:
    """Bundled parts followed by each application file, loaded separately as ``(file name, graph)``.

    Keeping the parts apart lets :mod:`kgcop.knowledge.validate` map a node back to the file that defines it.
    """
    parts = bundled_parts()
    for p in paths:
        parts.append((str(p), io.load_file(p)))
    return parts


def merge(parts: Iterable[tuple[str, Graph]]) -> Graph:
    """One graph holding all triples of ``parts``, with the kgcop prefixes bound."""
    graph = Graph()
    graph.bind("kg", KG)
    graph.bind("geo", GEO)
    graph.bind("app", APP)
    for _, g in parts:
        graph += g
    return graph


class Sources(NamedTuple):
    """What :func:`load_sources` returns: the application graph (ontology, control knowledge, the RDF files,
    closed under :func:`expand`) and the GeoJSON map layers read beside it, in file order."""

    graph: Graph
    layers: tuple[maps.MapLayer, ...]


def read_parts(paths: Iterable[str | os.PathLike[str]], *, origin: tuple[float, float] | None = None,
               keep_documents: bool = False) -> tuple[list[tuple[str, Graph]], list[maps.MapLayer]]:
    """Each application file read on its own: RDF files (and GeoJSON maps that use JSON-LD in their
    properties) as ``(file name, graph)``, GeoJSON maps as map layers (:func:`kgcop.knowledge.maps.read_geojson`,
    ``origin`` = (lat, lon) for geographic ones). The layers' frames are checked to agree."""
    parts: list[tuple[str, Graph]] = []
    layers: list[maps.MapLayer] = []
    with paused_gc():
        for p in paths:
            _read_one(p, parts, layers, origin, keep_documents)
    maps.check_frames(layers)
    return parts, layers


def _read_one(p: str | os.PathLike[str], parts: list[tuple[str, Graph]], layers: list[maps.MapLayer],
              origin: tuple[float, float] | None, keep_documents: bool) -> None:
    name = str(p)
    if os.path.splitext(name)[1].lower() in (".geojson", ".json"):
        text, doc = io.read_json(p)
        if maps.is_geojson(name, doc):
            try:
                layers.append(maps.read_geojson(name, origin=origin, text_doc=(text, doc),
                                                keep_document=keep_documents))
                return
            except maps.NotAMapLayer as exc:
                maps.check_rdf_reading_frame(doc, name, exc.reason, origin)
                parts.append((name, io.geojson_graph(doc, name)))
                return
    parts.append((name, io.load_file(p)))


def load_sources(paths: Iterable[str | os.PathLike[str]], *, origin: tuple[float, float] | None = None,
                 infer: bool = True) -> Sources:
    """The application files ``paths`` as a graph and map layers: what :func:`kgcop.assembly.compile_sources`,
    ``kgcop validate`` and every command read. GeoJSON maps become map layers (geometry straight into
    shapely, no RDF: :mod:`kgcop.knowledge.maps`); everything else is loaded into the graph as by
    :func:`load_application`. ``origin`` = (lat, lon) is the local origin of GeoJSON maps in geographic
    coordinates. Compile the result with ``compile_knowledge(graph, maps=layers)``.
    """
    files = [str(p) for p in paths]
    parts, layers = read_parts(files, origin=origin)
    if infer:
        check_schema_size(parts)
    graph = merge(bundled_parts() + parts)
    try:
        if infer:
            expand(graph)
        checks.refuse(graph)
    except KgcopError as exc:
        raise exc.locate([name for name, _ in parts]) from None
    return Sources(graph, tuple(layers))


def load_application(paths: Iterable[str | os.PathLike[str]], *, infer: bool = True) -> Graph:
    """Ontology + control knowledge + the application files ``paths``, closed under :func:`expand`: one RDF
    graph of everything, GeoJSON maps included (read through JSON-LD, so one map file holds at most
    :data:`kgcop.knowledge.io.MAX_STATEMENTS` statements, and a bare ``SA_type`` name means the kgcop class of
    that name), for SPARQL over all of it. The commands read files with :func:`load_sources` instead.

    Raises :class:`kgcop.errors.UnreadableInput` / :class:`kgcop.errors.UnsafeInput` for files that cannot
    be read safely (see :func:`kgcop.knowledge.io.load_file`).
    """
    parts = load_parts(paths)
    if infer:
        check_schema_size(parts[len(bundled_parts()):])
    graph = merge(parts)
    try:
        if infer:
            expand(graph)
        checks.refuse(graph)   # what validate reports as an error must not reach the controller
    except KgcopError as exc:
        raise exc.locate([name for name, _ in parts[len(bundled_parts()):]]) from None
    return graph


# ------------------------------------------------------------------------------------------------------
# Inference
# ------------------------------------------------------------------------------------------------------

def _needs_full_closure(graph: Graph) -> bool:
    for p in _UNSUPPORTED_PREDICATES:
        if (None, p, None) in graph:
            return True
    for t in _UNSUPPORTED_TYPES:
        if (None, RDF.type, t) in graph:
            return True
    return False


_TYPE = RDF.type   # rdflib resolves Namespace attributes on every access: looked up once here
_OWL_NS = str(OWL)


def _is_schema(t: tuple[Any, Any, Any]) -> bool:
    """A TBox triple: an RDFS/OWL schema predicate, or an rdf:type whose class is RDFS/OWL vocabulary."""
    _, p, o = t
    if p == _TYPE:
        return _is_meta(o) and o not in _ABOX_CLASSES
    return p in _SCHEMA_PREDICATES or (isinstance(p, URIRef) and p.startswith(_OWL_NS))


#: closed TBoxes by their input triples (the bundled TBox is the same for every load)
_TBOX_CACHE: dict[frozenset[tuple[Any, Any, Any]], tuple[tuple[Any, Any, Any], ...]] = {}
_TBOX_CACHE_SIZE = 8


def _closed_tbox(schema: frozenset[tuple[Any, Any, Any]]) -> tuple[tuple[Any, Any, Any], ...]:
    cached = _TBOX_CACHE.get(schema)
    if cached is None:
        g = Graph()
        for t in schema:
            g.add(t)
        _owlrl(g)
        cached = tuple(g)
        if len(_TBOX_CACHE) >= _TBOX_CACHE_SIZE:
            _TBOX_CACHE.pop(next(iter(_TBOX_CACHE)))
        _TBOX_CACHE[schema] = cached
    return cached


class _TBox:
    """Lookup tables of a closed TBox for the ABox rules (closure is transitive already: scm-sco, scm-spo)."""

    def __init__(self, closed: Iterable[tuple[Any, Any, Any]]):
        self.supers: dict[Any, set[Any]] = defaultdict(set)
        self.superprops: dict[Any, set[Any]] = defaultdict(set)
        self.domains: dict[Any, set[Any]] = defaultdict(set)
        self.ranges: dict[Any, set[Any]] = defaultdict(set)
        on_property: dict[Any, set[Any]] = defaultdict(set)
        has_value: dict[Any, set[Any]] = defaultdict(set)
        for s, p, o in closed:
            if p == RDFS.subClassOf:
                self.supers[s].add(o)
            elif p == OWL.equivalentClass:
                self.supers[s].add(o)
                self.supers[o].add(s)
            elif p == RDFS.subPropertyOf:
                self.superprops[s].add(o)
            elif p == OWL.equivalentProperty:
                self.superprops[s].add(o)
                self.superprops[o].add(s)
            elif p == RDFS.domain:
                self.domains[s].add(o)
            elif p == RDFS.range:
                self.ranges[s].add(o)
            elif p == OWL.onProperty:
                on_property[s].add(o)
            elif p == OWL.hasValue:
                has_value[s].add(o)
        self.hv_of: dict[Any, list[tuple[Any, Any]]] = defaultdict(list)   # restriction -> [(p, v)]
        self.hv_by_pv: dict[tuple[Any, Any], list[Any]] = defaultdict(list)  # (p, v) -> [restriction]
        for r, values in has_value.items():
            for p in on_property.get(r, ()):
                for v in values:
                    self.hv_of[r].append((p, v))
                    self.hv_by_pv[(p, v)].append(r)

    def consequences(self, t: tuple[Any, Any, Any]) -> Iterable[tuple[Any, Any, Any]]:
        """Direct consequences of one ABox triple under cax-sco, prp-spo1, prp-dom, prp-rng, cls-hv1/2."""
        s, p, o = t
        for q in self.superprops.get(p, ()):
            yield (s, q, o)
        for d in self.domains.get(p, ()):
            yield (s, _TYPE, d)
        if not isinstance(o, Literal):
            for r in self.ranges.get(p, ()):
                yield (o, _TYPE, r)
        for r in self.hv_by_pv.get((p, o), ()):
            yield (s, _TYPE, r)
        if p == _TYPE:
            for c in self.supers.get(o, ()):
                yield (s, _TYPE, c)
            for q, v in self.hv_of.get(o, ()):
                yield (s, q, v)


class InferenceTooLarge(UnreadableInput):
    """Inference over the files would exceed :data:`MAX_CLASS_DEPTH`, :data:`MAX_INFERENCE_STEPS` or
    :data:`MAX_DERIVED_TRIPLES`; raised instead of running for minutes (exit code 2)."""


class _Exhausted(Exception):
    pass


class _BoundedOWLRL(owlrl.OWLRL_Semantics):
    """owlrl's OWL 2 RL closure that gives up after :data:`MAX_INFERENCE_STEPS` rule applications (every
    candidate triple a rule produces and every triple a cycle scans counts one), so that its time is bounded
    whatever the data."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._steps = 0
        self._deadline = time.monotonic() + INFERENCE_TIME_BUDGET

    def _step(self) -> None:
        self._steps += 1
        if self._steps > MAX_INFERENCE_STEPS or (self._steps % 1024 == 0 and time.monotonic() > self._deadline):
            raise _Exhausted

    def store_triple(self, t: Any) -> None:
        self._step()
        super().store_triple(t)

    def rules(self, t: Any, cycle_num: int) -> None:
        self._step()
        super().rules(t, cycle_num)


def _owlrl(graph: Graph) -> None:
    closure = owlrl.DeductiveClosure(_BoundedOWLRL)
    try:
        closure.expand(graph)
    finally:
        # owlrl swaps rdflib's literal conversions for its own during expand() and swaps them back at the
        # end; a closure stopped by a bound never gets there, and rdflib would go on reading 0.4e0 as a Decimal
        if not owlrl.DeductiveClosure.improved_datatype_generic and closure.improved_datatypes:
            owlrl.DatatypeHandling.use_RDFLib_lexical_conversions()


def _why_expensive(graph: Graph) -> tuple[str, Any]:
    """The OWL constructs of ``graph`` that make the full closure expensive, as text, and a node using one."""
    found: list[tuple[str, Any]] = []
    for p in sorted(_UNSUPPORTED_PREDICATES, key=str):
        s = min(graph.subjects(p, None), key=str, default=None)
        if s is not None:
            found.append((f"owl:{local_name(p)}", s))
    for t in sorted(_UNSUPPORTED_TYPES, key=str):
        s = min(graph.subjects(RDF.type, t), key=str, default=None)
        if s is not None:
            found.append((f"owl:{local_name(t)}", s))
    if not found:
        return "a large class or property hierarchy", None
    return ", ".join(w for w, _ in found[:4]), found[0][1]


def _too_large(what: str, node: Any) -> InferenceTooLarge:
    return InferenceTooLarge(
        f"inference over these files needs more than {MAX_INFERENCE_STEPS} rule applications (the OWL-RL "
        f"closure grows fast with {what}); kgcop stops it instead of running for minutes",
        node=None if node is None else io.short(node),
        fix="remove those statements (kgcop's behaviors need only rdfs:subClassOf, rdfs:subPropertyOf, domains, "
            "ranges, equivalences and owl:hasValue), or write the facts they would entail explicitly")


def check_schema_size(app_parts: Sequence[tuple[str, Graph]]) -> None:
    """Refuse application files that, merged with the bundled knowledge, hold more than
    :data:`MAX_SCHEMA_STATEMENTS` distinct schema statements, naming the file that holds most of them and
    its first schema node (the loaders call this before they merge, so that the message names a file;
    :func:`expand` checks the merged graph again for callers that merge themselves)."""
    schema = set(_bundled_schema())
    own = []
    for name, g in app_parts:
        mine = {t for t in g if _is_schema(t)}
        own.append((len(mine), name, mine))
        schema |= mine
    if len(schema) <= MAX_SCHEMA_STATEMENTS:
        return
    n, name, mine = max(own, key=lambda c: c[0])
    node = min((t[0] for t in mine), key=str)
    raise _schema_too_large(node, f"; this file holds {n}").locate([name]).at(name)


@lru_cache(maxsize=1)
def _bundled_schema() -> frozenset[tuple[Any, Any, Any]]:
    return frozenset(t for _, g in bundled_parts() for t in g if _is_schema(t))


def _schema_too_large(node: Any, where: str = "") -> InferenceTooLarge:
    return InferenceTooLarge(
        f"the files hold more than {MAX_SCHEMA_STATEMENTS} schema statements (class and property "
        "definitions such as rdfs:subClassOf, rdfs:domain, owl: axioms); kgcop's inference accepts "
        f"{MAX_SCHEMA_STATEMENTS}{where}", node=io.short(node),
        fix="keep only the classes your semantic behaviors and map use (a few subclasses of "
            "kg:Wall, kg:Lane, ...); kgcop needs no imported ontology")


def _check_schema_size(graph: Graph) -> None:
    """Refuse more than :data:`MAX_SCHEMA_STATEMENTS` schema statements (before any inference)."""
    n = 0
    for t in graph:
        if _is_schema(t):
            n += 1
            if n > MAX_SCHEMA_STATEMENTS:
                break
    else:
        return
    # Name one of the application's nodes, the same on every run: the graph's iteration order depends on
    # the hash seed, and kgcop's own nodes (the ontology's kg: terms) are in no file the loaders can name.
    ours = str(KG)
    node = min((t[0] for t in graph if _is_schema(t) and isinstance(t[0], URIRef)
                and not str(t[0]).startswith(ours)), key=str, default=t[0])
    raise _schema_too_large(node)


def _check_hierarchy_depth(graph: Graph) -> None:
    """Refuse ``rdfs:subClassOf`` / ``rdfs:subPropertyOf`` chains deeper than :data:`MAX_CLASS_DEPTH` (before
    any inference: their closure is cubic in the depth). Iterative; edges back into the current path
    (cycles, i.e. equivalences) do not lengthen a chain."""
    for pred, what in ((RDFS.subClassOf, "rdfs:subClassOf"), (RDFS.subPropertyOf, "rdfs:subPropertyOf")):
        supers: dict[Any, list[Any]] = defaultdict(list)
        for s, o in graph.subject_objects(pred):
            if s != o:
                supers[s].append(o)
        depth: dict[Any, int] = {}
        for start in list(supers):
            if start in depth:
                continue
            stack = [(start, iter(supers[start]))]
            on_path = {start}
            while stack:
                node, it = stack[-1]
                nxt = next(it, None)
                if nxt is None:
                    stack.pop()
                    on_path.discard(node)
                    depth[node] = 1 + max((depth.get(o, 0) for o in supers.get(node, ()) if o not in on_path),
                                          default=0)
                elif nxt not in depth and nxt not in on_path:
                    on_path.add(nxt)
                    stack.append((nxt, iter(supers.get(nxt, ()))))
        deepest = max(depth, key=lambda n: (depth[n], str(n)), default=None)
        if deepest is not None and depth[deepest] > MAX_CLASS_DEPTH:
            raise InferenceTooLarge(
                f"the {what} chain from {io.short(deepest)} is {depth[deepest]} levels deep; kgcop accepts "
                f"{MAX_CLASS_DEPTH} (the closure of a chain costs about its depth cubed)", node=io.short(deepest),
                fix="make your classes subclasses of the kgcop class directly (e.g. "
                    ":OakWall rdfs:subClassOf kg:Wall) instead of through a long chain")


def expand(graph: Graph, *, fast: bool = True) -> Graph:
    """Close ``graph`` in place under OWL 2 RL and return it.

    The single inference entry point of kgcop. With ``fast=True`` (default) owlrl closes only the TBox
    (cached per distinct TBox) and the ABox is closed by the six rules that can apply to it (see the module
    docstring); the result has the same ``rdf:type`` and property triples as full owlrl. ``fast=False``, or
    any OWL construct outside the supported set, runs owlrl on the whole graph.

    Bounded: more than :data:`MAX_SCHEMA_STATEMENTS` schema statements, hierarchies deeper than
    :data:`MAX_CLASS_DEPTH`, closures needing more than
    :data:`MAX_INFERENCE_STEPS` owlrl rule applications (or :data:`INFERENCE_TIME_BUDGET` s) and ABox
    closures deriving more than
    :data:`MAX_DERIVED_TRIPLES` statements raise :class:`InferenceTooLarge` (naming a node; the loaders add
    its file). The graph may then be partly expanded.
    """
    _check_schema_size(graph)
    _check_hierarchy_depth(graph)
    why = _why_expensive(graph)  # before inference adds owlrl's own axioms
    try:
        if not fast or _needs_full_closure(graph):
            _owlrl(graph)
            return graph
        schema = frozenset(t for t in graph if _is_schema(t))
        closed = _closed_tbox(schema)
    except _Exhausted:
        raise _too_large(*why) from None
    closed_set = set(closed)
    tbox = _TBox(closed)
    known = set(graph)
    work = [t for t in known if t not in schema]
    derived: set[tuple[Any, Any, Any]] = set()
    while work:
        t = work.pop()
        for c in tbox.consequences(t):
            if c in known or c in derived:
                continue
            if _is_schema(c) and c not in closed_set:
                # an ABox fact turned into schema (e.g. a range of owl:Class): let owlrl do everything
                try:
                    _owlrl(graph)
                except _Exhausted:
                    raise _too_large(*why) from None
                return graph
            derived.add(c)
            if len(derived) > MAX_DERIVED_TRIPLES:
                raise InferenceTooLarge(
                    f"inference over these files would derive more than {MAX_DERIVED_TRIPLES} statements "
                    "(every SA inherits the types of all its classes' superclasses)", node=io.short(t[0]),
                    fix="give your classes fewer superclasses, or split the map into smaller files")
            work.append(c)
    for t in closed:
        graph.add(t)
    for t in derived:
        graph.add(t)
    return graph


# ------------------------------------------------------------------------------------------------------
# Priority between intentions
# ------------------------------------------------------------------------------------------------------

def priority_nodes(graph: Graph) -> tuple[list[Any], list[Any]]:
    """``(user, default)``: the kg:PriorityBetweenIntentions nodes of application files and of kgcop.

    A node counts as kgcop's own (the default of control.ttl) when its IRI is in the ``kg:`` namespace.
    """
    nodes = set(graph.subjects(RDF.type, KG.PriorityBetweenIntentions)) | set(graph.subjects(KG.priority_order, None))
    user = sorted((n for n in nodes if not str(n).startswith(str(KG))), key=str)
    default = sorted((n for n in nodes if str(n).startswith(str(KG))), key=str)
    return user, default


def priority_list(graph: Graph, node: Any) -> list[Any]:
    """The intentions of ``node``'s kg:priority_order list, highest first (as graph terms)."""
    head = graph.value(node, KG.priority_order)
    if head is None:
        return []
    return list(Collection(graph, head))


def priority_order(graph: Graph) -> list[str]:
    """Local names of the intentions of the effective priority, highest first.

    The effective priority is the application's kg:PriorityBetweenIntentions if one is given, else the
    default of control.ttl, else :data:`FALLBACK_PRIORITY`. Two application priorities are an error.
    """
    user, default = priority_nodes(graph)
    if len(user) > 1:
        raise InvalidInput(
            f"{len(user)} priorities between intentions are given ({', '.join(local_name(n) for n in user)}); "
            "kgcop needs exactly one",
            node=local_name(user[1]), fix="keep one kg:PriorityBetweenIntentions and delete the others",
        )
    chosen = user or default
    if not chosen:
        return list(FALLBACK_PRIORITY)
    return [local_name(i) for i in priority_list(graph, chosen[0])]


__all__ = ["FALLBACK_PRIORITY", "INFERENCE_TIME_BUDGET", "MAX_CLASS_DEPTH", "MAX_DERIVED_TRIPLES",
           "MAX_INFERENCE_STEPS", "MAX_SCHEMA_STATEMENTS", "InferenceTooLarge", "Sources", "bundled_parts", "expand",
           "load_application", "load_parts", "load_sources", "local_name", "merge", "priority_list", "priority_nodes",
           "priority_order", "read_parts"]
