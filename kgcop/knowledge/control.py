"""Loading the control knowledge (paper §4.2.3-4.2.4) from an RDF graph, once, into plain values.

:func:`load_control_spec` reads EB controls, control function templates, monitors, ``kg:binds_from`` and
the default priority from a graph holding ``kgcop.ttl`` and ``control.ttl`` (the application graph of
:func:`kgcop.knowledge.graph.load_application` holds both plus whatever the application files add: a new
EB control, a new monitor) and returns a :class:`kgcop.runtime.spec.ControlSpec`. :func:`default_spec` is
the bundled knowledge alone, parsed once per process.

Vocabulary (all ``kg:`` = ``https://w3id.org/kgcop#``): ``kg:EBControl`` with ``kg:controls`` (the EB),
``kg:objectives`` / ``kg:constraints`` (RDF lists of ``kg:Objective`` / ``kg:Constraint``); a control
function has ``kg:function_id``, ``kg:parameter_type`` (list of ``kg:ParameterType``), optionally
``kg:parameter_value`` (fixed values for types no BA parameter binds), and objectives
``kg:constraint_replacement_fid`` / ``_par_type`` / ``_par_value`` and ``kg:input_type``. A
``kg:Monitor`` has ``kg:FSQ``, ``kg:first_argument`` (a ``kg:BehaviorAreaType`` with ``kg:of_EB``) and
``kg:second_argument`` (a ``kg:MonitorRegion``: ``kg:SA_robot``, ``kg:ProximityRegion`` or ``kg:LookAheadRegion``).
"""
from __future__ import annotations

from typing import Any

from rdflib import Graph, Literal, URIRef
from rdflib.collection import Collection
from rdflib.namespace import RDF, RDFS

from kgcop.errors import InvalidInput
from kgcop.knowledge.names import local_name
from kgcop.knowledge.vocab import KG
from kgcop.runtime.spec import (
    MONITOR_FSQS,
    REGIONS,
    ControlSpec,
    EBControlSpec,
    FunctionSpec,
    MonitorSpec,
    check_value,
)

__all__ = ["default_spec", "load_control_spec"]

_DEFAULT: ControlSpec | None = None


def default_spec() -> ControlSpec:
    """The bundled control knowledge (``kgcop.ttl`` + ``control.ttl``), parsed once and cached."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_control_spec()
    return _DEFAULT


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
        return local_name(node)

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
            return check_value(py, "vector2", self.ptype_label(ptype), where)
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
            if fsq_name not in MONITOR_FSQS:
                raise InvalidInput(f"monitor {self.name(node)}: unknown FSQ {fsq_name}", node=str(node),
                                   fix=f"use one of {', '.join(MONITOR_FSQS)}")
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


