"""What every export starts from: the behavior map at one robot pose and destination, and what each BA does.

A behavior map is alive (continuous SBs follow the robot and the people, injected BAs come and go);
Nav2 masks and VDA 5050 zone sets are static. An export is therefore a **snapshot**: the BAs
:func:`kgcop.assembly.build_behavior_map` gives for ``--goal`` and ``--robot``. BAs of continuous SBs
(Algorithm 1) are marked ``dynamic`` in the report: they hold for that pose only.

What a BA does is read from its EB control (:meth:`kgcop.runtime.spec.ControlSpec.control_terms`): a
``NoEnterArea`` constraint makes it a keep-out area, ``SpeedLimitTrans`` / ``SpeedLimitRot`` give its
speed limits, ``AlignDirection`` its direction, ``AvoidArea`` an area to steer away from, ``Standstill``
a stop area. A user's own EB with these functions is exported like the paper's.
"""
from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kgcop.assembly import RobotDescription, build_behavior_map, compile_sources, default_priority
from kgcop.crs import MapCRS, resolve_crs
from kgcop.errors import KgcopError
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.behavior_map import BehaviorMap
from kgcop.runtime.priority import parse_priority
from kgcop.runtime.spec import ControlSpec, Term

#: function ids whose meaning the exports know
NO_ENTER, STANDSTILL = "NoEnterArea", "Standstill"
SPEED_TRANS, SPEED_ROT = "SpeedLimitTrans", "SpeedLimitRot"
ALIGN, AVOID, MAX_SPEED = "AlignDirection", "AvoidArea", "MaximizeTranslationalSpeed"


@dataclass
class ReportEntry:
    """What became of one BA in an export: ``exported`` (e.g. ``"keepout mask"``) and ``not_exported``
    (what, why) pairs."""

    ba: BehaviorArea
    dynamic: bool
    exported: list[str] = field(default_factory=list)
    not_exported: list[tuple[str, str]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        b = self.ba
        return {"ba": b.id, "semantic_behavior": b.semantic_behavior, "EB_type": b.EB_type,
                "intention_type": b.intention_type, "source_sas": list(b.source_sas),
                "dynamic": self.dynamic, "exported": list(self.exported),
                "not_exported": [{"what": w, "why": y} for w, y in self.not_exported]}


@dataclass
class ExportReport:
    """The per-BA account of an export plus notes that concern the whole export."""

    format: str
    entries: dict[str, ReportEntry] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=list)

    def entry(self, ba: BehaviorArea, dynamic: bool) -> ReportEntry:
        return self.entries.setdefault(ba.id, ReportEntry(ba, dynamic))

    def exported(self, ba: BehaviorArea, dynamic: bool, what: str) -> None:
        self.entry(ba, dynamic).exported.append(what)

    def skipped(self, ba: BehaviorArea, dynamic: bool, what: str, why: str) -> None:
        self.entry(ba, dynamic).not_exported.append((what, why))

    def to_dict(self, snapshot: Snapshot) -> dict[str, Any]:
        return {"format": self.format, **snapshot.describe(), "files": list(self.files),
                "notes": list(self.notes), "behavior_areas": [e.to_dict() for e in self.entries.values()]}

    def lines(self, max_ids: int = 6) -> list[str]:
        """A short account for people: what was not exported, grouped by reason, then the notes."""
        groups: dict[tuple[str, str], list[str]] = {}
        for e in self.entries.values():
            for what, why in e.not_exported:
                kind = re.sub(r"\s+[-+\d.eE]+\s*\S*$", "", what.split(" (")[0])  # without its value
                groups.setdefault((kind, why), []).append(e.ba.id)
        out = []
        for (kind, why), ids in groups.items():
            shown = ", ".join(ids[:max_ids]) + (f" and {len(ids) - max_ids} more" if len(ids) > max_ids else "")
            out.append(f"not exported: {kind} of {shown}: {why}")
        out += self.notes
        return out


