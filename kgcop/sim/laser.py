"""A simulated 2-D laser range finder (default: a Hokuyo UTM-30LX-like 270 deg, 541 beams, 30 m).

Rays are cast from the sensor pose against every edge of every obstacle polygon of a
:class:`~kgcop.sim.world.World` and against the humans' discs. The cast is vectorised with numpy and does
not test every beam against every edge: edges farther than the maximum range are dropped, and each
remaining edge is only intersected with the few beams whose angles fall inside the angular interval the
edge subtends as seen from the sensor. A 541-beam scan of a few hundred edges takes well under a
millisecond (``benchmarks/bench_laser.py``).

Frames and units: ranges in m; beam angles in rad in the **sensor frame** (0 = the sensor's forward axis,
counter-clockwise positive); returned points in m in the **map frame**. The sensor is mounted at
``mount = (x, y, yaw)`` in the robot frame (default: the robot's centre, looking forward).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from kgcop.runtime.state import Pose
from kgcop.sim.world import Obstacle, World

# Beams whose angular interval is widened by this many beam spacings on each side when pairing beams with
# edges, so that rounding never drops a true hit (the exact intersection test decides).
_MARGIN_BEAMS = 1.0


@dataclass(frozen=True)
class LaserConfig:
    """Scanner settings.

    ``beams``: number of rays; ``fov_deg``: field of view (deg), centred on the sensor's forward axis
    (rays at ``-fov/2 .. +fov/2`` inclusive, or ``beams`` rays evenly around the circle when 360);
    ``range_min`` / ``range_max``: m, returns outside are dropped; ``noise_std``: standard deviation (m) of
    Gaussian range noise added to hits (0 = exact); ``seed``: seed of the noise generator.
    """

    beams: int = 541
    fov_deg: float = 270.0
    range_max: float = 30.0
    range_min: float = 0.0
    noise_std: float = 0.0
    seed: int | None = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.beams, (int, np.integer)) and self.beams >= 1):
            raise ValueError("laser beams must be an integer >= 1")
        if not (0.0 < self.fov_deg <= 360.0):
            raise ValueError("laser fov_deg must be in (0, 360]")
        if not (0.0 <= self.range_min < self.range_max and math.isfinite(self.range_max)):
            raise ValueError("laser ranges need 0 <= range_min < range_max < inf (m)")
        if not (self.noise_std >= 0.0 and math.isfinite(self.noise_std)):
            raise ValueError("laser noise_std must be a finite number >= 0 (m)")

    def beam_geometry(self) -> tuple[float, float]:
        """(angle of the first beam, spacing between beams), rad, sensor frame."""
        fov = math.radians(self.fov_deg)
        if self.beams == 1:
            return (0.0, 0.0)
        if self.fov_deg >= 360.0:
            return (-math.pi, math.tau / self.beams)
        return (-fov / 2.0, fov / (self.beams - 1))

    def angles(self) -> np.ndarray:
        """Beam angles (rad, sensor frame), shape (beams,)."""
        a0, da = self.beam_geometry()
        return a0 + da * np.arange(self.beams)


@dataclass(frozen=True, eq=False)
class Scan:
    """One laser scan.

    ``t``: time (s); ``origin``: the sensor pose in the map frame; ``angles``: beam angles (rad, sensor
    frame), shape (beams,); ``ranges``: measured range per beam (m), ``inf`` where nothing was hit within
    range; ``points``: the hit points in the map frame (m), shape (n, 2), in beam order (no max-range rays);
    ``beam_index``: which beam produced each point, shape (n,). Ground truth, for tests and plots only (a
    controller must not use it): ``source_index`` (n,) indexes ``source_ids``, the ids of the bodies
    (obstacles, then humans) the points lie on; :attr:`source` gives the id per point.
    """

    t: float
    origin: Pose
    angles: np.ndarray
    ranges: np.ndarray
    points: np.ndarray
    beam_index: np.ndarray
    source_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    source_ids: tuple[str, ...] = ()

    @property
    def hit(self) -> np.ndarray:
        """Boolean mask of beams that returned a point, shape (beams,)."""
        return np.isfinite(self.ranges)

    @property
    def source(self) -> tuple[str, ...]:
        """Ground-truth id of the body each point lies on, shape (n,)."""
        return tuple(self.source_ids[i] for i in self.source_index)


def polygon_edges(polygons: list[Polygon | MultiPolygon]) -> tuple[np.ndarray, np.ndarray]:
    """All boundary edges of the polygons (exteriors and holes) as an (E, 4) array ``x0, y0, x1, y1`` (m),
    plus an (E,) array giving, for each edge, the index of its polygon in ``polygons``."""
    segs: list[np.ndarray] = []
    owner: list[np.ndarray] = []
    for i, geom in enumerate(polygons):
        parts = geom.geoms if isinstance(geom, MultiPolygon) else [geom]
        for part in parts:
            for ring in (part.exterior, *part.interiors):
                c = np.asarray(ring.coords, dtype=float)
                if len(c) < 2:
                    continue
                s = np.hstack([c[:-1], c[1:]])
                s = s[np.any(s[:, :2] != s[:, 2:], axis=1)]  # drop zero-length edges
                segs.append(s)
                owner.append(np.full(len(s), i, dtype=np.int64))
    if not segs:
        return np.zeros((0, 4)), np.zeros(0, dtype=np.int64)
    return np.vstack(segs), np.concatenate(owner)


def _beam_pairs(lo: np.ndarray, hi: np.ndarray, nb: int, da: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (element index, beam index) of the beams whose angle lies in ``[lo_i, hi_i]`` (rad relative to
    the first beam; ``hi - lo <= pi``), widened by :data:`_MARGIN_BEAMS`, with wrap-around over 2 pi."""
    n = len(lo)
    if nb == 1:
        return np.arange(n), np.zeros(n, dtype=np.int64)
    k_lo = np.concatenate([np.ceil((lo + sh) / da - _MARGIN_BEAMS) for sh in (0.0, -math.tau, math.tau)])
    k_hi = np.concatenate([np.floor((hi + sh) / da + _MARGIN_BEAMS) for sh in (0.0, -math.tau, math.tau)])
    k_lo = np.clip(k_lo, 0, nb).astype(np.int64)
    k_hi = np.clip(k_hi, -1, nb - 1).astype(np.int64)
    counts = np.maximum(k_hi - k_lo + 1, 0)
    total = int(counts.sum())
    owner = np.repeat(np.tile(np.arange(n), 3), counts)
    starts = np.cumsum(counts) - counts
    beam = np.repeat(k_lo - starts, counts) + np.arange(total)
    return owner, beam


