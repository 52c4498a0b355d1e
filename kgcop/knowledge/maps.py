"""Semantic maps as map layers: a GeoJSON FeatureCollection read straight into shapely geometry.

A GeoJSON map does not go through JSON-LD, RDF and SPARQL: :func:`read_geojson` reads the file into a
:class:`MapLayer` (ids, ``SA_type`` names, shapely geometries, ``displaceable`` values, annotations), and
:func:`layer_sas` turns a layer into the runtime's :class:`~kgcop.runtime.spatial.SA` values with the compiled
:class:`~kgcop.runtime.compiled.Vocabulary`, so that ``SA_type`` resolves like every other class name
(a kgcop class, or the one application class with that local name, e.g. ``:Obstacle rdfs:subClassOf
kg:Pillar`` declared in a Turtle file). The RDF graph keeps what the semantic behaviors' queries need
(ontology, control knowledge, SB files, RDF maps); :func:`kgcop.knowledge.graph.load_sources` returns both
and :func:`kgcop.knowledge.compiler.compile_knowledge` takes the layers as ``maps=``.

What is read, and what is checked (the format: ``docs/map-format.md``, ``kgcop/schemas/map.schema.json``):

* The structure is checked feature by feature with the very checks (and messages) of the JSON-LD reading
  (:func:`kgcop.knowledge.io.geojson_feature`): a FeatureCollection of Feature objects with ``properties``,
  a unique ``id`` that is a valid name, an ``SA_type``, ``displaceable`` true or false.
* Properties: ``id``, ``SA_type``, ``displaceable``, ``direction`` (a lane's driving direction, two numbers)
  and ``label`` are the map format's; other plain keys (letters, digits, ``_ - .``) with text, number or
  boolean values are kept for ``kgcop validate``, which reports them as unknown keys, as it does for any key
  outside the kgcop vocabulary. A file whose properties use JSON-LD (an object or nested array as a value,
  a prefixed or full IRI as a key, a key of the kgcop vocabulary other than the map format's) is not a map
  layer: :func:`read_geojson` returns None and the file is read through JSON-LD as before
  (:func:`kgcop.knowledge.io.load_file`), so nothing written in it changes meaning.
* Geometry goes straight to shapely with its vectorised constructors; positions must be 2 or 3 numbers
  (a third, the height, is dropped: kgcop maps are planar), rings closed and of 4 positions or more. Every
  geometry is checked (finite, within :data:`kgcop.units.MAX_COORDINATE`, GEOS-valid) in a few array
  operations. A feature that fails is diagnosed with :func:`kgcop.knowledge.validate.check_wkt`, the
  check of the RDF reading, so the messages are the same; its geometry is None and the problem is kept in
  :attr:`MapLayer.geometry_problems` (``kgcop validate`` reports it, compiling refuses it).
* Coordinates are metres in the map frame. A ``crs`` member (``{"type": "name", "properties": {"name":
  ...}}`` as QGIS/GDAL write it, or the name as a string) naming a geographic CRS (CRS84, EPSG:4326, ...)
  needs a local origin (the ``origin`` member ``{"lat": ..., "lon": ...}`` or ``--origin LAT,LON``); the
  coordinates are then projected with pyproj into the local metric frame of that origin (azimuthal
  equidistant on the map's own datum: x east, y north, metres; a projection only, no datum shift and no
  grid files; PROJ's network access is switched off). A projected CRS whose axes are metres and whose scale at the map is
  within 1 % of true (UTM, national grids) is taken as it is; one that is not (EPSG:3857 Web Mercator: 1.5×
  at 49° N) is treated like a geographic one. No ``crs``: the map is in kgcop's local metric frame.

Bounded work: a map file holds at most :data:`MAX_MAP_FEATURES` features and :data:`MAX_MAP_VERTICES`
positions, one feature at most :data:`MAX_FEATURE_VERTICES` (besides the 32 MiB of every file). These
replace, for GeoJSON maps, the RDF statement bound of the JSON-LD reading.
"""
from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
import shapely

from kgcop.errors import InvalidInput, KgcopError, UnreadableInput, UnsafeInput
from kgcop.knowledge import io
from kgcop.units import MAX_COORDINATE

#: Most features one GeoJSON map file may hold (a 100,000-SA warehouse is 22 MB and loads in seconds).
MAX_MAP_FEATURES: int = 250_000
#: Most positions (vertices, counted as written: a closed ring's last position too) of one map file.
MAX_MAP_VERTICES: int = 2_500_000
#: Most positions of one feature's geometry: a behavior area made from it is evaluated by the monitors and
#: handed to the MPC, so one feature cannot be a traced outline of a whole building.
MAX_FEATURE_VERTICES: int = 20_000
#: a projected CRS whose scale at the map differs from 1 by more than this is not taken as metres
MAX_SCALE_ERROR: float = 0.01

#: property keys with a meaning of their own in a map file
RESERVED_KEYS = frozenset({"id", "SA_type", "displaceable"})
#: annotations of the map format, read onto the SAs (``direction`` a unit 2-tuple, ``label`` as written)
ANNOTATION_KEYS = ("direction", "label")
#: a key that JSON-LD would expand to ``kg:<key>`` without a change of meaning
_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_\-.]*\Z")
_SCALARS = (str, int, float, bool)

GEOMETRY_FIX = ('write a GeoJSON geometry such as {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 2], '
                '[0, 2], [0, 0]]]} (metres, map frame, the first position repeated last)')


# ------------------------------------------------------------------------------------------------------
# The layer
# ------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Frame:
    """The coordinate frame a map layer's geometry is in after reading.

    ``kind`` is ``"local"`` (kgcop's metric map frame; ``origin`` = (lat, lon) when the file's coordinates
    were projected into the local frame of that origin) or ``"crs"`` (a projected metric CRS taken as it is,
    ``crs`` its name)."""

    kind: str = "local"
    origin: tuple[float, float] | None = None
    crs: str | None = None
    #: what the file's ``crs`` member named (None: none)
    declared: str | None = None
    #: the map files in this frame (set on the frame of several layers: :func:`common_frame`)
    files: tuple[str, ...] = ()

    def describe(self) -> str:
        if self.kind == "crs":
            return f"the projected CRS {self.crs} (metres, taken as they are)"
        if self.origin is not None:
            return (f"the local metric frame at latitude {self.origin[0]:g}, longitude {self.origin[1]:g} "
                    f"(x east, y north; projected from {self.declared})")
        return "kgcop's local metric map frame"


