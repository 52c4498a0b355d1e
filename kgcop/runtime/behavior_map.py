"""The behavior map: Algorithm 2 of the paper (§4.2.1) evaluated per tick, incremental.

A :class:`BehaviorMap` is built from compiled knowledge (:class:`kgcop.runtime.compiled.Knowledge`, made
once by :func:`kgcop.knowledge.compile_knowledge` from the application graph): the semantic map's SAs go
into a :class:`kgcop.runtime.spatial.SpatialStore`, and every SB's :class:`~kgcop.runtime.compiled.Plan`
(EB, parameters in SI, intention, TSQ, filtered-SA expression tree, Algorithm 1's verdict) is evaluated
with geometry only:

* the first use (``bas``, :meth:`tick` or :meth:`generate`) generates every BA;
* :meth:`tick` re-evaluates only the continuous SBs (their ``remove_at_every_loop`` BAs are dropped and
  regenerated) when a displaceable SA changed, and drops expired injected BAs. Static BAs stay the same
  Python objects;
* the whole map is regenerated, without being asked, when SBs are added or removed or when a
  non-displaceable SA's geometry, classes or annotations change (which includes moving the destination,
  :meth:`set_destination`). The engine detects it from the store's change counters.

This module never imports an RDF library: the mutation API (:meth:`update_displaceable`,
:meth:`add_displaceable`, :meth:`remove_displaceable`, :meth:`set_robot_pose`, :meth:`inject`) and
:meth:`tick` touch shapely geometry and numbers only. SBs from another graph are added through
:func:`kgcop.knowledge.add_behaviors`, which compiles them and calls :meth:`extend`.

Units and frame: coordinates in metres in the map frame; parameter values in SI (m/s, rad/s, m, rad);
directions as unit 2-tuples in the map frame.
"""
from __future__ import annotations

import math
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from kgcop.errors import InvalidInput
from kgcop.perf import paused_gc
from kgcop.runtime import spatial
from kgcop.runtime.behavior_area import BehaviorArea, read_rings
from kgcop.runtime.compiled import (
    AGAINST_LANE_DIRECTION,
    APP,
    KG,
    LANE_TOKENS,
    TOWARD_DESTINATION,
    ClassLeaf,
    FilterNode,
    Knowledge,
    Node,
    Plan,
    SALeaf,
    Token,
    Vocabulary,
    leaves,
)
from kgcop.runtime.values import check_geometry, convert_value, new_ba, parse_wkt, ring_polygon

__all__ = ["DEFAULT_ROBOT_ID", "BehaviorMap", "BehaviorMapWarning", "FilterEvaluator", "bas_to_geojson"]

#: id of the robot SA created by :meth:`BehaviorMap.set_robot_pose` when the map has none.
DEFAULT_ROBOT_ID = "robot"
#: default robot footprint radius (m).
DEFAULT_ROBOT_RADIUS = 0.3
#: an SB evaluated on at least this many SAs has its TSQ applied in array operations (same BAs)
_BATCH = 16

_KG = KG
_APP = APP


class BehaviorMapWarning(UserWarning):
    """Something in the application yields no behavior area, but is not an error (e.g. an SB whose filter
    names a map SA that does not exist, ``toward_destination`` without a destination, or
    ``against_lane_direction`` on an SA that lies on no lane or on a lane without a direction)."""


class FilterEvaluator(Protocol):
    """Evaluates the static part of the compiled plans somewhere else than in process (e.g. in PostGIS:
    :class:`kgcop.store.evaluator.PostGISEvaluator`), at full regenerations only; per-tick work never
    reaches it. Every method may return None: the behavior map then evaluates in process, with shapely.

    * ``begin(bm)`` — a full regeneration of ``bm`` starts (``bm.store`` holds the SAs as they are now);
    * ``filter(node, bm)`` — the value of a static :class:`~kgcop.runtime.compiled.FilterNode` (one that
      depends on no displaceable SA): the members of its first argument that pass, as an
      :class:`~kgcop.runtime.spatial.SASet` of ``bm.store``'s SA objects in the first argument's order;
    * ``transform(plan, sas, bm)`` — for an SB whose whole filter is static, its TSQ applied to each SA of
      ``sas``: one list of simple polygons per SA (:func:`kgcop.runtime.spatial.simple_polygons`), an entry
      None for an SA to transform in process.
    """

    def begin(self, bm: BehaviorMap) -> None: ...

    def filter(self, node: FilterNode, bm: BehaviorMap) -> spatial.SASet | None: ...

    def transform(self, plan: Plan, sas: spatial.SASet, bm: BehaviorMap) -> list[list[Polygon] | None] | None: ...


