"""Semantic consistency checks that need no solver (``kgcop analyze``, the ``findings`` of ``analysis.json``).

Each check reads the compiled knowledge, the behavior maps the sampled poses produced (one per signature,
see :mod:`kgcop.analysis.composability`) and the drivable region, and returns findings
``{"severity": "warning" | "info", "check": ..., "message": ..., "fix": ...}``:

* **SBs that never yield a BA** on this map, and why: the first empty part of their filter
  ("Intersects(Pillar, Lane) is empty: no Pillar intersects a Lane"), a class the map has no SA of, or no
  sampled robot pose that satisfies the filter. SBs on SAs that perception adds at run time (humans,
  unclassified laser points) are reported as ``info``;
* **stop areas that no drive area reaches** (the robot can never drive into them), and stop areas too
  narrow for the footprint (``Contains(BA_stop, SA_robot)`` never holds: they never stop the robot);
* **goals no lane reaches** (a goal outside the drivable region; no drive area of any sampled pose
  overlaps the analysed goal);
* **drive areas whose directions oppose each other where they overlap** (in one behavior map);
* **avoid areas that span a lane's whole width** (every route along the lane crosses them at their speed
  limit) and **no-enter areas that cut a lane** (the footprint cannot pass);
* **speed limits that make an area a trap** (a translational limit of ~0: a robot inside cannot leave;
  a rotational limit of ~0: it cannot turn).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from kgcop.runtime import spatial
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.compiled import KG, ClassLeaf, FilterNode, Knowledge, Node, SALeaf, leaves

__all__ = ["check_consistency"]

#: a translational speed limit at or below this (m/s) makes its area a trap
TRAP_SPEED = 0.01
#: a rotational speed limit at or below this (rad/s) leaves the robot unable to turn
TRAP_OMEGA = 1e-3
#: opposing directions: cosine below this (about 120 degrees apart)
OPPOSED_COS = -0.5
#: overlaps smaller than this (m²) are ignored
MIN_OVERLAP = 0.01
#: SA classes that perception adds at run time
RUNTIME_CLASSES = (KG + "Human", KG + "UnclassifiedLaserpoint")


def _local(iri: str) -> str:
    return iri.rsplit("#", 1)[-1].rsplit("/", 1)[-1]


def _expr(node: Node) -> str:
    if isinstance(node, FilterNode):
        return f"{node.fsq}({_expr(node.first)}, {_expr(node.second)})"
    if isinstance(node, ClassLeaf):
        return _local(node.cls)
    return node.sa_id


def _xy(g: BaseGeometry) -> str:
    p = g.representative_point()
    return f"({p.x:.2f}, {p.y:.2f})"


def _why_empty(plan: Any, knowledge: Knowledge, analysis_goal: str | None = None) -> tuple[str, str]:
    """(severity, reason) for an SB that yielded no BA at any sampled pose."""
    static = [sa for sa in knowledge.sas if not sa.displaceable]
    robot = KG + "Robot"
    vocab = knowledge.vocabulary
    lv = list(leaves(plan.tree))
    runtime = [x for x in lv if isinstance(x, ClassLeaf) and any(c in vocab.closure(x.cls) for c in RUNTIME_CLASSES)
               and not any(x.cls in sa.classes for sa in knowledge.sas)]
    if runtime:
        return "info", (f"it applies to {', '.join(sorted({_local(x.cls) for x in runtime}))} SAs, which the map has "
                        "none of: perception adds them at run time")
    missing: list[str] = []

    def value(node: Node) -> list[Any] | None:
        if isinstance(node, ClassLeaf):
            if robot in vocab.closure(node.cls):
                return None
            out = [sa for sa in static if node.cls in sa.classes]
            if not out and node.cls == KG + "Destination" and analysis_goal is None:
                missing.append("no goal is the destination (give --goal)")
            elif not out and not any(node.cls in sa.classes for sa in knowledge.sas):
                missing.append(f"the map has no SA of class {_local(node.cls)}")
            return out
        if isinstance(node, SALeaf):
            out = [sa for sa in static if sa.id == node.sa_id]
            if not out:
                missing.append(f"the map has no SA {node.sa_id}")
            return out
        a, b = value(node.first), value(node.second)
        if a is None or b is None:
            if a == [] or b == []:
                return []
            return None
        got = list(spatial.FSQS[node.fsq](a, b))
        if not got and a and b:
            missing.append(f"{_expr(node)} is empty: no {_expr(node.first)} {_relation(node.fsq)} "
                           f"{_expr(node.second)}")
        return got

    v = value(plan.tree)
    if missing:
        return "warning", missing[0]
    if v is None:
        return "warning", (f"no sampled robot pose satisfies {_expr(plan.tree)} (the robot is never where the "
                           "filter needs it)")
    if v:
        return "warning", (f"its {plan.tsq} of {', '.join(sa.id for sa in v[:4])} gives no area "
                           "(points or lines need BufferArea)")
    return "warning", f"{_expr(plan.tree)} selects no SA"


def _relation(fsq: str) -> str:
    return {"Contains": "contains a", "ContainedIn": "lies in a", "Intersects": "intersects a"}.get(fsq, fsq)


def _pieces(g: BaseGeometry) -> list[Polygon]:
    """The connected parts of an areal geometry (holes kept: a pillar inside a lane does not cut it)."""
    if g.is_empty:
        return []
    parts = getattr(g, "geoms", [g])
    return [p for p in parts if isinstance(p, Polygon)]


def _direction(b: BehaviorArea) -> tuple[float, float] | None:
    for v in b.EB_parameter_value:
        if isinstance(v, (tuple, list)) and len(v) == 2:
            n = math.hypot(float(v[0]), float(v[1]))
            if n > 0:
                return (float(v[0]) / n, float(v[1]) / n)
    return None


def check_consistency(knowledge: Knowledge, analysis: Any, sig_bas: Mapping[Any, Sequence[BehaviorArea]],
                      drivable: BaseGeometry) -> list[dict[str, Any]]:
    """The findings of the checks listed in the module docstring."""
    spec = knowledge.control
    radius = analysis.robot.radius
    out: list[dict[str, Any]] = []
    bas: list[BehaviorArea] = analysis.bas
    # -- SBs that never yield a BA
    seen = {b.semantic_behavior for b in bas}
    for sid in sorted(knowledge.plans):
        if sid in seen:
            continue
        plan = knowledge.plans[sid]
        sev, why = _why_empty(plan, knowledge, analysis.goal)
        out.append({"severity": sev, "check": "SB never yields a BA", "sbs": [sid],
                    "message": f"{sid} yields no behavior area on this map at any sampled pose: {why}",
                    "fix": "" if sev == "info" else "check its filter and the map's SA classes "
                                                    "(kgcop behavior-map --robot X,Y,THETA shows one pose)"})
    # -- stop areas
    drive = [b for b in bas if b.EB_type in spec.drive_types]
    contains_monitor = {m.eb_type for m in spec.monitors if m.fsq == "Contains" and m.region == "SA_robot"}
    done: set[tuple[Any, ...]] = set()
    for b in bas:
        if b.EB_type not in spec.stop_types:
            continue
        key = (b.semantic_behavior, b.source_sas, b.coordinates_x, b.coordinates_y)
        if key in done:
            continue
        done.add(key)
        if not any(d.polygon.intersection(b.polygon).area > MIN_OVERLAP for d in drive):
            out.append({"severity": "warning", "check": "stop area no drive area reaches", "sbs": [b.semantic_behavior],
                        "message": f"stop area {b.id} ({b.semantic_behavior}) at {_xy(b.polygon)} overlaps no drive "
                                   "area of any sampled pose: the robot never drives into it",
                        "fix": "put it on a lane that a drive SB covers, or drop it"})
        if b.EB_type in contains_monitor and b.polygon.buffer(-radius).is_empty:
            out.append({"severity": "warning", "check": "stop area narrower than the robot", "sbs": [b.semantic_behavior],
                        "message": f"stop area {b.id} ({b.semantic_behavior}) at {_xy(b.polygon)} cannot contain the "
                                   f"footprint (radius {radius:g} m): its monitor Contains(BA_stop, SA_robot) never "
                                   "holds, so it never stops the robot",
                        "fix": f"make it at least {2 * radius:g} m wide in every direction"})
    # -- goals
    for sa in knowledge.sas:
        if KG + "Goal" not in sa.classes:
            continue
        if not drivable.intersects(sa.geometry):
            out.append({"severity": "warning", "check": "goal no lane reaches", "sas": [sa.id],
                        "message": f"goal {sa.id} at {_xy(sa.geometry)} lies on no lane or drive area",
                        "fix": "move it onto a lane"})
        elif sa.id == analysis.goal and not any(d.polygon.intersects(sa.geometry) for d in drive):
            out.append({"severity": "warning", "check": "goal no lane reaches", "sas": [sa.id],
                        "message": f"no drive area of any sampled pose reaches goal {sa.id}",
                        "fix": "check the drive SB's filter (does the lane contain the goal?)"})
    # -- opposing drive directions in one behavior map
    reported: set[tuple[Any, ...]] = set()
    for group in sig_bas.values():
        ds = [(b, _direction(b)) for b in group if b.EB_type in spec.drive_types]
        for i in range(len(ds)):
            for j in range(i + 1, len(ds)):
                (a, da), (b, db) = ds[i], ds[j]
                if da is None or db is None or da[0] * db[0] + da[1] * db[1] >= OPPOSED_COS:
                    continue
                key = tuple(sorted(((a.id, da), (b.id, db))))
                if key in reported:
                    continue
                ov = a.polygon.intersection(b.polygon)
                if ov.area <= MIN_OVERLAP:
                    continue
                reported.add(key)
                out.append({"severity": "warning", "check": "opposing drive directions",
                            "sbs": sorted({a.semantic_behavior or "injected", b.semantic_behavior or "injected"}),
                            "message": f"drive areas {a.id} (direction {da[0]:.2f}, {da[1]:.2f}) and {b.id} "
                                       f"(direction {db[0]:.2f}, {db[1]:.2f}) overlap by {ov.area:.2f} m² at "
                                       f"{_xy(ov)} and point opposite ways: AlignDirection objectives of one "
                                       "intention are summed there",
                            "fix": "give overlapping lanes compatible directions, or separate them"})
    # -- avoid areas across a lane, no-enter areas cutting a lane
    lanes = [sa for sa in knowledge.sas if KG + "Lane" in sa.classes and not sa.displaceable]
    foot = math.pi * radius ** 2
    done = set()
    for b in bas:
        avoid = b.EB_type in spec.speed_limited_types and b.EB_type not in spec.drive_types
        keep_out = b.EB_type in spec.keep_out_types
        if not (avoid or keep_out):
            continue
        key = (b.semantic_behavior, b.coordinates_x, b.coordinates_y)
        if key in done:
            continue
        done.add(key)
        area = b.polygon.buffer(radius) if keep_out else b.polygon
        for lane in lanes:
            if not lane.geometry.intersects(b.polygon):
                continue
            pieces = [p for p in _pieces(lane.geometry.difference(area)) if p.area > foot]
            if len(pieces) < 2:
                continue
            if keep_out:
                out.append({"severity": "warning", "check": "no-enter area cuts a lane", "sbs": [b.semantic_behavior],
                            "sas": [lane.id],
                            "message": f"no-enter area {b.id} ({b.semantic_behavior}) at {_xy(b.polygon)} leaves no "
                                       f"gap of {2 * radius:g} m across lane {lane.id}: the robot cannot pass along it",
                            "fix": "narrow the area or widen the lane"})
            else:
                v = b.parameter("translational speed limit")
                slows = isinstance(v, (int, float)) and v < analysis.robot.v_max
                out.append({"severity": "warning" if slows else "info", "check": "avoid area spans a lane", "sbs": [b.semantic_behavior],
                            "sas": [lane.id],
                            "message": f"avoid area {b.id} ({b.semantic_behavior}, {b.intention_type}"
                                       + (f", {v:g} m/s" if isinstance(v, (int, float)) else "")
                                       + f") at {_xy(b.polygon)} spans the whole width of lane {lane.id}: every "
                                       "route along the lane crosses it",
                            "fix": "expected for a deliberate slow zone; otherwise narrow it so the robot can pass "
                                   "beside it"})
    # -- traps
    done = set()
    for b in bas:
        key = (b.semantic_behavior, b.coordinates_x, b.coordinates_y)
        if key in done:
            continue
        done.add(key)
        v = b.parameter("translational speed limit")
        w = b.parameter("rotational speed limit")
        if isinstance(v, (int, float)) and v <= TRAP_SPEED:
            out.append({"severity": "warning", "check": "speed limit trap", "sbs": [b.semantic_behavior],
                        "message": f"{b.EB_type} area {b.id} ({b.semantic_behavior}, {b.intention_type}) at "
                                   f"{_xy(b.polygon)} limits the speed to {v:g} m/s: where its intention wins, a "
                                   "robot inside cannot leave",
                        "fix": "use a stop area for a deliberate stop; give a positive speed limit otherwise"})
        elif isinstance(w, (int, float)) and w <= TRAP_OMEGA:
            out.append({"severity": "warning", "check": "speed limit trap", "sbs": [b.semantic_behavior],
                        "message": f"{b.EB_type} area {b.id} ({b.semantic_behavior}) at {_xy(b.polygon)} limits the "
                                   f"rotational speed to {w:g} rad/s: a robot inside cannot turn",
                        "fix": "give a positive rotational speed limit"})
    return out
