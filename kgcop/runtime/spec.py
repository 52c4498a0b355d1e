"""Control specifications and monitors (paper §4.2.3-4.2.4) as plain values, and their per-tick use.

The knowledge is data: EB controls (which objectives and constraints each elementary behavior
contributes), the templates of those control functions, the monitors and the default priority between
intentions. :func:`kgcop.knowledge.control.load_control_spec` reads it once from the application graph
(the bundled ``ontology/control.ttl`` plus what application files add) into the frozen dataclasses of
this module; the per-tick functions :meth:`ControlSpec.monitor` and :meth:`ControlSpec.control_terms`
use nothing but shapely and Python.

What a behavior area *does* is known from the functions its EB control contributes, not from the EB's
name: :attr:`ControlSpec.keep_out_types` (EBs with the hard ``NoEnterArea`` constraint: the safety layer
never brakes into them, the laser classification explains points by them, the simulator counts entries),
:attr:`ControlSpec.stop_types` (``Standstill``: the stop latch), :attr:`ControlSpec.drive_types`
(``AlignDirection``: areas that say which way to go) and :attr:`ControlSpec.speed_limited_types`
(``SpeedLimitTrans``). A user's EB whose control reuses these functions behaves accordingly with no
Python change.

Vocabulary (all ``kg:`` = ``https://w3id.org/kgcop#``): ``kg:EBControl`` with ``kg:controls`` (the EB),
``kg:objectives`` / ``kg:constraints`` (RDF lists of ``kg:Objective`` / ``kg:Constraint``); a control
function has ``kg:function_id``, ``kg:parameter_type`` (list of ``kg:ParameterType``), optionally
``kg:parameter_value`` (fixed values for types no BA parameter binds), and objectives
``kg:constraint_replacement_fid`` / ``_par_type`` / ``_par_value`` and ``kg:input_type``. A
``kg:Monitor`` has ``kg:FSQ`` (``kg:Intersects`` / ``kg:Contains`` / ``kg:ContainedIn``),
``kg:first_argument`` (a ``kg:BehaviorAreaType`` with ``kg:of_EB``) and ``kg:second_argument`` (a
``kg:MonitorRegion``: ``kg:SA_robot``, ``kg:ProximityRegion`` or ``kg:LookAheadRegion``).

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
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from kgcop.errors import InvalidInput
from kgcop.runtime.behavior_area import BehaviorArea

#: The two input types of the paper's unicycle input u = (v, ω) (labels of kg:TranslationalVelocity /
#: kg:RotationalVelocity).
TRANSLATIONAL = "translational velocity"
ROTATIONAL = "rotational velocity"

#: Monitor regions the code knows how to compute (local names of kg:MonitorRegion individuals).
REGIONS = ("SA_robot", "LookAheadRegion", "ProximityRegion")
#: width (m) of the ``ProximityRegion`` round the footprint when the caller gives none (MPCSettings.monitor_proximity)
PROXIMITY = 1.0

#: Filtering spatial queries usable in monitors: name -> (predicate(BA polygon, region), STRtree
#: predicate name). STRtree.query(region, predicate=p) tests ``p(region, tree_geometry)``.
MONITOR_FSQS: dict[str, tuple[Any, str]] = {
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
    region: str     # "SA_robot" | "LookAheadRegion" | "ProximityRegion"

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

    # --- roles: what BAs of an EB type do, from the functions their EB control contributes -------------
    def eb_types_with(self, function_id: str) -> frozenset[str]:
        """The EB types whose EB control contributes an objective or constraint ``function_id``."""
        return frozenset(eb for eb, c in self.controls.items()
                         if any(f.function_id == function_id for f in (*c.objectives, *c.constraints)))

    @property
    def keep_out_types(self) -> frozenset[str]:
        """EB types whose BAs are hard no-enter areas (``NoEnterArea``)."""
        return self._role("NoEnterArea")

    @property
    def stop_types(self) -> frozenset[str]:
        """EB types whose BAs stop the robot (``Standstill``)."""
        return self._role("Standstill")

    @property
    def drive_types(self) -> frozenset[str]:
        """EB types whose BAs give a driving direction (``AlignDirection``)."""
        return self._role("AlignDirection")

    @property
    def speed_limited_types(self) -> frozenset[str]:
        """EB types whose BAs limit the translational speed (``SpeedLimitTrans``)."""
        return self._role("SpeedLimitTrans")

    def _role(self, function_id: str) -> frozenset[str]:
        cache = self.__dict__.setdefault("_roles", {})
        if function_id not in cache:
            cache[function_id] = self.eb_types_with(function_id)
        return cache[function_id]

    # --- §4.2.3 monitors --------------------------------------------------------------------------------
    def monitor(self, bas: Iterable[BehaviorArea], robot_footprint: BaseGeometry,
                lookahead_region: BaseGeometry, proximity_region: BaseGeometry | None = None) -> list[BehaviorArea]:
        """The relevant BAs (Algorithm 3, line 4), in input order.

        ``robot_footprint`` is the robot's footprint (``SA_robot``) and ``lookahead_region`` the region it
        can reach within the horizon (``LookAheadRegion``), ``proximity_region`` the footprint grown by the
        proximity distance (``ProximityRegion``; default: by :data:`PROXIMITY`), shapely geometries in the
        map frame (m).
        """
        bas = list(bas)
        if not bas:
            return []
        regions = {"SA_robot": robot_footprint, "LookAheadRegion": lookahead_region,
                   "ProximityRegion": proximity_region}
        if proximity_region is None and any(m.region == "ProximityRegion" for m in self.monitors):
            regions["ProximityRegion"] = robot_footprint.buffer(PROXIMITY, quad_segs=8)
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
                mask = _evaluate_fsq(m.fsq, polys, regions[m.region])
                if m.fsq == "Contains" and m.region == "SA_robot" and not mask.all():
                    mask |= _holds_centre(polys, robot_footprint, ~mask)
                relevant[idx] |= mask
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
            values.append(check_value(value, self.parameter_kinds.get(ptype), ptype, ba.id))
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
# Helpers
# --------------------------------------------------------------------------------------------------------
#: per BA polygon (by identity): whether it can hold a disc of the given radius (see _holds_centre)
_HOLDS_CACHE: dict[tuple[int, float], tuple[Polygon, bool]] = {}


def _holds_centre(polys: Sequence[Polygon], footprint: BaseGeometry, todo: np.ndarray) -> np.ndarray:
    """``Contains(BA, SA_robot)`` for an area too small to hold the footprint (kgcop's reading, not the
    paper's): such an area — a goal smaller than the robot, say — can never contain the disc, so its
    centre inside counts instead. Returns a mask over ``polys`` (only the ``todo`` ones are tested): the
    polygon cannot contain a disc of the footprint's radius, and it covers the footprint's centre."""
    out = np.zeros(len(polys), dtype=bool)
    c = footprint.centroid
    radius = math.sqrt(footprint.area / math.pi)   # the circumscribed polygon: within 0.5 % of the disc
    for k in np.flatnonzero(todo):
        poly = polys[k]
        key = (id(poly), round(radius, 6))
        hit = _HOLDS_CACHE.get(key)
        if hit is None or hit[0] is not poly:
            inner = poly.buffer(-0.999 * radius, quad_segs=4)
            hit = (poly, bool(not inner.is_empty and inner.area > 1e-9))
            if len(_HOLDS_CACHE) > 4096:
                _HOLDS_CACHE.clear()
            _HOLDS_CACHE[key] = hit
        out[k] = not hit[1] and poly.covers(c)
    return out


def _evaluate_fsq(fsq: str, polys: Sequence[Polygon], region: BaseGeometry) -> np.ndarray:
    """Boolean mask: ``fsq(poly, region)`` for each polygon (vectorised, or an STRtree for many)."""
    pred, tree_pred = MONITOR_FSQS[fsq]
    if len(polys) > STRTREE_THRESHOLD:
        tree = shapely.STRtree(polys)
        mask = np.zeros(len(polys), dtype=bool)
        mask[tree.query(region, predicate=tree_pred)] = True
        return mask
    return np.asarray(pred(np.asarray(polys, dtype=object), region), dtype=bool)


def check_value(value: Any, kind: str | None, ptype: str, where: str) -> Any:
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