@dataclass(eq=False)
class MapLayer:
    """The semantic annotations of one GeoJSON map file, column by column (index ``i`` = feature ``i``).

    ``ids`` are the SA ids (the feature ids as the runtime names them), ``sa_types`` the ``SA_type`` names
    as written, ``geometries`` shapely geometries in metres (None where the geometry is unusable: see
    ``geometry_problems``, ``i -> (message, fix)``), ``displaceable`` the stated values (None: the class
    decides), ``annotations`` the map format's annotations as written (``direction`` a list),
    ``extra_keys`` the other property keys per feature (``i -> keys``: not in the map format).
    """

    file: str
    ids: list[str]
    sa_types: list[str]
    geometries: list[Any]
    displaceable: list[bool | None]
    annotations: list[dict[str, Any]]
    extra_keys: dict[int, list[str]] = field(default_factory=dict)
    geometry_problems: dict[int, tuple[str, str]] = field(default_factory=dict)
    frame: Frame = field(default_factory=Frame)
    vertices: int = 0
    #: the parsed document (kept for ``kgcop validate``'s schema check; None once dropped)
    document: Any = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.ids)

    def index(self) -> dict[str, int]:
        """Feature index by SA id."""
        return {sid: i for i, sid in enumerate(self.ids)}


class NotAMapLayer(Exception):
    """A GeoJSON file that uses JSON-LD in its properties: read it through JSON-LD (``reason`` says why)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


# ------------------------------------------------------------------------------------------------------
# Reading
# ------------------------------------------------------------------------------------------------------

@lru_cache(maxsize=1)
def _vocabulary_keys() -> frozenset[str]:
    """Keys that mean something in the kgcop vocabulary (context terms and kgcop names): as a feature property
    other than the map format's they would change the JSON-LD reading of the feature, so such a file is read
    through JSON-LD."""
    from rdflib import URIRef

    from kgcop.knowledge.graph import bundled_parts
    from kgcop.knowledge.vocab import KG

    names = {k for k in io._bundled_context() if not k.startswith("@")}
    for _, g in bundled_parts():
        for s in g.subjects(unique=True):
            if isinstance(s, URIRef) and str(s).startswith(str(KG)):
                names.add(str(s)[len(str(KG)):])
    return frozenset(names - set(ANNOTATION_KEYS) - RESERVED_KEYS)


def is_geojson(path: str, doc: Any) -> bool:
    """Whether a parsed ``.json`` / ``.geojson`` file is a GeoJSON map (not JSON-LD)."""
    return str(path).lower().endswith(".geojson") or (
        isinstance(doc, dict) and doc.get("type") == "FeatureCollection" and "@context" not in doc)


def read_geojson(path: str, *, origin: tuple[float, float] | None = None, text_doc: tuple[str, Any] | None = None,
                 keep_document: bool = False) -> MapLayer:
    """Read the GeoJSON map ``path`` into a :class:`MapLayer` (see the module docstring).

    ``origin`` = (lat, lon) is the local origin for maps in a geographic CRS (it overrides the file's
    ``origin`` member). ``text_doc`` is the file's text and parsed JSON when already read
    (:func:`kgcop.knowledge.io.read_json`). Raises :class:`NotAMapLayer` when the file must be read
    through JSON-LD, :class:`~kgcop.errors.UnreadableInput` / :class:`~kgcop.errors.UnsafeInput` like the
    JSON-LD reading for a file that is not a usable map, and for one beyond the bounds.
    """
    name = str(path)
    _, doc = text_doc if text_doc is not None else io.read_json(path)
    features = io.geojson_features(doc, name)
    if len(features) > MAX_MAP_FEATURES:
        raise UnreadableInput(
            f"the map holds {len(features)} features, more than the {MAX_MAP_FEATURES} kgcop reads from one map "
            "file", file=name, fix="split the map into several files (kgcop reads them together), or leave out "
                                   "features no semantic behavior uses")
    frame_spec = _frame_spec(doc, name, origin)
    vocab_keys = _vocabulary_keys()
    ids: list[str] = []
    sa_types: list[str] = []
    disp: list[bool | None] = []
    annotations: list[dict[str, Any]] = []
    extra: dict[int, list[str]] = {}
    geoms_json: list[Any] = []
    seen: set[str] = set()
    check_text = io._check_text
    surrogate = io._SURROGATES.search
    for i, feat in enumerate(features):
        fid, props, sa_type = io.geojson_feature(i, feat, name, seen)
        if surrogate(fid):
            check_text(fid, name, None)
        if surrogate(sa_type):
            check_text(sa_type, name, fid)
        if io._BAD_IRI_CHARS.search(sa_type):
            raise UnreadableInput(
                f"feature #{i} ({fid}): SA_type {sa_type!r} is not a class name (it contains spaces, control "
                "characters or one of <>\"{}|\\^`)", file=name, node=fid,
                fix='write the name of a class, e.g. "SA_type": "Lane", or its full IRI')
        ann: dict[str, Any] = {}
        keys: list[str] | None = None
        for key, value in props.items():
            if key in RESERVED_KEYS:
                continue
            io.geojson_property(i, fid, key, value, name)
            if surrogate(key):
                check_text(key, name, fid)
            if key in ANNOTATION_KEYS:
                if key == "direction":
                    items = value if isinstance(value, list) else [value]
                    if not all(type(v) in _SCALARS for v in items):
                        raise NotAMapLayer(f"feature {fid}: its direction holds a nested value")
                    for v in items:
                        if type(v) is str and surrogate(v):
                            check_text(v, name, fid)
                    ann[key] = list(items)
                else:
                    if type(value) not in _SCALARS:
                        raise NotAMapLayer(f"feature {fid}: property {key!r} holds a JSON value that is no text, "
                                           "number or boolean")
                    if type(value) is str and surrogate(value):
                        check_text(value, name, fid)
                    ann[key] = value
                continue
            if not _PLAIN_KEY.match(key) or key in vocab_keys:
                raise NotAMapLayer(f"feature {fid}: property key {key!r} is read as JSON-LD")
            if type(value) not in _SCALARS:
                raise NotAMapLayer(f"feature {fid}: property {key!r} holds a JSON value that is no text, number "
                                   "or boolean")
            if type(value) is str and surrogate(value):
                check_text(value, name, fid)
            if keys is None:
                keys = extra.setdefault(i, [])
            keys.append(key)
        ids.append(_sa_id(fid))
        sa_types.append(sa_type)
        disp.append(props.get("displaceable"))
        annotations.append(ann)
        geoms_json.append(feat.get("geometry"))
    geometries, problems, frame, n_vertices = _geometries(geoms_json, ids, name, frame_spec)
    return MapLayer(file=name, ids=ids, sa_types=sa_types, geometries=geometries, displaceable=disp,
                    annotations=annotations, extra_keys=extra, geometry_problems=problems, frame=frame,
                    vertices=n_vertices, document=doc if keep_document else None)


def _sa_id(fid: str) -> str:
    """The SA id of a feature id: the id itself, unless it is an IRI or a relative reference, which JSON-LD
    resolves against the application namespace (``kg:X`` -> ``X``, ``../x`` -> its resolution)."""
    if ":" not in fid and fid[0] not in "#/?." and "/" not in fid:
        return fid
    from rdflib import URIRef

    from kgcop.knowledge.names import short_id
    return short_id(URIRef(_context().resolve(fid)))


@lru_cache(maxsize=1)
def _context() -> Any:
    from rdflib.plugins.shared.jsonld.context import Context

    from kgcop.knowledge.vocab import APP
    ctx = Context(base=str(APP), version=1.1)
    ctx.load(io._bundled_context(), str(APP))
    return ctx


# ------------------------------------------------------------------------------------------------------
# Coordinates: crs, origin, projection
# ------------------------------------------------------------------------------------------------------

@dataclass
class _FrameSpec:
    declared: str | None = None
    crs: Any = None                    # pyproj CRS
    origin: tuple[float, float] | None = None
    origin_from: str = ""
    geographic: bool = False


def parse_origin(value: Any, where: str, name: str | None = None) -> tuple[float, float]:
    """``(lat, lon)`` of an ``origin`` member ``{"lat": .., "lon": ..}`` (or a ``(lat, lon)`` pair);
    UnreadableInput naming ``where`` otherwise."""
    fix = 'write "origin": {"lat": 49.0069, "lon": 8.4037} (degrees, WGS 84)'
    if isinstance(value, Mapping):
        extra = sorted(set(value) - {"lat", "lon"})
        if extra or "lat" not in value or "lon" not in value:
            raise UnreadableInput(f"{where} must have exactly the members lat and lon"
                                  + (f" (found {', '.join(map(repr, extra))})" if extra else ""),
                                  file=name, node="origin", fix=fix)
        lat, lon = value["lat"], value["lon"]
    elif isinstance(value, (tuple, list)) and len(value) == 2:
        lat, lon = value
    else:
        raise UnreadableInput(f"{where} is not a latitude and longitude", file=name, node="origin", fix=fix)
    for label, v, bound in (("latitude", lat, 90.0), ("longitude", lon, 180.0)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > bound:
            raise UnreadableInput(f"{where}: {label} {v!r} is not a number of degrees within ±{bound:g}",
                                  file=name, node="origin", fix=fix)
    return float(lat), float(lon)


def _crs_name(member: Any, name: str) -> str:
    if isinstance(member, str) and member:
        return member
    if isinstance(member, Mapping):
        kind = member.get("type")
        props = member.get("properties")
        if kind == "link":
            raise UnsafeInput("the crs member links to a CRS definition elsewhere; kgcop never fetches it",
                              file=name, node="crs",
                              fix='name the CRS instead: "crs": {"type": "name", "properties": {"name": '
                                  '"urn:ogc:def:crs:EPSG::25832"}}')
        if kind == "name" and isinstance(props, Mapping) and isinstance(props.get("name"), str) and props["name"]:
            return props["name"]
    raise UnreadableInput("the crs member is not a named CRS", file=name, node="crs",
                          fix='write "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::25832"}} '
                              "(as QGIS writes it), or leave it out for coordinates in metres in the map frame")


#: a CRS written as WKT (what ``kgcop import lanelet2`` and GDAL write for a CRS without an authority code)
_WKT_CRS = re.compile(r"(PROJCRS|PROJCS|GEOGCRS|GEOGCS|GEODCRS|COMPOUNDCRS|COMPD_CS|BOUNDCRS)\[")


def _crs_text_ok(declared: str) -> bool:
    """Whether a ``crs`` name is one kgcop hands to PROJ: a name, URN or PROJ string of at most 2000
    characters, none of them a control character or one an IRI may not hold (spaces aside), or a WKT
    definition of at most 20,000 characters without control characters."""
    if _WKT_CRS.match(declared):
        return len(declared) <= 20_000 and not re.search(r"[\x00-\x08\x0b-\x1f\x7f]", declared)
    plain = declared.replace(" ", "")
    return len(declared) <= 2000 and io._BAD_IRI_CHARS.sub("", plain) == plain


def _frame_spec(doc: Mapping[str, Any], name: str, origin: tuple[float, float] | None) -> _FrameSpec:
    spec = _FrameSpec()
    file_origin = doc.get("origin")
    if origin is not None:
        spec.origin, spec.origin_from = origin, "--origin"
    elif file_origin is not None:
        spec.origin, spec.origin_from = parse_origin(file_origin, "the origin member", name), "the file's origin"
    if "crs" not in doc:
        return spec
    declared = _crs_name(doc["crs"], name)
    if not _crs_text_ok(declared):
        raise UnreadableInput(f"the crs name {declared[:80]!r} is not a CRS name", file=name, node="crs",
                              fix='write e.g. "urn:ogc:def:crs:EPSG::25832" or "EPSG:25832"')
    from pyproj import CRS, network
    from pyproj.exceptions import CRSError
    network.set_network_enabled(active=False)   # PROJ never fetches grids or definitions for kgcop
    try:
        crs = CRS.from_user_input(declared)
    except CRSError as exc:
        raise UnreadableInput(f"the crs {declared!r} is not a coordinate reference system kgcop knows "
                              f"({str(exc).splitlines()[0][:200]})", file=name, node="crs",
                              fix='name an EPSG or OGC CRS, e.g. "urn:ogc:def:crs:EPSG::25832", or leave the crs '
                                  "out for coordinates in metres in the map frame") from None
    if crs.is_compound:
        crs = crs.sub_crs_list[0]
    spec.declared, spec.crs = declared, crs
    if crs.is_geographic:
        spec.geographic = True
        if spec.origin is None:
            raise UnreadableInput(
                f"the map's coordinates are longitude and latitude in degrees (crs {declared}), but kgcop maps are "
                "in metres: without a local origin the degrees would be used as metres", file=name, node="crs",
                fix='give the local origin of the map frame: --origin LAT,LON on the command line, or '
                    '"origin": {"lat": 49.0069, "lon": 8.4037} in the file; kgcop then projects the coordinates '
                    "into metres around it (x east, y north)")
        return spec
    units = {a.unit_name for a in crs.axis_info}
    if not units <= {"metre", "meter"}:
        raise UnreadableInput(f"the crs {declared} ({crs.name}) has axes in {', '.join(sorted(units))}, not metres",
                              file=name, node="crs",
                              fix="reproject the map into a metric CRS (e.g. UTM) or into longitude/latitude "
                                  "(EPSG:4326, then give --origin)")
    return spec


def check_rdf_reading_frame(doc: Mapping[str, Any], name: str, reason: str,
                            origin: tuple[float, float] | None = None) -> None:
    """A GeoJSON file that is read through JSON-LD (:class:`NotAMapLayer`, ``reason``) keeps its coordinates
    as written: refuse it when its ``crs`` says they are degrees, which that reading cannot project."""
    if "crs" not in doc:
        return
    spec = _frame_spec(doc, name, origin)      # refuses degrees without an origin, unknown CRSs, feet
    if spec.geographic:
        raise UnreadableInput(
            f"the map's coordinates are longitude and latitude (crs {spec.declared}), but it is read through "
            f"JSON-LD ({reason}), which takes coordinates as metres and cannot project them", file=name,
            node="crs", fix="write the properties in the map format (docs/map-format.md: id, SA_type, "
                            "displaceable, direction, label and plain keys), so that kgcop projects the map, "
                            "or reproject it into a metric CRS")


def _transformer(spec: _FrameSpec) -> Any:
    lat, lon = spec.origin  # type: ignore[misc]
    return _local_transformer(spec.crs.to_wkt(), lat, lon)


@lru_cache(maxsize=8)
def _local_transformer(crs_wkt: str, lat: float, lon: float) -> Any:
    """From the CRS ``crs_wkt`` into the local frame at (lat, lon): an azimuthal equidistant projection on the
    map's own geodetic datum, so the transformation is a projection only (no datum shift, no grid files)."""
    from pyproj import CRS, Transformer
    from pyproj.crs import ProjectedCRS
    from pyproj.crs.coordinate_operation import AzimuthalEquidistantConversion
    src = CRS.from_wkt(crs_wkt)
    local = ProjectedCRS(conversion=AzimuthalEquidistantConversion(latitude_natural_origin=lat,
                                                                   longitude_natural_origin=lon),
                         geodetic_crs=src.geodetic_crs)
    return Transformer.from_crs(src, local, always_xy=True)


