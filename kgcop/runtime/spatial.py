"""Spatial queries (paper §3.2 Definition 4, §4.1.3, Figure 4) and the spatial store of a semantic map.

Pure shapely 2: nothing here knows about RDF. All coordinates are metres in the map frame; directions
are 2-vectors in the map frame (normalised here); every length parameter is in metres.

Filtering spatial queries (FSQs) work on *sets* of semantic annotations (SAs). The first argument is
the set being filtered, the second the set the relation is checked against (Figure 4)::

    contains(A, B)      -> [a in A such that a contains some b in B]
    contained_in(A, B)  -> [a in A such that a lies within some b in B]
    intersects(A, B)    -> [a in A such that a intersects some b in B]

They return an :class:`SASet` (a subset of ``A`` in ``A``'s order), so they nest to any depth:
``contains(contains(lanes, destinations), robots)`` is "the lane that contains the destination and the
robot". Relations are shapely's (DE-9IM): ``contains`` allows shared boundary but needs the second
geometry to have a point in the interior of the first; ``intersects`` includes mere touching.

Transformative spatial queries (TSQs) turn one SA geometry into an area::

    equal_area(g)                                the SA's own area
    buffer_area(g, buffer)                       g grown by ``buffer`` m (points/lines become discs/strips)
    around_area(g, width)                        a ring of ``width`` m around g, outside g
    area_in_direction(g, direction, length, width)  a rectangle in front of g along ``direction``
    human_in_direction(g, radius, length, toward)   a comfort zone around a person, longer toward ``toward``

Degenerate input: ``equal_area`` of a point or line set has no area; it yields nothing and emits a
:class:`DegenerateGeometryWarning` (use ``buffer_area`` to give points and lines an area). Every TSQ
result that becomes a behavior area goes through :func:`simple_polygons`, which splits it into simple
polygons without holes (a ring is cut in pieces), because a BA has exactly one ring.

:class:`SpatialStore` holds the SAs of a semantic map: an STRtree over the static (non-displaceable)
SAs, a short list of displaceable ones (robot, humans, laser points) that move every tick, and an index
by class IRI (each SA carries its classes *including superclasses*).
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import GeometryCollection, MultiPolygon, Point, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from kgcop import units

__all__ = [
    "FSQS",
    "SA",
    "TSQS",
    "DegenerateGeometryWarning",
    "SASet",
    "SpatialStore",
    "TSQSpec",
    "apply_tsq",
    "apply_tsq_many",
    "area_in_direction",
    "area_in_direction_many",
    "around_area",
    "buffer_area",
    "check_tsq_parameters",
    "contained_in",
    "contains",
    "equal_area",
    "human_in_direction",
    "intersects",
    "lane_of",
    "simple_polygons",
    "simple_polygons_many",
    "unit_vector",
]

#: segments per quarter circle of buffered (round) corners; 8 keeps the chord error below 2 % of the buffer.
QUAD_SEGS = 8
#: vertices of a HumanInDirection outline.
HUMAN_SHAPE_VERTICES = 64
#: pieces smaller than this (m²) are numerical slivers and are dropped by :func:`simple_polygons`.
MIN_PIECE_AREA = units.MIN_AREA


class DegenerateGeometryWarning(UserWarning):
    """A spatial query got a geometry it cannot make an area from (e.g. EqualArea of points)."""


# ---------------------------------------------------------------------------------------------------
# Semantic annotations and sets of them
# ---------------------------------------------------------------------------------------------------

@dataclass(eq=False)
class SA:
    """One semantic annotation of the map: an id, its classes, a geometry (metres, map frame).

    ``classes`` holds class IRIs including all superclasses (e.g. a ``:WoodenWall`` also carries
    ``kg:Wall`` and ``kg:SemanticAnnotation``). ``annotations`` holds further properties by local name,
    e.g. ``{"direction": (1.0, 0.0)}`` on a lane.
    """

    id: str
    classes: frozenset[str]
    geometry: BaseGeometry
    displaceable: bool = False
    annotations: dict[str, Any] = field(default_factory=dict)

    def is_a(self, cls: str) -> bool:
        """True if the SA is of class ``cls`` (an IRI; subclasses count)."""
        return cls in self.classes


class SASet(Sequence[SA]):
    """An immutable ordered set of SAs with a lazily built STRtree over their geometries.

    FSQs reuse the tree of an SASet they are given, so a set that is evaluated once and queried many
    times (the static part of a filter expression) is indexed only once.
    """

    __slots__ = ("_geoms", "_ids", "_items", "_tree")

    def __init__(self, items: Iterable[SA] = ()):
        self._items: tuple[SA, ...] = tuple(items)
        self._geoms: np.ndarray | None = None
        self._ids: list[str] | None = None
        self._tree: STRtree | None = None

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, i):  # type: ignore[override]
        return self._items[i]

    def __iter__(self) -> Iterator[SA]:
        return iter(self._items)

    def __repr__(self) -> str:
        return f"SASet({[sa.id for sa in self._items]!r})"

    @property
    def ids(self) -> list[str]:
        """The ids of the member SAs, in order (a list cached with the set: do not change it)."""
        if self._ids is None:
            self._ids = [sa.id for sa in self._items]
        return self._ids

    @property
    def geoms(self) -> np.ndarray:
        """The member geometries as a numpy object array (cached)."""
        if self._geoms is None:
            self._geoms = np.array([sa.geometry for sa in self._items], dtype=object)
        return self._geoms

    @property
    def tree(self) -> STRtree:
        """An STRtree over :attr:`geoms` (built on first use, then cached)."""
        if self._tree is None:
            self._tree = STRtree(self.geoms)
        return self._tree

    def has_tree(self) -> bool:
        """Whether the STRtree has already been built."""
        return self._tree is not None


def _as_set(sas: Sequence[SA] | Iterable[SA]) -> SASet:
    return sas if isinstance(sas, SASet) else SASet(sas)


# ---------------------------------------------------------------------------------------------------
# Filtering spatial queries
# ---------------------------------------------------------------------------------------------------

#: predicate(a, b) as an STRtree predicate name, and its converse predicate(b, a).
_PREDICATES = {
    "contains": ("contains", "within"),
    "contained_in": ("within", "contains"),
    "intersects": ("intersects", "intersects"),
}


def _filter(first: Sequence[SA], second: Sequence[SA], relation: str) -> SASet:
    a_set, b_set = _as_set(first), _as_set(second)
    if not a_set or not b_set:
        return SASet()
    pred, converse = _PREDICATES[relation]
    # Query the tree of one set with the geometries of the other. Use an already built tree when there
    # is one (cached static sets); otherwise index the larger set and query it with the smaller one.
    use_a_tree = a_set.has_tree() if a_set.has_tree() != b_set.has_tree() else len(a_set) > len(b_set)
    if use_a_tree:
        hits = a_set.tree.query(b_set.geoms, predicate=converse)[1]
    else:
        hits = b_set.tree.query(a_set.geoms, predicate=pred)[0]
    if hits.size == 0:
        return SASet()
    keep = np.unique(hits)  # sorted: keeps the first argument's order
    items = a_set._items
    return SASet(items[i] for i in keep)


def contains(first: Sequence[SA], second: Sequence[SA]) -> SASet:
    """FSQ Contains(SA_1, SA_2): the members of ``first`` that contain at least one member of ``second``."""
    return _filter(first, second, "contains")


def contained_in(first: Sequence[SA], second: Sequence[SA]) -> SASet:
    """FSQ ContainedIn(SA_1, SA_2): the members of ``first`` that lie within some member of ``second``."""
    return _filter(first, second, "contained_in")


def intersects(first: Sequence[SA], second: Sequence[SA]) -> SASet:
    """FSQ Intersects(SA_1, SA_2): the members of ``first`` that intersect (or touch) some member of ``second``."""
    return _filter(first, second, "intersects")


#: FSQ name as in the ontology (local name of ``kg:Contains`` ...) -> function.
FSQS: dict[str, Callable[[Sequence[SA], Sequence[SA]], SASet]] = {
    "Contains": contains,
    "ContainedIn": contained_in,
    "Intersects": intersects,
}


# ---------------------------------------------------------------------------------------------------
# Transformative spatial queries
# ---------------------------------------------------------------------------------------------------

def unit_vector(direction: Sequence[float]) -> tuple[float, float]:
    """``direction`` (a 2-vector, map frame) scaled to length 1. Raises ValueError for a zero or non-finite vector."""
    if len(direction) != 2:
        raise ValueError(f"a direction must have 2 components, got {len(direction)}")
    dx, dy = float(direction[0]), float(direction[1])
    n = math.hypot(dx, dy)
    if not math.isfinite(n) or n < units.MIN_DIRECTION_NORM:
        raise ValueError(f"direction {list(direction)!r} has no usable length")
    return (dx / n, dy / n)


def _has_area(geom: BaseGeometry) -> bool:
    return (not geom.is_empty) and geom.area > 0.0


def equal_area(geom: BaseGeometry) -> BaseGeometry:
    """TSQ EqualArea(SA, []): the SA's own area.

    Points and lines have no area: the result is empty and a :class:`DegenerateGeometryWarning` is
    emitted (give them an area with :func:`buffer_area`).
    """
    if not _has_area(geom):
        warnings.warn(
            f"EqualArea of a {geom.geom_type} has no area and yields no behavior area; "
            "use BufferArea to give points and lines an area", DegenerateGeometryWarning, stacklevel=2)
        return Polygon()
    return geom


def buffer_area(geom: BaseGeometry, buffer: float) -> BaseGeometry:
    """TSQ BufferArea(SA, [buffer value]): the SA grown by ``buffer`` metres (>= 0) on every side.

    Works for points (discs) and lines (strips with round caps) too.
    """
    if not buffer >= 0.0:
        raise ValueError(f"buffer value must be >= 0 m, got {buffer}")
    if buffer == 0.0:
        return geom if _has_area(geom) else Polygon()
    return geom.buffer(buffer, quad_segs=QUAD_SEGS)


def around_area(geom: BaseGeometry, width: float) -> BaseGeometry:
    """TSQ AroundArea(SA, [width]): the ring of ``width`` metres (> 0) around the SA, outside it.

    The ring is ``buffer(width) - SA``: it touches the SA along its boundary and never overlaps its
    interior. (For a point or line SA, which has no interior, this is the buffer itself.) A ring has a
    hole; :func:`simple_polygons` cuts it into simple pieces.
    """
    if not width > 0.0:
        raise ValueError(f"width must be > 0 m, got {width}")
    grown = geom.buffer(width, quad_segs=QUAD_SEGS)
    return grown.difference(geom) if _has_area(geom) else grown


def area_in_direction(geom: BaseGeometry, direction: Sequence[float], length: float, width: float) -> Polygon:
    """TSQ AreaInDirection(SA, [direction, length, width]): a rectangle in front of the SA.

    With ``d`` the unit ``direction`` (map frame) and ``n`` its left normal, the rectangle is ``width``
    metres wide across ``d``, centred on the SA's extent along ``n``, and spans ``length`` metres along
    ``d`` starting at the SA's boundary: its back edge is at the SA's farthest point along ``d`` within
    that band, so it touches the SA and lies wholly on the ``d`` side of it ("in front of pillars":
    ``direction`` against the lane's driving direction).
    """
    if not length > 0.0:
        raise ValueError(f"length must be > 0 m, got {length}")
    if not width > 0.0:
        raise ValueError(f"width must be > 0 m, got {width}")
    if geom.is_empty:
        return Polygon()
    return area_in_direction_many(np.array([geom], dtype=object), direction, length, width)[0]


def area_in_direction_many(geoms: np.ndarray, direction: Sequence[float], length: float, width: float
                           ) -> np.ndarray:
    """:func:`area_in_direction` of every geometry of the object array ``geoms`` (none empty), one direction,
    length and width for all, in array operations (:func:`area_in_direction` is this on one geometry, so
    the results are the same exactly)."""
    dx, dy = unit_vector(direction)
    nx, ny = -dy, dx
    n = len(geoms)
    if n == 0:
        return np.empty(0, dtype=object)
    pts, owner = shapely.get_coordinates(geoms, return_index=True)
    starts = np.searchsorted(owner, np.arange(n))
    s = pts[:, 0] * nx + pts[:, 1] * ny
    t = pts[:, 0] * dx + pts[:, 1] * dy
    centre_n = 0.5 * (np.minimum.reduceat(s, starts) + np.maximum.reduceat(s, starts))
    half = 0.5 * width
    t_hi = np.maximum.reduceat(t, starts)
    # Where the SA ends along d inside the band of the rectangle (|n.p - centre_n| <= width / 2).
    t0 = _band_reach(geoms, dx, dy, nx, ny, centre_n - half, centre_n + half, t_hi)
    return _oriented_rects(dx, dy, centre_n, half, t0, t0 + length)


def _band_reach(geoms: np.ndarray, dx: float, dy: float, nx: float, ny: float, lo: np.ndarray, hi: np.ndarray,
                default: np.ndarray) -> np.ndarray:
    """Per geometry, the largest d.p over the part of it inside the band lo <= n.p <= hi (``default`` where
    none is): the largest of its vertices inside the band and of the points where its edges cross the band's
    sides. Over a polygon (whose boundary is its edges) or a line the maximum of a linear function lies
    there, so this is the maximum over the intersection with the band, in array operations."""
    out = default.copy()
    parts, part_of = shapely.get_parts(geoms, return_index=True)
    lines, line_part = shapely.get_rings(parts, return_index=True)   # polygons' rings
    kinds = shapely.get_type_id(parts)
    not_poly = np.flatnonzero(kinds != 3)
    if len(not_poly):   # points and lines: their own vertices (and edges)
        lines = np.concatenate((lines, parts[not_poly]))
        line_part = np.concatenate((line_part, not_poly))
    pts, seq = shapely.get_coordinates(lines, return_index=True)
    if not len(pts):
        return out
    owner = part_of[line_part][seq]
    s = pts[:, 0] * nx + pts[:, 1] * ny
    t = pts[:, 0] * dx + pts[:, 1] * dy
    lo_p, hi_p = lo[owner], hi[owner]
    best = np.full(len(out), -np.inf)
    inside = (s >= lo_p) & (s <= hi_p)
    np.maximum.at(best, owner[inside], t[inside])
    edge = np.flatnonzero(seq[1:] == seq[:-1])          # consecutive vertices of one ring or line
    if len(edge):
        sa, sb, ta, tb = s[edge], s[edge + 1], t[edge], t[edge + 1]
        o = owner[edge]
        ds = sb - sa
        with np.errstate(divide="ignore", invalid="ignore"):
            for side in (lo[o], hi[o]):
                u = (side - sa) / ds
                cross = (ds != 0) & (u >= 0.0) & (u <= 1.0)
                np.maximum.at(best, o[cross], (ta + u * (tb - ta))[cross])
    found = np.isfinite(best)
    out[found] = best[found]
    return out


def _oriented_rects(dx: float, dy: float, centre_n: np.ndarray, half: float, t0: np.ndarray, t1: np.ndarray
                    ) -> np.ndarray:
    """Rectangles {p : t0 <= d.p <= t1, |n.p - centre_n| <= half} with d = (dx, dy), n = (-dy, dx), one per
    entry of the arrays (corners in the order (t0, -), (t1, -), (t1, +), (t0, +))."""
    nx, ny = -dy, dx
    lo, hi = centre_n - half, centre_n + half
    ts = np.stack((t0, t1, t1, t0, t0), axis=1)
    ss = np.stack((lo, lo, hi, hi, lo), axis=1)
    coords = np.stack((ts * dx + ss * nx, ts * dy + ss * ny), axis=2)
    return shapely.polygons(coords)


def human_in_direction(geom: BaseGeometry, radius: float, length: float,
                       toward: Sequence[float] | None) -> Polygon:
    """TSQ HumanInDirection(SA, [radius, length]): a comfort zone around a person (after Neggers et al. 2022).

    Centred on the person's centroid ``c`` with ``u`` the unit vector toward the point ``toward`` (the
    robot; map frame): behind the person (away from the robot) a half disc of ``radius`` metres, in
    front a half ellipse with semi-axes ``radius + length`` along ``u`` and ``radius`` across — the
    contour of an asymmetric Gaussian personal space, longer toward the approaching robot. The two halves
    join with a common tangent, so the outline is smooth; it reaches ``radius + length`` toward the robot
    and ``radius`` beside and behind the person. Without ``toward`` (no robot), or with the robot on the
    person, it is the disc. The person's own geometry is always inside the zone.
    """
    if not radius > 0.0:
        raise ValueError(f"radius must be > 0 m, got {radius}")
    if not length >= 0.0:
        raise ValueError(f"length must be >= 0 m, got {length}")
    if geom.is_empty:
        return Polygon()
    c = geom.centroid
    cx, cy = c.x, c.y
    ux, uy = 1.0, 0.0
    front = radius
    if toward is not None:
        vx, vy = float(toward[0]) - cx, float(toward[1]) - cy
        n = math.hypot(vx, vy)
        if n > 1e-9:
            ux, uy = vx / n, vy / n
            front = radius + length
    # theta in [-pi/2, pi/2] is the front half (ellipse), the rest the back half (circle)
    theta = np.linspace(-math.pi, math.pi, HUMAN_SHAPE_VERTICES, endpoint=False)
    a = np.where(np.abs(theta) <= math.pi / 2, front, radius) * np.cos(theta)  # along u
    b = radius * np.sin(theta)                                                 # across u
    xs = cx + a * ux - b * uy
    ys = cy + a * uy + b * ux
    zone = Polygon(np.column_stack((xs, ys)))
    if _has_area(geom) and not zone.contains(geom):
        zone = zone.union(geom)
    return zone


@dataclass(frozen=True)
class TSQSpec:
    """A TSQ: its function and the labels of its parameters, in order (as ``kg:transformation_parameter_type``)."""

    name: str
    function: Callable[..., BaseGeometry]
    parameters: tuple[str, ...]
    #: True when the query also needs the robot position (``toward``).
    needs_robot: bool = False


#: TSQ name as in the ontology's ``kg:transformation_type`` -> spec.
TSQS: dict[str, TSQSpec] = {
    "EqualArea": TSQSpec("EqualArea", equal_area, ()),
    "BufferArea": TSQSpec("BufferArea", buffer_area, ("buffer value",)),
    "AroundArea": TSQSpec("AroundArea", around_area, ("width",)),
    "AreaInDirection": TSQSpec("AreaInDirection", area_in_direction, ("direction", "length", "width")),
    "HumanInDirection": TSQSpec("HumanInDirection", human_in_direction, ("radius", "length"), needs_robot=True),
}


def check_tsq_parameters(name: str, params: Sequence[Any]) -> None:
    """Raise ValueError if ``params`` (SI, in the spec's order) cannot be used by TSQ ``name``.

    Run once when a semantic behavior is compiled, so that evaluation never fails on a parameter.
    """
    spec = TSQS.get(name)
    if spec is None:
        raise ValueError(f"unknown TSQ {name!r}; known: {', '.join(TSQS)}")
    if len(params) != len(spec.parameters):
        raise ValueError(f"{name} takes {len(spec.parameters)} parameter(s) {list(spec.parameters)}, "
                         f"got {len(params)}")
    for label, value in zip(spec.parameters, params):
        if label == "direction":
            if isinstance(value, str):
                continue  # a symbolic direction, resolved by the caller per SA
            unit_vector(value)
            continue
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise ValueError(f"{name} parameter {label!r} must be a finite number of metres, got {value!r}")
    probe = Point(0.0, 0.0).buffer(1.0)
    args = list(params)
    if spec.needs_robot:
        args.append(None)
    if name == "AreaInDirection" and isinstance(args[0], str):
        args[0] = (1.0, 0.0)
    spec.function(probe, *args)  # raises ValueError for out-of-range values


def apply_tsq(name: str, geom: BaseGeometry, params: Sequence[Any],
              toward: Sequence[float] | None = None) -> list[Polygon]:
    """Run TSQ ``name`` on one geometry with SI ``params`` and return the result as simple polygons."""
    spec = TSQS[name]
    if spec.needs_robot:
        out = spec.function(geom, *params, toward)
    else:
        out = spec.function(geom, *params)
    return simple_polygons(out)


def apply_tsq_many(name: str, geoms: np.ndarray, params: Sequence[Any], *, checked: list[bool] | None = None
                   ) -> tuple[list[Polygon], list[int]]:
    """:func:`apply_tsq` on every geometry of the object array ``geoms`` with the same SI ``params`` (a TSQ
    that needs no robot position, a numeric direction): the simple polygons of all results, and for each the
    index of the geometry it came from, in order (geometry by geometry, pieces as :func:`simple_polygons`
    orders them). The same results as one :func:`apply_tsq` call per geometry, in array operations.
    ``checked``: see :func:`simple_polygons_many`."""
    spec = TSQS[name]
    if spec.needs_robot:
        raise ValueError(f"{name} needs the robot position; apply it one geometry at a time")
    n = len(geoms)
    if n == 0:
        return [], []
    empty = shapely.is_empty(geoms)
    areal = ~empty & (shapely.area(geoms) > 0.0)
    out = np.empty(n, dtype=object)
    if name == "EqualArea":
        if not areal.all():
            warnings.warn(
                f"EqualArea of a {geoms[~areal][0].geom_type} has no area and yields no behavior area; use "
                "BufferArea to give points and lines an area",
                DegenerateGeometryWarning, stacklevel=2)
        out[:] = np.where(areal, geoms, None)
    elif name == "BufferArea":
        (buffer,) = params
        if not buffer >= 0.0:
            raise ValueError(f"buffer value must be >= 0 m, got {buffer}")
        out[:] = np.where(areal, geoms, None) if buffer == 0.0 else shapely.buffer(geoms, buffer, quad_segs=QUAD_SEGS)
    elif name == "AroundArea":
        (width,) = params
        if not width > 0.0:
            raise ValueError(f"width must be > 0 m, got {width}")
        grown = shapely.buffer(geoms, width, quad_segs=QUAD_SEGS)
        out[:] = grown
        if areal.any():
            out[areal] = shapely.difference(grown[areal], geoms[areal])
    elif name == "AreaInDirection":
        direction, length, width = params
        if not length > 0.0:
            raise ValueError(f"length must be > 0 m, got {length}")
        if not width > 0.0:
            raise ValueError(f"width must be > 0 m, got {width}")
        if (~empty).any():
            out[~empty] = area_in_direction_many(geoms[~empty], direction, length, width)
    else:  # a TSQ without an array form: one geometry at a time
        for k, g in enumerate(geoms):
            out[k] = spec.function(g, *params)
        return simple_polygons_many(out, checked=checked)
    # map SAs are valid (checked when they enter the map); buffers, overlays and the rectangles are too
    return simple_polygons_many(out, valid=True, checked=checked)


def simple_polygons_many(geoms: np.ndarray, min_area: float = MIN_PIECE_AREA, *, valid: bool = False,
                         checked: list[bool] | None = None) -> tuple[list[Polygon], list[int]]:
    """:func:`simple_polygons` of every entry of the object array ``geoms`` (None counts as empty): the pieces
    and the index of the entry each came from. Polygons without holes (the usual case) are handled in array
    operations: one already counter-clockwise is its own piece, others are reversed; the rest go through
    :func:`simple_polygons`. ``valid=True`` says the polygons are known to be valid (map SA geometries are
    checked when they enter the map; GEOS buffers and overlays are valid), which saves the validity test."""
    n = len(geoms)
    present = np.array([g is not None for g in geoms], dtype=bool) if n else np.zeros(0, dtype=bool)
    fast = np.zeros(n, dtype=bool)
    ccw = np.zeros(n, dtype=bool)
    if present.any():
        idx = np.flatnonzero(present)
        g = geoms[idx]
        simple = (shapely.get_type_id(g) == 3) & ~shapely.is_empty(g) & (shapely.get_num_interior_rings(g) == 0)
        cand = idx[simple]
        if len(cand):
            xy, owner = shapely.get_coordinates(geoms[cand], return_index=True)
            starts = np.searchsorted(owner, np.arange(len(cand)))
            x, y = xy[:, 0], xy[:, 1]
            cross = np.empty(len(xy))
            cross[:-1] = x[:-1] * y[1:] - x[1:] * y[:-1]
            cross[-1] = 0.0
            last = np.r_[starts[1:], len(xy)] - 1       # the closing vertex of each ring: no edge after it
            cross[last] = 0.0
            signed = 0.5 * np.add.reduceat(cross, starts)
            # a non-finite coordinate makes the sum NaN or infinite: such a polygon takes the slow path
            big = np.isfinite(signed) & (np.abs(signed) >= min_area)
            ok = big if valid else big & shapely.is_valid(geoms[cand])
            fast[cand[ok]] = True
            ccw[cand[ok & (signed > 0)]] = True
    oriented = np.empty(n, dtype=object)
    turn = fast & ~ccw
    if turn.any():
        oriented[turn] = shapely.orient_polygons(geoms[turn], exterior_cw=False)
    pieces: list[Polygon] = []
    owner_of: list[int] = []
    for k in np.flatnonzero(present).tolist():
        if fast[k]:
            pieces.append(geoms[k] if ccw[k] else oriented[k])
            owner_of.append(k)
            if checked is not None:
                checked.append(True)
        else:
            for piece in simple_polygons(geoms[k], min_area):
                pieces.append(piece)
                owner_of.append(k)
                if checked is not None:
                    checked.append(False)
    return pieces, owner_of


def lane_of(geom: BaseGeometry, lanes: Iterable[SA]) -> SA | None:
    """The lane among ``lanes`` that ``geom`` overlaps most, or None if it intersects none of them.

    "Most" is the area of the intersection; for a geometry without area (a point, a line) or lanes it only
    touches, the length of the intersection, then mere touching. A tie goes to the lane with the smallest
    id, so the choice does not depend on the order of the map. Used to resolve the lane-relative direction
    tokens of AreaInDirection (``against_lane_direction``, ``along_lane_direction``) per SA.
    """
    ranked = []
    for lane in lanes:
        if geom.intersects(lane.geometry):
            inter = geom.intersection(lane.geometry)
            # rounded to 1e-9 m² / m: equal overlaps computed two ways compare equal, and the id decides
            ranked.append((-round(float(inter.area), 9), -round(float(inter.length), 9), lane.id, lane))
    return min(ranked, key=lambda r: r[:3])[3] if ranked else None


# ---------------------------------------------------------------------------------------------------
# Decomposition into simple polygons (one ring each)
# ---------------------------------------------------------------------------------------------------

def _polygons_of(geom: BaseGeometry) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, (MultiPolygon, GeometryCollection)):
        out: list[Polygon] = []
        for part in geom.geoms:
            out.extend(_polygons_of(part))
        return out
    return []  # points and lines have no area


def _split_holes(poly: Polygon, out: list[Polygon], min_area: float) -> None:
    if poly.area < min_area:
        return
    if not poly.interiors:
        out.append(poly)
        return
    # Cut with a vertical line through the inside of the first hole: that hole opens up into the
    # outline of both halves, so every piece has at least one hole fewer. Recurse until none is left.
    x0 = Polygon(poly.interiors[0]).representative_point().x
    minx, miny, maxx, maxy = poly.bounds
    for half in (box(minx - 1.0, miny - 1.0, x0, maxy + 1.0), box(x0, miny - 1.0, maxx + 1.0, maxy + 1.0)):
        for piece in _polygons_of(poly.intersection(half)):
            _split_holes(piece, out, min_area)


def simple_polygons(geom: BaseGeometry, min_area: float = MIN_PIECE_AREA) -> list[Polygon]:
    """Split an areal geometry into simple polygons without holes, counter-clockwise, slivers dropped.

    Points and lines (and the point/line parts of a collection) contribute nothing. Invalid input is
    repaired with ``shapely.make_valid`` first.
    """
    if geom.is_empty:
        return []
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    out: list[Polygon] = []
    for poly in _polygons_of(geom):
        _split_holes(poly, out, min_area)
    return [orient(p, 1.0) for p in out]


# ---------------------------------------------------------------------------------------------------
# The spatial store
# ---------------------------------------------------------------------------------------------------

class SpatialStore:
    """The SAs of a semantic map, indexed for spatial queries.

    Static (non-displaceable) SAs live in an STRtree that is rebuilt only when one of them changes;
    displaceable SAs (robot, humans, laser point sets) are kept in a plain list and may move every tick
    via :meth:`update`. ``static_version`` / ``dynamic_version`` count changes of each kind, so users
    (the behavior map) can tell what has to be recomputed; :meth:`class_version` counts the changes of
    the displaceable SAs of one class (superclasses included), so that they can tell which.
    """

    def __init__(self, sas: Iterable[SA] = ()):
        self._sas: dict[str, SA] = {}
        self._by_class: dict[str, list[str]] = {}
        #: the displaceable SAs' ids by class (few: robot, humans, laser points), so that a class's moving
        #: members are found without scanning its static ones
        self._moving_by_class: dict[str, list[str]] = {}
        self._static_cache: dict[str, SASet] = {}
        self._static_tree: tuple[STRtree, list[SA]] | None = None
        self.static_version = 0
        self.dynamic_version = 0
        self._class_versions: dict[str, int] = {}
        for sa in sas:
            self.add(sa)

    # -- container ------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._sas)

    def __iter__(self) -> Iterator[SA]:
        return iter(self._sas.values())

    def __contains__(self, sa_id: object) -> bool:
        return sa_id in self._sas

    def get(self, sa_id: str) -> SA:
        """The SA with id ``sa_id``; KeyError if there is none."""
        return self._sas[sa_id]

    @property
    def static(self) -> list[SA]:
        """The non-displaceable SAs."""
        return [sa for sa in self._sas.values() if not sa.displaceable]

    @property
    def displaceable(self) -> list[SA]:
        """The displaceable SAs."""
        return [sa for sa in self._sas.values() if sa.displaceable]

    # -- changes --------------------------------------------------------------------------------
    def _touch(self, displaceable: bool, classes: Iterable[str] = ()) -> None:
        if displaceable:
            self.dynamic_version += 1
            for cls in classes:
                self._class_versions[cls] = self._class_versions.get(cls, 0) + 1
        else:
            self.static_version += 1
            self._static_cache.clear()
            self._static_tree = None

    def add(self, sa: SA) -> None:
        """Add an SA (ValueError if its id exists)."""
        if sa.id in self._sas:
            raise ValueError(f"an SA with id {sa.id!r} is already in the map")
        self._sas[sa.id] = sa
        for cls in sa.classes:
            self._by_class.setdefault(cls, []).append(sa.id)
            if sa.displaceable:
                self._moving_by_class.setdefault(cls, []).append(sa.id)
        self._touch(sa.displaceable, sa.classes)

    def remove(self, sa_id: str) -> SA:
        """Remove and return the SA ``sa_id`` (KeyError if absent)."""
        sa = self._sas.pop(sa_id)
        for cls in sa.classes:
            for index in (self._by_class, self._moving_by_class) if sa.displaceable else (self._by_class,):
                ids = index.get(cls)
                if ids is not None:
                    ids.remove(sa_id)
                    if not ids:
                        del index[cls]
        self._touch(sa.displaceable, sa.classes)
        return sa

    def update(self, sa_id: str, geometry: BaseGeometry) -> None:
        """Move a displaceable SA to ``geometry`` (cheap: no index is rebuilt).

        Raises ValueError for a static SA: use :meth:`replace` for those.
        """
        sa = self._sas[sa_id]
        if not sa.displaceable:
            raise ValueError(f"SA {sa_id!r} is not displaceable; change it with replace()")
        sa.geometry = geometry
        self._touch(True, sa.classes)

    def touch(self, sa_id: str) -> None:
        """Record a change of displaceable SA ``sa_id`` made in place (e.g. to its annotations)."""
        sa = self._sas[sa_id]
        self._touch(sa.displaceable, sa.classes)

    def class_version(self, cls: str) -> int:
        """How often a displaceable SA of class ``cls`` was added, removed, moved or touched."""
        return self._class_versions.get(cls, 0)

    def replace(self, sa_id: str, *, geometry: BaseGeometry | None = None,
                classes: Iterable[str] | None = None, annotations: dict[str, Any] | None = None) -> SA:
        """Change any SA's geometry, classes (with superclasses) and/or annotations (merged).

        For a static SA this invalidates the STRtree and the class caches.
        """
        old = self._sas[sa_id]
        new = SA(old.id, frozenset(classes) if classes is not None else old.classes,
                 geometry if geometry is not None else old.geometry, old.displaceable,
                 {**old.annotations, **(annotations or {})})
        for cls in old.classes - new.classes:
            for index in (self._by_class, self._moving_by_class) if old.displaceable else (self._by_class,):
                index[cls].remove(sa_id)
                if not index[cls]:
                    del index[cls]
        for cls in new.classes - old.classes:
            self._by_class.setdefault(cls, []).append(sa_id)
            if new.displaceable:
                self._moving_by_class.setdefault(cls, []).append(sa_id)
        self._sas[sa_id] = new
        self._touch(new.displaceable, old.classes | new.classes)
        return new

    # -- lookups --------------------------------------------------------------------------------
    def by_class(self, cls: str) -> SASet:
        """All SAs of class ``cls`` (IRI; subclasses included), static ones first, each in insertion order.

        The static part is cached (with its STRtree) until a static SA changes.
        """
        static = self.static_by_class(cls)
        dynamic = [self._sas[i] for i in self._moving_by_class.get(cls, ())]
        return SASet((*static, *dynamic)) if dynamic else static

    def static_by_class(self, cls: str) -> SASet:
        """The non-displaceable SAs of class ``cls`` (cached SASet, STRtree built on first query)."""
        hit = self._static_cache.get(cls)
        if hit is None:
            hit = SASet(self._sas[i] for i in self._by_class.get(cls, ()) if not self._sas[i].displaceable)
            self._static_cache[cls] = hit
        return hit

    def displaceable_by_class(self, cls: str) -> list[SA]:
        """The displaceable SAs of class ``cls``."""
        return [self._sas[i] for i in self._moving_by_class.get(cls, ())]

    def has_class(self, cls: str) -> bool:
        """Whether any SA is of class ``cls``."""
        return bool(self._by_class.get(cls))

    def query(self, geometry: BaseGeometry, predicate: str = "intersects", cls: str | None = None) -> list[SA]:
        """SAs ``s`` with ``predicate(geometry, s.geometry)`` (an STRtree predicate name), optionally of class ``cls``.

        Static SAs are found through the STRtree, displaceable ones by a scan of the short list.
        """
        if self._static_tree is None:
            static = self.static
            self._static_tree = (STRtree([sa.geometry for sa in static]), static)
        tree, static = self._static_tree
        found = [static[i] for i in tree.query(geometry, predicate=predicate)]
        # the displaceable SAs (of the class, through its index): a scan of all SAs would make every query
        # cost O(map), e.g. a lane lookup per pillar at regeneration
        moving = (self._sas[i] for i in self._moving_by_class.get(cls, ())) if cls is not None else \
            (sa for sa in self._sas.values() if sa.displaceable)
        for sa in moving:
            if _PREDICATE_FN[predicate](geometry, sa.geometry):
                found.append(sa)
        if cls is not None:
            found = [sa for sa in found if cls in sa.classes]
        return found


_PREDICATE_FN: dict[str, Callable[[BaseGeometry, BaseGeometry], bool]] = {
    "intersects": shapely.intersects,
    "within": shapely.within,
    "contains": shapely.contains,
    "overlaps": shapely.overlaps,
    "crosses": shapely.crosses,
    "touches": shapely.touches,
    "covers": shapely.covers,
    "covered_by": shapely.covered_by,
    "contains_properly": shapely.contains_properly,
}
