"""Nav2 costmap-filter masks from a behavior map: ``keepout_mask`` and ``speed_mask`` with their map YAML,
and the ``nav2_params.yaml`` entries that load them.

Nav2 reads a mask with ``nav2_map_server`` (``map_io.cpp``): the YAML's ``image`` (relative to the YAML),
``resolution`` (m/cell), ``origin`` (x, y, yaw of the lower-left corner of the lower-left pixel; yaw 0),
``negate``, ``occupied_thresh``, ``free_thresh`` and ``mode``. Image row 0 is the top (largest y). A pixel
of gray value p gives occ = 1 - p/255 (negate 0), and the mask value d in [0, 100] (or -1, unknown):

* **keepout mask** — ``mode: trinary``, thresholds 0.65 / 0.25: black (p = 0) is 100 (occupied), white
  (p = 255) is 0 (free). The keepout filter turns d = 100 into a lethal cost. Keep-out BAs (EBs whose
  control has ``NoEnterArea``) are black, every other cell white: no gray, which trinary reads as
  unknown and the filter skips. With ``avoid_cost`` N (1..99) the mask is written in ``mode: scale``
  instead (thresholds 0 / 1, so d = 100 (1 - p/255) exactly) and avoid areas (``AvoidArea``) get d = N:
  the keepout filter's "weighted areas", cost round(N * 254/100), undesirable but passable.
* **speed mask** — ``mode: scale``, thresholds 0 / 1 (the speed-filter tutorial's "1:1 full range
  conversion"), so a pixel encodes d = 0..100 exactly with p = round(255 (1 - d/100)). The
  ``CostmapFilterInfoServer`` has ``type: 2`` (SPEED_FILTER_ABSOLUTE, m/s), ``base: 0`` and
  ``multiplier`` = the speed step, so the speed filter publishes ``speed_limit = d * multiplier`` m/s;
  d = 0 (white) is "no limit". The value of a cell is the translational speed limit kgcop applies to a
  robot centred on it: the limits of the BAs whose **monitor** holds there (a drive area's monitor is
  ``Intersects(BA, SA_robot)``, so its limit holds within one robot radius of the area; an avoid area's
  is ``Intersects(BA, ProximityRegion)``, so its limit holds within the robot radius plus the proximity
  distance of the area — kgcop slows down before it enters), resolved by Algorithm 3 (the limits of the highest
  intention win, the smallest of those applies). ``speed_zones="drawn"`` uses the BA polygons as drawn
  instead. Limits are rounded *down* to the step (never faster than kgcop).

A cell belongs to an area when the area covers any part of it (conservative: thin walls are not lost).

**No Nav2 equivalent** (named per BA in the report and in ``nav2_params.yaml``): drive directions
(Nav2's costmaps have no direction of travel), the priority between intentions (one mask, one value per
cell; the speed mask holds the value Algorithm 3 resolves with the export's priority), rotational speed
limits (Nav2's ``SpeedLimit`` is translational; MPPI scales all speeds by the same ratio), stop areas
(a 0 m/s limit cannot be encoded: d = 0 is "no limit"; Nav2's goal checker ends a navigation instead),
and avoid areas' steering unless ``avoid_cost`` is given.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from kgcop.errors import InvalidInput, KgcopError
from kgcop.export.snapshot import (
    ALIGN,
    AVOID,
    NO_ENTER,
    SPEED_ROT,
    SPEED_TRANS,
    STANDSTILL,
    ExportReport,
    Snapshot,
)
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.cop import generate_cop
from kgcop.runtime.mpc import MPCSettings

#: largest mask the exporter writes (cells); beyond it ask for a coarser resolution
MAX_CELLS = 25_000_000
#: Nav2's keepout mask thresholds as in nav2_bringup's depot_keepout.yaml
KEEPOUT_OCCUPIED, KEEPOUT_FREE = 0.65, 0.25
#: the monitors' discs are circumscribed 32-gons (kgcop.runtime.spec._disc): their radius factor
_DISC = 1.0 / math.cos(math.pi / 32)


@dataclass(frozen=True)
class Grid:
    """A mask's cells: ``origin`` (x, y) of the lower-left corner of cell (0, 0) (m), ``resolution`` (m),
    ``width`` x ``height`` cells. Cell (mx, my) covers [ox + mx res, ox + (mx+1) res) x [oy + my res, ...);
    in the image it is pixel (col mx, row height-1-my)."""

    origin: tuple[float, float]
    resolution: float
    width: int
    height: int

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float], resolution: float, pad: float) -> Grid:
        """The grid aligned to multiples of ``resolution`` that covers ``bounds`` grown by ``pad`` (m)."""
        x0, y0, x1, y1 = bounds
        ox = math.floor((x0 - pad) / resolution) * resolution
        oy = math.floor((y0 - pad) / resolution) * resolution
        w = max(1, math.ceil((x1 + pad - ox) / resolution - 1e-9))
        h = max(1, math.ceil((y1 + pad - oy) / resolution - 1e-9))
        if w * h > MAX_CELLS:
            raise InvalidInput(f"a mask of {w} x {h} cells at {resolution} m is too large (more than "
                               f"{MAX_CELLS:,} cells)", node="--resolution",
                               fix=f"use a coarser --resolution, e.g. {resolution * math.ceil(math.sqrt(w * h / MAX_CELLS)):g}")
        return cls((ox, oy), resolution, w, h)

    def world_to_map(self, x: float, y: float) -> tuple[int, int]:
        """Nav2's ``worldToMap``: the cell (mx, my) that holds the point (x, y) (m)."""
        return (math.floor((x - self.origin[0]) / self.resolution), math.floor((y - self.origin[1]) / self.resolution))

    def cover(self, geom: BaseGeometry) -> np.ndarray:
        """Boolean (height, width) array, row = my: the cells whose interior the area ``geom`` meets."""
        out = np.zeros((self.height, self.width), dtype=bool)
        if geom.is_empty or geom.area <= 0:
            return out
        res, (ox, oy) = self.resolution, self.origin
        x0, y0, x1, y1 = geom.bounds
        i0, j0 = max(0, math.floor((x0 - ox) / res)), max(0, math.floor((y0 - oy) / res))
        i1, j1 = min(self.width - 1, math.floor((x1 - ox) / res)), min(self.height - 1, math.floor((y1 - oy) / res))
        if i0 > i1 or j0 > j1:
            return out
        shapely.prepare(geom)
        # cells whose centre is inside
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1))
        inside = shapely.contains_xy(geom, ox + (ii + 0.5) * res, oy + (jj + 0.5) * res)
        out[j0:j1 + 1, i0:i1 + 1] = inside
        # cells the boundary crosses (their centre may be outside): candidates near boundary samples, tested
        # exactly against slightly shrunk cells, so that an edge lying on a cell border marks one side only
        pts = shapely.get_coordinates(shapely.segmentize(geom.boundary, res / 4))
        if len(pts):
            ci = np.floor((pts[:, 0] - ox) / res).astype(np.int64)
            cj = np.floor((pts[:, 1] - oy) / res).astype(np.int64)
            offsets = np.array([(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)], dtype=np.int64)
            ni = (ci[:, None] + offsets[None, :, 0]).ravel()
            nj = (cj[:, None] + offsets[None, :, 1]).ravel()
            ok = (ni >= 0) & (ni < self.width) & (nj >= 0) & (nj < self.height)
            flat = np.unique(nj[ok] * self.width + ni[ok])
            flat = flat[~out.ravel()[flat]]
            if len(flat):
                cand_i, cand_j = flat % self.width, flat // self.width
                e = res * 1e-6
                bx0 = ox + cand_i * res + e
                by0 = oy + cand_j * res + e
                boxes = shapely.box(bx0, by0, bx0 + res - 2 * e, by0 + res - 2 * e)
                hit = shapely.intersects(geom, boxes)
                out[cand_j[hit], cand_i[hit]] = True
        return out