class BehaviorMap:
    """The behavior map of a semantic map and a set of semantic behaviors, kept current incrementally.

    ``knowledge`` is the compiled knowledge (:func:`kgcop.knowledge.compile_knowledge`); the map copies its
    SAs, so one Knowledge can serve several behavior maps. From construction on, :attr:`store` is the live
    semantic map. ``robot_radius`` (m) is the footprint used by :meth:`set_robot_pose` by default.

    Decisions where the paper is silent:

    * Algorithm 1 is applied literally: an SB is continuous iff the end of its ``first_argument`` chain is
      displaceable. A non-continuous SB whose *second* argument is displaceable (Table 1 SB2, "lane that
      contains goal and robot") is evaluated with the robot pose of the last full regeneration; the first
      placement of the robot (:meth:`set_robot_pose`) counts as initialisation and regenerates.
    * Injected BAs (§5.2.2) are not SB output, so a full regeneration keeps them; they go when removed,
      when their lifetime ends, or at the next tick if ``remove_at_every_loop`` is true.
    * A static sub-expression of a continuous SB's filter (one that depends on no displaceable SA) is
      evaluated once per full regeneration and reused, with its STRtree, on every tick.

    ``evaluator`` (optional, also settable as :attr:`evaluator`) evaluates those static sub-expressions,
    and the TSQs of SBs whose whole filter is static, at full regenerations only — e.g.
    :class:`kgcop.store.evaluator.PostGISEvaluator` runs them in PostGIS. See :class:`FilterEvaluator`.
    """

    def __init__(self, knowledge: Knowledge, *, robot_radius: float = DEFAULT_ROBOT_RADIUS,
                 evaluator: FilterEvaluator | None = None):
        self.knowledge = knowledge
        #: evaluates static filter sub-expressions at full regenerations (None: in process, with shapely)
        self.evaluator: FilterEvaluator | None = evaluator
        self._regenerating = False
        self._vocab = knowledge.vocabulary
        self.robot_radius = float(robot_radius)
        self.stats: dict[str, int] = {
            "regenerations": 0,            # full regenerations (Algorithm 2 lines 2-6)
            "continuous_evaluations": 0,   # evaluations of one continuous SB outside a full regeneration
            "ticks": 0,
            "last_tick_reevaluated_sbs": 0,
        }
        self.store = spatial.SpatialStore()
        with paused_gc():
            for sa in knowledge.sas:
                self.store.add(_copy_sa(sa))
        self._plans: dict[str, Plan] = dict(knowledge.plans)
        self._removed_sbs: set[str] = set()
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
        #: per static SA, the lane-relative direction resolution: (lane id or None, lane direction or None)
        self._lane_cache: dict[str, tuple[str | None, tuple[float, float] | None]] = {}
        #: per lane resolved for ``toward_destination``: (destination id, unit axis, extent of the
        #: destination along it (min, max), sign chosen); survives regenerations (hysteresis)
        self._direction_refs: dict[str, tuple[str, tuple[float, float], float, float, float]] = {}
        #: per continuous SB, the change counters of its inputs when its BAs were last made
        self._continuous_inputs: dict[str, tuple[Any, ...]] = {}
        #: STRtree over the BAs of non-continuous SBs, for bas_near(): (the dict it indexes, tree, entries)
        self._static_index: tuple[Any, Any, list[tuple[tuple[int, int, int], BehaviorArea]]] | None = None

    @property
    def vocabulary(self) -> Vocabulary:
        """The vocabulary of the knowledge this map was built from (classes, parameter types, EBs, intentions)."""
        return self._vocab

    def resolve_class(self, name: str) -> str:
        """The IRI of an SA class given as IRI, ``kg:Name`` or a local name (:meth:`Vocabulary.resolve_class`)."""
        return self._vocab.resolve_class(name)

    def _closure(self, cls: str) -> frozenset[str]:
        return self._vocab.closure(cls)

    def _check_leaf_references(self) -> None:
        for plan in self._plans.values():
            for leaf in leaves(plan.tree):
                if isinstance(leaf, SALeaf) and leaf.sa_id not in self.store:
                    warnings.warn(f"SB {plan.sb} names map SA {leaf.sa_id}, which is not in the map",
                                  BehaviorMapWarning, stacklevel=3)

    @property
    def plans(self) -> dict[str, Plan]:
        """The compiled SBs in use, by id (a copy)."""
        return dict(self._plans)

    @property
    def removed_behaviors(self) -> frozenset[str]:
        """Ids of the SBs removed with :meth:`remove_behavior`."""
        return frozenset(self._removed_sbs)

    def extend(self, knowledge: Knowledge, *, plans: Mapping[str, Plan], sas: Iterable[spatial.SA] = ()) -> None:
        """Adopt ``knowledge`` (a superset of this map's), add or replace ``plans`` and add the new map
        ``sas``; the map regenerates at the next tick. :func:`kgcop.knowledge.add_behaviors` calls this."""
        sas = list(sas)
        for sa in sas:
            if sa.id in self.store:
                raise InvalidInput(f"an SA with id {sa.id!r} already exists", node=sa.id, fix="use another id")
        self.knowledge = knowledge
        self._vocab = knowledge.vocabulary
        for sa in sas:
            self.store.add(_copy_sa(sa))
        self._plans.update(plans)
        self._removed_sbs -= set(plans)
        self._check_leaf_references()
        self._full_dirty = True


    # -- SBs at runtime ---------------------------------------------------------------------------------
    @property
    def semantic_behaviors(self) -> list[str]:
        """Ids of the compiled SBs, in evaluation order."""
        return sorted(self._plans)

    def is_continuous(self, sb_id: str) -> bool:
        """Algorithm 1's verdict for SB ``sb_id``."""
        return self._plan(sb_id).continuous

    def _plan(self, sb_id: str) -> Plan:
        key = sb_id
        for ns in (_APP, _KG):
            key = key.removeprefix(ns)
        try:
            return self._plans[key]
        except KeyError:
            raise InvalidInput(f"no semantic behavior {sb_id!r}", node=sb_id,
                               fix=f"known SBs: {', '.join(sorted(self._plans))}") from None

    def remove_behavior(self, sb_id: str) -> None:
        """Remove SB ``sb_id`` (id or IRI) and its BAs; the map regenerates by itself."""
        plan = self._plan(sb_id)
        del self._plans[plan.sb]
        self._removed_sbs.add(plan.sb)
        self._full_dirty = True

    def drive_classes(self) -> tuple[str, ...]:
        """The SA classes (IRIs) the drive SBs execute on: the class at the end of the first-argument
        chain of the area of execution of each SB whose EB gives a driving direction (``kg:Lane`` for
        Table 1's SB2). These are the drivable areas a route may use (:mod:`kgcop.runtime.navigation`)."""
        drive = self.knowledge.control.drive_types
        out = set()
        for plan in self._plans.values():
            if plan.eb_type not in drive:
                continue
            node: Node = plan.tree
            while isinstance(node, FilterNode):
                node = node.first
            if isinstance(node, ClassLeaf):
                out.add(node.cls)
        return tuple(sorted(out))

    def token_parameters(self, sb_id: str) -> tuple[str, ...]:
        """The EB parameter types (labels) of SB ``sb_id`` whose value is the ``toward_destination``
        token (resolved per SA by the behavior map; :mod:`kgcop.runtime.navigation` may refine it per
        tick)."""
        plan = self._plan(sb_id)
        return tuple(t for t, v in zip(plan.eb_parameter_type, plan.eb_parameter_value)
                     if isinstance(v, Token) and v.name == TOWARD_DESTINATION)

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
        self.store.update(sa_id, check_geometry(geometry, sa_id))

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
        sa = spatial.SA(sa_id, self._closure(cls), check_geometry(geometry, sa_id), True, dict(annotations or {}))
        self.store.add(sa)
        # A static leaf that now gets a moving member can no longer be cached: regenerate once.
        if (self._static_leaf_classes & sa.classes) or sa_id in self._static_leaf_ids:
            self._full_dirty = True

    def remove_displaceable(self, sa_id: str) -> None:
        """Remove a displaceable SA (a human that left, laser points that are gone)."""
        sa = self._sa(sa_id)
        if not sa.displaceable:
            raise InvalidInput(f"SA {sa_id} is not displaceable", node=sa_id,
                               fix="remove non-displaceable SAs with remove_sa")
        self.store.remove(sa_id)
        if sa_id == self.robot_id:
            self.robot_id = None

    def update_sa(self, sa_id: str, geometry: BaseGeometry | str | None = None,
                  annotations: Mapping[str, Any] | None = None) -> None:
        """Change an SA's geometry (shapely or WKT, m) and/or annotations (merged).

        For a non-displaceable SA the behavior map regenerates by itself; for a displaceable one this is
        the same as :meth:`update_displaceable`.
        """
        sa = self._sa(sa_id)
        geom = None
        if geometry is not None:
            geom = parse_wkt(geometry, sa_id) if isinstance(geometry, str) else check_geometry(geometry, sa_id)
        if sa.displaceable:
            if annotations:
                sa.annotations.update(annotations)
            if geom is not None:
                self.store.update(sa_id, geom)
            else:
                self.store.touch(sa_id)
        else:
            self.store.replace(sa_id, geometry=geom, annotations=dict(annotations or {}))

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
            displaceable = self._vocab.displaceable(classes)
        if displaceable:
            self.add_displaceable(sa_id, cls, geometry if not isinstance(geometry, str) else
                                  parse_wkt(geometry, sa_id), annotations)
            return
        geom = parse_wkt(geometry, sa_id) if isinstance(geometry, str) else check_geometry(geometry, sa_id)
        self.store.add(spatial.SA(sa_id, classes, geom, False, dict(annotations or {})))

    def remove_sa(self, sa_id: str) -> None:
        """Remove any SA; removing a non-displaceable one regenerates the map."""
        self._sa(sa_id)
        self.store.remove(sa_id)
        if sa_id == self.robot_id:
            self.robot_id = None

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

    def _sa(self, sa_id: str) -> spatial.SA:
        try:
            return self.store.get(sa_id)
        except KeyError:
            raise InvalidInput(f"no SA with id {sa_id!r} in the map", node=sa_id,
                               fix="use the id of a map feature (e.g. L1, G2) or of an SA added at runtime") from None

    # -- injected BAs (§5.2.2) ----------------------------------------------------------------------------
    def inject(self, ba: Mapping[str, Any], lifetime: float | None = None, now: float | None = None, *,
               frame: Sequence[float] | None = None) -> str:
        """Add a BA given in the paper's data structure (``BA_1`` / ``BA_2`` of §5.2.2); return its id.

        Keys: ``EB_type`` (an EB type of the knowledge: ``stop``, ``drive``, ``avoid``, ``no_enter``, or one
        the application defines), ``EB_parameter_type`` (labels; default: the EB's list),
        ``EB_parameter_value`` (numbers in SI or strings with units such as ``"0.2 m/s"``),
        ``intention_type`` (an intention of the knowledge), ``coordinates_x``/``coordinates_y`` (m, one
        simple ring), ``remove_at_every_loop`` (default false: true means it is dropped at the next tick),
        optional ``id``. ``frame`` = (x, y, θ) says the coordinates and direction vectors are given in that
        frame (x forward, y left; e.g. the robot's pose), else they are in the map frame. ``lifetime`` (s)
        makes it disappear at the first tick with ``now >= now_at_injection + lifetime``; ``now`` defaults to
        ``time.monotonic()`` — use the same clock as for :meth:`tick`.

        Raises InvalidInput, leaving the map unchanged, for an unknown EB_type or intention, NaN or
        non-numeric coordinates, fewer than 3 vertices, a self-intersecting ring or bad parameter values.
        """
        area = self.check_injection(ba, lifetime=lifetime, now=now, frame=frame)
        if area.id is None or area.id in self._injected:  # generated id
            self._injected_counter += 1
            area.id = f"injected/{self._injected_counter}"
        self._injected[area.id] = area
        return area.id

    def check_injection(self, ba: Mapping[str, Any], lifetime: float | None = None, now: float | None = None, *,
                        frame: Sequence[float] | None = None, where: str = "injected BA",
                        resolve: bool = True) -> BehaviorArea:
        """The :class:`BehaviorArea` that :meth:`inject` would add (its id None when it would get one), without
        adding it; raises InvalidInput like :meth:`inject`, whose ``field`` attribute is the path of the
        offending key inside ``ba`` (e.g. ``("EB_parameter_value", 0)``). A scenario loader uses it to refuse
        a bad BA before the run starts, naming the key in its own file; with ``resolve=False`` a
        ``toward_destination`` token is left unresolved (the destination at injection time decides it)."""
        if not isinstance(ba, Mapping):
            raise InvalidInput(f"{where} must be a mapping in the paper's BA structure, got {type(ba).__name__}")
        node = str(ba.get("id", where))[:200]

        def fail(field: tuple[Any, ...], message: str, fix: str = "") -> InvalidInput:
            exc = InvalidInput(f"{where}: {message}" if where else message, node=node, fix=fix)
            exc.field = field  # type: ignore[attr-defined]
            return exc

        ebs = self._vocab.elementary_behaviors
        eb_type = ba.get("EB_type")
        if not isinstance(eb_type, str) or eb_type not in ebs:
            raise fail(("EB_type",), f"EB_type {_shown(eb_type)} is unknown{_did_you_mean(eb_type, ebs)}",
                       f"use one of {', '.join(sorted(ebs))}")
        intentions = self._vocab.intentions
        intention = ba.get("intention_type")
        if not isinstance(intention, str) or (intentions and intention not in intentions):
            raise fail(("intention_type",), f"intention_type {_shown(intention)} is unknown"
                       f"{_did_you_mean(intention, intentions)}", f"use one of {', '.join(sorted(intentions))}")
        labels = ba.get("EB_parameter_type", ebs.get(eb_type, ()))
        values = ba.get("EB_parameter_value", ())
        if isinstance(labels, str) or not isinstance(labels, Sequence):
            raise fail(("EB_parameter_type",), "EB_parameter_type must be a list of parameter labels")
        if isinstance(values, str) or not isinstance(values, Sequence):
            raise fail(("EB_parameter_value",), "EB_parameter_value must be a list of values")
        allowed = ebs.get(eb_type, ())
        for j, label in enumerate(labels):
            if label not in allowed:
                known = self._vocab.parameter_type(label) if isinstance(label, str) else None
                hint = "" if known is not None else _did_you_mean(label, allowed)
                raise fail(("EB_parameter_type", j), f"EB {eb_type} has no parameter {_shown(label)}{hint}",
                           f"{eb_type} takes " + (", ".join(f"'{a}'" for a in allowed) or "no parameters"))
        if len(labels) != len(values):
            raise fail(("EB_parameter_value",), f"{len(values)} value(s) for {len(labels)} parameter type(s)",
                       "give one value per entry of EB_parameter_type, in the same order")
        xs, ys = ba.get("coordinates_x"), ba.get("coordinates_y")
        to_map = _frame_transform(frame, where)
        try:
            polygon = ring_polygon(xs, ys, where)
        except InvalidInput as exc:
            exc.field = ("coordinates_x",)  # type: ignore[attr-defined]
            raise
        if to_map is not None:
            polygon = Polygon([to_map(x, y) for x, y in polygon.exterior.coords[:-1]])
        converted: list[Any] = []
        for j, (label, value) in enumerate(zip(labels, values)):
            p = self._vocab.parameter_type(label)
            assert p is not None  # every label of an EB is a parameter type of the vocabulary
            members = list(value) if isinstance(value, (list, tuple)) else None
            if p.kind == "vector2" and to_map is not None and members is not None and len(members) == 2 and \
                    all(isinstance(m, (int, float)) and not isinstance(m, bool) for m in members):
                c, s = math.cos(frame[2]), math.sin(frame[2])  # type: ignore[index]
                members = [c * members[0] - s * members[1], s * members[0] + c * members[1]]
            try:
                v = convert_value(value, members, p, repr(label), node)
            except InvalidInput as exc:
                raise fail(("EB_parameter_value", j), exc.problem.message, exc.problem.fix) from None
            if isinstance(v, Token) and resolve:
                if v.name in LANE_TOKENS:
                    lane_id, d = self._lane_direction_of(polygon)
                    if d is None:
                        raise fail(("EB_parameter_value", j), f"{v.name!r}: " + _lane_problem(lane_id),
                                   _LANE_FIX)
                    v = d if v.name != AGAINST_LANE_DIRECTION else (0.0 - d[0], 0.0 - d[1])
                else:
                    d = self._toward_destination_of(polygon, {})
                    if d is None:
                        raise fail(("EB_parameter_value", j), f"{TOWARD_DESTINATION!r} needs a destination",
                                   "set a destination first or give the direction as two numbers")
                    v = d
            converted.append(v)
        remove = ba.get("remove_at_every_loop", False)
        if not isinstance(remove, bool):
            raise fail(("remove_at_every_loop",), "remove_at_every_loop must be true or false")
        if lifetime is not None and not (isinstance(lifetime, (int, float)) and math.isfinite(lifetime)
                                         and lifetime > 0):
            raise fail(("duration",), f"lifetime {lifetime!r} must be a positive number of seconds")
        ba_id = ba.get("id")
        if ba_id is not None and (not isinstance(ba_id, str) or ba_id in self._injected):
            raise fail(("id",), f"id {_shown(ba_id)} is not a new string id")
        now = time.monotonic() if now is None else float(now)
        area = new_ba(
            "pending", polygon, EB_type=eb_type, EB_parameter_type=tuple(labels),
            EB_parameter_value=tuple(converted), intention_type=intention, remove_at_every_loop=remove,
            semantic_behavior=None, source_sas=(), expires_at=None if lifetime is None else now + lifetime)
        area.id = ba_id  # type: ignore[assignment]
        return area

    def remove_injected(self, ba_id: str) -> None:
        """Remove injected BA ``ba_id``."""
        if self._injected.pop(ba_id, None) is None:
            raise InvalidInput(f"no injected BA with id {ba_id!r}", node=ba_id,
                               fix=f"injected BAs: {', '.join(self._injected) or 'none'}")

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
        self.update(now)
        return self.bas

    def update(self, now: float | None = None) -> None:
        """:meth:`tick` without building the list of all BAs: for a caller that reads the BAs near the
        robot (:meth:`bas_near`), as the control loop does, so that a tick's cost does not grow with the map
        (the list of 118,000 BAs of a 100,000-SA map takes 3 ms to build)."""
        now = time.monotonic() if now is None else float(now)
        self.stats["ticks"] += 1
        self.stats["last_tick_reevaluated_sbs"] = 0
        gone = [k for k, b in self._injected.items()
                if b.remove_at_every_loop or (b.expires_at is not None and now >= b.expires_at)]
        for k in gone:
            del self._injected[k]
        if self._direction_passed():
            self._full_dirty = True
        self._ensure_current()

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
    def injected_bas(self) -> list[BehaviorArea]:
        """The injected BAs the map holds now (the end of :attr:`bas`), in the order they were injected."""
        return list(self._injected.values())

    @property
    def injected_ids(self) -> frozenset[str]:
        """The ids of the injected BAs the map holds now (expired ones are dropped at :meth:`tick`)."""
        return frozenset(self._injected)

    @property
    def bas(self) -> list[BehaviorArea]:
        """All current BAs: per SB in id order, then the injected ones. Brought up to date first."""
        self._ensure_current()
        # built afresh on every read: one copy of the references, as returning a copy of a cached list
        # would be, and no second one on a tick whose continuous BAs changed (100,000 SAs: 118,000 BAs)
        out: list[BehaviorArea] = []
        for sid in sorted(self._plans):
            out.extend(self._static_bas.get(sid, ()))
            out.extend(self._continuous_bas.get(sid, ()))
        out.extend(self._injected.values())
        return out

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
        with paused_gc():
            self._regenerate_all()

    def _regenerate_all(self) -> None:
        self._node_static.clear()
        self._static_values.clear()
        self._direction_cache.clear()
        self._lane_cache.clear()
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
            self._mark_static(self._plans[sid].tree)
        if self.evaluator is not None:
            self.evaluator.begin(self)
        self._regenerating = True
        try:
            for sid in sorted(self._plans):
                plan = self._plans[sid]
                if plan.continuous:
                    self._continuous_inputs[sid] = self._inputs_version(plan)
                (continuous if plan.continuous else static)[sid] = self._evaluate(plan)
        finally:
            self._regenerating = False
        self._static_bas, self._continuous_bas = static, continuous
        self._static_index = None
        self._generated = True
        self._full_dirty = False
        self._seen_static = self.store.static_version
        self._seen_dynamic = self.store.dynamic_version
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
        self.stats["continuous_evaluations"] += n
        self.stats["last_tick_reevaluated_sbs"] = n

    def _inputs_version(self, plan: Plan) -> tuple[Any, ...]:
        """Change counters of everything displaceable that ``plan``'s result depends on."""
        store = self.store
        out: list[Any] = []
        for leaf in leaves(plan.tree):
            if isinstance(leaf, ClassLeaf):
                out.append(store.class_version(leaf.cls))
            elif leaf.sa_id in store:
                out.append(tuple(store.class_version(c) for c in sorted(store.get(leaf.sa_id).classes)))
            else:
                out.append(None)
        if spatial.TSQS[plan.tsq].needs_robot:
            out += [self.robot_id, store.class_version(_KG + "Robot")]
        return tuple(out)

    # geometry evaluation -----------------------------------------------------------------------------------
    def _mark_static(self, node: Node) -> bool:
        """Whether ``node``'s value depends on no displaceable SA (cached until the next regeneration)."""
        key = id(node)
        if key in self._node_static:
            return self._node_static[key]
        if isinstance(node, ClassLeaf):
            result = not self._vocab.class_displaceable.get(node.cls, False) and \
                not self.store.displaceable_by_class(node.cls)
            if result:
                self._static_leaf_classes.add(node.cls)
        elif isinstance(node, SALeaf):
            result = node.sa_id not in self.store or not self.store.get(node.sa_id).displaceable
            if result:
                self._static_leaf_ids.add(node.sa_id)
        else:
            a, b = self._mark_static(node.first), self._mark_static(node.second)
            result = a and b
        self._node_static[key] = result
        return result

    def _eval(self, node: Node) -> spatial.SASet:
        if isinstance(node, ClassLeaf):
            return self.store.by_class(node.cls)
        if isinstance(node, SALeaf):
            return spatial.SASet([self.store.get(node.sa_id)]) if node.sa_id in self.store else spatial.SASet()
        key = id(node)
        hit = self._static_values.get(key)
        if hit is not None:
            return hit
        value = None
        if self.evaluator is not None and self._regenerating and self._node_static.get(key, False):
            value = self.evaluator.filter(node, self)
        if value is None:
            value = spatial.FSQS[node.fsq](self._eval(node.first), self._eval(node.second))
        if self._node_static.get(key, False):
            self._static_values[key] = value
        return value

    def _robot_xy(self) -> tuple[float, float] | None:
        if self.robot_id is None or self.robot_id not in self.store:
            return None
        c = self.store.get(self.robot_id).geometry.centroid
        return (c.x, c.y)

    def _evaluate(self, plan: Plan) -> list[BehaviorArea]:
        """Lines 14-36 of Algorithm 2 for one SB: its BAs from the current semantic map."""
        sas = self._eval(plan.tree)
        if not sas:
            return []
        areas = None   # the TSQ evaluated elsewhere (PostGIS) at a full regeneration, if the evaluator does
        if self.evaluator is not None and self._regenerating and self._node_static.get(id(plan.tree), False):
            areas = self.evaluator.transform(plan, sas, self)
        pre: list[Any] = []   # tokens already resolved per SA by the array path (not resolved, and warned, twice)
        if areas is None and len(sas) >= _BATCH and not spatial.TSQS[plan.tsq].needs_robot:
            if plan.has_tokens:
                batch, pre = self._evaluate_token_batch(plan, sas)
            else:
                batch = self._evaluate_batch(plan, sas)
            if batch is not None:
                return batch
        toward = self._robot_xy() if spatial.TSQS[plan.tsq].needs_robot else None
        out: list[BehaviorArea] = []
        for i, sa in enumerate(sas):
            tparams, ebvalues = plan.tsq_parameters, plan.eb_parameter_value
            if plan.has_tokens:
                resolved = pre[i] if i < len(pre) else self._resolve_tokens(plan, sa)
                if resolved is None:
                    continue
                tparams, ebvalues = resolved
            try:
                polys = areas[i] if areas is not None and areas[i] is not None else \
                    spatial.apply_tsq(plan.tsq, sa.geometry, tparams, toward)
            except (shapely.errors.GEOSException, ValueError, FloatingPointError, OverflowError) as exc:
                raise InvalidInput(f"SB {plan.sb}: its transformation of SA {sa.id} failed ({exc})", node=plan.sb,
                                   fix="check the SB's transformation parameters and the SA's geometry "
                                       "(kgcop validate names the value)") from None
            for k, poly in enumerate(polys):
                out.append(new_ba(
                    f"{plan.sb}/{sa.id}/{k}", poly, EB_type=plan.eb_type,
                    EB_parameter_type=plan.eb_parameter_type, EB_parameter_value=ebvalues,
                    intention_type=plan.intention, remove_at_every_loop=plan.continuous,
                    semantic_behavior=plan.sb, source_sas=(sa.id,)))
        return out

    def _evaluate_token_batch(self, plan: Plan, sas: spatial.SASet
                              ) -> tuple[list[BehaviorArea] | None, list[Any]]:
        """:meth:`_evaluate` for an SB whose parameters hold tokens (``against_lane_direction``, ...), on many
        SAs at once: the tokens resolved per SA (the lanes of all SAs looked up in one STRtree query), the SAs
        grouped by the values they resolve to (a warehouse's lanes have a handful of directions) and each
        group evaluated in array operations. The same BAs, in the same order, as one SA at a time; None when
        the one-by-one path must run (values that cannot be grouped, a group the array path declines), with
        the resolutions made so far (per SA, None: not resolvable), which that path then uses."""
        self._prefill_lanes(sas)
        groups: dict[tuple[Any, Any], list[int]] = {}
        resolved_of: list[tuple[tuple[Any, ...], tuple[Any, ...]] | None] = []
        try:
            for i, sa in enumerate(sas):
                resolved = self._resolve_tokens(plan, sa)     # warns for an SA it cannot resolve: no BA
                resolved_of.append(resolved)
                if resolved is not None:
                    groups.setdefault(resolved, []).append(i)
        except TypeError:   # unhashable values: no grouping
            return None, resolved_of
        if len(groups) == 1 and len(next(iter(groups.values()))) == len(sas):
            ((tparams, ebvalues),) = groups
            return self._evaluate_batch(plan, sas, tparams, ebvalues), resolved_of
        rows: list[tuple[int, int, BehaviorArea]] = []
        items = list(sas)
        for (tparams, ebvalues), idx in groups.items():
            part = self._evaluate_batch(plan, spatial.SASet(items[i] for i in idx), tparams, ebvalues)
            if part is None:
                return None, resolved_of
            rank = {items[i].id: i for i in idx}
            rows.extend((rank[ba.source_sas[0]], k, ba) for k, ba in enumerate(part))
        rows.sort(key=lambda r: (r[0], r[1]))    # SA order; within an SA the pieces keep their order
        return [ba for _, _, ba in rows], resolved_of

    def _prefill_lanes(self, sas: spatial.SASet) -> None:
        """The lane (and its direction) of every non-displaceable SA of ``sas`` not yet cached, in one STRtree
        query: an SA on exactly one lane gets that lane, as :func:`~kgcop.runtime.spatial.lane_of` would give
        it; SAs on several lanes or none are left to :meth:`_lane_of_sa`. Skipped while a lane moves."""
        lane_cls = _KG + "Lane"
        if self.store.displaceable_by_class(lane_cls):
            return
        todo = [sa for sa in sas if not sa.displaceable and sa.id not in self._lane_cache]
        lanes = self.store.static_by_class(lane_cls)
        if len(todo) < _BATCH or not lanes:
            return
        tree = shapely.STRtree(lanes.geoms)
        which, lane_index = tree.query(np.array([sa.geometry for sa in todo], dtype=object), predicate="intersects")
        counts = np.bincount(which, minlength=len(todo))
        first = np.full(len(todo), -1, dtype=np.int64)
        first[which[::-1]] = lane_index[::-1]         # some lane of each SA (the only one where counts == 1)
        for k in np.flatnonzero(counts == 1).tolist():
            self._lane_cache[todo[k].id] = self._lane_direction(lanes[int(first[k])])

    def _evaluate_batch(self, plan: Plan, sas: spatial.SASet, tparams: tuple[Any, ...] | None = None,
                        ebvalues: tuple[Any, ...] | None = None) -> list[BehaviorArea] | None:
        """:meth:`_evaluate` for an SB whose TSQ needs no robot, on many SAs at once, with the TSQ parameters
        ``tparams`` and EB values ``ebvalues`` (default the plan's; tokens resolved by the caller): the TSQ
        and the decomposition into simple polygons in array operations
        (:func:`kgcop.runtime.spatial.apply_tsq_many`), the rings of all BAs read and checked in one go. The
        same BAs (ids, order, coordinates) as one SA at a time; None when something needs the one-by-one path
        to report it (a GEOS error, a non-finite vertex)."""
        tparams = plan.tsq_parameters if tparams is None else tparams
        ebvalues = plan.eb_parameter_value if ebvalues is None else ebvalues
        checked: list[bool] = []
        try:
            pieces, owner = spatial.apply_tsq_many(plan.tsq, sas.geoms, tparams, checked=checked)
        except (shapely.errors.GEOSException, ValueError, FloatingPointError, OverflowError):
            return None
        if not pieces:
            return []
        rest = [j for j, ok in enumerate(checked) if not ok]
        if rest:   # pieces of the one-by-one decomposition: check their rings here
            xy, index = shapely.get_coordinates(np.asarray([pieces[j] for j in rest], dtype=object),
                                                return_index=True)   # no holes: the exterior rings
            if not np.isfinite(xy).all() or (np.bincount(index, minlength=len(rest)) < 4).any():
                return None   # let the one-by-one path say what is wrong
        own = np.asarray(owner)
        first = np.r_[True, own[1:] != own[:-1]]
        ids_of = sas.ids
        sids = [ids_of[o] for o in owner]
        prefix = plan.sb + "/"
        if first.all():   # one piece per SA, the usual case
            ids = [f"{prefix}{sid}/0" for sid in sids]
        else:
            run_start = np.maximum.accumulate(np.where(first, np.arange(len(own)), 0))
            ks = (np.arange(len(own)) - run_start).tolist()
            ids = [f"{prefix}{sid}/{k}" for sid, k in zip(sids, ks)]
        fields = {"EB_type": plan.eb_type, "EB_parameter_type": plan.eb_parameter_type,
                  "EB_parameter_value": ebvalues, "intention_type": plan.intention,
                  "remove_at_every_loop": plan.continuous, "semantic_behavior": plan.sb}
        return BehaviorArea.many_checked(fields, ids, pieces, list(zip(sids)))

    def _resolve_tokens(self, plan: Plan, sa: spatial.SA) -> tuple[tuple[Any, ...], tuple[Any, ...]] | None:
        """``plan``'s TSQ and EB parameters with every :class:`Token` resolved for SA ``sa``, or None (and a
        :class:`BehaviorMapWarning`) when one cannot be resolved: then ``sa`` gets no BA from ``plan``."""
        values: dict[str, tuple[float, float]] = {}
        for v in (*plan.tsq_parameters, *plan.eb_parameter_value):
            if not isinstance(v, Token) or v.name in values:
                continue
            d = self._resolve_token(v.name, sa)
            if d is None:
                if v.name in LANE_TOKENS:
                    lane_id = self._lane_of_sa(sa)[0]
                    warnings.warn(f"SB {plan.sb}: {v.name!r} on {sa.id} cannot be resolved: "
                                  f"{_lane_problem(lane_id)}; no BA for {sa.id}", BehaviorMapWarning, stacklevel=4)
                else:
                    warnings.warn(f"SB {plan.sb}: {TOWARD_DESTINATION!r} on {sa.id} cannot be resolved (no "
                                  "destination and no lane direction); no BA", BehaviorMapWarning, stacklevel=4)
                return None
            values[v.name] = d
        sub = (lambda vals: tuple(values[v.name] if isinstance(v, Token) else v for v in vals))
        return sub(plan.tsq_parameters), sub(plan.eb_parameter_value)

    def _resolve_token(self, name: str, sa: spatial.SA) -> tuple[float, float] | None:
        """The unit direction token ``name`` stands for on SA ``sa`` (None: it cannot be resolved)."""
        if name in LANE_TOKENS:
            lane_id, d = self._lane_of_sa(sa)
            if d is None and lane_id is not None and lane_id in self.store:
                # a two-way lane (no direction): the way a robot drives it toward the destination, as
                # toward_destination resolves it for that lane (None without a destination)
                d = self._resolve_token(TOWARD_DESTINATION, self.store.get(lane_id))
            if d is None:
                return None
            return (0.0 - d[0], 0.0 - d[1]) if name == AGAINST_LANE_DIRECTION else d
        if sa.displaceable:
            return self._toward_destination_of(sa.geometry, sa.annotations)
        if sa.id not in self._direction_cache:
            self._direction_cache[sa.id] = self._toward_destination_of(sa.geometry, sa.annotations, sa.id)
        return self._direction_cache[sa.id]

    def _lane_of_sa(self, sa: spatial.SA) -> tuple[str | None, tuple[float, float] | None]:
        """:meth:`_lane_direction_of` for SA ``sa``, cached per regeneration for a non-displaceable SA."""
        if sa.displaceable:
            return self._lane_direction_of(sa.geometry)
        hit = self._lane_cache.get(sa.id)
        if hit is None:
            hit = self._lane_cache[sa.id] = self._lane_direction_of(sa.geometry)
        return hit

    def _lane_direction_of(self, geometry: BaseGeometry) -> tuple[str | None, tuple[float, float] | None]:
        """The lane ``geometry`` overlaps most (:func:`kgcop.runtime.spatial.lane_of`; an SA of class
        ``kg:Lane``, subclasses included; a lane's own geometry overlaps itself most) and its driving
        direction as a unit vector: ``(lane id, direction)``; ``(None, None)`` on no lane, ``(lane id,
        None)`` when that lane has no ``direction``. The lane-relative tokens of AreaInDirection are
        resolved from it."""
        lane = spatial.lane_of(geometry, self.store.query(geometry, "intersects", cls=_KG + "Lane"))
        if lane is None:
            return None, None
        return self._lane_direction(lane)

    @staticmethod
    def _lane_direction(lane: spatial.SA) -> tuple[str | None, tuple[float, float] | None]:
        """``(lane id, its direction as a unit vector or None)``."""
        d = lane.annotations.get("direction")
        if d is None:
            return lane.id, None
        try:
            u = spatial.unit_vector(d)
        except (ValueError, TypeError):
            return lane.id, None
        return lane.id, (u[0] + 0.0, u[1] + 0.0)

    def lane_token_problems(self) -> list[tuple[str, str, str, str]]:
        """Where the lane-relative direction tokens of the SBs cannot be resolved on the map as it is now:
        one ``(SB id, SA id, message, fix)`` per SA that an SB's filter selects and whose AreaInDirection
        says ``against_lane_direction`` or ``along_lane_direction``, but that lies on no lane (on a lane
        without ``direction`` the token follows the way to the destination at run time). Such an SA gets
        no BA from that SB (and a
        :class:`BehaviorMapWarning` when the map is generated). ``kgcop validate`` reports these as
        warnings; filters that need the robot or a destination select what they select without them."""
        self._ensure_current()
        out: list[tuple[str, str, str, str]] = []
        for sid in sorted(self._plans):
            plan = self._plans[sid]
            names = sorted({v.name for v in (*plan.tsq_parameters, *plan.eb_parameter_value)
                            if isinstance(v, Token) and v.name in LANE_TOKENS})
            if not names:
                continue
            for sa in self._eval(plan.tree):
                lane_id = self._lane_of_sa(sa)[0]
                if lane_id is None:
                    message = (f"{names[0]!r} on {sa.id} cannot be resolved: {_lane_problem(lane_id)}, so {sid} "
                               f"gives {sa.id} no behavior area")
                    out.append((sid, sa.id, message, _LANE_FIX))
        return out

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