def local_frame_transformer(crs: str, origin: tuple[float, float]) -> Any:
    """The pyproj transformer kgcop uses from ``crs`` into the local metric frame at ``origin`` = (lat, lon)
    (``always_xy``: x, y = longitude, latitude in, metres east, north out)."""
    from pyproj import CRS
    return _local_transformer(CRS.from_user_input(crs).to_wkt(), float(origin[0]), float(origin[1]))


def _scale_error(spec: _FrameSpec, x: float, y: float) -> float:
    """How far the projected CRS's scale at (x, y) differs from 1 (relative)."""
    from pyproj import Proj, Transformer
    to_geo = Transformer.from_crs(spec.crs, spec.crs.geodetic_crs, always_xy=True)
    lon, lat = to_geo.transform(x, y)
    if not (math.isfinite(lon) and math.isfinite(lat)):
        return math.inf
    f = Proj(spec.crs).get_factors(lon, lat)
    return max(abs(f.meridional_scale - 1.0), abs(f.parallel_scale - 1.0))


def _project(spec: _FrameSpec, xy: list[np.ndarray], name: str) -> tuple[Frame, Callable[[Any], Any] | None]:
    """Decide the frame of a layer whose raw coordinates are ``xy`` (arrays of x, y) and return it with the
    function that maps raw (n, 2) coordinates into it (None: unchanged)."""
    if spec.crs is None:
        return Frame(), None
    if not spec.geographic:
        raw = np.concatenate([a for a in xy if len(a)]) if any(len(a) for a in xy) else np.zeros((0, 2))
        finite = raw[np.isfinite(raw).all(axis=1)] if len(raw) else raw
        if len(finite):
            cx, cy = np.median(finite, axis=0)
            err = _scale_error(spec, float(cx), float(cy))
        else:
            err = 0.0
        if err <= MAX_SCALE_ERROR:
            return Frame(kind="crs", crs=spec.crs.name, declared=spec.declared), None
        if spec.origin is None:
            shown = "not finite" if not math.isfinite(err) else f"{1 + err:.3g}"
            raise UnreadableInput(
                f"the crs {spec.declared} ({spec.crs.name}) has metre axes, but its scale at the map is {shown}, "
                "not 1: its 'metres' are not metres there (Web Mercator is 1/cos(latitude) too large)", file=name,
                node="crs", fix="give the local origin (--origin LAT,LON or \"origin\": {\"lat\": ..., \"lon\": ...}), "
                                "and kgcop projects the map into true metres around it; or reproject it to UTM")
    transformer = _transformer(spec)

    def to_local(coords: np.ndarray) -> np.ndarray:
        if not len(coords):
            return coords
        x, y = transformer.transform(coords[:, 0], coords[:, 1])
        return np.column_stack((x, y))

    return Frame(origin=spec.origin, declared=spec.declared), to_local


