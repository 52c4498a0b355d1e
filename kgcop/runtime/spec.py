"""Control specifications and monitors (paper §4.2.3-4.2.4), read from ``ontology/control.ttl``.

The knowledge is data: EB controls (which objectives and constraints each elementary behavior
contributes), the templates of those control functions, the monitors and the default priority between
intentions. :func:`load_control_spec` reads it once from an rdflib graph (rdflib API, at load time only)
into plain frozen dataclasses; the per-tick functions :meth:`ControlSpec.monitor` and
:meth:`ControlSpec.control_terms` use nothing but shapely and Python.

Vocabulary (all ``kg:`` = ``https://w3id.org/kgcop#``): ``kg:EBControl`` with ``kg:controls`` (the EB),
``kg:objectives`` / ``kg:constraints`` (RDF lists of ``kg:Objective`` / ``kg:Constraint``); a control
function has ``kg:function_id``, ``kg:parameter_type`` (list of ``kg:ParameterType``), optionally
``kg:parameter_value`` (fixed values for types no BA parameter binds), and objectives
``kg:constraint_replacement_fid`` / ``_par_type`` / ``_par_value`` and ``kg:input_type``. A
``kg:Monitor`` has ``kg:FSQ`` (``kg:Intersects`` / ``kg:Contains`` / ``kg:ContainedIn``),
``kg:first_argument`` (a ``kg:BehaviorAreaType`` with ``kg:of_EB``) and ``kg:second_argument`` (a
``kg:MonitorRegion``: ``kg:SA_robot`` or ``kg:LookAheadRegion``).

Units: parameter values in :class:`Term` are SI (m/s, rad/s, rad, m); a direction is a unit 2-tuple in
the map frame. Geometry is metres in the map frame.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from rdflib import Graph, Literal, URIRef
from rdflib.collection import Collection
from rdflib.namespace import RDF, RDFS
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.errors import InvalidInput
from kgcop.knowledge.vocab import KG

#: The two input types of the paper's unicycle input u = (v, ω) (labels of kg:TranslationalVelocity /
#: kg:RotationalVelocity).
TRANSLATIONAL = "translational velocity"
ROTATIONAL = "rotational velocity"

#: Monitor regions the code knows how to compute (local names of kg:MonitorRegion individuals).
REGIONS = ("SA_robot", "LookAheadRegion")

#: Filtering spatial queries usable in monitors: name -> (predicate(BA polygon, region), STRtree
#: predicate name). STRtree.query(region, predicate=p) tests ``p(region, tree_geometry)``.
_FSQ: dict[str, tuple[Any, str]] = {
    "Intersects": (shapely.intersects, "intersects"),
    "Contains": (shapely.contains, "within"),      # BA contains region  <=> region within BA
    "ContainedIn": (shapely.within, "contains"),   # BA within region    <=> region contains BA
}

#: Above this many BAs of one type, monitors query an STRtree instead of testing every polygon.
STRTREE_THRESHOLD = 48


# --------------------------------------------------------------------------------------------------------
# Plain values
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Term:
    """One objective or constraint instance of the COP, with exactly the members of the paper (§4.2.4).

    ``parameter_value`` follows ``parameter_type`` position by position (labels such as
    ``"translational speed limit"``), in SI units; a direction is a unit 2-tuple in the map frame.
    ``input_type`` is ``"translational velocity"`` / ``"rotational velocity"`` for objectives, None for
    constraints. ``source_ba`` is the id of the BA the term came from (for a replacement constraint: the
    BA of the dismissed objective); ``area`` is that BA's polygon (metres, map frame) — the region of an
    AvoidArea or NoEnterArea term, kept on every BA-derived term as provenance.
    """

    function_id: str
    parameter_type: tuple[str, ...]
    parameter_value: tuple[Any, ...]
    intention_type: str
    constraint_replacement_fid: str | None = None
    constraint_replacement_par_type: tuple[str, ...] = ()
    constraint_replacement_par_value: tuple[Any, ...] = ()
    input_type: str | None = None
    source_ba: str | None = None
    area: Polygon | None = field(default=None, repr=False)

    def parameter(self, ptype: str, default: Any = None) -> Any:
        """The value of the parameter of type ``ptype`` (a label), or ``default``."""
        try:
            return self.parameter_value[self.parameter_type.index(ptype)]
        except ValueError:
            return default

    def key(self) -> tuple[Any, ...]:
        """Identity of the term's content (function, parameters, intention, area vertices), without its
        source: two terms with equal keys are duplicates."""
        area = None if self.area is None else shapely.to_wkb(self.area)
        return (self.function_id, self.parameter_type, _hashable(self.parameter_value), self.intention_type,
                area)

    def to_dict(self) -> dict[str, Any]:
        """The §4.2.4 members plus ``source_ba`` and ``area`` (vertex lists), JSON-serialisable."""
        d: dict[str, Any] = {
            "function_id": self.function_id,
            "parameter_type": list(self.parameter_type),
            "parameter_value": _plain(self.parameter_value),
            "intention_type": self.intention_type,
            "constraint_replacement_fid": self.constraint_replacement_fid,
            "constraint_replacement_par_type": list(self.constraint_replacement_par_type),
            "constraint_replacement_par_value": _plain(self.constraint_replacement_par_value),
            "input_type": self.input_type,
            "source_ba": self.source_ba,
        }
        if self.area is not None:
            xs, ys = self.area.exterior.coords.xy
            d["area"] = {"coordinates_x": [float(v) for v in xs[:-1]],
                         "coordinates_y": [float(v) for v in ys[:-1]]}
        return d

    def describe(self) -> str:
        """One line: function id, parameters, intention, source."""
        params = ", ".join(f"{t}={_fmt(v)}" for t, v in zip(self.parameter_type, self.parameter_value))
        text = self.function_id + (f"({params})" if params else "")
        if self.input_type:
            text += f" [{self.input_type}]"
        text += f"  intention={self.intention_type}"
        if self.constraint_replacement_fid:
            rp = ", ".join(f"{t}={_fmt(v)}" for t, v in zip(self.constraint_replacement_par_type,
                                                             self.constraint_replacement_par_value))
            text += f"  replacement={self.constraint_replacement_fid}({rp})"
        if self.source_ba is not None:
            text += f"  from {self.source_ba}"
        return text


@dataclass(frozen=True)
class FunctionSpec:
    """Template of a control function (a ``kg:Objective`` or ``kg:Constraint`` of control.ttl).

    ``parameter_type`` are labels; ``fixed_value`` gives, per position, the SI value used where no BA
    parameter binds the type (None = must be bound by the BA). Replacement values are SI.
    """

    iri: str
    kind: str  # "objective" | "constraint"
    function_id: str
    parameter_type: tuple[str, ...]
    fixed_value: tuple[Any, ...]
    constraint_replacement_fid: str | None = None
    constraint_replacement_par_type: tuple[str, ...] = ()
    constraint_replacement_par_value: tuple[Any, ...] = ()
    input_type: str | None = None


@dataclass(frozen=True)
class EBControlSpec:
    """An EB_control (§4.2.4): the objectives and constraints a relevant BA of ``eb_type`` contributes."""

    iri: str
    eb_type: str
    objectives: tuple[FunctionSpec, ...]
    constraints: tuple[FunctionSpec, ...]


@dataclass(frozen=True)
class MonitorSpec:
    """A monitor (§4.2.3): BAs of ``eb_type`` are relevant when ``fsq(BA, region)`` holds."""

    iri: str
    fsq: str        # "Intersects" | "Contains" | "ContainedIn"
    eb_type: str    # EB type of the first argument's behavior area type
    region: str     # "SA_robot" | "LookAheadRegion"

    def __str__(self) -> str:
        return f"{{FSQ: {self.fsq}, first_argument: BA_{self.eb_type}, second_argument: {self.region}}}"


@dataclass(frozen=True)
class ControlSpec:
    """All control-layer knowledge, as plain values.

    ``controls`` maps an EB type (``"drive"``...) to its EB control; ``monitors`` lists the monitors
    (a BA type with several monitors is relevant when any holds; a BA type without a monitor is always
    relevant, the conservative choice); ``default_priority`` lists intention names, highest first;
    ``binds_from`` maps a function parameter label to the BA parameter labels that may supply it;
    ``functions`` maps every function_id to its template; ``parameter_kinds`` maps a parameter label to
    its quantity kind.
    """

    controls: Mapping[str, EBControlSpec]
    monitors: tuple[MonitorSpec, ...]
    default_priority: tuple[str, ...]
    binds_from: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    functions: Mapping[str, FunctionSpec] = field(default_factory=dict)
    parameter_kinds: Mapping[str, str] = field(default_factory=dict)

    # --- §4.2.3 monitors --------------------------------------------------------------------------------
    def monitor(self, bas: Iterable[BehaviorArea], robot_footprint: BaseGeometry,
                lookahead_region: BaseGeometry) -> list[BehaviorArea]:
        """The relevant BAs (Algorithm 3, line 4), in input order.

        ``robot_footprint`` is the robot's footprint (``SA_robot``) and ``lookahead_region`` the region it
        can reach within the horizon (``LookAheadRegion``), both shapely geometries in the map frame (m).
        """
        bas = list(bas)
        if not bas:
            return []
        regions = {"SA_robot": robot_footprint, "LookAheadRegion": lookahead_region}
        by_type: dict[str, list[int]] = {}
        for i, ba in enumerate(bas):
            by_type.setdefault(ba.EB_type, []).append(i)
        relevant = np.zeros(len(bas), dtype=bool)
        for eb_type, idx in by_type.items():
            mons = [m for m in self.monitors if m.eb_type == eb_type]
            if not mons:
                relevant[idx] = True
                continue
            polys = [bas[i].polygon for i in idx]
            for m in mons:
                relevant[idx] |= _evaluate_fsq(m.fsq, polys, regions[m.region])
        return [ba for ba, r in zip(bas, relevant) if r]

    # --- §4.2.4 control specifications -------------------------------------------------------------------
    def control_terms(self, relevant_bas: Iterable[BehaviorArea]) -> tuple[list[Term], list[Term]]:
        """Instantiate each relevant BA's EB control (Algorithm 3, line 5) -> (objectives, constraints).

        Every template is instantiated with the BA's intention and its parameters bound by parameter type
        (directly, or through ``kg:binds_from``; else the template's fixed value). Raises
        :class:`~kgcop.errors.InvalidInput` for a BA whose EB has no control specification or that lacks
        a parameter a template needs.
        """
        objectives: list[Term] = []
        constraints: list[Term] = []
        for ba in relevant_bas:
            ctrl = self.controls.get(ba.EB_type)
            if ctrl is None:
                raise InvalidInput(f"no EB control specification for EB type {ba.EB_type!r}", node=ba.id,
                                   fix="add a kg:EBControl with kg:controls for this EB to control.ttl")
            for fs in ctrl.objectives:
                objectives.append(self._instantiate(fs, ba))
            for fs in ctrl.constraints:
                constraints.append(self._instantiate(fs, ba))
        return objectives, constraints

    def _instantiate(self, fs: FunctionSpec, ba: BehaviorArea) -> Term:
        values = []
        for ptype, fixed in zip(fs.parameter_type, fs.fixed_value):
            value = self._bind(ptype, ba)
            if value is None:
                value = fixed
            if value is None:
                raise InvalidInput(
                    f"{fs.function_id} needs a parameter of type {ptype!r}, which BA {ba.id} "
                    f"(EB {ba.EB_type}, parameters {list(ba.EB_parameter_type)}) does not give",
                    node=ba.id, fix="give the parameter in the semantic behavior's EB_parameter_value")
            values.append(_check_value(value, self.parameter_kinds.get(ptype), ptype, ba.id))
        return Term(
            function_id=fs.function_id,
            parameter_type=fs.parameter_type,
            parameter_value=tuple(values),
            intention_type=ba.intention_type,
            constraint_replacement_fid=fs.constraint_replacement_fid,
            constraint_replacement_par_type=fs.constraint_replacement_par_type,
            constraint_replacement_par_value=fs.constraint_replacement_par_value,
            input_type=fs.input_type,
            source_ba=ba.id,
            area=ba.polygon,
        )

    def _bind(self, ptype: str, ba: BehaviorArea) -> Any:
        if ptype in ba.EB_parameter_type:
            return ba.parameter(ptype)
        for other in self.binds_from.get(ptype, ()):
            if other in ba.EB_parameter_type:
                return ba.parameter(other)
        return None


# --------------------------------------------------------------------------------------------------------
# Module-level conveniences (default spec, loaded once)
# --------------------------------------------------------------------------------------------------------
_DEFAULT: ControlSpec | None = None


def default_spec() -> ControlSpec:
    """The bundled control knowledge (``kgcop.ttl`` + ``control.ttl``), parsed once and cached."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_control_spec()
    return _DEFAULT


def monitor(bas: Iterable[BehaviorArea], robot_footprint: BaseGeometry, lookahead_region: BaseGeometry,
            spec: ControlSpec | None = None) -> list[BehaviorArea]:
    """Relevant BAs by the monitors of ``spec`` (default: the bundled ones). See :meth:`ControlSpec.monitor`."""
    return (spec or default_spec()).monitor(bas, robot_footprint, lookahead_region)


def control_terms(relevant_bas: Iterable[BehaviorArea],
                  spec: ControlSpec | None = None) -> tuple[list[Term], list[Term]]:
    """(objectives, constraints) of the relevant BAs. See :meth:`ControlSpec.control_terms`."""
    return (spec or default_spec()).control_terms(relevant_bas)


def _disc(x: float, y: float, radius: float, quad_segs: int) -> Polygon:
    """A polygon that contains the disc of ``radius`` (m) at (x, y) and touches it at its edges' midpoints
    (circumscribed): a buffered point's vertices lie on the circle, its edges inside it."""
    return shapely.Point(x, y).buffer(radius / math.cos(math.pi / (4 * quad_segs)), quad_segs=quad_segs)


def lookahead_region(x: float, y: float, v_max: float, horizon: int, dt: float, radius: float,
                     quad_segs: int = 8) -> Polygon:
    """The ``LookAheadRegion``: disc around (x, y) (m, map frame) of radius ``v_max * horizon * dt +
    radius`` — every point the robot's footprint can reach within the horizon (v_max in m/s, dt in s);
    the polygon contains the disc."""
    return _disc(x, y, max(v_max, 0.0) * horizon * dt + radius, quad_segs)


def robot_footprint(x: float, y: float, radius: float, quad_segs: int = 8) -> Polygon:
    """The ``SA_robot`` region: the robot's circular footprint of ``radius`` (m) at (x, y), as a polygon
    that contains the disc — so ``Contains(BA_stop, SA_robot)`` holds only when the whole disc is inside
    the stop area, as the simulator's goal test requires, and ``Intersects`` errs on the safe side."""
    return _disc(x, y, radius, quad_segs)


# --------------------------------------------------------------------------------------------------------
# Loading (rdflib, once)
# --------------------------------------------------------------------------------------------------------
def load_control_spec(graph: Graph | None = None) -> ControlSpec:
    """Read the control knowledge from ``graph`` (an rdflib graph holding ``kgcop.ttl`` and
    ``control.ttl``; a ``KGraph``-like object with a ``.graph`` attribute is accepted too). Without a
    graph the bundled files are parsed. Raises :class:`~kgcop.errors.InvalidInput` for inconsistent data
    (unknown FSQ or region, missing function_id, parameter type without label, ...)."""
    if graph is None:
        from kgcop import resources
        graph = Graph()
        graph.parse(resources.ontology_path(), format="turtle")
        graph.parse(resources.control_path(), format="turtle")
    elif not isinstance(graph, Graph) and hasattr(graph, "graph"):
        graph = graph.graph
    return _Loader(graph).load()


class _Loader:
    def __init__(self, g: Graph):
        self.g = g

    def name(self, node: Any) -> str:
        return str(node).rsplit("#", 1)[-1].rsplit("/", 1)[-1]

    def label(self, node: Any) -> str:
        lab = self.g.value(node, RDFS.label)
        return str(lab) if lab is not None else self.name(node)

    def items(self, node: Any, prop: URIRef) -> list[Any]:
        head = self.g.value(node, prop)
        if head is None:
            return []
        if head != RDF.nil and self.g.value(head, RDF.first) is None:
            raise InvalidInput(f"{self.name(node)}: {self.name(prop)} must be an RDF list", node=str(node),
                               fix="write the value as a Turtle list ( ... )")
        return list(Collection(self.g, head))

    def ptype_label(self, node: Any) -> str:
        lab = self.g.value(node, RDFS.label)
        if lab is None:
            raise InvalidInput(f"parameter type {self.name(node)} has no rdfs:label", node=str(node),
                               fix="load kgcop.ttl together with control.ttl, or label the parameter type")
        return str(lab)

    def kind(self, node: Any) -> str | None:
        k = self.g.value(node, KG.quantity_kind)
        return None if k is None else str(k)

    def value(self, raw: Any, ptype: Any, where: str) -> Any:
        kind = self.kind(ptype)
        if isinstance(raw, Literal):
            py = raw.toPython()
        elif (raw, RDF.first, None) in self.g or raw == RDF.nil:
            py = [x.toPython() for x in Collection(self.g, raw)]
        else:
            py = raw
        if kind == "vector2" or isinstance(py, list):
            return _check_value(py, "vector2", self.ptype_label(ptype), where)
        if kind is None:
            return py
        from kgcop.units import to_si
        try:
            return to_si(py, kind)
        except InvalidInput as exc:
            raise InvalidInput(f"{where}: value for {self.ptype_label(ptype)!r}: {exc.problem.message}",
                               node=where, fix=exc.problem.fix) from None

    def function(self, node: Any, kind: str) -> FunctionSpec:
        fid = self.g.value(node, KG.function_id)
        if fid is None:
            raise InvalidInput(f"control function {self.name(node)} has no kg:function_id", node=str(node),
                               fix="add kg:function_id \"...\" naming the MPC builder")
        ptypes = self.items(node, KG.parameter_type)
        fixed_raw = self.items(node, KG.parameter_value)
        if len(fixed_raw) > len(ptypes):
            raise InvalidInput(f"{fid}: more parameter values than parameter types", node=str(node))
        fixed = [self.value(v, t, str(fid)) for v, t in zip(fixed_raw, ptypes)]
        fixed += [None] * (len(ptypes) - len(fixed))
        rfid = self.g.value(node, KG.constraint_replacement_fid)
        rtypes = self.items(node, KG.constraint_replacement_par_type)
        rvals_raw = self.items(node, KG.constraint_replacement_par_value)
        if len(rtypes) != len(rvals_raw):
            raise InvalidInput(f"{fid}: constraint_replacement_par_type and _par_value differ in length",
                               node=str(node), fix="give one replacement value per replacement parameter type")
        rvals = tuple(self.value(v, t, f"{fid} replacement") for v, t in zip(rvals_raw, rtypes))
        itype = self.g.value(node, KG.input_type)
        if kind == "objective" and itype is None:
            raise InvalidInput(f"objective {fid} has no kg:input_type", node=str(node),
                               fix="add kg:input_type kg:TranslationalVelocity or kg:RotationalVelocity")
        return FunctionSpec(
            iri=str(node), kind=kind, function_id=str(fid),
            parameter_type=tuple(self.ptype_label(t) for t in ptypes), fixed_value=tuple(fixed),
            constraint_replacement_fid=None if rfid is None or str(rfid).lower() == "none" else str(rfid),
            constraint_replacement_par_type=tuple(self.ptype_label(t) for t in rtypes),
            constraint_replacement_par_value=rvals,
            input_type=None if itype is None else self.label(itype),
        )

    def eb_type_of_ba_type(self, ba_type: Any) -> str:
        eb = self.g.value(ba_type, KG.of_EB)
        lit = self.g.value(eb, KG.EB_type) if eb is not None else None
        if lit is None:
            raise InvalidInput(f"monitor argument {self.name(ba_type)} is not a behavior area type with "
                               f"kg:of_EB and an EB_type", node=str(ba_type),
                               fix="use kg:BA_stop, kg:BA_drive, kg:BA_avoid or kg:BA_no_enter")
        return str(lit)

    def load(self) -> ControlSpec:
        g = self.g
        functions: dict[str, FunctionSpec] = {}
        for cls, kind in ((KG.Objective, "objective"), (KG.Constraint, "constraint")):
            for node in sorted(set(g.subjects(RDF.type, cls)), key=str):
                fs = self.function(node, kind)
                if fs.function_id in functions and functions[fs.function_id] != fs:
                    raise InvalidInput(f"function_id {fs.function_id} is defined twice", node=str(node))
                functions[fs.function_id] = fs
        controls: dict[str, EBControlSpec] = {}
        for node in sorted(set(g.subjects(RDF.type, KG.EBControl)), key=str):
            eb = g.value(node, KG.controls)
            lit = g.value(eb, KG.EB_type) if eb is not None else None
            if lit is None:
                raise InvalidInput(f"EB control {self.name(node)} does not name an EB with an EB_type",
                                   node=str(node), fix="add kg:controls kg:EB_...")
            objs = tuple(self._ref(f, functions, "objective") for f in self.items(node, KG.objectives))
            cons = tuple(self._ref(f, functions, "constraint") for f in self.items(node, KG.constraints))
            if str(lit) in controls:
                raise InvalidInput(f"two EB controls for EB type {lit}", node=str(node))
            controls[str(lit)] = EBControlSpec(str(node), str(lit), objs, cons)
        monitors = []
        for node in sorted(set(g.subjects(RDF.type, KG.Monitor)), key=str):
            fsq = g.value(node, KG.FSQ)
            first = g.value(node, KG.first_argument)
            second = g.value(node, KG.second_argument)
            if fsq is None or first is None or second is None:
                raise InvalidInput(f"monitor {self.name(node)} needs kg:FSQ, kg:first_argument and "
                                   f"kg:second_argument", node=str(node))
            fsq_name, region = self.name(fsq), self.name(second)
            if fsq_name not in _FSQ:
                raise InvalidInput(f"monitor {self.name(node)}: unknown FSQ {fsq_name}", node=str(node),
                                   fix=f"use one of {', '.join(_FSQ)}")
            if region not in REGIONS:
                raise InvalidInput(f"monitor {self.name(node)}: unknown region {region}", node=str(node),
                                   fix=f"use one of {', '.join('kg:' + r for r in REGIONS)}")
            monitors.append(MonitorSpec(str(node), fsq_name, self.eb_type_of_ba_type(first), region))
        prio_node = KG.default_priority
        order = tuple(self.label(i) for i in self.items(prio_node, KG.priority_order))
        if not order:
            raise InvalidInput("control knowledge has no kg:default_priority with a kg:priority_order",
                               fix="add kg:default_priority kg:priority_order ( kg:NoDamage ... )")
        binds: dict[str, tuple[str, ...]] = {}
        for s, o in g.subject_objects(KG.binds_from):
            binds.setdefault(self.ptype_label(s), ())
            binds[self.ptype_label(s)] += (self.ptype_label(o),)
        binds = {k: tuple(sorted(v)) for k, v in binds.items()}
        kinds = {}
        for pt in set(g.subjects(RDF.type, KG.ParameterType)):
            lab, k = g.value(pt, RDFS.label), self.kind(pt)
            if lab is not None and k is not None:
                kinds[str(lab)] = k
        spec = ControlSpec(controls=controls, monitors=tuple(monitors), default_priority=order,
                           binds_from=binds, functions=functions, parameter_kinds=kinds)
        _check_replacements(spec)
        return spec

    def _ref(self, node: Any, functions: dict[str, FunctionSpec], kind: str) -> FunctionSpec:
        fid = self.g.value(node, KG.function_id)
        fs = functions.get(str(fid)) if fid is not None else None
        if fs is None or fs.kind != kind:
            raise InvalidInput(f"{self.name(node)} is listed as an {kind} but is no kg:"
                               f"{kind.capitalize()} with a kg:function_id", node=str(node))
        return fs


def _check_replacements(spec: ControlSpec) -> None:
    """A replacement constraint's template parameters must all be obtainable from the replacement values
    and the dismissed objective's own parameters."""
    for fs in spec.functions.values():
        if fs.kind != "objective" or not fs.constraint_replacement_fid:
            continue
        target = spec.functions.get(fs.constraint_replacement_fid)
        if target is None:
            continue
        have = set(fs.constraint_replacement_par_type) | set(fs.parameter_type)
        missing = [t for t in target.parameter_type if t not in have]
        if missing:
            raise InvalidInput(f"{fs.function_id}: its replacement {target.function_id} needs {missing}, which "
                               f"neither the replacement values nor the objective's parameters give",
                               node=fs.iri)


# --------------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------------
def _evaluate_fsq(fsq: str, polys: Sequence[Polygon], region: BaseGeometry) -> np.ndarray:
    """Boolean mask: ``fsq(poly, region)`` for each polygon (vectorised, or an STRtree for many)."""
    pred, tree_pred = _FSQ[fsq]
    if len(polys) > STRTREE_THRESHOLD:
        tree = shapely.STRtree(polys)
        mask = np.zeros(len(polys), dtype=bool)
        mask[tree.query(region, predicate=tree_pred)] = True
        return mask
    return np.asarray(pred(np.asarray(polys, dtype=object), region), dtype=bool)


def _check_value(value: Any, kind: str | None, ptype: str, where: str) -> Any:
    """SI number or unit 2-tuple (vector2), finite; raises InvalidInput otherwise."""
    if kind == "vector2" or isinstance(value, (list, tuple)):
        try:
            vx, vy = (float(v) for v in value)
        except (TypeError, ValueError):
            raise InvalidInput(f"{where}: {ptype!r} must be two numbers, got {value!r}", node=where,
                               fix="resolve tokens such as \"toward_destination\" before control") from None
        n = math.hypot(vx, vy)
        if not (math.isfinite(n) and n > 0):
            raise InvalidInput(f"{where}: {ptype!r} must be a finite non-zero vector, got {value!r}",
                               node=where)
        return (vx / n, vy / n)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidInput(f"{where}: {ptype!r} must be a number (SI), got {value!r}", node=where)
    if not math.isfinite(float(value)):
        raise InvalidInput(f"{where}: {ptype!r} must be finite, got {value!r}", node=where)
    return float(value)


def _plain(v: Any) -> Any:
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _hashable(v: Any) -> Any:
    return tuple(_hashable(x) for x in v) if isinstance(v, (tuple, list)) else v


def _fmt(v: Any) -> str:
    if isinstance(v, (tuple, list)):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
