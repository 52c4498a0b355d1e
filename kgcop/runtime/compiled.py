"""Compiled knowledge: what the knowledge layer hands to the runtime, as plain values.

:func:`kgcop.knowledge.compile_knowledge` reads an application graph (ontology + control knowledge + map +
SB files, with inference) once and produces a :class:`Knowledge`. Nothing in here refers to an RDF library:
identifiers are strings (the short ids of :func:`kgcop.knowledge.names.short_id`: ``"SB_2"``, ``"L1"``,
``"Progress"``), class identifiers are full IRIs, parameter values are SI.

* :class:`Vocabulary` — the interaction layer's vocabulary as found in the graph: SA classes with their
  superclasses and displaceable default, parameter types, elementary behaviors (EB type -> parameter labels),
  intentions. It is open: a user's file that declares ``:Careful a kg:Intention`` or a subclass of
  ``kg:Pillar`` extends it, and everything that checks a name checks it here.
* :class:`Plan` — one semantic behavior compiled for Algorithm 2: EB type and SI parameters, intention, TSQ
  and SI parameters, the filtered-SA expression tree (:class:`ClassLeaf`, :class:`SALeaf`,
  :class:`FilterNode`) and Algorithm 1's verdict (``continuous``).
* :class:`Knowledge` — the vocabulary, the semantic map's SAs, the plans, the control specification
  (:class:`kgcop.runtime.spec.ControlSpec`) and the priority between intentions.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from kgcop.errors import InvalidInput
from kgcop.runtime.spatial import SA
from kgcop.runtime.spec import ControlSpec

#: namespace of the kgcop vocabulary (the string; the RDF namespace object lives in kgcop.knowledge.vocab)
KG = "https://w3id.org/kgcop#"
#: base IRI of application entities written without a namespace
APP = "https://w3id.org/kgcop/app/"
#: the token a drive direction may carry instead of two numbers (design.md, "Values and units")
TOWARD_DESTINATION = "toward_destination"
#: tokens an AreaInDirection direction may carry instead of two numbers: the driving direction of the lane
#: the transformed SA lies on, reversed ("in front of" a pillar for a robot driving along the lane) or as is
AGAINST_LANE_DIRECTION = "against_lane_direction"
ALONG_LANE_DIRECTION = "along_lane_direction"
#: the lane-relative tokens, resolved per SA from the lane it overlaps most
LANE_TOKENS = frozenset({AGAINST_LANE_DIRECTION, ALONG_LANE_DIRECTION})


@dataclass(frozen=True)
class ParamType:
    """A ``kg:ParameterType``: its IRI, label (the paper's string, e.g. ``"translational speed limit"``),
    quantity kind (``"speed"``, ``"angular_speed"``, ``"length"``, ``"angle"``, ``"vector2"``), bounds and
    accepted tokens (``"toward_destination"``)."""

    iri: str
    label: str
    kind: str | None
    min_inclusive: float | None = None
    min_exclusive: float | None = None
    tokens: frozenset[str] = frozenset()


@dataclass(frozen=True)
class Token:
    """A symbolic parameter value resolved per SA at evaluation time (``toward_destination``,
    ``against_lane_direction``, ``along_lane_direction``)."""

    name: str


@dataclass(eq=False)
class ClassLeaf:
    """An SA entity of a behavior file: all map SAs of class ``cls`` (an IRI; subclasses included)."""

    cls: str
    node: str


@dataclass(eq=False)
class SALeaf:
    """A map SA named directly by its id."""

    sa_id: str
    node: str


@dataclass(eq=False)
class FilterNode:
    """A filtered SA: ``fsq(first, second)`` (``fsq`` one of :data:`kgcop.runtime.spatial.FSQS`)."""

    fsq: str
    first: ClassLeaf | SALeaf | FilterNode
    second: ClassLeaf | SALeaf | FilterNode
    node: str


Node = ClassLeaf | SALeaf | FilterNode


def leaves(node: Node) -> Iterable[ClassLeaf | SALeaf]:
    """The leaves of a filtered-SA expression tree, first argument first."""
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, FilterNode):
            stack.append(n.second)
            stack.append(n.first)
        else:
            yield n


@dataclass(eq=False)
class Plan:
    """A compiled SB: everything Algorithm 2 needs, with no reference to the graph.

    ``eb_parameter_value`` and ``tsq_parameters`` hold SI values, unit 2-tuples or :class:`Token` values;
    ``continuous`` is Algorithm 1's verdict (the end of the ``first_argument`` chain is displaceable).
    """

    sb: str
    eb_type: str
    eb_parameter_type: tuple[str, ...]
    eb_parameter_value: tuple[Any, ...]
    intention: str
    tsq: str
    tsq_parameters: tuple[Any, ...]
    tree: Node
    continuous: bool
    first_sa_entity: str
    has_tokens: bool = False


@dataclass(frozen=True)
class Vocabulary:
    """The interaction layer's vocabulary as compiled from the graph (see the module docstring).

    ``classes`` maps every SA class IRI to the SA classes it is a subclass of (itself included);
    ``class_displaceable`` the classes whose ``kg:displaceable`` default is known; ``parameter_types``
    maps a parameter type IRI to its :class:`ParamType`; ``elementary_behaviors`` an EB type
    (``"drive"``) to its parameter labels in order; ``intentions`` lists the intention ids.
    """

    classes: Mapping[str, frozenset[str]]
    class_displaceable: Mapping[str, bool]
    parameter_types: Mapping[str, ParamType]
    elementary_behaviors: Mapping[str, tuple[str, ...]]
    intentions: tuple[str, ...]
    _by_label: dict[str, ParamType] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._by_label.update({p.label: p for p in self.parameter_types.values()})

    def closure(self, cls: str) -> frozenset[str]:
        """``cls`` and its SA superclasses (``{cls}`` for a class the vocabulary does not know)."""
        return self.classes.get(cls, frozenset({cls}))

    def displaceable(self, classes: Iterable[str]) -> bool:
        """The displaceable default of an SA of these classes (any class that says true)."""
        return any(self.class_displaceable.get(c, False) for c in classes)

    def parameter_type(self, label: str) -> ParamType | None:
        """The parameter type with this label (e.g. ``"rotational speed limit"``), or None."""
        return self._by_label.get(label)

    @property
    def parameter_labels(self) -> tuple[str, ...]:
        """Every parameter type label, sorted."""
        return tuple(sorted(self._by_label))

    def resolve_class(self, name: str) -> str:
        """The IRI of an SA class given as IRI, ``kg:Name`` or a local name (``"Human"``).

        A bare name resolves to the kgcop class of that name or, failing that, to the one class with
        that local name among those declared in the application (several: an error naming them).
        Raises InvalidInput for a name that is no subclass of kg:SemanticAnnotation.
        """
        if name in self.classes:
            return name
        name = name.removeprefix("kg:")
        if "://" not in name and ":" not in name:
            for c in (KG + name, APP + name):
                if c in self.classes:
                    return c
            same = sorted(c for c in self.classes if _local(c) == name)
            if len(same) == 1:
                return same[0]
            if len(same) > 1:
                raise InvalidInput(f"SA class name {name!r} is ambiguous: {', '.join(same)}", node=name,
                                   fix="write the class's full IRI")
        known = ", ".join(sorted(_local(c) for c in self.classes))
        raise InvalidInput(f"{name!r} is not a semantic annotation class", node=name,
                           fix=f"use one of {known}, or declare it rdfs:subClassOf one of them")


def _local(iri: str) -> str:
    return iri.rsplit("#", 1)[-1].rsplit("/", 1)[-1]


@dataclass(frozen=True)
class Knowledge:
    """Everything the runtime needs from the knowledge layer, compiled once (see the module docstring).

    ``sas`` are the semantic map's SAs sorted by id (a :class:`~kgcop.runtime.behavior_map.BehaviorMap`
    copies them, so one Knowledge can serve several behavior maps); ``plans`` maps an SB id to its
    :class:`Plan`; ``control`` is the control specification found in the application graph (the bundled
    ``control.ttl`` plus whatever the application files add); ``priority`` the priority between intentions
    the files give (else the control knowledge's default), highest first. ``source`` is the knowledge-side
    object it was compiled from (an rdflib graph), opaque to the runtime; :func:`kgcop.knowledge.add_behaviors`
    uses it to extend a running behavior map. ``files`` lists the application files it came from.
    """

    vocabulary: Vocabulary
    sas: tuple[SA, ...]
    plans: Mapping[str, Plan]
    control: ControlSpec
    priority: tuple[str, ...]
    files: tuple[str, ...] = ()
    source: Any = field(default=None, repr=False, compare=False)
    #: what compiling cost: ``sparql_queries`` run, ``compiled_sbs``
    stats: Mapping[str, int] = field(default_factory=dict, repr=False, compare=False)
    #: the frame the GeoJSON map layers' coordinates were read into (a :class:`kgcop.knowledge.maps.Frame`,
    #: opaque to the runtime, for outputs that name their CRS); None when no map layer was read
    frame: Any = field(default=None, repr=False, compare=False)

    @property
    def intentions(self) -> tuple[str, ...]:
        """The intention ids of the vocabulary."""
        return self.vocabulary.intentions

    @property
    def eb_types(self) -> tuple[str, ...]:
        """The EB types of the vocabulary (``"stop"``, ``"drive"``, ...), sorted."""
        return tuple(sorted(self.vocabulary.elementary_behaviors))

    def sa(self, sa_id: str) -> SA:
        """The map SA ``sa_id`` (InvalidInput naming the known ids otherwise)."""
        for s in self.sas:
            if s.id == sa_id:
                return s
        raise InvalidInput(f"no SA with id {sa_id!r} in the map", node=sa_id,
                           fix=f"use one of the map's ids, e.g. {', '.join(s.id for s in self.sas[:8])}")