# ------------------------------------------------------------------------------------------------------
# Geometry
# ------------------------------------------------------------------------------------------------------

class _Flat:
    """Positions of all features, flattened per kind of coordinate sequence, for shapely's vectorised
    constructors: points, lines (LineString parts) and rings (Polygon parts)."""

    def __init__(self) -> None:
        self.px: list[float] = []
        self.py: list[float] = []
        self.lx: list[float] = []
        self.ly: list[float] = []
        self.line_len: list[int] = []
        self.rx: list[float] = []
        self.ry: list[float] = []
        self.ring_len: list[int] = []
        self.poly_nrings: list[int] = []
        # the feature of each point, line and polygon
        self.point_feat: list[int] = []
        self.line_feat: list[int] = []
        self.poly_feat: list[int] = []
        # per feature built: (kind, first part index, number of parts)
        self.parts: list[tuple[str, int, int]] = []
        #: the feature being added
        self.feature = 0


_NUMBER_TYPES = (int, float)


def _seq(seq: Any, xs: list[float], ys: list[float]) -> int:
    """Append the positions of one coordinate sequence; the count, or -1 when it is not a list of positions of
    2 or 3 numbers (bools and texts are no numbers; integers beyond the map bound are refused here, before a
    float conversion could overflow)."""
    if type(seq) is not list:
        return -1
    n = 0
    for p in seq:
        if type(p) is not list or not 2 <= len(p) <= 3:
            return -1
        x, y = p[0], p[1]
        tx, ty = type(x), type(y)
        if tx is not float and (tx is not int or not -1e12 < x < 1e12):
            return -1
        if ty is not float and (ty is not int or not -1e12 < y < 1e12):
            return -1
        if len(p) == 3 and type(p[2]) not in _NUMBER_TYPES:
            return -1
        xs.append(x)
        ys.append(y)
        n += 1
    return n


