"""Value checks shared by the knowledge compiler (at load time) and the behavior map (at run time).

Plain Python and shapely only: a parameter value in SI following its :class:`~kgcop.runtime.compiled.ParamType`,
an SA geometry checked for validity and the map bound, a WKT literal parsed safely, the simple polygon of an
injected BA's coordinates. Every failure is an :class:`~kgcop.errors.InvalidInput` naming the node and the fix.
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Sequence
from decimal import Decimal
from typing import Any

import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from kgcop.errors import InvalidInput
from kgcop.runtime import spatial
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.compiled import ParamType, Token
from kgcop.units import MAX_COORDINATE, to_si

#: WKT literals nested deeper than this many parentheses are refused: GEOS parses nested
#: GEOMETRYCOLLECTIONs recursively and crashes the process (a segmentation fault) on deep ones.
MAX_WKT_NESTING: int = 16


def wkt_nesting(text: str) -> int:
    """Deepest parenthesis nesting of a WKT string (``POLYGON ((0 0, ...))`` -> 2)."""
    depth = deepest = 0
    for ch in text:
        if ch == "(":
            depth += 1
            deepest = max(deepest, depth)
        elif ch == ")":
            depth -= 1
    return deepest


def parse_wkt(wkt: str, sa_id: str) -> BaseGeometry:
    text = wkt.strip()
    if text.startswith("<"):  # GeoSPARQL: optional "<crs-iri> " before the WKT
        text = text[text.find(">") + 1:].strip()
    if wkt_nesting(text) > MAX_WKT_NESTING:   # GEOS parses nesting recursively and can crash on it
        raise InvalidInput(f"map SA {sa_id}: WKT nested more than {MAX_WKT_NESTING} levels deep", node=sa_id,
                           fix="write a POLYGON, LINESTRING or POINT (a MULTIPOLYGON at most)")
    try:
        geom = shapely.from_wkt(text)
    except (shapely.errors.GEOSException, ValueError, TypeError) as exc:
        raise InvalidInput(f"map SA {sa_id}: geometry is not readable WKT ({exc})", node=sa_id,
                           fix="write e.g. POLYGON ((0 0, 1 0, 1 1, 0 1, 0 0)) in metres") from None
    return check_geometry(geom, sa_id)


def check_geometry(geom: Any, sa_id: str) -> BaseGeometry:
    if not isinstance(geom, BaseGeometry):
        raise InvalidInput(f"SA {sa_id}: geometry must be a shapely geometry, got {type(geom).__name__}", node=sa_id)
    if geom.is_empty:
        raise InvalidInput(f"SA {sa_id}: geometry is empty", node=sa_id, fix="give it at least one point")
    coords = shapely.get_coordinates(geom)
    if not (coords.size and bool(shapely.is_valid(geom)) and bool((abs(coords) < MAX_COORDINATE).all())):
        reason = shapely.is_valid_reason(geom) if coords.size else "no coordinates"
        raise InvalidInput(f"SA {sa_id}: geometry is not valid ({reason})", node=sa_id,
                           fix="use finite coordinates in metres and rings that do not cross themselves")
    return geom


def convert_value(value: Any, members: list[Any] | None, p: ParamType, where: str, node: str) -> Any:
    """One parameter value in SI following parameter type ``p`` (raises InvalidInput)."""
    if p.kind == "vector2":
        if isinstance(value, str) and members is None:
            if value in p.tokens:
                return Token(value)
            accepted = f" or one of {sorted(p.tokens)}" if p.tokens else ""
            near = difflib.get_close_matches(value[:200], sorted(p.tokens), n=1, cutoff=0.6)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise InvalidInput(f"{where}: {value[:200]!r} is not a direction{hint}", node=node,
                               fix=f"write two numbers in the map frame such as [1, 0]{accepted}")
        if members is None or len(members) != 2:
            raise InvalidInput(f"{where}: {value!r} is not a 2-vector", node=node,
                               fix="write two numbers in the map frame such as [1, 0]")
        nums = list(members)
        try:
            if any(isinstance(n, bool) or not isinstance(n, (int, float, Decimal)) for n in nums):
                raise TypeError("not numbers")
            return spatial.unit_vector([float(n) for n in nums])
        except (ValueError, TypeError):
            raise InvalidInput(f"{where}: {nums!r} is not a non-zero 2-vector", node=node,
                               fix="write two finite numbers, not both zero") from None
    if members is not None:
        raise InvalidInput(f"{where} is a {(p.kind or 'number').replace('_', ' ')} (one number), got a list",
                           node=node, fix='write one number (SI) or a number with a unit, e.g. "0.2 m/s"')
    if p.kind is None:
        raise InvalidInput(f"{where}: parameter type {p.label!r} has no quantity kind", node=node)
    try:
        v = to_si(value, p.kind)
    except InvalidInput as exc:
        raise InvalidInput(f"{where}: {exc.problem.message}", node=node, fix=exc.problem.fix) from None
    if p.kind == "length" and abs(v) >= MAX_COORDINATE:   # areas that large overflow the geometry
        raise InvalidInput(f"{where}: {v:g} m is beyond the map bound of {MAX_COORDINATE:g} m", node=node,
                           fix="write the length in metres (plain numbers are SI)")
    if p.min_inclusive is not None and v < p.min_inclusive:
        what = "cannot be negative" if p.min_inclusive == 0 else f"is below the minimum {p.min_inclusive:g}"
        raise InvalidInput(f"{where}: {value!r} {what}", node=node, fix=f"use a value >= {p.min_inclusive:g}")
    if p.min_exclusive is not None and v <= p.min_exclusive:
        raise InvalidInput(f"{where}: {value!r} must be greater than {p.min_exclusive}", node=node,
                           fix=f"use a value > {p.min_exclusive}")
    return v


def ring_polygon(xs: Any, ys: Any, where: str) -> Polygon:
    """The simple polygon of an injected BA's coordinates (raises InvalidInput)."""
    def numbers(v: Any, name: str) -> list[float]:
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence):
            raise InvalidInput(f"{where}: {name} must be a list of numbers", node=where)
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise InvalidInput(f"{where}: {name} contains {x!r}, not a finite number", node=where,
                                   fix="give finite coordinates in metres")
            out.append(float(x))
        return out
    x, y = numbers(xs, "coordinates_x"), numbers(ys, "coordinates_y")
    if len(x) != len(y):
        raise InvalidInput(f"{where}: coordinates_x has {len(x)} values, coordinates_y {len(y)}", node=where,
                           fix="give one x and one y per vertex")
    pts = list(zip(x, y))
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    if len(set(pts)) < 3:
        raise InvalidInput(f"{where}: a BA needs at least 3 distinct vertices, got {len(set(pts))}", node=where)
    poly = Polygon(pts)
    if not poly.is_valid or poly.area <= 0:
        raise InvalidInput(f"{where}: the ring is not a simple polygon ({shapely.is_valid_reason(poly)})",
                           node=where, fix="list the vertices in order around the area, without crossings")
    return poly


def new_ba(ba_id: str, polygon: Polygon, **fields: Any) -> BehaviorArea:
    """:meth:`BehaviorArea.from_polygon`, reading the ring with numpy (shapely's ``coords.xy`` loops in Python)."""
    xy = shapely.get_coordinates(polygon.exterior)[:-1]
    ba = BehaviorArea(id=ba_id, coordinates_x=tuple(xy[:, 0].tolist()), coordinates_y=tuple(xy[:, 1].tolist()),
                      **fields)
    ba._polygon = polygon
    return ba