def speed_to_pixel(d: np.ndarray | int) -> np.ndarray:
    """Mask value d (0..100) -> gray value p of a ``scale`` mode image with thresholds 0 / 1."""
    return np.rint(255.0 * (1.0 - np.asarray(d, dtype=float) / 100.0)).astype(np.uint8)


def activation_region(ba: BehaviorArea, snap: Snapshot, zones: str) -> BaseGeometry | None:
    """Where a robot *centre* must be for ``ba``'s monitor to hold (None: everywhere, a BA type without
    monitor). ``zones="drawn"``: the BA polygon itself."""
    poly = ba.polygon
    if zones == "drawn":
        return poly
    mons = [m for m in snap.spec.monitors if m.eb_type == ba.EB_type]
    if not mons:
        return None
    r = snap.robot.radius
    ms = MPCSettings()
    radii = {"SA_robot": r * _DISC, "LookAheadRegion": (snap.robot.v_max * ms.horizon * snap.robot.dt + r) * _DISC,
             "ProximityRegion": (r + ms.monitor_proximity) * _DISC}
    parts = []
    for m in mons:
        rad = radii[m.region]
        if m.fsq == "Intersects":       # the disc meets the BA: centre within rad of it
            parts.append(poly.buffer(rad, quad_segs=16))
        elif m.fsq == "Contains":       # the disc inside the BA
            parts.append(poly.buffer(-rad, quad_segs=16))
        elif m.fsq == "ContainedIn":    # the BA inside the disc: centre within rad of every vertex
            hull = shapely.get_coordinates(poly.convex_hull)
            part = shapely.Point(hull[0]).buffer(rad, quad_segs=16)
            for x, y in hull[1:]:
                part = part.intersection(shapely.Point(x, y).buffer(rad, quad_segs=16))
            parts.append(part)
    return shapely.union_all(parts)