def cast_rays(ox: float, oy: float, heading: float, config: LaserConfig, edges: np.ndarray,
              discs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cast the beams of ``config`` from ``(ox, oy)`` (m, map frame) with the sensor heading ``heading`` (rad).

    ``edges``: (E, 4) segments ``x0, y0, x1, y1``; ``discs``: optional (H, 3) circles ``cx, cy, r``.
    Returns ``(ranges, which)``: per beam the range to the nearest hit (m, ``inf`` if none within
    ``[range_min, range_max]``), and the index of the hit element (edges first, then discs; -1 if none).
    No noise is added here.
    """
    nb = config.beams
    a0, da = config.beam_geometry()
    rmin, rmax = config.range_min, config.range_max
    first = heading + a0
    cand_beam: list[np.ndarray] = []
    cand_s: list[np.ndarray] = []
    cand_src: list[np.ndarray] = []

    if len(edges):
        px, py = edges[:, 0] - ox, edges[:, 1] - oy
        ex, ey = edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1]
        # prefilter: distance from the sensor to each segment <= range_max
        u = np.clip(-(px * ex + py * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        dx, dy = px + u * ex, py + u * ey
        keep = np.flatnonzero(dx * dx + dy * dy <= rmax * rmax)
        if len(keep):
            px, py, ex, ey = px[keep], py[keep], ex[keep], ey[keep]
            qx, qy = px + ex, py + ey
            # angular interval subtended by each edge, relative to the first beam: [lo, hi], hi - lo <= pi
            ap = np.mod(np.arctan2(py, px) - first, math.tau)
            d = np.arctan2(px * qy - py * qx, px * qx + py * qy)
            e_idx, beam = _beam_pairs(ap + np.minimum(d, 0.0), ap + np.maximum(d, 0.0), nb, da)
            if len(beam):
                ang = first + da * beam
                ux, uy = np.cos(ang), np.sin(ang)
                pxe, pye, exe, eye = px[e_idx], py[e_idx], ex[e_idx], ey[e_idx]
                den = ux * eye - uy * exe
                with np.errstate(all="ignore"):  # parallel beam and edge: den = 0, filtered below
                    s = (pxe * eye - pye * exe) / den
                    w = (pxe * uy - pye * ux) / den
                ok = (np.abs(den) > 1e-12) & (w >= 0.0) & (w <= 1.0) & (s >= rmin) & (s <= rmax)
                cand_beam.append(beam[ok])
                cand_s.append(s[ok])
                cand_src.append(keep[e_idx[ok]])

    if discs is not None and len(discs):
        cx, cy, r = discs[:, 0] - ox, discs[:, 1] - oy, discs[:, 2]
        dist = np.hypot(cx, cy)
        near = np.flatnonzero(dist - r <= rmax)
        if len(near):
            cx, cy, r, dist = cx[near], cy[near], r[near], dist[near]
            ac = np.mod(np.arctan2(cy, cx) - first, math.tau)
            half = np.where(dist > r, np.arcsin(np.minimum(r / np.maximum(dist, 1e-300), 1.0)), math.pi / 2)
            h_idx, beam = _beam_pairs(ac - half, ac + half, nb, da)
            inside = dist[h_idx] <= r[h_idx]
            if inside.any():  # sensor inside a disc: every beam sees its boundary
                h_idx = np.concatenate([h_idx[~inside], np.repeat(np.flatnonzero(dist <= r), nb)])
                beam = np.concatenate([beam[~inside], np.tile(np.arange(nb), int((dist <= r).sum()))])
            if len(beam):
                ang = first + da * beam
                mx, my, rr = cx[h_idx], cy[h_idx], r[h_idx]
                b = np.cos(ang) * mx + np.sin(ang) * my
                c = mx * mx + my * my - rr * rr
                disc = b * b - c
                root = np.sqrt(np.maximum(disc, 0.0))
                s = np.where(c > 0, b - root, b + root)    # sensor inside a disc: the exit point
                ok = (disc >= 0) & (s >= rmin) & (s <= rmax)
                cand_beam.append(beam[ok])
                cand_s.append(s[ok])
                cand_src.append(len(edges) + near[h_idx[ok]])

    best = np.full(nb, np.inf)
    which = np.full(nb, -1, dtype=np.int64)
    if cand_beam:
        beam, s, src = np.concatenate(cand_beam), np.concatenate(cand_s), np.concatenate(cand_src)
        if len(beam):
            order = np.lexsort((s, beam))
            beam, s, src = beam[order], s[order], src[order]
            firsts = np.flatnonzero(np.r_[True, beam[1:] != beam[:-1]])
            best[beam[firsts]] = s[firsts]
            which[beam[firsts]] = src[firsts]
    return best, which


class LaserScanner:
    """A simulated 2-D laser scanner attached to the robot of a :class:`World`.

    ``mount``: sensor pose in the robot frame ``(x, y, yaw)`` (m, m, rad). Edges of the world's obstacles
    are extracted once and re-extracted only when the obstacle set changes. Dropout: :meth:`drop` makes
    :meth:`scan` return ``None`` during a time window (a missing scan, as when the driver stalls); the
    ``dropout`` argument of :meth:`scan` forces one missing scan.
    """

    def __init__(self, config: LaserConfig | None = None, mount: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        self.config = config or LaserConfig()
        self.mount = tuple(float(v) for v in mount)
        self._rng = np.random.default_rng(self.config.seed)
        self._edges_world: World | None = None
        self._edges_version = -1
        self._edges = np.zeros((0, 4))
        self._edge_owner = np.zeros(0, dtype=np.int64)
        self._owner_ids: list[str] = []
        self._dropouts: list[tuple[float, float]] = []

    def drop(self, start: float, duration: float) -> None:
        """Return no scan for times ``start <= t < start + duration`` (s)."""
        if not duration > 0:
            raise ValueError("dropout duration must be > 0 s")
        self._dropouts.append((float(start), float(start) + float(duration)))

    def dropped(self, t: float) -> bool:
        """Whether a dropout window covers time ``t`` (s)."""
        return any(a <= t < b for a, b in self._dropouts)

    def _world_edges(self, world: World) -> None:
        if self._edges_world is not world or self._edges_version != world.geometry_version:
            obstacles: list[Obstacle] = list(world.obstacles)
            self._edges, self._edge_owner = polygon_edges([o.polygon for o in obstacles])
            self._owner_ids = [o.id for o in obstacles]
            self._edges_world, self._edges_version = world, world.geometry_version

    def sensor_pose(self, pose: Pose) -> Pose:
        """The sensor's pose in the map frame for a robot pose."""
        x, y = pose.to_map(self.mount[0], self.mount[1])
        return Pose(x, y, pose.theta + self.mount[2])

    def scan(self, world: World, *, dropout: bool = False) -> Scan | None:
        """Scan the world from the robot's current pose at the world's current time.

        Returns ``None`` (no scan) when ``dropout`` is set or a :meth:`drop` window covers ``world.t``.
        Otherwise a :class:`Scan` whose points lie on the obstacles' boundaries and the humans' circles
        (exactly, when ``noise_std`` is 0).
        """
        if dropout or self.dropped(world.t):
            return None
        self._world_edges(world)
        humans = [*world.human_states(), *world.other_robots]   # moving discs: people and other robots
        discs = np.array([(h.x, h.y, h.radius) for h in humans], dtype=float).reshape(-1, 3)
        origin = self.sensor_pose(world.state.pose)
        ranges, which = cast_rays(origin.x, origin.y, origin.theta, self.config, self._edges, discs)
        cfg = self.config
        hit = np.isfinite(ranges)
        if cfg.noise_std > 0 and hit.any():
            noisy = ranges[hit] + self._rng.normal(0.0, cfg.noise_std, int(hit.sum()))
            ranges[hit] = np.clip(noisy, cfg.range_min, cfg.range_max)
        angles = cfg.angles()
        idx = np.flatnonzero(hit)
        glob = origin.theta + angles[idx]
        pts = np.column_stack([origin.x + ranges[idx] * np.cos(glob), origin.y + ranges[idx] * np.sin(glob)])
        # body index per point: the edge's polygon, or len(obstacles) + the human's index
        n_edges, n_obs = len(self._edges), len(self._owner_ids)
        w = which[idx]
        owner = np.where(w < n_edges, self._edge_owner[np.minimum(w, max(n_edges - 1, 0))] if n_edges else 0,
                         n_obs + (w - n_edges))
        return Scan(t=world.t, origin=origin, angles=angles, ranges=ranges, points=pts, beam_index=idx,
                    source_index=owner.astype(np.int64),
                    source_ids=(*self._owner_ids, *(h.id for h in humans)))
