"""Helpers for tests, benchmarks and experiments: standard geometries, behavior areas and small worlds.

Like ``shapely.testing``, this module is public so that users who test their own behaviors and maps can use
it too. Everything is plain values; nothing here touches the network or a file other than the ones a
caller names.

* Geometry: :func:`rect`, :func:`disc`.
* Behavior areas in the paper's structure: :func:`behavior_area`, :func:`drive_area`, :func:`avoid_area`,
  :func:`no_enter_area`, :func:`stop_area` (speed limits in m/s and rad/s, directions as 2-vectors).
* Knowledge: :func:`bundled_control` (the bundled control specification), :func:`paper_files` (the paper's
  lab map and Table 1 SBs), :func:`paper_knowledge` (compiled once per process), :func:`controller`.
* Worlds a test builds itself: :class:`MapBuilder` writes a GeoJSON semantic map (lanes with directions,
  walls, pillars, goals, functional areas, doors) that ``kgcop`` reads like any user's map.
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

from shapely.geometry import Point, Polygon

from kgcop.runtime.behavior_area import BehaviorArea

#: the drive EB's parameter labels, in order (the bundled ontology)
DRIVE_PARAMETERS = ("translational speed limit", "rotational speed limit", "direction array")
#: the avoid EB's parameter labels
AVOID_PARAMETERS = DRIVE_PARAMETERS[:2]


def rect(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    """The axis-aligned rectangle with corners (x0, y0) and (x1, y1) (m), counter-clockwise."""
    return Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def disc(x: float, y: float, radius: float, quad_segs: int = 8) -> Polygon:
    """A disc of ``radius`` m around (x, y) as a polygon (vertices on the circle)."""
    return Point(x, y).buffer(radius, quad_segs=quad_segs)


def behavior_area(ba_id: str, eb: str, polygon: Polygon, intention: str, ptypes: Sequence[str] = (),
                  values: Sequence[Any] = (), **fields: Any) -> BehaviorArea:
    """A :class:`BehaviorArea` of EB ``eb`` on ``polygon`` (SI values, not injected, not continuous)."""
    fields.setdefault("remove_at_every_loop", False)
    return BehaviorArea.from_polygon(ba_id, polygon, EB_type=eb, EB_parameter_type=tuple(ptypes),
                                     EB_parameter_value=tuple(values), intention_type=intention, **fields)


def drive_area(polygon: Polygon, direction: Sequence[float] = (1.0, 0.0), v: float = 1.0, w: float = 1.5,
               ba_id: str = "lane", intention: str = "Progress") -> BehaviorArea:
    """A drive area: speed limits ``v`` (m/s) and ``w`` (rad/s), ``direction`` a unit 2-vector (map frame)."""
    return behavior_area(ba_id, "drive", polygon, intention, DRIVE_PARAMETERS, (v, w, tuple(direction)))


def avoid_area(polygon: Polygon, v: float = 0.4, w: float = 0.5, ba_id: str = "avoid",
               intention: str = "Safety") -> BehaviorArea:
    """An avoid area with speed limits ``v`` (m/s) and ``w`` (rad/s)."""
    return behavior_area(ba_id, "avoid", polygon, intention, AVOID_PARAMETERS, (v, w))


def no_enter_area(polygon: Polygon, ba_id: str = "no_enter", intention: str = "NoDamage") -> BehaviorArea:
    """A no-enter area."""
    return behavior_area(ba_id, "no_enter", polygon, intention)


def stop_area(polygon: Polygon, ba_id: str = "stop", intention: str = "CompleteTask") -> BehaviorArea:
    """A stop area."""
    return behavior_area(ba_id, "stop", polygon, intention)


# ------------------------------------------------------------------------------------------------ knowledge
def bundled_control() -> Any:
    """The bundled control specification (``control.ttl``), parsed once per process."""
    from kgcop.knowledge.control import default_spec
    return default_spec()


def paper_files() -> list[Path]:
    """The paper's lab map and the Table 1 SBs (Turtle), bundled with kgcop."""
    from kgcop.resources import data_dir
    d = data_dir()
    return [d / "maps" / "paper_lab.geojson", d / "behaviors" / "paper_table1.ttl"]