@dataclass
class Nav2Export:
    """What :func:`export_nav2` computed: the grid, the two masks as mask values d (row = my), the speed
    step (m/s per unit of d) and the report."""

    grid: Grid
    keepout: np.ndarray
    speed: np.ndarray
    speed_step: float
    keepout_mode: str
    report: ExportReport


def compute_masks(snap: Snapshot, *, resolution: float = 0.05, speed_zones: str = "monitored",
                  avoid_cost: int | None = None, speed_step: float | None = None) -> Nav2Export:
    """The keepout and speed masks of the snapshot (module docstring). ``resolution`` m/cell;
    ``speed_zones`` ``"monitored"`` (where kgcop applies the limit) or ``"drawn"``; ``avoid_cost`` None
    or 1..99; ``speed_step`` m/s per mask unit (default: the largest limit / 100, at least 0.01)."""
    if not (math.isfinite(resolution) and resolution > 0):
        raise InvalidInput(f"resolution {resolution!r} is not a positive number of metres", node="--resolution")
    if speed_zones not in ("monitored", "drawn"):
        raise InvalidInput(f"speed zones {speed_zones!r} are unknown", node="--speed-zones",
                           fix="use monitored or drawn")
    if avoid_cost is not None and not 1 <= avoid_cost <= 99:
        raise InvalidInput(f"avoid cost {avoid_cost} is outside 1..99", node="--avoid-cost",
                           fix="give a mask value from 1 (nearly free) to 99 (nearly lethal)")
    report = ExportReport(format="nav2")
    x0, y0, x1, y1 = snap.bounds()
    look = snap.robot.v_max * MPCSettings().horizon * snap.robot.dt + snap.robot.radius
    grid = Grid.covering((x0, y0, x1, y1), resolution, pad=max(resolution, (look if speed_zones == "monitored" else 0.0)))
    keepout = np.zeros((grid.height, grid.width), dtype=np.uint8)
    limited: list[tuple[BehaviorArea, np.ndarray]] = []
    for ba in snap.bas:
        dyn = snap.dynamic(ba)
        fids = snap.functions(ba)
        if NO_ENTER in fids:
            keepout[grid.cover(ba.polygon)] = 100
            report.exported(ba, dyn, "keepout mask (lethal)")
        if AVOID in fids:
            if avoid_cost is not None:
                cells = grid.cover(ba.polygon)
                keepout[cells] = np.maximum(keepout[cells], avoid_cost)
                report.exported(ba, dyn, f"keepout mask (weighted, mask value {avoid_cost})")
            else:
                report.skipped(ba, dyn, "avoid objective (steer away from the area)",
                               "Nav2 costmaps have no objective; give --avoid-cost N to write it as a weighted "
                               "keepout area")
        if SPEED_TRANS in fids:
            region = activation_region(ba, snap, speed_zones)
            cells = np.ones_like(keepout, dtype=bool) if region is None else grid.cover(region)
            limited.append((ba, cells))
        if SPEED_ROT in fids:
            report.skipped(ba, dyn, f"rotational speed limit {snap.speed_limit(ba, SPEED_ROT):.3g} rad/s",
                           "Nav2's speed filter limits the translational speed only")
        if ALIGN in fids:
            d = snap.direction(ba)
            shown = f" ({math.degrees(math.atan2(d[1], d[0])):.0f} deg)" if d else ""
            report.skipped(ba, dyn, f"drive direction{shown}", "Nav2 costmaps have no direction of travel")
        if STANDSTILL in fids:
            report.skipped(ba, dyn, "stop area (stand still when inside)",
                           "a speed limit of 0 m/s cannot be encoded (mask value 0 means no limit); Nav2's goal "
                           "checker ends a navigation instead")
        if not fids & {NO_ENTER, AVOID, SPEED_TRANS, SPEED_ROT, ALIGN, STANDSTILL}:
            report.skipped(ba, dyn, f"EB {ba.EB_type} ({', '.join(sorted(fids)) or 'no functions'})",
                           "kgcop knows no Nav2 equivalent of these control functions")
        report.entry(ba, dyn)
    speed_values, step = _resolve_speeds(snap, grid, limited, speed_step, report)
    report.notes.append("priority between intentions: no Nav2 equivalent; the speed mask holds the limit "
                        f"Algorithm 3 resolves with the priority {' > '.join(snap.priority)}")
    if any(snap.dynamic(b) for b in snap.bas):
        report.notes.append("BAs marked dynamic hold for this snapshot only (the robot pose and destination "
                            "given); the masks are static")
    return Nav2Export(grid=grid, keepout=keepout, speed=speed_values, speed_step=step,
                      keepout_mode="trinary" if avoid_cost is None else "scale", report=report)


