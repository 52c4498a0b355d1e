"""Lanelet2 maps (OSM XML) -> kgcop GeoJSON semantic maps, with the ``lanelet2`` package.

Lanelet2 (FZI / KIT) loads the map and projects it (:class:`lanelet2.projection.LocalCartesianProjector`
at ``origin``: x east, y north, metres, (0, 0) at the origin), resolves the geometry (a lanelet's polygon
is its left bound followed by its right bound reversed; the centreline is computed when absent) and
applies its traffic rules (one-way, speed limits with the precedence of its ``GenericTrafficRules``: a
speed-limit regulatory element, then the lanelet's ``speed_limit`` tag, then the default of its
subtype and location; in m/s). This module only translates the result:

=================================  ===========================================================================
Lanelet2                           kgcop semantic annotation (``SA_type``, classes in ``ontology/lanelet2.ttl``)
=================================  ===========================================================================
lanelet, subtype S                 ``ll2:<S>`` ⊑ ``ll2:Lanelet`` ⊑ ``kg:Lane``; ``direction`` = the unit vector
                                   from the first to the last centreline point when the lanelet is one-way
                                   for the participant
area (multipolygon), subtype S     ``ll2:<S>`` ⊑ ``ll2:Area`` (keepout, parking, freespace, vegetation,
                                   traffic_island, walkway); a building is ``ll2:Building`` ⊑ ``kg:Wall``
speed_limit regulatory element     ``ll2:SpeedLimit``: the union of the lanelets that refer to it, with the
                                   ``speed_limit`` (m/s) Lanelet2's traffic rules give there
right_of_way regulatory element    ``ll2:RightOfWay`` (its right-of-way lanelets) and ``ll2:Yield`` (its yield
                                   lanelets); its stop line (``ref_line``) ``ll2:StopLine`` ⊑ ``kg:StopMarking``
traffic_sign / traffic_light /     ``ll2:TrafficSign`` / ``ll2:TrafficLight`` / ``ll2:AllWayStop`` over the
all_way_stop                       lanelets that refer to it; stop lines as above
=================================  ===========================================================================

Attributes are properties in the ``ll2:`` namespace (``https://w3id.org/kgcop/lanelet2#``; kgcop's own
namespace is reserved for its vocabulary): ``ll2:id`` (the Lanelet2 id), ``ll2:one_way``,
``ll2:speed_limit`` (m/s, Lanelet2's traffic rules) and ``ll2:speed_limit_mandatory`` on lanelets and
speed-limit SAs, ``ll2:refers_from`` (the lanelets of a regulatory element), ``ll2:tag_<key>`` (every OSM
tag as written). Ids are ``lanelet_<id>``, ``area_<id>``, ``speed_limit_<id>``, ``right_of_way_<id>``, ``yield_<id>``,
``stop_line_<id>_<line id>`` (Lanelet2 ids), so an SB can also name one SA directly
(``kg:execute_transformation_on :speed_limit_300``). The output declares its CRS: the ellipsoidal
orthographic projection at the origin (``+proj=ortho``), which is what a local Cartesian (ENU) frame is
on the ground. Lanelet2 is imported only when this runs (``pip install "kgcop[lanelet2]"``).
"""
from __future__ import annotations

import math
import re
import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import LineString, Polygon, mapping
from shapely.geometry.polygon import orient

from kgcop.errors import InvalidInput, KgcopError, UnreadableInput

NS = "https://w3id.org/kgcop/lanelet2#"
#: largest OSM file read (bytes), as for other map files
MAX_OSM_BYTES = 64 * 2**20
#: a lanelet whose centreline turns more than this (deg) gets a warning: a kgcop Lane has one direction
MAX_TURN_DEG = 30.0

_LANELET_SUBTYPES = {"road": "Road", "highway": "Highway", "play_street": "PlayStreet",
                     "emergency_lane": "EmergencyLane", "bus_lane": "BusLane", "bicycle_lane": "BicycleLane",
                     "exit": "Exit", "walkway": "Walkway", "shared_walkway": "SharedWalkway",
                     "crosswalk": "Crosswalk", "stairs": "Stairs"}
_AREA_SUBTYPES = {"parking": "Parking", "freespace": "Freespace", "vegetation": "Vegetation",
                  "keepout": "Keepout", "building": "Building", "traffic_island": "TrafficIsland",
                  "walkway": "WalkwayArea"}
_REGELEM_SUBTYPES = {"speed_limit": "SpeedLimit", "right_of_way": "RightOfWay", "traffic_sign": "TrafficSign",
                     "traffic_light": "TrafficLight", "all_way_stop": "AllWayStop"}