# ---------------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------------

_LANE_FIX = ("give the lane a driving direction (\"direction\": [1, 0] in the GeoJSON map), put the SA on a lane, "
             "or write the direction as two numbers in the map frame")


def _lane_problem(lane_id: str | None) -> str:
    """Why a lane-relative direction cannot be resolved: the SA lies on no lane, or its lane has no direction."""
    if lane_id is None:
        return "it lies on no lane (kg:Lane)"
    return f"lane {lane_id}, the lane it overlaps most, has no direction and there is no destination to drive it toward"


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1]


def bas_to_geojson(bas: Iterable[BehaviorArea]) -> dict[str, Any]:
    """A GeoJSON FeatureCollection with one Feature per BA: the BA polygon (closed ring, m, map frame) and
    its fields as properties (the paper's BA fields, ``semantic_behavior``, ``source_sas``, ``id``)."""
    bas = list(bas)
    features = []
    with paused_gc():   # millions of small lists for a large map
        read_rings(bas)
        for ba in bas:
            xs, ys = ba.coordinates_x, ba.coordinates_y
            ring = list(map(list, zip(xs, ys)))
            ring.append([xs[0], ys[0]])
            features.append({"type": "Feature", "id": ba.id,
                             "geometry": {"type": "Polygon", "coordinates": [ring]},
                             "properties": ba.to_dict()})
    return {"type": "FeatureCollection", "features": features}