def _resolve_speeds(snap: Snapshot, grid: Grid, limited: list[tuple[BehaviorArea, np.ndarray]],
                    speed_step: float | None, report: ExportReport) -> tuple[np.ndarray, float]:
    """Per cell, Algorithm 3 on the speed-limit constraints of the BAs relevant there -> mask values."""
    values = np.zeros((grid.height, grid.width), dtype=np.uint8)
    limits = [snap.speed_limit(ba) for ba, _ in limited]
    top = max([v for v in limits if v is not None and math.isfinite(v)] or [1.0])
    step = speed_step if speed_step is not None else max(0.01, top / 100.0)
    if not (math.isfinite(step) and step > 0):
        raise InvalidInput(f"speed step {step!r} is not a positive number of m/s", node="--speed-step")
    if top > 100 * step * (1 + 1e-9):
        raise InvalidInput(f"the speed limit {top:g} m/s needs more than 100 steps of {step:g} m/s", node="--speed-step",
                           fix=f"use --speed-step {top / 100:g} or more")
    if not limited:
        return values, step
    relevant = np.stack([cells for _, cells in limited], axis=-1)          # (h, w, k)
    flat = relevant.reshape(-1, len(limited))
    packed = np.ascontiguousarray(np.packbits(flat, axis=1))
    rows = packed.view(np.dtype((np.void, packed.shape[1]))).ravel()   # one bytes key per cell: fast to sort
    keys, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    combos = packed[first]
    inverse = inverse.reshape(-1)
    cell_values = np.zeros(len(keys), dtype=np.uint8)
    terms = [snap.term(ba, SPEED_TRANS) for ba, _ in limited]
    rounded: set[str] = set()
    for n, combo in enumerate(combos):
        on = np.unpackbits(combo)[:len(limited)].astype(bool)
        if not on.any():
            continue
        cop = generate_cop([], [terms[i] for i in np.flatnonzero(on)], snap.priority)
        kept = [c for c in cop.constraints if c.function_id == SPEED_TRANS]
        if not kept:
            continue
        lim = min(float(c.parameter_value[0]) for c in kept)
        d = math.floor(lim / step + 1e-9)
        if d < 1:
            rounded.add(f"{lim:g} m/s")
            d = 1
        cell_values[n] = min(d, 100)
    if rounded:
        report.notes.append(f"speed limits below one step ({', '.join(sorted(rounded))}) are written as "
                            f"{step:g} m/s: a mask value of 0 means no limit in Nav2")
    for ba, _ in limited:
        lim = snap.speed_limit(ba)
        report.exported(ba, snap.dynamic(ba), f"speed mask ({lim:g} m/s where its monitor holds)")
    return cell_values[inverse].reshape(grid.height, grid.width), step