PARTICIPANTS = {"vehicle": "Vehicle", "car": "VehicleCar", "bus": "VehicleBus", "truck": "VehicleTruck",
                "bicycle": "Bicycle", "pedestrian": "Pedestrian"}


@dataclass
class LaneletImport:
    """The result of an import: the GeoJSON ``document``, ``warnings`` for people, counts per class."""

    document: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)


def _lanelet2() -> Any:
    try:
        import lanelet2
        import lanelet2.io
        import lanelet2.projection
        import lanelet2.traffic_rules
    except ImportError:
        raise InvalidInput("importing Lanelet2 maps needs the lanelet2 package", node="lanelet2",
                           fix='pip install "kgcop[lanelet2]" (or pip install lanelet2)') from None
    return lanelet2


def _key(k: str) -> str:
    """A Lanelet2 attribute as a GeoJSON property key: an IRI in the ``ll2:`` namespace (keys in kgcop's
    own namespace are reserved for its vocabulary; kgcop keeps the others in the graph and ignores them)."""
    return NS + re.sub(r"[^A-Za-z0-9_]", "_", k)


def _tags(attrs: Any, skip: Iterable[str] = ("type",)) -> dict[str, str]:
    """The primitive's OSM tags, as ``ll2:tag_<key>`` properties (strings as written)."""
    return {_key("tag_" + k): str(v) for k, v in sorted(dict(attrs).items()) if k not in skip}


def _polygon(points: Iterable[Any]) -> Polygon | None:
    coords = [(float(p.x), float(p.y)) for p in points]
    if len(coords) >= 2 and coords[0] == coords[-1]:
        coords = coords[:-1]
    if len(coords) < 3:
        return None
    poly = Polygon(coords)
    if not poly.is_valid or poly.area <= 0:
        return None
    return orient(poly, sign=1.0)


def _geometry(geom: Any) -> dict[str, Any]:
    geom = shapely.set_precision(geom, 1e-6)  # micrometres: the OSM degrees carry no more
    if geom.geom_type == "Polygon":
        geom = orient(geom, sign=1.0)
    elif geom.geom_type == "MultiPolygon":
        geom = shapely.MultiPolygon([orient(p, sign=1.0) for p in geom.geoms])
    return mapping(geom)