def _add(flat: _Flat, g: Any) -> int:
    """Flatten one GeoJSON geometry into ``flat``; its number of positions, or -1 when it is not one kgcop
    can build directly (it is then diagnosed with the checks of the RDF reading)."""
    if type(g) is not dict:
        return -1
    kind = g.get("type")
    c = g.get("coordinates")
    if type(c) is not list:
        return -1
    if kind == "Polygon":
        return _add_polygon(flat, c, "Polygon")
    if kind == "Point":
        if not 2 <= len(c) <= 3:
            return -1
        start = len(flat.px)
        if _seq([c], flat.px, flat.py) != 1:
            return -1
        flat.point_feat.append(flat.feature)
        flat.parts.append(("Point", start, 1))
        return 1
    if kind == "LineString":
        start = len(flat.line_len)
        n = _seq(c, flat.lx, flat.ly)
        if n < 2:
            return -1
        flat.line_len.append(n)
        flat.line_feat.append(flat.feature)
        flat.parts.append(("LineString", start, 1))
        return n
    if kind == "MultiPolygon":
        if not c:
            return -1
        start, total = len(flat.poly_nrings), 0
        for poly in c:
            n = _add_polygon(flat, poly, None)
            if n < 0:
                return -1
            total += n
        flat.parts.append(("MultiPolygon", start, len(c)))
        return total
    if kind == "MultiLineString":
        if not c:
            return -1
        start, total = len(flat.line_len), 0
        for line in c:
            n = _seq(line, flat.lx, flat.ly)
            if n < 2:
                return -1
            flat.line_len.append(n)
            flat.line_feat.append(flat.feature)
            total += n
        flat.parts.append(("MultiLineString", start, len(c)))
        return total
    if kind == "MultiPoint":
        if not c:
            return -1
        start = len(flat.px)
        n = _seq(c, flat.px, flat.py)
        if n < 1:
            return -1
        flat.point_feat.extend([flat.feature] * n)
        flat.parts.append(("MultiPoint", start, n))
        return n
    return -1


def _add_polygon(flat: _Flat, rings: Any, kind: str | None) -> int:
    if type(rings) is not list or not rings:
        return -1
    start, total = len(flat.poly_nrings), 0
    for ring in rings:
        if type(ring) is not list or len(ring) < 4 or ring[0] != ring[-1]:
            return -1
        n = _seq(ring, flat.rx, flat.ry)
        if n < 0:
            return -1
        flat.ring_len.append(n)
        total += n
    flat.poly_nrings.append(len(rings))
    flat.poly_feat.append(flat.feature)
    if kind is not None:
        flat.parts.append((kind, start, 1))
    return total


class _Rollback:
    """Lengths of the lists of a :class:`_Flat` before a feature, to undo a feature that fails halfway."""

    __slots__ = ("sizes",)

    def __init__(self, flat: _Flat):
        self.sizes = (len(flat.px), len(flat.lx), len(flat.line_len), len(flat.rx), len(flat.ring_len),
                      len(flat.poly_nrings), len(flat.parts))

    def undo(self, flat: _Flat) -> None:
        npx, nlx, nll, nrx, nrl, npr, npa = self.sizes
        del flat.px[npx:], flat.py[npx:], flat.point_feat[npx:], flat.lx[nlx:], flat.ly[nlx:]
        del flat.line_len[nll:], flat.line_feat[nll:], flat.rx[nrx:], flat.ry[nrx:], flat.ring_len[nrl:]
        del flat.poly_nrings[npr:], flat.poly_feat[npr:], flat.parts[npa:]


def _array(xs: list[float], ys: list[float]) -> np.ndarray:
    a = np.empty((len(xs), 2), dtype=np.float64)
    if len(xs):
        a[:, 0] = xs
        a[:, 1] = ys
    return a