# ------------------------------------------------------------------------------------------------ files
def _image(values: np.ndarray) -> np.ndarray:
    """Mask values d (row = my) -> the gray image Nav2 reads (row 0 = top): p = round(255 (1 - d/100))."""
    return speed_to_pixel(values)[::-1]


def _fmt(v: float) -> str:
    return repr(float(round(v, 9)))


def _map_yaml(image: str, grid: Grid, mode: str, header: list[str]) -> str:
    occ, free = (KEEPOUT_OCCUPIED, KEEPOUT_FREE) if mode == "trinary" else (1.0, 0.0)
    lines = [f"# {h}" for h in header] + [
        f"image: {image}",
        f"mode: {mode}",
        f"resolution: {_fmt(grid.resolution)}",
        f"origin: [{_fmt(grid.origin[0])}, {_fmt(grid.origin[1])}, 0.0]",
        "negate: 0",
        f"occupied_thresh: {_fmt(occ)}",
        f"free_thresh: {_fmt(free)}",
    ]
    return "\n".join(lines) + "\n"


def _params_yaml(out: Path, step: float, header: list[str]) -> str:
    import yaml
    keepout = {"plugin": "nav2_costmap_2d::KeepoutFilter", "enabled": True,
               "filter_info_topic": "keepout_costmap_filter_info"}
    speed = {"plugin": "nav2_costmap_2d::SpeedFilter", "enabled": True,
             "filter_info_topic": "speed_costmap_filter_info", "speed_limit_topic": "speed_limit"}
    doc: dict[str, Any] = {
        "keepout_filter_mask_server": {"ros__parameters": {
            "topic_name": "keepout_filter_mask", "frame_id": "map",
            "yaml_filename": str((out / "keepout_mask.yaml").resolve())}},
        "keepout_costmap_filter_info_server": {"ros__parameters": {
            "type": 0, "filter_info_topic": "keepout_costmap_filter_info", "mask_topic": "keepout_filter_mask",
            "base": 0.0, "multiplier": 1.0}},
        "speed_filter_mask_server": {"ros__parameters": {
            "topic_name": "speed_filter_mask", "frame_id": "map",
            "yaml_filename": str((out / "speed_mask.yaml").resolve())}},
        "speed_costmap_filter_info_server": {"ros__parameters": {
            "type": 2, "filter_info_topic": "speed_costmap_filter_info", "mask_topic": "speed_filter_mask",
            "base": 0.0, "multiplier": float(step)}},
        "global_costmap": {"global_costmap": {"ros__parameters": {
            "filters": ["keepout_filter", "speed_filter"], "keepout_filter": keepout, "speed_filter": speed}}},
        "local_costmap": {"local_costmap": {"ros__parameters": {
            "filters": ["keepout_filter"], "keepout_filter": dict(keepout)}}},
        "controller_server": {"ros__parameters": {"speed_limit_topic": "speed_limit"}},
    }
    body = yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)
    return "\n".join(f"# {h}" for h in header) + "\n" + body


