"""Which coordinate reference system (CRS) a map's coordinates are in, for outputs that name it.

kgcop computes in metres in the map frame. A map drawn in QGIS is often in a projected CRS (UTM, a
national grid): its coordinates are metres already and kgcop uses them as they are. ``kgcop behavior-map``
and ``kgcop export`` accept such a CRS (``--crs EPSG:25832``, or the map's own GeoJSON ``crs`` member as
QGIS writes it) and write it into their outputs, so that the results land in the right place in QGIS,
Nav2 or a fleet manager.

What is accepted: a projected CRS whose axes are in metres and whose scale is true to within 1 % over its
area of use (UTM, Gauss-Krüger, LV95, a local ``+proj=aeqd`` / ``+proj=tmerc`` ...). Refused: geographic
CRSs (degrees are not metres; see the map loader for projecting those), feet, and Web Mercator
(EPSG:3857, "metres" that are 1/cos(latitude) too long: 52 % at 49° N).

pyproj (PROJ, with its bundled data, offline) does the work; it is imported only when a CRS is named.
"""
from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kgcop.errors import InvalidInput, UnreadableInput

#: largest relative scale error accepted for "metres" of a projected CRS at the centre of its area of use
MAX_SCALE_ERROR = 0.01
#: map files larger than this are not scanned for a ``crs`` member (the loader refuses them anyway)
_MAX_SCAN_BYTES = 64 * 2**20


@dataclass(frozen=True)
class MapCRS:
    """A checked projected CRS: ``name`` as written into outputs (an OGC URN such as
    ``urn:ogc:def:crs:EPSG::25832`` when the CRS has an authority code, else its WKT2), ``label`` for
    people (``EPSG:25832 (ETRS89 / UTM zone 32N)``), ``source`` where it came from."""

    name: str
    label: str
    source: str

    def geojson_member(self) -> dict[str, Any]:
        """The GeoJSON (2008) ``crs`` member in the form GDAL / QGIS read and write."""
        return {"type": "name", "properties": {"name": self.name}}


def _pyproj() -> Any:
    try:
        import pyproj
    except ImportError:  # pragma: no cover - pyproj is a dependency
        raise InvalidInput("naming a CRS needs the pyproj package", fix="pip install pyproj") from None
    return pyproj


def check_crs(text: str, *, source: str = "--crs", at: tuple[float, float] | None = None) -> MapCRS:
    """Parse and check a projected metric CRS given as ``EPSG:25832``, an OGC URN, a PROJ string or WKT.

    ``at`` is a point of the map in that CRS (x, y): the scale is checked there; without it, over the
    CRS's area of use. Raises :class:`~kgcop.errors.InvalidInput` (naming ``source``) for an unknown CRS,
    a geographic one, one whose axes are not metres, or one whose scale is off by more than
    :data:`MAX_SCALE_ERROR`.
    """
    pyproj = _pyproj()
    where = {"node": source} if source.startswith("--") else {"file": source, "node": "crs"}
    try:
        crs = pyproj.CRS.from_user_input(text)
    except pyproj.exceptions.CRSError:
        raise InvalidInput(f"{text!r} is not a coordinate reference system PROJ knows", **where,
                           fix="name a projected CRS such as EPSG:25832 (ETRS89 / UTM zone 32N)") from None
    code = crs.to_authority()
    label = f"{code[0]}:{code[1]} ({crs.name})" if code else crs.name
    if crs.is_geographic or not crs.is_projected:
        kind = "geographic (degrees)" if crs.is_geographic else "not a projected CRS"
        raise InvalidInput(f"the CRS {label} is {kind}; kgcop computes in metres", **where,
                           fix="reproject the map to a projected CRS in metres (QGIS: Export > Save Features "
                               "As..., CRS e.g. the UTM zone of the site) and name that CRS")
    units = {a.unit_name for a in crs.axis_info}
    if units != {"metre"}:
        raise InvalidInput(f"the CRS {label} has axes in {', '.join(sorted(units))}, not metres", **where,
                           fix="use a projected CRS in metres")
    scale = _worst_scale(pyproj, crs, at)
    if scale is not None and abs(scale - 1.0) > MAX_SCALE_ERROR:
        place = "at the map" if at is not None else "in its area of use"
        raise InvalidInput(f"the CRS {label} is not true to scale: its scale factor {place} is {scale:.3f}, "
                           f"so its distances are {abs(scale - 1) * 100:.0f} % off the distances on the ground "
                           "(Web Mercator and the like)", **where,
                           fix="use a conformal projection with little scale error there, e.g. the UTM zone "
                               "of the site")
    name = f"urn:ogc:def:crs:{code[0]}::{code[1]}" if code else crs.to_wkt()
    return MapCRS(name=name, label=label, source=source)


def _worst_scale(pyproj: Any, crs: Any, at: tuple[float, float] | None) -> float | None:
    """The meridional / parallel scale farthest from 1: at the map point ``at`` (CRS coordinates), else
    over a 5 x 5 grid of the CRS's area of use (latitudes clipped to +-84 deg); None when unknown."""
    try:
        if at is not None:
            to_geo = pyproj.Transformer.from_crs(crs, crs.geodetic_crs, always_xy=True)
            lon, lat = to_geo.transform(*at)
            points = [(lon, lat)]
        elif crs.area_of_use is not None:
            a = crs.area_of_use
            east = a.east if a.east >= a.west else a.east + 360.0
            south, north = max(a.south, -84.0), min(a.north, 84.0)
            points = [(((a.west + (east - a.west) * i / 4) + 180) % 360 - 180, south + (north - south) * j / 4)
                      for i in range(5) for j in range(5)]
        else:
            return None
        proj = pyproj.Proj(crs)
        scales = []
        for lon, lat in points:
            f = proj.get_factors(lon, lat)
            scales += [f.meridional_scale, f.parallel_scale]
    except Exception:  # noqa: BLE001 - PROJ may lack factors for exotic projections: skip the check
        return None
    scales = [s for s in scales if math.isfinite(s)]
    return max(scales, key=lambda s: abs(s - 1.0)) if scales else None