def import_lanelet2(path: str | Path, origin: tuple[float, float], *, participant: str = "vehicle",
                    ignore_errors: bool = False) -> LaneletImport:
    """Read the Lanelet2 OSM map ``path`` projected at ``origin`` = (lat, lon) (degrees, WGS 84) and
    translate it (module docstring). ``participant`` chooses Lanelet2's traffic rules (German rules; one of
    :data:`PARTICIPANTS`). Load errors Lanelet2 reports make it an :class:`~kgcop.errors.UnreadableInput`
    unless ``ignore_errors`` (then they are warnings and what loaded is translated)."""
    lat, lon = origin
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise InvalidInput(f"origin {lat}, {lon} is not a latitude, longitude in degrees", node="--origin",
                           fix="give --origin LAT,LON, e.g. --origin 49.0,8.4")
    if participant not in PARTICIPANTS:
        raise InvalidInput(f"participant {participant!r} is unknown", node="--participant",
                           fix=f"use one of {', '.join(PARTICIPANTS)}")
    p = Path(path)
    name = str(p)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise UnreadableInput(f"cannot read the Lanelet2 map: {exc.strerror}", file=name,
                              fix="check the path") from None
    if size > MAX_OSM_BYTES:
        raise UnreadableInput(f"the map is {size / 2**20:.0f} MiB, more than the {MAX_OSM_BYTES // 2**20} MiB "
                              "kgcop reads", file=name, fix="cut the map to the site")
    if p.suffix.lower() != ".osm":
        raise UnreadableInput("a Lanelet2 map must be an OSM XML file (.osm)", file=name,
                              fix="export the map from JOSM or Lanelet2 as .osm")
    ll2 = _lanelet2()
    projector = ll2.projection.LocalCartesianProjector(ll2.io.Origin(lat, lon))
    try:
        lmap, errors = ll2.io.loadRobust(name, projector)
    except RuntimeError as exc:
        raise UnreadableInput(f"Lanelet2 cannot read the map: {str(exc).strip()[:300]}", file=name,
                              fix="check that it is a Lanelet2 OSM map (lanelet2_maps/README.md)") from None
    errors = [e.strip().lstrip("- ").strip() for e in errors if e.strip() and not e.startswith("Errors ocurred")]
    result = LaneletImport(document={})
    if errors and not ignore_errors:
        shown = "; ".join(errors[:5]) + (f"; and {len(errors) - 5} more" if len(errors) > 5 else "")
        raise UnreadableInput(f"Lanelet2 reports {len(errors)} error(s) in the map: {shown}", file=name,
                              fix="fix the map (JOSM with the Lanelet2 validator) or pass --ignore-errors to "
                                  "import what loaded")
    result.warnings += [f"Lanelet2: {e}" for e in errors]
    tr = ll2.traffic_rules
    rules = tr.create(tr.Locations.Germany, getattr(tr.Participants, PARTICIPANTS[participant]))

    features: list[dict[str, Any]] = []
    polys: dict[int, Polygon] = {}            # lanelet or area id -> polygon
    users: dict[int, list[int]] = {}          # regulatory element id -> lanelet/area ids that refer to it

    def add(fid: str, cls: str, geom: Any, props: dict[str, Any]) -> None:
        features.append({"type": "Feature", "id": fid,
                         "properties": {"id": fid, "SA_type": NS + cls, **props}, "geometry": _geometry(geom)})
        result.counts[cls] = result.counts.get(cls, 0) + 1

    for ll in sorted(ll2_iter(lmap.laneletLayer), key=lambda x: x.id):
        poly = _polygon(ll.polygon2d())
        if poly is None:
            result.warnings.append(f"lanelet {ll.id}: its bounds do not make a simple polygon; skipped")
            continue
        polys[ll.id] = poly
        for r in ll.regulatoryElements:
            users.setdefault(r.id, []).append(ll.id)
        attrs = dict(ll.attributes)
        subtype = attrs.get("subtype", "road")
        props: dict[str, Any] = {_key("id"): ll.id}
        one_way = bool(rules.isOneWay(ll))
        props[_key("one_way")] = one_way
        if one_way:
            c = [(float(q.x), float(q.y)) for q in ll.centerline]
            dx, dy = c[-1][0] - c[0][0], c[-1][1] - c[0][1]
            n = math.hypot(dx, dy)
            if n > 0:
                props["direction"] = [round(dx / n, 9), round(dy / n, 9)]
                turn = _turn(c)
                if turn > MAX_TURN_DEG:
                    result.warnings.append(f"lanelet {ll.id} turns by {turn:.0f} deg; a kgcop Lane has one "
                                           "direction (first to last centreline point): split the lanelet")
        sl = rules.speedLimit(ll)
        if math.isfinite(sl.speedLimitMPS) and sl.speedLimitMPS > 0:
            props[_key("speed_limit")] = round(float(sl.speedLimitMPS), 6)
            props[_key("speed_limit_mandatory")] = bool(sl.isMandatory)
        props.update(_tags(attrs))
        cls = _LANELET_SUBTYPES.get(subtype)
        if cls is None:
            result.warnings.append(f"lanelet {ll.id}: subtype {subtype!r} is not a Lanelet2 lanelet subtype; "
                                   "imported as ll2:Lanelet")
            cls = "Lanelet"
        add(f"lanelet_{ll.id}", cls, poly, props)

    for area in sorted(ll2_iter(lmap.areaLayer), key=lambda x: x.id):
        outer = _polygon(area.outerBoundPolygon())
        if outer is None:
            result.warnings.append(f"area {area.id}: its outer bound is not a simple polygon; skipped")
            continue
        holes = [h for h in (_polygon(ib) for ib in area.innerBoundPolygons()) if h is not None]
        poly = Polygon(outer.exterior.coords, [h.exterior.coords for h in holes]) if holes else outer
        if not poly.is_valid:
            result.warnings.append(f"area {area.id}: its holes do not lie inside it; skipped")
            continue
        polys[area.id] = poly
        for r in area.regulatoryElements:
            users.setdefault(r.id, []).append(area.id)
        attrs = dict(area.attributes)
        subtype = attrs.get("subtype", "")
        cls = _AREA_SUBTYPES.get(subtype, "Area")
        if cls == "Area":
            result.warnings.append(f"area {area.id}: subtype {subtype!r} has no kgcop class; imported as ll2:Area")
        add(f"area_{area.id}", cls, poly, {_key("id"): area.id, **_tags(attrs)})

    for reg in sorted(ll2_iter(lmap.regulatoryElementLayer), key=lambda x: x.id):
        attrs = dict(reg.attributes)
        subtype = attrs.get("subtype", "")
        cls = _REGELEM_SUBTYPES.get(subtype)
        if cls is None:
            result.warnings.append(f"regulatory element {reg.id}: subtype {subtype!r} is not imported")
            continue
        base = {_key("id"): reg.id, **_tags(attrs)}
        params = {k: list(v) for k, v in reg.parameters.items()}
        if subtype == "right_of_way":
            groups = [("RightOfWay", "right_of_way", [x.id for x in params.get("right_of_way", [])]),
                      ("Yield", "yield", [x.id for x in params.get("yield", [])])]
        else:
            groups = [(cls, subtype, users.get(reg.id, []))]
        for gcls, prefix, ids in groups:
            parts = [polys[i] for i in ids if i in polys]
            if not parts:
                result.warnings.append(f"regulatory element {reg.id} ({subtype}): no imported lanelet or area "
                                       f"refers to it as {prefix}; no {gcls} SA")
                continue
            props = dict(base, **{_key("refers_from"): [f"lanelet_{i}" if lmap.laneletLayer.exists(i) else f"area_{i}"
                                                           for i in ids]})
            if subtype == "speed_limit":
                limits = {round(float(rules.speedLimit(lmap.laneletLayer[i]).speedLimitMPS), 6)
                          for i in ids if lmap.laneletLayer.exists(i)}
                if len(limits) == 1:
                    props[_key("speed_limit")] = limits.pop()
                elif limits:
                    result.warnings.append(f"speed limit {reg.id}: its lanelets have different limits "
                                           f"({', '.join(map(str, sorted(limits)))} m/s); no speed_limit value")
            add(f"{prefix}_{reg.id}", gcls, shapely.union_all(parts), props)
        for line in params.get("ref_line", []):
            coords = [(float(q.x), float(q.y)) for q in line]
            if len(coords) >= 2:
                add(f"stop_line_{reg.id}_{line.id}", "StopLine", LineString(coords),
                    {_key("id"): line.id, _key("regulatory_element"): f"{prefix}_{reg.id}", **_tags(line.attributes)})

    crs = f"+proj=ortho +lat_0={lat!r} +lon_0={lon!r} +datum=WGS84 +units=m +no_defs +type=crs"
    result.document = {
        "type": "FeatureCollection", "name": p.stem,
        "description": f"imported from the Lanelet2 map {p.name} by kgcop import lanelet2; metres east/north of "
                       f"the origin {lat}, {lon} (Lanelet2's LocalCartesianProjector)",
        "crs": {"type": "name", "properties": {"name": _crs_wkt(crs, f"kgcop local frame: metres east/north of "
                                                                       f"{lat}, {lon} (Lanelet2 LocalCartesian)")}},
        "origin": {"lat": lat, "lon": lon},
        "features": features,
    }
    if not features:
        result.warnings.append("the map holds no lanelet, area or regulatory element kgcop imports")
    return result