def _geometries(geoms_json: list[Any], ids: list[str], name: str, spec: _FrameSpec
                ) -> tuple[list[Any], dict[int, tuple[str, str]], Frame, int]:
    """Shapely geometries (metres, map frame) of the features' GeoJSON geometries, the problems of those that
    cannot be used, the frame and the number of positions."""
    flat = _Flat()
    suspect: list[int] = []
    total = 0
    owner: list[int] = []          # feature of each entry of flat.parts
    for i, g in enumerate(geoms_json):
        mark = _Rollback(flat)
        flat.feature = i
        n = _add(flat, g)
        if n < 0:
            mark.undo(flat)
            suspect.append(i)
            n = _count_positions(g)
        else:
            owner.append(i)
        if n > MAX_FEATURE_VERTICES:
            raise UnreadableInput(
                f"feature #{i} ({ids[i]}) has {n} positions, more than the {MAX_FEATURE_VERTICES} kgcop reads for one "
                "feature", file=name, node=ids[i],
                fix="simplify its outline (QGIS: Vector > Geometry Tools > Simplify; shapely: geom.simplify(0.01)) "
                    "or split it into several features")
        total += n
        if total > MAX_MAP_VERTICES:
            raise UnreadableInput(
                f"the map holds more than {MAX_MAP_VERTICES} positions (vertices), more than kgcop reads from one map "
                "file", file=name, fix="simplify the outlines or split the map into several files")
    pts, lines, rings = _array(flat.px, flat.py), _array(flat.lx, flat.ly), _array(flat.rx, flat.ry)
    frame, to_local = _project(spec, [pts, lines, rings], name)
    if to_local is not None:
        pts, lines, rings = to_local(pts), to_local(lines), to_local(rings)
    geometries: list[Any] = [None] * len(geoms_json)
    bad = set(suspect)
    # coordinates that are not finite or beyond the map bound: per part kind, the features they belong to
    owners = (np.asarray(flat.point_feat, dtype=np.int64),
              np.repeat(np.asarray(flat.line_feat, dtype=np.int64), flat.line_len),
              np.repeat(np.repeat(np.asarray(flat.poly_feat, dtype=np.int64), flat.poly_nrings), flat.ring_len))
    for arr, owner_of in zip((pts, lines, rings), owners):
        if not len(arr):
            continue
        wrong = ~(np.isfinite(arr).all(axis=1) & (np.abs(arr) < MAX_COORDINATE).all(axis=1))
        if wrong.any():
            bad.update(int(f) for f in np.unique(owner_of[wrong]))
    built = _build(flat, pts, lines, rings)
    order = np.asarray(owner, dtype=np.int64)
    if len(order):
        valid = shapely.is_valid(built)
        for j in np.flatnonzero(~valid):
            bad.add(int(order[j]))
        for j, i in enumerate(owner):
            geometries[i] = built[j]
    problems: dict[int, tuple[str, str]] = {}
    for i in sorted(bad):
        geometries[i] = None
        geom, problem = diagnose(geoms_json[i], to_local)
        if problem is not None:
            problems[i] = problem
        else:
            geometries[i] = geom
    return geometries, problems, frame, total


def _count_positions(g: Any, depth: int = 0) -> int:
    """Positions in a geometry kgcop does not build directly (for the bounds), without recursion limits."""
    if not isinstance(g, dict):
        return 0
    stack = [(g.get("coordinates"), 0)]
    n = 0
    while stack:
        value, d = stack.pop()
        if isinstance(value, list) and d < 8:
            if value and all(isinstance(v, (int, float)) for v in value):
                n += 1
            else:
                stack.extend((v, d + 1) for v in value)
    return n


def _build(flat: _Flat, pts: np.ndarray, lines: np.ndarray, rings: np.ndarray) -> np.ndarray:
    """One shapely geometry per entry of ``flat.parts``, with shapely's vectorised constructors."""
    with np.errstate(invalid="ignore"):
        points = shapely.points(pts) if len(pts) else np.empty(0, dtype=object)
        if flat.line_len:
            line_arr = shapely.linestrings(lines, indices=np.repeat(np.arange(len(flat.line_len)), flat.line_len))
        else:
            line_arr = np.empty(0, dtype=object)
        if flat.ring_len:
            ring_arr = shapely.linearrings(rings, indices=np.repeat(np.arange(len(flat.ring_len)), flat.ring_len))
            polys = shapely.polygons(ring_arr, indices=np.repeat(np.arange(len(flat.poly_nrings)), flat.poly_nrings))
        else:
            polys = np.empty(0, dtype=object)
    out = np.empty(len(flat.parts), dtype=object)
    multi: dict[str, tuple[list[int], list[int], list[int]]] = {
        "MultiPoint": ([], [], []), "MultiLineString": ([], [], []), "MultiPolygon": ([], [], [])}
    for j, (kind, start, count) in enumerate(flat.parts):
        if kind == "Polygon":
            out[j] = polys[start]
        elif kind == "Point":
            out[j] = points[start]
        elif kind == "LineString":
            out[j] = line_arr[start]
        else:
            members, index, slots = multi[kind]
            members.extend(range(start, start + count))
            index.extend([len(slots)] * count)
            slots.append(j)
    for kind, (members, index, slots) in multi.items():
        if not slots:
            continue
        source = {"MultiPoint": points, "MultiLineString": line_arr, "MultiPolygon": polys}[kind]
        make = {"MultiPoint": shapely.multipoints, "MultiLineString": shapely.multilinestrings,
                "MultiPolygon": shapely.multipolygons}[kind]
        made = make(source[np.asarray(members)], indices=np.asarray(index))
        for k, j in enumerate(slots):
            out[j] = made[k]
    return out


def geojson_fix(fix: str) -> str:
    """A fix hint of the WKT checks said in GeoJSON (the file at fault is a GeoJSON map)."""
    if "POLYGON ((" in fix:
        return GEOMETRY_FIX
    return fix.replace("use a POLYGON, MULTIPOLYGON, LINESTRING or POINT",
                       "use a Polygon, MultiPolygon, LineString or Point geometry")


def diagnose(geometry: Any, to_local: Callable[[np.ndarray], np.ndarray] | None = None
             ) -> tuple[Any, tuple[str, str] | None]:
    """The geometry of a feature that the vectorised reading did not take, with the checks of the RDF reading
    (:func:`kgcop.knowledge.io.geojson_to_wkt`, :func:`kgcop.knowledge.validate.check_wkt`): ``(geometry,
    None)`` when it is usable after all, else ``(None, (message, fix))``."""
    from kgcop.knowledge.validate import check_wkt
    from kgcop.runtime.values import check_geometry
    try:
        wkt = io.geojson_to_wkt(geometry)
    except (TypeError, ValueError, RecursionError) as exc:
        return None, (f"geometry is not valid GeoJSON: {exc}", GEOMETRY_FIX)
    err = check_wkt(wkt)
    if err is not None:
        return None, (err[0], geojson_fix(err[1]))
    try:
        geom = shapely.force_2d(shapely.from_wkt(wkt))
        if to_local is not None:
            geom = shapely.transform(geom, to_local)
        check_geometry(geom, "")
    except (shapely.errors.GEOSException, ValueError, TypeError, InvalidInput):
        return None, ("geometry cannot be used in the map frame (not finite or not valid after projection)",
                      "check that the coordinates are in the map's crs, and the origin")
    return geom, None


