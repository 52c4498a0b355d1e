"""The behavior area (BA) data structure of the paper (§4.2.1, Figure 5), plus provenance.

A BA is a plain value. Its geometry is always one simple polygon (no holes): the paper's
``coordinates_x`` / ``coordinates_y`` describe one ring, so a transformed area with holes or several parts
(e.g. an AroundArea ring) is split into several BAs by the behavior map engine.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

#: The EB types of the bundled ontology (``kg:EB_type`` of kg:EB_stop, ...). The vocabulary is open: an
#: application may define more (see :class:`kgcop.runtime.compiled.Vocabulary`); this tuple is for display order.
PAPER_EB_TYPES = ("stop", "drive", "avoid", "no_enter")


@dataclass(eq=False)
class BehaviorArea:
    """One behavior area. Coordinates are metres in the map frame; parameter values are SI.

    ``EB_parameter_value`` follows ``EB_parameter_type`` position by position, already converted to SI
    (m/s, rad/s; a direction array is a unit 2-tuple in the map frame).
    """

    id: str
    EB_type: str
    EB_parameter_type: tuple[str, ...]
    EB_parameter_value: tuple[Any, ...]
    intention_type: str
    coordinates_x: tuple[float, ...]
    coordinates_y: tuple[float, ...]
    remove_at_every_loop: bool
    #: provenance: IRI (or local name) of the semantic behavior that produced this BA; None when injected.
    semantic_behavior: str | None = None
    #: provenance: ids of the semantic annotations whose geometry produced this BA.
    source_sas: tuple[str, ...] = ()
    #: simulation/robot time (s) after which an injected BA disappears; None = permanent.
    expires_at: float | None = None
    _polygon: Polygon | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.EB_type, str) or not self.EB_type:
            raise ValueError(f"BA {self.id}: EB_type {self.EB_type!r} is not an EB type name")
        if len(self.coordinates_x) != len(self.coordinates_y) or len(self.coordinates_x) < 3:
            raise ValueError(f"BA {self.id}: coordinates_x and coordinates_y need the same length >= 3")
        if not all(math.isfinite(v) for v in (*self.coordinates_x, *self.coordinates_y)):
            raise ValueError(f"BA {self.id}: coordinates must be finite numbers")

    @property
    def polygon(self) -> Polygon:
        """The BA's area as a shapely polygon (built once, then cached)."""
        if self._polygon is None:
            self._polygon = Polygon(list(zip(self.coordinates_x, self.coordinates_y)))
        return self._polygon

    def parameter(self, ptype: str, default: Any = None) -> Any:
        """The value of the EB parameter of type ``ptype`` (e.g. ``"translational speed limit"``)."""
        try:
            return self.EB_parameter_value[self.EB_parameter_type.index(ptype)]
        except ValueError:
            return default

    def to_dict(self) -> dict[str, Any]:
        """The paper's fields plus provenance, JSON-serialisable."""
        def plain(v: Any) -> Any:
            return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v
        return {
            "id": self.id,
            "EB_type": self.EB_type,
            "EB_parameter_type": list(self.EB_parameter_type),
            "EB_parameter_value": plain(self.EB_parameter_value),
            "intention_type": self.intention_type,
            "coordinates_x": list(self.coordinates_x),
            "coordinates_y": list(self.coordinates_y),
            "remove_at_every_loop": self.remove_at_every_loop,
            "semantic_behavior": self.semantic_behavior,
            "source_sas": list(self.source_sas),
            **({"expires_at": self.expires_at} if self.expires_at is not None else {}),
        }

    @classmethod
    def many_checked(cls, fields: dict[str, Any], ids: Sequence[str], polygons: Sequence[Polygon],
                     sources: Sequence[tuple[str, ...]]) -> list[BehaviorArea]:
        """BAs made from simple polygons whose exterior rings the caller has already checked (at least 3
        vertices, all finite: the behavior map checks the rings of a whole regeneration in one array
        operation): one per entry of ``ids``, with its polygon and ``source_sas``, the other fields
        (``EB_type``, ``EB_parameter_type``, ``EB_parameter_value``, ``intention_type``,
        ``remove_at_every_loop``, ``semantic_behavior``) from ``fields``. ``coordinates_x`` /
        ``coordinates_y`` are read from the polygon when first asked for (most BAs of a large map are
        only ever tested against the robot's surroundings), and :meth:`__post_init__`'s per-vertex checks
        are skipped."""
        if not isinstance(fields.get("EB_type"), str) or not fields["EB_type"]:
            raise ValueError(f"EB_type {fields.get('EB_type')!r} is not an EB type name")
        base = {"id": None, "EB_type": fields["EB_type"], "EB_parameter_type": fields["EB_parameter_type"],
                "EB_parameter_value": fields["EB_parameter_value"], "intention_type": fields["intention_type"],
                "_cx": None, "_cy": None, "remove_at_every_loop": fields["remove_at_every_loop"],
                "semantic_behavior": fields.get("semantic_behavior"), "source_sas": (),
                "expires_at": fields.get("expires_at"), "_polygon": None}
        new = cls.__new__
        out = []
        for ba_id, polygon, src in zip(ids, polygons, sources):
            ba = new(cls)
            d = base.copy()
            d["id"] = ba_id
            d["source_sas"] = src
            d["_polygon"] = polygon
            ba.__dict__ = d
            out.append(ba)
        return out

    @classmethod
    def from_polygon(cls, id: str, polygon: Polygon, **kw: Any) -> BehaviorArea:
        """Build a BA from a simple shapely polygon (its exterior ring, without the closing vertex)."""
        xs, ys = polygon.exterior.coords.xy
        ba = cls(id=id, coordinates_x=tuple(xs[:-1]), coordinates_y=tuple(ys[:-1]), **kw)
        ba._polygon = polygon
        return ba