def _shown(value: Any) -> str:
    """``repr(value)``, cut to 80 characters (values in messages come from untrusted input)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _did_you_mean(value: Any, options: Iterable[str]) -> str:
    import difflib
    if not isinstance(value, str):
        return ""
    near = difflib.get_close_matches(value[:200], list(options), n=1, cutoff=0.6)
    return f"; did you mean '{near[0]}'?" if near else ""


def _frame_transform(frame: Sequence[float] | None, where: str) -> Any:
    """The map-frame transform of a pose ``frame`` = (x, y, θ) (x forward, y left), or None."""
    if frame is None:
        return None
    try:
        fx, fy, fth = (float(v) for v in frame)
    except (TypeError, ValueError):
        raise InvalidInput(f"{where}: frame {frame!r} is not (x, y, theta)", node=where) from None
    if not all(math.isfinite(v) for v in (fx, fy, fth)):
        raise InvalidInput(f"{where}: frame {frame!r} is not finite", node=where)
    c, s = math.cos(fth), math.sin(fth)
    return lambda x, y: (fx + c * x - s * y, fy + s * x + c * y)


def _copy_sa(sa: spatial.SA) -> spatial.SA:
    """A map SA the behavior map may change (annotations are a fresh dict)."""
    return spatial.SA(sa.id, sa.classes, sa.geometry, sa.displaceable, dict(sa.annotations))