# ------------------------------------------------------------------------------------------------------
# Frames of several layers
# ------------------------------------------------------------------------------------------------------

def check_frames(layers: Sequence[MapLayer]) -> None:
    """All map layers read together must be in one frame: kgcop's local frame (with one origin for those that
    were projected) or one projected CRS. UnreadableInput naming the second file otherwise."""
    first: MapLayer | None = None
    origin_layer: MapLayer | None = None
    for layer in layers:
        f = layer.frame
        if f.origin is not None:
            if origin_layer is not None and origin_layer.frame.origin != f.origin:
                raise UnreadableInput(
                    f"the map is projected around the origin {f.origin}, {origin_layer.file} around "
                    f"{origin_layer.frame.origin}: their metres would not line up", file=layer.file, node="origin",
                    fix="give the maps one origin (--origin LAT,LON applies to all of them)")
            origin_layer = origin_layer or layer
        if first is None:
            first = layer
            continue
        a, b = first.frame, f
        if (a.kind == "crs") != (b.kind == "crs") or (a.kind == "crs" and a.crs != b.crs):
            raise UnreadableInput(
                f"the map is in {b.describe()}, but {first.file} is in {a.describe()}: kgcop reads all maps "
                "in one frame", file=layer.file, node="crs",
                fix="reproject the maps into one CRS, or give the geographic ones one --origin")


def common_frame(layers: Sequence[MapLayer]) -> Frame | None:
    """The frame all ``layers`` are in (they agree: :func:`check_frames`), with their files; None without
    layers. The most telling frame wins: one projected around an origin, else a projected CRS, else kgcop's
    local frame."""
    if not layers:
        return None
    frames = [layer.frame for layer in layers]
    best = next((f for f in frames if f.origin is not None), None) or \
        next((f for f in frames if f.kind == "crs"), frames[0])
    return Frame(kind=best.kind, origin=best.origin, crs=best.crs, declared=best.declared,
                 files=tuple(layer.file for layer in layers))


def local_frame_crs(frame: Frame) -> Any:
    """The pyproj CRS of a frame projected around an origin (azimuthal equidistant on the datum of the CRS
    the map declared, x east, y north, metres): what the coordinates of such a map are in once read, for
    outputs that name their CRS. None for a frame without an origin."""
    if frame.origin is None:
        return None
    from pyproj import CRS
    from pyproj.crs import ProjectedCRS
    from pyproj.crs.coordinate_operation import AzimuthalEquidistantConversion
    lat, lon = frame.origin
    src = CRS.from_user_input(frame.declared) if frame.declared else CRS.from_epsg(4326)
    if src.is_compound:
        src = src.sub_crs_list[0]
    return ProjectedCRS(conversion=AzimuthalEquidistantConversion(latitude_natural_origin=lat,
                                                                  longitude_natural_origin=lon),
                        geodetic_crs=src.geodetic_crs,
                        name=f"kgcop local frame: metres east/north of {lat:g}, {lon:g} (azimuthal equidistant)")


# ------------------------------------------------------------------------------------------------------
# Layers -> SAs (with the compiled vocabulary)
# ------------------------------------------------------------------------------------------------------

Report = Callable[[MapLayer, int, str, str, str], None]


def _raise(layer: MapLayer, i: int, message: str, fix: str, severity: str = "error") -> None:
    raise InvalidInput(message, node=layer.ids[i], fix=fix).locate([layer.file])


def resolve_class(vocabulary: Any, name: str) -> str:
    """The SA class IRI of an ``SA_type`` as written in a map: a kgcop class by its name (``Lane``), else the
    one class of the application files with that local name (``Obstacle`` for ``:Obstacle rdfs:subClassOf
    kg:Pillar``; two such classes in different namespaces are ambiguous: InvalidInput naming both), a prefixed
    name (``kg:Wall``, ``app:Obstacle``) or a full IRI. InvalidInput for anything else."""
    from kgcop.runtime.compiled import APP, KG
    classes = vocabulary.classes
    if name in classes:
        return name
    if "://" not in name:
        for prefix, ns in (("kg:", KG), ("app:", APP)):
            if name.startswith(prefix) and ns + name[len(prefix):] in classes:
                return ns + name[len(prefix):]
        if ":" not in name:
            if KG + name in classes:
                return KG + name
            same = sorted(c for c in classes if not c.startswith(KG) and _local(c) == name)
            if len(same) == 1:
                return same[0]
            if len(same) > 1:
                raise InvalidInput(f"SA class name {name!r} is ambiguous: {', '.join(same)}", node=name,
                                   fix="write the class's full IRI")
    return vocabulary.resolve_class(name)   # raises InvalidInput naming the known classes