@dataclass
class Snapshot:
    """The behavior map of an export and the knowledge needed to read its BAs."""

    behavior_map: BehaviorMap
    bas: list[BehaviorArea]
    spec: ControlSpec
    robot: RobotDescription
    priority: tuple[str, ...]
    crs: MapCRS | None
    maps: tuple[str, ...]
    behaviors: tuple[str, ...]
    robot_pose: tuple[float, float, float] | None
    #: warnings of the behavior map (an SB that yields nothing, no destination ...)
    warnings: list[str] = field(default_factory=list)
    _terms: dict[str, tuple[list[Term], list[Term]]] = field(default_factory=dict, repr=False)

    # --- what a BA does -------------------------------------------------------------------------------
    def terms(self, ba: BehaviorArea) -> tuple[list[Term], list[Term]]:
        """The BA's objectives and constraints (its EB control instantiated with its parameters)."""
        if ba.id not in self._terms:
            self._terms[ba.id] = self.spec.control_terms([ba])
        return self._terms[ba.id]

    def functions(self, ba: BehaviorArea) -> set[str]:
        objectives, constraints = self.terms(ba)
        return {t.function_id for t in (*objectives, *constraints)}

    def term(self, ba: BehaviorArea, function_id: str) -> Term | None:
        objectives, constraints = self.terms(ba)
        return next((t for t in (*objectives, *constraints) if t.function_id == function_id), None)

    def speed_limit(self, ba: BehaviorArea, function_id: str = SPEED_TRANS) -> float | None:
        """The BA's translational (m/s) or, with ``SPEED_ROT``, rotational (rad/s) speed limit, or None."""
        t = self.term(ba, function_id)
        return None if t is None else float(t.parameter_value[0])

    def direction(self, ba: BehaviorArea) -> tuple[float, float] | None:
        """The unit direction (map frame) of the BA's AlignDirection objective, or None."""
        t = self.term(ba, ALIGN)
        if t is None:
            return None
        for v in t.parameter_value:
            if isinstance(v, (tuple, list)) and len(v) == 2:
                n = math.hypot(float(v[0]), float(v[1]))
                if n > 0:
                    return (float(v[0]) / n, float(v[1]) / n)
        return None

    def dynamic(self, ba: BehaviorArea) -> bool:
        """True when the BA holds only for this snapshot: an injected BA, or one of a continuous SB."""
        if ba.semantic_behavior is None:
            return True
        try:
            return self.behavior_map.is_continuous(ba.semantic_behavior)
        except KgcopError:
            return True

    # --- the map --------------------------------------------------------------------------------------
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the semantic map's static SAs and the BAs (m)."""
        geoms = [sa.geometry for sa in self.behavior_map.store if not sa.displaceable and not sa.geometry.is_empty]
        geoms += [b.polygon for b in self.bas]
        if not geoms:
            return (0.0, 0.0, 1.0, 1.0)
        bs = [g.bounds for g in geoms]
        return (min(b[0] for b in bs), min(b[1] for b in bs), max(b[2] for b in bs), max(b[3] for b in bs))

    def frame(self, urn: bool = False) -> str:
        """The coordinate frame of the export, for people (``urn``: with the CRS's OGC URN when it has one)."""
        if self.crs is None:
            return "the map frame of the semantic map (metres, no CRS given)"
        if urn and self.crs.name.startswith("urn:"):
            return f"{self.crs.label}, {self.crs.name}"
        return self.crs.label

    def describe(self) -> dict[str, Any]:
        """Where the export came from (for reports)."""
        return {"maps": list(self.maps), "behaviors": list(self.behaviors),
                "destination": self.behavior_map.destination,
                "robot_pose": list(self.robot_pose) if self.robot_pose else None,
                "robot": {"radius": self.robot.radius, "v_max": self.robot.v_max},
                "priority": list(self.priority),
                "crs": None if self.crs is None else self.crs.name,
                "frame": self.frame(), "warnings": list(self.warnings)}


def take_snapshot(maps: Sequence[str | Path], behaviors: Sequence[str | Path], *, goal: str | None = None,
                  robot_pose: tuple[float, float, float] | None = None, robot: RobotDescription | None = None,
                  priority: str | Sequence[str] | None = None, crs: str | None = None,
                  origin: tuple[float, float] | None = None) -> Snapshot:
    """Build the behavior map of ``maps`` + ``behaviors`` with ``goal`` the destination and the robot at
    ``robot_pose`` (x, y, θ; m, rad; None: no robot SA), for ``robot`` (its radius is the footprint).
    ``priority``: intentions highest first (default: the knowledge's). ``crs``: the projected CRS the
    maps are in (checked against the maps' own ``crs`` members, see :func:`kgcop.crs.resolve_crs`).
    ``origin`` = (lat, lon): the local origin for GeoJSON maps in geographic coordinates (the outputs are
    then in the local frame around it, and name that frame as their CRS). Errors name the file that holds
    the offending node."""
    robot = robot or RobotDescription()
    files = [str(m) for m in maps] + [str(b) for b in behaviors]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            knowledge = compile_sources(files, origin=origin)
            bm = build_behavior_map(knowledge, robot_radius=robot.radius, goal=goal)
            if robot_pose is not None:
                bm.set_robot_pose(*robot_pose)
            bas = list(bm.bas)
            order = default_priority(knowledge) if priority is None else \
                parse_priority(priority, knowledge.intentions, where="--priority", example=knowledge.priority)
        except KgcopError as exc:
            raise exc.locate(files) from None
    notes = list(dict.fromkeys(str(w.message) for w in caught))
    if bm.destination is None:
        notes.append("no Goal is the destination, so SBs on kg:Destination yield no BA (use --goal ID)")
    if bm.robot_id is None:
        notes.append("the map has no robot, so SBs that filter on kg:Robot yield no BA (use --robot X,Y,THETA)")
    snap = Snapshot(behavior_map=bm, bas=bas, spec=knowledge.control, robot=robot, priority=tuple(order),
                    crs=None, maps=tuple(str(m) for m in maps), behaviors=tuple(str(b) for b in behaviors),
                    robot_pose=robot_pose, warnings=notes)
    x0, y0, x1, y1 = snap.bounds()
    snap.crs = resolve_crs(crs, snap.maps, at=((x0 + x1) / 2, (y0 + y1) / 2), frame=knowledge.frame)
    return snap


__all__ = ["ExportReport", "ReportEntry", "Snapshot", "take_snapshot"]