def ll2_iter(layer: Any) -> list[Any]:
    """The primitives of a Lanelet2 layer as a list."""
    return list(layer)


def _turn(c: list[tuple[float, float]]) -> float:
    """The largest heading change (deg) between the first segment and any later one of a polyline."""
    segs = [(b[0] - a[0], b[1] - a[1]) for a, b in pairwise(c) if (b[0] - a[0], b[1] - a[1]) != (0.0, 0.0)]
    if len(segs) < 2:
        return 0.0
    h0 = math.atan2(segs[0][1], segs[0][0])
    return max(abs(math.degrees((math.atan2(s[1], s[0]) - h0 + math.pi) % (2 * math.pi) - math.pi)) for s in segs)


def _crs_wkt(proj_string: str, name: str) -> str:
    """The WKT2 of a PROJ CRS string, with ``name``."""
    import pyproj
    d = pyproj.CRS.from_user_input(proj_string).to_json_dict()
    d["name"] = name
    return str(pyproj.CRS.from_json_dict(d).to_wkt())


def write_import(result: LaneletImport, out: str | Path) -> list[Path]:
    """Write the GeoJSON map to ``out`` and the class declarations (``ontology/lanelet2.ttl``) next to it
    as ``<stem>.lanelet2.ttl``; returns the paths written."""
    import json

    from kgcop.resources import lanelet2_classes_path

    out = Path(out)
    classes = out.with_name(out.stem + ".lanelet2.ttl")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result.document, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        shutil.copyfile(lanelet2_classes_path(), classes)
    except OSError as exc:
        raise KgcopError(f"cannot write the map: {exc}", file=str(exc.filename or out),
                         fix="choose a writable --out path") from None
    return [out, classes]


__all__ = ["NS", "PARTICIPANTS", "LaneletImport", "import_lanelet2", "write_import"]
