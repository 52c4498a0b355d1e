"""The behavior area (BA) data structure of the paper (§4.2.1, Figure 5), plus provenance.

A BA is a plain value. Its geometry is always one simple polygon (no holes): the paper's
``coordinates_x`` / ``coordinates_y`` describe one ring, so a transformed area with holes or several parts
(e.g. an AroundArea ring) is split into several BAs by the behavior map engine.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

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
    def from_polygon(cls, id: str, polygon: Polygon, **kw: Any) -> BehaviorArea:
        """Build a BA from a simple shapely polygon (its exterior ring, without the closing vertex)."""
        xs, ys = polygon.exterior.coords.xy
        ba = cls(id=id, coordinates_x=tuple(xs[:-1]), coordinates_y=tuple(ys[:-1]), **kw)
        ba._polygon = polygon
        return ba