def layer_sas(layer: MapLayer, vocabulary: Any, *, report: Report | None = None,
              resolved: list[str] | None = None) -> list[Any]:
    """The SAs of ``layer`` (geometry in metres, classes with superclasses, displaceable, annotations), in
    feature order. Problems (an unusable geometry, an unknown or ambiguous class, a displaceable value that
    contradicts the class, a direction that is no 2-vector) raise InvalidInput naming the file and the feature,
    or, with ``report(layer, i, message, fix, severity)``, are reported and the feature skipped. ``resolved``
    receives the class IRI each returned SA was declared with."""
    from kgcop.runtime import spatial

    fail: Report = report or _raise
    closures: dict[str, tuple[str, frozenset[str], bool | None] | KgcopError] = {}
    out: list[Any] = []
    for i, sid in enumerate(layer.ids):
        problem = layer.geometry_problems.get(i)
        if problem is not None:
            fail(layer, i, problem[0], problem[1], "error")
            continue
        name = layer.sa_types[i]
        entry = closures.get(name)
        if entry is None:
            try:
                cls = resolve_class(vocabulary, name)
                classes = vocabulary.closure(cls)
                defaults = {vocabulary.class_displaceable[c] for c in classes if c in vocabulary.class_displaceable}
                entry = (cls, classes, defaults.pop() if len(defaults) == 1 else None)
            except InvalidInput as exc:
                entry = exc
            closures[name] = entry
        if isinstance(entry, KgcopError):
            message, fix = class_problem(name, entry, vocabulary)
            fail(layer, i, message, fix, "error")
            continue
        cls, classes, default = entry
        own = layer.displaceable[i]
        if own is not None and default is not None and own != default:
            fail(layer, i, f"map SA {sid} is both displaceable and not (displaceable is {str(own).lower()}, but SAs "
                           f"of class {_local(name)} are {'displaceable' if default else 'not displaceable'})",
                 'remove "displaceable", or give the SA a class whose default matches', "error")
            continue
        annotations: dict[str, Any] = {}
        raw = layer.annotations[i]
        if "direction" in raw:
            try:
                annotations["direction"] = spatial.unit_vector(tuple(raw["direction"]))
            except (ValueError, TypeError):
                fail(layer, i, f"map SA {sid}: direction {raw['direction']!r} is not a 2-vector",
                     'write "direction": [1, 0]', "error")
                continue
        if "label" in raw:
            annotations["label"] = raw["label"]
        out.append(spatial.SA(sid, classes, layer.geometries[i], own if own is not None else bool(default),
                              annotations))
        if resolved is not None:
            resolved.append(cls)
    return out


def class_problem(name: str, exc: KgcopError, vocabulary: Any) -> tuple[str, str]:
    """Message and fix for an ``SA_type`` that does not resolve (``exc`` from the vocabulary)."""
    import difflib

    message = exc.problem.message
    if "ambiguous" in message:
        return (f"SA_type {message.removeprefix('SA class name ')}",
                "write the class's full IRI or prefixed name (app:Obstacle) in SA_type")
    local = _local(name)
    known = sorted({_local(c) for c in vocabulary.classes})
    near = difflib.get_close_matches(local[:200].lower(), [k.lower() for k in known], n=1, cutoff=0.7)
    hint = ""
    if near:
        match = next(k for k in known if k.lower() == near[0])
        if match != local:
            hint = f"; did you mean {match}?"
    return (f"unknown class {local!r}{hint}",
            ("use a kgcop class (Lane, Wall, Pillar, Goal, ...) or your own class declared rdfs:subClassOf one "
             "(in a Turtle file: :Obstacle rdfs:subClassOf kg:Pillar)"))


def _local(iri: str) -> str:
    return iri.removeprefix("kg:").rsplit("#", 1)[-1].rsplit("/", 1)[-1] if "://" in iri or iri.startswith("kg:") \
        else iri


def layer_sa_ids(layers: Iterable[MapLayer]) -> set[str]:
    """The SA ids of all ``layers``."""
    out: set[str] = set()
    for layer in layers:
        out.update(layer.ids)
    return out



# ------------------------------------------------------------------------------------------------------
# The JSON Schema of the map format
# ------------------------------------------------------------------------------------------------------

@lru_cache(maxsize=1)
def map_schema() -> dict[str, Any]:
    """The bundled JSON Schema of the map format (``kgcop/schemas/map.schema.json``, draft-07)."""
    import json

    from kgcop.resources import schema_path
    with schema_path("map").open(encoding="utf-8") as fh:
        return json.load(fh)


def _feature_schema(*, coordinates: bool = True) -> dict[str, Any]:
    """The schema of one feature; without ``coordinates`` the rules on a geometry's coordinates are left out
    (the reading checks the same rules itself, position by position: :func:`read_geojson`)."""
    import copy

    root = map_schema()
    definitions = root["definitions"]
    if not coordinates:
        definitions = copy.deepcopy(definitions)
        del definitions["geometry"]["allOf"]
    return {"$schema": root["$schema"], "$ref": "#/definitions/feature", "definitions": definitions}


@lru_cache(maxsize=1)
def _fast_feature_check() -> Callable[[Any], Any] | None:
    """The feature schema compiled to Python by fastjsonschema (about 50x faster than jsonschema), or None
    when fastjsonschema is not installed (jsonschema then checks every feature)."""
    try:
        import fastjsonschema
    except ImportError:   # pragma: no cover - a dependency; the check still runs, slower
        return None
    return fastjsonschema.compile(_feature_schema(coordinates=False))


def schema_errors(doc: Any, limit: int = 200) -> list[tuple[int | None, tuple[Any, ...], str]]:
    """Where the parsed map ``doc`` departs from :func:`map_schema`: ``(feature index or None, path inside it,
    message)``, at most ``limit``. Features are checked with the schema compiled to Python, without its
    coordinate rules (:func:`read_geojson` checks those itself, with the RDF reading's messages); a feature
    that fails (and the members besides the features) is explained with jsonschema."""
    import jsonschema

    root = map_schema()
    top = {k: v for k, v in doc.items() if k != "features"} if isinstance(doc, dict) else doc
    if isinstance(top, dict):
        top["features"] = []
    out: list[tuple[int | None, tuple[Any, ...], str]] = [
        (None, tuple(e.absolute_path), e.message) for e in jsonschema.Draft7Validator(root).iter_errors(top)]
    features = doc.get("features") if isinstance(doc, dict) else None
    if not isinstance(features, list):
        return out[:limit]
    fast = _fast_feature_check()
    explain = jsonschema.Draft7Validator(_feature_schema())
    if fast is not None:
        from fastjsonschema import JsonSchemaValueException
    for i, feat in enumerate(features):
        if fast is not None:
            try:
                fast(feat)
                continue
            except JsonSchemaValueException:
                pass
        for e in explain.iter_errors(feat):
            out.append((i, tuple(e.absolute_path), e.message))
            if len(out) >= limit:
                return out
    return out


__all__ = ["ANNOTATION_KEYS", "MAX_FEATURE_VERTICES", "MAX_MAP_FEATURES", "MAX_MAP_VERTICES", "MAX_SCALE_ERROR",
           "Frame", "MapLayer", "NotAMapLayer", "check_frames", "check_rdf_reading_frame", "class_problem",
           "common_frame", "diagnose", "geojson_fix", "is_geojson", "layer_sa_ids", "layer_sas", "local_frame_crs",
           "local_frame_transformer", "map_schema", "parse_origin", "read_geojson", "resolve_class", "schema_errors"]