def declared_crs(path: str | Path) -> str | None:
    """The ``crs`` member of a GeoJSON map file (``properties.name`` of a ``name`` CRS), or None when the
    file is not GeoJSON or declares none. Raises :class:`~kgcop.errors.UnreadableInput` for a ``crs``
    member kgcop cannot read."""
    p = Path(path)
    if p.suffix.lower() not in (".geojson", ".json"):
        return None
    try:
        if p.stat().st_size > _MAX_SCAN_BYTES:
            return None
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None  # the loader reports unreadable files with their position
    if not isinstance(doc, dict) or "crs" not in doc:
        return None
    crs = doc["crs"]
    name = crs.get("properties", {}).get("name") if isinstance(crs, dict) and crs.get("type") == "name" \
        and isinstance(crs.get("properties"), dict) else None
    if not isinstance(name, str) or not name:
        raise UnreadableInput('the "crs" member is not {"type": "name", "properties": {"name": ...}}',
                              file=str(p), node="crs",
                              fix='write e.g. "crs": {"type": "name", "properties": {"name": '
                                  '"urn:ogc:def:crs:EPSG::25832"}} or remove it')
    return name


def frame_crs(frame: Any) -> MapCRS | None:
    """The CRS of a local frame that the map loader projected geographic coordinates into (``frame``: the
    :class:`kgcop.knowledge.maps.Frame` of the compiled knowledge, with an ``origin``): its WKT, named
    ``kgcop local frame: metres east/north of LAT, LON``, so that QGIS places the outputs where the map
    is. None for any other frame."""
    if frame is None or getattr(frame, "origin", None) is None:
        return None
    from kgcop.knowledge.maps import local_frame_crs
    crs = local_frame_crs(frame)
    return MapCRS(name=crs.to_wkt(), label=f"{crs.name} (projected from {frame.declared})",
                  source=", ".join(frame.files) or "the map")


def centre_of(geometries: Iterable[Any]) -> tuple[float, float] | None:
    """The centre of the bounding box of ``geometries`` (shapely; empty ones skipped), where a CRS's scale
    is checked; None when there is none."""
    import numpy as np
    import shapely

    geoms = np.array(list(geometries), dtype=object)
    b = shapely.bounds(geoms) if len(geoms) else np.empty((0, 4))
    b = b[np.isfinite(b).all(axis=1)]          # empty geometries have NaN bounds
    if not len(b):
        return None
    return float(b[:, 0].min() + b[:, 2].max()) / 2, float(b[:, 1].min() + b[:, 3].max()) / 2


def resolve_crs(user: str | None, map_files: Iterable[str | Path], *,
                at: tuple[float, float] | None = None, frame: Any = None,
                stored: MapCRS | None = None) -> MapCRS | None:
    """The CRS of a run's outputs: ``user`` (``--crs``) and the ``crs`` members the GeoJSON maps declare
    must agree; None when neither names one (a local map frame in metres). ``at``: a point of the map
    (its centre), where the scale is checked. ``frame``: the frame the map loader read the GeoJSON map
    layers into (``Knowledge.frame``); the files it lists are not read again, and a frame projected around
    an origin (a geographic map read with ``--origin``) is the local CRS of :func:`frame_crs`. A map
    file that declares a geographic CRS and is not such a layer is refused here, as its coordinates would
    be degrees. ``stored``: the CRS a database keeps with its map (``kgcop map push``), for maps read from it.
    """
    given = check_crs(user, at=at) if user is not None else None
    found: MapCRS | None = stored or frame_crs(frame)
    layers = {str(f) for f in getattr(frame, "files", ())}
    if frame is not None and frame.kind == "crs" and frame.declared:
        found = check_crs(frame.declared, source=frame.files[0] if frame.files else "the map", at=at)
    for f in map_files:
        if str(f) in layers:
            continue
        name = declared_crs(f)
        if name is None:
            continue
        this = check_crs(name, source=str(f), at=at)
        if found is not None and not _same(found, this):
            raise InvalidInput(f"the maps declare different CRSs: {found.label} ({found.source}) and "
                               f"{this.label}", file=str(f), node="crs",
                               fix="reproject the maps to one CRS")
        found = found or this
    if given is not None and found is not None and not _same(given, found):
        raise InvalidInput(f"--crs {given.label} differs from the CRS {found.label} that {found.source} declares",
                           node="--crs", fix="leave out --crs or reproject the map")
    return given or found


def _same(a: MapCRS, b: MapCRS) -> bool:
    pyproj = _pyproj()
    return bool(pyproj.CRS.from_user_input(a.name).equals(pyproj.CRS.from_user_input(b.name)))


__all__ = ["MAX_SCALE_ERROR", "MapCRS", "centre_of", "check_crs", "declared_crs", "frame_crs", "resolve_crs"]