@cache
def paper_knowledge() -> Any:
    """The compiled knowledge of :func:`paper_files`, once per process (do not mutate it)."""
    from kgcop.assembly import compile_sources
    return compile_sources([str(p) for p in paper_files()])


def controller(spec: Any = None, **kwargs: Any) -> Any:
    """A controller stage (:func:`kgcop.assembly.build_controller`) with the bundled control specification
    unless ``spec`` is given; ``kwargs`` as for build_controller (``robot``, ``solver``, ``mpc``, ``safety``,
    ``wall_clock``)."""
    from kgcop.assembly import build_controller
    return build_controller(spec if spec is not None else bundled_control(), **kwargs)


# ------------------------------------------------------------------------------------------------ worlds
class MapBuilder:
    """A semantic map written as GeoJSON, the way a user draws one (metres, map frame).

    >>> m = MapBuilder()
    >>> m.lane("L1", rect(0, 0, 20, 2.7), direction=(1, 0)).goal("G1", rect(17, 0, 19, 2.7))
    ... # doctest: +ELLIPSIS
    <kgcop.testing.MapBuilder object at ...>
    >>> len(m.features)
    2
    """

    def __init__(self) -> None:
        self.features: list[dict[str, Any]] = []

    def add(self, sa_id: str, sa_type: str, geometry: Polygon | Any, **properties: Any) -> MapBuilder:
        """Any SA: ``sa_type`` a class name (``"Lane"``, ``"Wall"``, ...), shapely ``geometry``."""
        from shapely.geometry import mapping
        props = {"id": sa_id, "SA_type": sa_type, **properties}
        self.features.append({"type": "Feature", "properties": props, "geometry": _plain(mapping(geometry))})
        return self

    def lane(self, sa_id: str, polygon: Polygon, direction: Sequence[float] | None = None) -> MapBuilder:
        """A lane; ``direction`` its driving direction (a 2-vector), None for a lane without one."""
        extra = {} if direction is None else {"direction": [float(direction[0]), float(direction[1])]}
        return self.add(sa_id, "Lane", polygon, **extra)

    def wall(self, sa_id: str, polygon: Polygon) -> MapBuilder:
        """A wall (a physical body)."""
        return self.add(sa_id, "Wall", polygon)

    def pillar(self, sa_id: str, polygon: Polygon) -> MapBuilder:
        """A pillar (a physical body)."""
        return self.add(sa_id, "Pillar", polygon)

    def goal(self, sa_id: str, polygon: Polygon) -> MapBuilder:
        """A goal area."""
        return self.add(sa_id, "Goal", polygon)

    def functional_area(self, sa_id: str, polygon: Polygon) -> MapBuilder:
        """A functional area (a work cell, a charging spot)."""
        return self.add(sa_id, "FunctionalArea", polygon)

    def walls_around(self, free: Polygon, thickness: float = 0.2, prefix: str = "W") -> MapBuilder:
        """Walls of ``thickness`` m around the bounding box of ``free`` (four rectangles)."""
        x0, y0, x1, y1 = free.bounds
        t = thickness
        for k, r in enumerate((rect(x0 - t, y0 - t, x1 + t, y0), rect(x0 - t, y1, x1 + t, y1 + t),
                               rect(x0 - t, y0, x0, y1), rect(x1, y0, x1 + t, y1))):
            self.wall(f"{prefix}{k + 1}", r)
        return self

    def to_geojson(self) -> dict[str, Any]:
        """The FeatureCollection."""
        return {"type": "FeatureCollection", "features": list(self.features)}

    def write(self, path: str | Path) -> Path:
        """Write the map to ``path`` (a ``.geojson`` file) and return the path."""
        p = Path(path)
        p.write_text(json.dumps(self.to_geojson(), indent=1), encoding="utf-8")
        return p


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return float(v) if isinstance(v, float) else v


def ids(bas: Iterable[BehaviorArea]) -> list[str]:
    """The ids of ``bas``, in order."""
    return [b.id for b in bas]


__all__ = ["AVOID_PARAMETERS", "DRIVE_PARAMETERS", "MapBuilder", "avoid_area", "behavior_area", "bundled_control",
           "controller", "disc", "drive_area", "ids", "no_enter_area", "paper_files", "paper_knowledge", "rect",
           "stop_area"]