def _read_ring(ba: BehaviorArea) -> None:
    """Fill in the coordinates of a BA made by :meth:`BehaviorArea.many_checked` from its polygon (the
    exterior ring without the closing vertex, as :func:`kgcop.runtime.values.new_ba` reads it)."""
    xy = shapely.get_coordinates(ba._polygon.exterior)[:-1]   # type: ignore[union-attr]
    ba.__dict__["_cx"] = tuple(xy[:, 0].tolist())
    ba.__dict__["_cy"] = tuple(xy[:, 1].tolist())


def read_rings(bas: Sequence[BehaviorArea]) -> None:
    """Fill in, in one array operation, the coordinates of the BAs among ``bas`` that have not read their
    ring yet (before writing many BAs out: one ``get_coordinates`` call instead of one per BA)."""
    todo = [ba for ba in bas if ba.__dict__.get("_cx") is None and ba._polygon is not None]
    if not todo:
        return
    xy, index = shapely.get_coordinates(shapely.get_exterior_ring([ba._polygon for ba in todo]), return_index=True)
    ends = np.searchsorted(index, np.arange(1, len(todo) + 1)).tolist()
    xs, ys = tuple(xy[:, 0].tolist()), tuple(xy[:, 1].tolist())
    start = 0
    for ba, end in zip(todo, ends):
        d = ba.__dict__
        d["_cx"] = xs[start:end - 1]
        d["_cy"] = ys[start:end - 1]
        start = end


def _get_x(self: BehaviorArea) -> tuple[float, ...]:
    v = self.__dict__.get("_cx")
    if v is None:
        _read_ring(self)
        v = self.__dict__["_cx"]
    return v


def _get_y(self: BehaviorArea) -> tuple[float, ...]:
    v = self.__dict__.get("_cy")
    if v is None:
        _read_ring(self)
        v = self.__dict__["_cy"]
    return v


def _set_x(self: BehaviorArea, value: tuple[float, ...]) -> None:
    self.__dict__["_cx"] = value


def _set_y(self: BehaviorArea, value: tuple[float, ...]) -> None:
    self.__dict__["_cy"] = value


# The ring is a field of the dataclass (the paper's coordinates_x / coordinates_y: constructor arguments, in
# repr and asdict) stored behind a property, so that a BA made from a polygon reads it only when asked.
BehaviorArea.coordinates_x = property(_get_x, _set_x, doc="x of the ring's vertices (m, map frame), not closed")  # type: ignore[assignment]
BehaviorArea.coordinates_y = property(_get_y, _set_y, doc="y of the ring's vertices (m, map frame), not closed")  # type: ignore[assignment]