def write_nav2(snap: Snapshot, out_dir: str | Path, **kw: Any) -> Nav2Export:
    """Compute the masks (:func:`compute_masks`, keywords passed on) and write ``keepout_mask.pgm/.yaml``,
    ``speed_mask.pgm/.yaml``, ``nav2_params.yaml`` and ``kgcop_export.json`` into ``out_dir``."""
    from PIL import Image

    from kgcop.jsonout import write_json

    exp = compute_masks(snap, **kw)
    out = Path(out_dir)
    sources = f"{', '.join(Path(m).name for m in snap.maps)} + {', '.join(Path(b).name for b in snap.behaviors)}"
    common = [f"written by kgcop export nav2 from {sources}", f"frame 'map' = {snap.frame(urn=True)}"]
    try:
        out.mkdir(parents=True, exist_ok=True)
        Image.fromarray(_image(exp.keepout), mode="L").save(out / "keepout_mask.pgm")
        Image.fromarray(_image(exp.speed), mode="L").save(out / "speed_mask.pgm")
        keep_note = "keepout filter mask: black = no-enter BA (lethal)" + (
            "" if exp.keepout_mode == "trinary" else "; gray = avoid BA (weighted), d = 100 (1 - p/255)")
        speed_note = (f"speed filter mask (type 2, absolute): speed_limit = d * {exp.speed_step:g} m/s with "
                      "d = 100 (1 - p/255); white (d = 0) = no limit")
        (out / "keepout_mask.yaml").write_text(_map_yaml("keepout_mask.pgm", exp.grid, exp.keepout_mode,
                                                         [*common, keep_note]), encoding="utf-8")
        (out / "speed_mask.yaml").write_text(_map_yaml("speed_mask.pgm", exp.grid, "scale", [*common, speed_note]),
                                             encoding="utf-8")
        notes = [*common, "Drop these entries into your Nav2 params (the two mask servers and filter info servers are",
                 "lifecycle nodes: add them to a lifecycle manager, see Nav2's keepout/speed zone launch files).",
                 "No Nav2 equivalent (see kgcop_export.json): drive directions, the priority between intentions,",
                 "rotational speed limits, stop areas" + ("" if exp.keepout_mode == "scale" else ", avoid areas' steering") + ".",
                 "yaml_filename is absolute: change it if you move these files."]
        (out / "nav2_params.yaml").write_text(_params_yaml(out, exp.speed_step, notes), encoding="utf-8")
        exp.report.files = [str(out / n) for n in ("keepout_mask.pgm", "keepout_mask.yaml", "speed_mask.pgm",
                                                   "speed_mask.yaml", "nav2_params.yaml", "kgcop_export.json")]
        doc = exp.report.to_dict(snap)
        doc["nav2"] = {"resolution": exp.grid.resolution, "origin": [*exp.grid.origin, 0.0],
                       "width": exp.grid.width, "height": exp.grid.height, "keepout_mode": exp.keepout_mode,
                       "speed_filter": {"type": 2, "base": 0.0, "multiplier": exp.speed_step}}
        write_json(doc, out / "kgcop_export.json")
    except OSError as exc:
        raise KgcopError(f"cannot write the Nav2 files: {exc}", file=str(exc.filename or out),
                         fix="choose a writable --out folder") from None
    return exp


def decode_speed(p: int, step: float) -> float:
    """What Nav2's speed filter publishes for a ``scale``-mode pixel p (0..255) with thresholds 0 / 1,
    type 2, base 0, ``multiplier`` = ``step``: 0.0 = no limit. (For tests and docs; Jazzy's formula.)"""
    occ = 1.0 - p / 255.0
    d = 100 if occ >= 1.0 else 0 if occ <= 0.0 else int(np.round(np.float32(occ) * 100))
    return 0.0 if d == 0 else d * step


__all__ = ["Grid", "Nav2Export", "activation_region", "compute_masks", "decode_speed", "speed_to_pixel", "write_nav2"]
