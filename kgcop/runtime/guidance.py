"""Guidance: a cost-to-go field over the region the robot may drive, for the short-horizon MPC.

The paper's COP is instantaneous and local: a 1.5 s horizon cannot see round a pallet or into the next
lane. This module computes, over a grid, the *cost-to-go* ``V(p)`` (seconds) from a robot centre
position ``p`` (map frame, m) to a target region, through a drivable region from which blocked areas
(no-enter areas, grown by the footprint radius) are removed. Costlier areas (avoid areas, the margin
outside a lane) multiply the time per metre; speed zones bound the speed that time is counted at.
The field is what a global planner's "navigation function" is to Nav2's local controllers: the MPC
gets it as a cost-to-go on its horizon (it samples a patch of the field around the robot each tick, see
:class:`kgcop.runtime.mpc.CostToGoBuilder`) and/or as the local drive direction
(:meth:`GuidanceField.direction`).

Nothing here knows about RDF, behavior areas or the MPC: inputs are shapely polygons and numbers,
outputs are numpy arrays and tuples. Frames and units: map frame, metres, seconds; directions are unit
2-tuples in the map frame. The grid may be rotated (``GridFrame.angle``) so that it is aligned with the
lanes, which keeps the 8-neighbour metric close to the Euclidean one along them.

The solver (:func:`cost_to_go`) is a min-plus *sweeping* method: each pass scans the grid along its rows,
columns and both diagonals in both senses, and relaxes every cell from all cells before it on its line
in one vectorised ``numpy.minimum.accumulate`` (with prefix sums of the edge costs). It converges to
the shortest 8-neighbour path costs in a few passes on lane-like maps (each pass follows a path through
any number of cells and, per line direction, one turn), without a Python loop over cells.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

__all__ = ["GridFrame", "Guidance", "GuidanceField", "arrival_region", "build_field", "cost_to_go", "is_arrived",
           "keep_halfplanes"]

#: cost per metre (s/m) given to blocked cells inside the solver's prefix sums: large enough that no
#: path through a blocked cell is ever cheaper than a real one, small enough to keep float64 exact
_BLOCKED = 1e5


# ------------------------------------------------------------------------------------------------ arrival
def arrival_region(goal: BaseGeometry, radius: float) -> BaseGeometry:
    """The centre positions (map frame) at which a robot of footprint ``radius`` (m) has arrived in
    ``goal``: where the whole disc is inside the goal; when the goal is too small to hold the disc, where
    the centre is inside the goal."""
    inner = goal.buffer(-radius, quad_segs=4)
    if inner.is_empty or inner.area < 1e-6:
        return goal
    return inner


def is_arrived(goal: BaseGeometry, x: float, y: float, radius: float) -> bool:
    """Whether a robot centred at (x, y) (m, map frame) with footprint ``radius`` (m) has arrived in
    ``goal``: the whole disc inside it, or — for a goal smaller than the footprint — the centre inside."""
    p = Point(x, y)
    if not goal.covers(p):
        return False
    inner = goal.buffer(-radius, quad_segs=4)
    if inner.is_empty or inner.area < 1e-6:
        return True
    return goal.boundary.distance(p) >= radius - 1e-9


# ------------------------------------------------------------------------------------------------ the grid
@dataclass(frozen=True)
class GridFrame:
    """A regular grid of ``nx`` x ``ny`` cells of ``h`` m. Cell (i, j) (row i, column j) has its centre
    at ``origin + j h e_u + i h e_v`` in the map frame, with e_u = (cos angle, sin angle) and e_v = e_u
    turned by +90°."""

    origin: tuple[float, float]
    angle: float
    h: float
    nx: int
    ny: int

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The unit vectors e_u (along rows) and e_v (along columns), map frame."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        return np.array([c, s]), np.array([-s, c])

    def to_cells(self, xy: np.ndarray) -> np.ndarray:
        """Map-frame points (K, 2) -> continuous cell coordinates (K, 2) as (column, row)."""
        eu, ev = self.axes
        d = np.asarray(xy, dtype=float).reshape(-1, 2) - np.asarray(self.origin)
        return np.stack([d @ eu, d @ ev], axis=1) / self.h

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Map-frame x and y of every cell centre, each of shape (ny, nx)."""
        eu, ev = self.axes
        jj, ii = np.meshgrid(np.arange(self.nx), np.arange(self.ny))
        x = self.origin[0] + self.h * (jj * eu[0] + ii * ev[0])
        y = self.origin[1] + self.h * (jj * eu[1] + ii * ev[1])
        return x, y

    @classmethod
    def covering(cls, geom: BaseGeometry, h: float, angle: float = 0.0, margin: float = 0.0) -> GridFrame:
        """The grid of cell size ``h`` (m), rotated by ``angle`` (rad), that covers ``geom`` plus
        ``margin`` (m) on every side."""
        c, s = math.cos(angle), math.sin(angle)
        pts = shapely.get_coordinates(geom)
        u = pts @ np.array([c, s])
        v = pts @ np.array([-s, c])
        u0, v0 = u.min() - margin, v.min() - margin
        nx = max(2, math.ceil((u.max() + margin - u0) / h) + 1)
        ny = max(2, math.ceil((v.max() + margin - v0) / h) + 1)
        origin = (u0 * c - v0 * s, u0 * s + v0 * c)
        return cls(origin=(float(origin[0]), float(origin[1])), angle=float(angle), h=float(h), nx=nx, ny=ny)


def principal_angle(geom: BaseGeometry) -> float:
    """The direction (rad, map frame) of the long side of ``geom``'s minimum rotated rectangle."""
    rect = geom.minimum_rotated_rectangle
    if not isinstance(rect, Polygon):
        return 0.0
    (x0, y0), (x1, y1), (x2, y2) = list(rect.exterior.coords)[:3]
    e1, e2 = (x1 - x0, y1 - y0), (x2 - x1, y2 - y1)
    e = e1 if math.hypot(*e1) >= math.hypot(*e2) else e2
    return math.atan2(e[1], e[0])


def field_extent(region: BaseGeometry, h: float, max_cells: int, margin: float = 1.0) -> Polygon:
    """The area the grid of :func:`build_field` over ``region`` covers (the same orientation, cell size raised
    as it raises it for ``max_cells``, one more cell on every side): what lies outside cannot change the
    field, so a caller may leave out the areas that do not reach it (big maps)."""
    angle = principal_angle(region)
    grid = GridFrame.covering(region, h, angle, margin)
    if grid.nx * grid.ny > max_cells:
        h = h * math.sqrt(grid.nx * grid.ny / max_cells) * 1.01
        grid = GridFrame.covering(region, h, angle, margin)
    c, s = math.cos(angle), math.sin(angle)
    (ox, oy), w, d = grid.origin, (grid.nx + 1) * grid.h, (grid.ny + 1) * grid.h
    u0, v0 = -grid.h, -grid.h
    corners = [(ox + u * c - v * s, oy + u * s + v * c) for u, v in ((u0, v0), (w, v0), (w, d), (u0, d))]
    return Polygon(corners)


# ------------------------------------------------------------------------------------------------ solver
class _Lines:
    """Prefix sums of the edge costs along one family of grid lines (rows, columns or a diagonal), in
    both senses, for a fixed per-cell cost array: the sweeps then relax a whole line at once."""

    def __init__(self, cost: np.ndarray, h: float, kind: str,
                 factors: tuple[np.ndarray, np.ndarray] | None = None):
        ny, nx = cost.shape
        self.kind = kind
        if kind in ("rows", "cols"):
            self.gather = None
            step = h
        else:  # diagonals: each diagonal becomes a row of a sheared array, position along it = grid row
            ii, jj = np.mgrid[0:ny, 0:nx]
            line = jj - ii + (ny - 1) if kind == "diag" else jj + ii   # (i+1, j+1) resp. (i+1, j-1) steps
            self.gather = (line, ii)
            step = h * math.sqrt(2.0)
        self.shape = (ny, nx) if kind == "rows" else (nx, ny) if kind == "cols" else (nx + ny - 1, ny)

        def prefix(c_cells: np.ndarray) -> np.ndarray:
            c = self._layout(c_cells, _BLOCKED)
            e = 0.5 * step * (c[:, 1:] + c[:, :-1])
            return np.concatenate([np.zeros((c.shape[0], 1)), np.cumsum(e, axis=1)], axis=1)

        # S_pos: edge costs moving along the line (+), S_neg: against it (-); the same without factors
        self.S_pos = prefix(cost if factors is None else cost * factors[0])
        self.S_neg = self.S_pos if factors is None else prefix(cost * factors[1])

    def _layout(self, a: np.ndarray, fill: float) -> np.ndarray:
        if self.kind == "rows":
            return a
        if self.kind == "cols":
            return a.T
        out = np.full(self.shape, fill)
        out[self.gather] = a
        return out

    def to_lines(self, V: np.ndarray) -> np.ndarray:
        if self.kind == "rows":
            return V
        if self.kind == "cols":
            return V.T
        out = np.full(self.shape, np.inf)
        out[self.gather] = V
        return out

    def from_lines(self, L: np.ndarray) -> np.ndarray:
        if self.kind == "rows":
            return L
        if self.kind == "cols":
            return L.T
        return L[self.gather]

    def sweep(self, L: np.ndarray) -> np.ndarray:
        """Relax every line of ``L`` (values in line layout) forward and backward; returns the new values."""
        # from j back to k < j (moving against the line): S_neg[j] - S_neg[k]
        S = self.S_neg
        fwd = S + np.minimum.accumulate(L - S, axis=1)
        L = np.minimum(L, fwd)
        # from j on to k > j (moving along the line): S_pos[k] - S_pos[j]
        S = self.S_pos
        bwd = np.flip(np.minimum.accumulate(np.flip(L + S, axis=1), axis=1), axis=1) - S
        return np.minimum(L, bwd)


#: the four families of grid lines and the step (column, row) that moves along each
FAMILIES = (("rows", (1, 0)), ("cols", (0, 1)), ("diag", (1, 1)), ("anti", (-1, 1)))


def cost_to_go(cost: np.ndarray, initial: np.ndarray, h: float, *, fixed: np.ndarray | None = None,
               max_passes: int = 60, tol: float = 1e-6,
               directional: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> tuple[np.ndarray, int]:
    """Shortest 8-neighbour path costs on a grid.

    ``cost`` (ny, nx) is the cost per metre (s/m) of each cell (``inf``: blocked); an edge between
    neighbouring cells costs its length (``h`` or ``h√2``, m) times the mean of its two cells' costs.
    ``initial`` holds the start values (0 on target cells, ``inf`` elsewhere; finite values on other
    cells act as sources with that cost). Cells in ``fixed`` keep their initial value. ``directional``:
    per family of :data:`FAMILIES`, factors (ny, nx) on the cells' costs for moving along the family's
    step and against it (one-way lanes). Returns ``(V, passes)``: V (s) is ``inf`` where nothing is
    reachable.
    """
    c = np.where(np.isfinite(cost), cost, _BLOCKED).astype(float)
    V = np.array(initial, dtype=float)
    fixed_vals = V[fixed] if fixed is not None else None
    families = [_Lines(c, h, k, None if directional is None else directional.get(k)) for k, _ in FAMILIES]
    passes = 0
    for passes in range(1, max_passes + 1):
        before = V.copy()
        for fam in families:
            V = fam.from_lines(fam.sweep(fam.to_lines(V)))
            if fixed is not None:
                V[fixed] = fixed_vals
        finite = np.isfinite(V)
        if np.array_equal(finite, np.isfinite(before)) and \
                (not finite.any() or float(np.max(before[finite] - V[finite])) <= tol):
            break
    V[V >= 0.25 * _BLOCKED * h] = np.inf     # only reachable through blocked cells
    V[~np.isfinite(cost)] = np.inf
    return V, passes


_NEIGHBOURS = ((-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
               (-1, -1, math.sqrt(2.0)), (-1, 1, math.sqrt(2.0)), (1, -1, math.sqrt(2.0)), (1, 1, math.sqrt(2.0)))


def _shift(a: np.ndarray, di: int, dj: int, fill: float) -> np.ndarray:
    """``out[i, j] = a[i + di, j + dj]`` (``fill`` beyond the edges)."""
    out = np.full(a.shape, fill, dtype=a.dtype)
    ny, nx = a.shape
    out[max(0, -di):ny - max(0, di), max(0, -dj):nx - max(0, dj)] = \
        a[max(0, di):ny - max(0, -di), max(0, dj):nx - max(0, -dj)]
    return out


def _dilate_rings(V: np.ndarray, seed: np.ndarray, step: float, rings: int) -> tuple[np.ndarray, np.ndarray]:
    """Extend ``V`` from the ``seed`` cells ring by ring (8-neighbour), each new cell taking the largest
    value of its already assigned neighbours plus ``step`` (x √2 diagonally): every cell of a ring lies
    above all its neighbours nearer the seed, so the extended field slopes back into the seed region
    everywhere (the smallest neighbour would let a ring undercut the free cells beside it where the field
    falls steeply along the boundary). Returns (assigned, values; inf where unassigned)."""
    assigned = seed.copy()
    out = np.where(seed, V, -np.inf)
    for _ in range(rings):
        best = np.full(V.shape, -np.inf)
        for di, dj, f in _NEIGHBOURS:
            best = np.maximum(best, _shift(out, di, dj, -np.inf) + f * step)
        new = ~assigned & np.isfinite(best)
        if not new.any():
            break
        out[new] = best[new]
        assigned |= new
    return assigned, np.where(assigned, out, np.inf)


# ------------------------------------------------------------------------------------------------ the field
@dataclass
class GuidanceField:
    """A computed cost-to-go field.

    ``V`` (ny, nx) is the cost-to-go (s) at each cell centre of ``grid``, finite everywhere: inside the
    free region the shortest-path time to the target, outside it (blocked cells, the unreachable rest of
    the grid) that of the nearest reachable cell plus ``outside_cost`` s/m, so that the field always
    slopes back into the free region. ``free`` marks the reachable free cells, ``target`` the target cells.
    """

    grid: GridFrame
    V: np.ndarray
    free: np.ndarray
    target: np.ndarray
    #: time (ms) it took to build the field (rasterisation, solver, extension)
    build_ms: float = 0.0
    #: solver passes (free region, extension)
    passes: tuple[int, int] = (0, 0)
    #: cost per metre (s/m) of the extension outside the free region
    outside_cost: float = 0.0
    info: dict[str, float] = field(default_factory=dict)
    _grad: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    _frame: tuple[float, float, float, float, float] = field(default=(0.0, 0.0, 1.0, 0.0, 1.0), repr=False)
    #: the last :meth:`direction` asked for and its answer (in one tick the navigator, for the drive
    #: directions, and the MPC, for the cost-to-go's turn term, ask at the robot's position)
    _last_direction: tuple[Any, Any] | None = field(default=None, repr=False, compare=False)

    # -- sampling
    def value(self, x: float, y: float) -> float:
        """V (s) at (x, y) (m, map frame), bilinear; points off the grid take the nearest edge value."""
        return float(self.sample(np.array([[x, y]]))[0])

    def sample(self, xy: np.ndarray) -> np.ndarray:
        """V (s) at map-frame points (K, 2), bilinear interpolation, clamped to the grid."""
        uv = self.grid.to_cells(xy)
        g = self.grid
        u = np.clip(uv[:, 0], 0.0, g.nx - 1.000001)
        v = np.clip(uv[:, 1], 0.0, g.ny - 1.000001)
        j, i = np.floor(u).astype(int), np.floor(v).astype(int)
        fu, fv = u - j, v - i
        V = self.V
        return ((1 - fu) * (1 - fv) * V[i, j] + fu * (1 - fv) * V[i, j + 1]
                + (1 - fu) * fv * V[i + 1, j] + fu * fv * V[i + 1, j + 1])

    def gradient(self, x: float, y: float) -> np.ndarray:
        """∇V (s/m, map frame) at (x, y): the cell-centred differences of V, interpolated bilinearly
        (points off the grid take the nearest edge value)."""
        gu, gv = self._grad_at(x, y)
        eu, ev = self.grid.axes
        return gu * eu + gv * ev

    def __post_init__(self) -> None:
        g = self.grid
        self._frame = (g.origin[0], g.origin[1], math.cos(g.angle), math.sin(g.angle), 1.0 / g.h)

    def _uv(self, x: float, y: float) -> tuple[float, float]:
        """Continuous cell coordinates (column, row) of (x, y), scalar arithmetic."""
        ox, oy, c, s, inv = self._frame
        dx, dy = x - ox, y - oy
        return (dx * c + dy * s) * inv, (-dx * s + dy * c) * inv

    def _grad_at(self, x: float, y: float) -> tuple[float, float]:
        """∇V in grid axes (s/m) at (x, y), scalar arithmetic (the per-step call of the descent path)."""
        if self._grad is None:
            gv, gu = np.gradient(self.V, self.grid.h)
            self._grad = (gu, gv)
        u, v = self._uv(x, y)
        u = min(max(u, 0.0), self.grid.nx - 1.000001)
        v = min(max(v, 0.0), self.grid.ny - 1.000001)
        j, i = int(u), int(v)
        fu, fv = u - j, v - i
        out = []
        for a in self._grad:
            out.append((1 - fu) * (1 - fv) * a[i, j] + fu * (1 - fv) * a[i, j + 1]
                       + (1 - fu) * fv * a[i + 1, j] + fu * fv * a[i + 1, j + 1])
        return float(out[0]), float(out[1])

    def reachable(self, x: float, y: float) -> bool:
        """Whether (x, y) lies in (or within one cell of) the free region from which the target is reached."""
        u, v = self._uv(x, y)
        j, i = round(u), round(v)
        g = self.grid
        i0, i1, j0, j1 = max(0, i - 1), min(g.ny, i + 2), max(0, j - 1), min(g.nx, j + 2)
        return bool(i0 < i1 and j0 < j1 and self.free[i0:i1, j0:j1].any())

    def in_target(self, x: float, y: float) -> bool:
        """Whether the cell nearest to (x, y) is a target cell."""
        u, v = self._uv(x, y)
        j, i = round(u), round(v)
        g = self.grid
        return bool(0 <= i < g.ny and 0 <= j < g.nx and self.target[i, j])

    # -- for the MPC
    def descent_path(self, x: float, y: float, length: float = 1.0) -> np.ndarray:
        """Points (K, 2) (m, map frame) along the path of steepest descent of V from (x, y), half a cell
        apart, up to ``length`` m or into the target."""
        step = 0.5 * self.grid.h
        c, s = math.cos(self.grid.angle), math.sin(self.grid.angle)
        out = [(x, y)]
        travelled = 0.0
        while travelled < length:
            gu, gv = self._grad_at(x, y)
            n = math.hypot(gu, gv)
            if n < 1e-9:
                break
            du, dv = -gu / n, -gv / n
            x, y = x + step * (du * c - dv * s), y + step * (du * s + dv * c)
            travelled += step
            out.append((x, y))
            if self.in_target(x, y):
                break
        return np.asarray(out)

    def visible(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight segment a -> b (map frame) runs through free cells only (sampled every
        half cell; the cell nearest to each sample must be free)."""
        return bool(self._visible_from(np.asarray(a, dtype=float), np.asarray(b, dtype=float)[None, :])[0])

    def _visible_from(self, a: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """For each row of ``targets`` (K, 2): whether the segment from ``a`` to it runs through free cells."""
        g = self.grid
        length = float(np.max(np.hypot(*(targets - a[None, :]).T))) if len(targets) else 0.0
        m = max(2, math.ceil(length / (0.5 * g.h)) + 1)
        t = np.linspace(0.0, 1.0, m)
        pts = a[None, None, :] + t[None, :, None] * (targets - a[None, :])[:, None, :]     # (K, m, 2)
        uv = np.rint(g.to_cells(pts.reshape(-1, 2))).astype(int)
        j, i = uv[:, 0], uv[:, 1]
        inside = (i >= 0) & (i < g.ny) & (j >= 0) & (j < g.nx)
        ok = np.zeros(len(uv), dtype=bool)
        ok[inside] = self.free[i[inside], j[inside]]
        return ok.reshape(len(targets), m).all(axis=1)

    def direction(self, x: float, y: float, lookahead: float = 1.0) -> tuple[float, float] | None:
        """The local drive direction at (x, y): the unit vector (map frame) toward a "carrot" on the
        descent path — the farthest of its points within ``lookahead`` m that is in straight sight of
        (x, y) through free cells. Looking ahead smooths the grid's metric and turns early at corners;
        the line of sight keeps the direction from cutting a corner through an obstacle. (From outside
        the free region, the farthest point of the path.) None on the target or where the field is flat."""
        key = (x, y, lookahead)
        if self._last_direction is not None and self._last_direction[0] == key:
            return self._last_direction[1]
        out = self._direction(x, y, lookahead)
        self._last_direction = (key, out)
        return out

    def _direction(self, x: float, y: float, lookahead: float) -> tuple[float, float] | None:
        if self.in_target(x, y):
            return None
        p = np.array([x, y], dtype=float)
        path = self.descent_path(x, y, lookahead)
        if len(path) < 2:
            return None
        q = path[-1]
        if self.reachable(x, y):
            seen = np.flatnonzero(self._visible_from(p, path[1:]))
            q = path[1 + seen[-1]] if len(seen) else path[1]
        d = q - p
        n = float(np.hypot(d[0], d[1]))
        if n < 1e-9:
            return None
        return (float(d[0] / n), float(d[1] / n))


def build_field(region: BaseGeometry, target: BaseGeometry, *, v_max: float, radius: float,
                blocked: Iterable[BaseGeometry] = (), costly: Sequence[tuple[BaseGeometry, float]] = (),
                hinges: Sequence[tuple[BaseGeometry, float, float]] = (),
                speed_zones: Sequence[tuple[BaseGeometry, float]] = (), h: float = 0.1,
                angle: float | None = None, relax: float | None = None, margin: float = 1.0,
                outside_cost: float | None = None, max_cells: int = 40000,
                ring_depth: float = 0.6, clearance: float = 0.0, clearance_factor: float = 1.0,
                arrival_bonus: float = 0.0,
                directions: Sequence[tuple[BaseGeometry, tuple[float, float] | None]] = (),
                wrong_way_factor: float = 1.0) -> GuidanceField:
    """The cost-to-go field to ``target`` over ``region``.

    * ``region``: where the robot's centre may be (m, map frame), e.g. the route's lanes;
    * ``blocked``: no-enter areas; they are grown by ``radius - relax`` (m) and removed from the region
      (``relax`` defaults to half a cell: the field keeps passages open that are as narrow as the grid,
      the MPC's hard no-enter constraints keep the footprint out exactly);
    * ``costly``: (area, factor >= 1) pairs; time per metre inside the area is multiplied by the factor
      (the largest factor counts where areas overlap);
    * ``hinges``: (area, offset m, kappa 1/m²) triples; time per metre is multiplied by
      1 + Σ kappa · max(0, offset - s)², s the signed distance (m, negative inside) of the centre to the
      area — the MPC's AvoidArea penalty per second, in seconds of the field (see :mod:`kgcop.runtime.navigation`);
    * ``speed_zones``: (area, speed limit m/s) pairs; time is counted at min(v_max, limit) there;
    * ``target``: the centre positions that count as arrived (see :func:`arrival_region`); target cells
      that are not free still count when no free cell is in the target;
    * ``h``: cell size (m), raised so that the grid has at most ``max_cells`` cells; ``angle``: grid
      orientation (rad; default the long axis of ``region``); ``margin``: extra grid around the region (m);
    * ``clearance`` (m), ``clearance_factor``: where the footprint would pass closer than ``clearance``
      to a blocked area, time costs ``clearance_factor`` times more (a costmap's inflation: the way keeps
      some room from obstacles where there is room, which the MPC's linearised no-enter constraints need
      to follow it round corners; in a narrow passage it still leads through);
    * ``arrival_bonus`` (s): added to V everywhere but on the target, so that getting into the target is
      worth that much more than getting close to it (the time-to-go alone makes the last centimetres
      worth almost nothing, less than an avoid area's penalty for entering a goal it overlaps);
    * ``directions``: (area, unit direction or None) of the lanes: where every area that holds a cell
      is one-way against a move (a step whose direction is more than ~93° off the lane's), that move
      costs ``wrong_way_factor`` times more (so that the way the field shows follows one-way lanes, as
      the route does; a robot that must back up a little still can); cells in no area, or in a two-way
      one, move freely;
    * ``outside_cost``: s/m of the extension outside the free region (default 3 / v_max); within
      ``ring_depth`` m of the free region a cell's value comes from the cells nearer the free region only,
      so that the field slopes back into the free region there whatever the costs inside.

    Times in s, at speeds in m/s.
    """
    import time
    t0 = time.perf_counter()
    v_max = max(float(v_max), 1e-3)
    if relax is None:
        relax = 0.5 * h
    if angle is None:
        angle = principal_angle(region)
    grid = GridFrame.covering(region, h, angle, margin)
    if grid.nx * grid.ny > max_cells:
        h = h * math.sqrt(grid.nx * grid.ny / max_cells) * 1.01
        relax = min(relax, 0.5 * h) if relax is not None else 0.5 * h
        grid = GridFrame.covering(region, h, angle, margin)
    X, Y = grid.centres()
    blocked = [b for b in blocked if b is not None and not b.is_empty]
    free_geom = region
    grow = max(0.0, radius - relax)
    near_obstacle = None
    if blocked:
        union = shapely.union_all(blocked)
        obstacles = shapely.buffer(union, grow, quad_segs=4)
        free_geom = shapely.difference(region, obstacles)
        if clearance > 0 and clearance_factor > 1.0:
            near_obstacle = shapely.buffer(union, radius + clearance, quad_segs=4)
    shapely.prepare(free_geom)
    free = shapely.contains_xy(free_geom, X, Y)
    t_raster = time.perf_counter()
    cost = np.full(free.shape, 1.0 / v_max)
    for area, limit in speed_zones:
        if limit is None or not math.isfinite(limit) or limit <= 0 or limit >= v_max:
            continue
        inside = shapely.contains_xy(area, X, Y)
        cost = np.where(inside, np.maximum(cost, 1.0 / limit), cost)
    factor = np.ones(free.shape)
    if near_obstacle is not None:
        shapely.prepare(near_obstacle)
        factor = np.where(shapely.contains_xy(near_obstacle, X, Y), clearance_factor, factor)
    for area, f in costly:
        if f > 1.0:
            inside = shapely.contains_xy(area, X, Y)
            factor = np.where(inside, np.maximum(factor, f), factor)
    for area, offset, kappa in hinges:
        if kappa <= 0:
            continue
        x0, y0, x1, y1 = area.bounds
        near = (X >= x0 - offset) & (X <= x1 + offset) & (Y >= y0 - offset) & (Y <= y1 + offset)
        if not near.any():
            continue
        px, py = X[near], Y[near]
        pts = shapely.points(px, py)
        sd = shapely.distance(area.boundary, pts)
        sd = np.where(shapely.contains_xy(area, px, py), -sd, sd)
        z = np.maximum(0.0, offset - sd)
        add = np.zeros(free.shape)
        add[near] = kappa * z * z
        factor = factor + add
    cost = cost * factor
    tgt_all = shapely.contains_xy(target, X, Y)
    if not tgt_all.any():   # a target smaller than a cell: the cell nearest to its centre
        c = target.centroid
        uv = grid.to_cells(np.array([[c.x, c.y]]))[0]
        j = int(np.clip(round(uv[0]), 0, grid.nx - 1))
        i = int(np.clip(round(uv[1]), 0, grid.ny - 1))
        tgt_all[i, j] = True
    tgt = tgt_all & free
    if not tgt.any():
        tgt = tgt_all
    c_free = np.where(free | tgt, cost, np.inf)
    directional = _direction_factors(grid, X, Y, directions, wrong_way_factor) \
        if directions and wrong_way_factor > 1.0 else None
    V, p1 = cost_to_go(c_free, np.where(tgt, 0.0, np.inf), grid.h, directional=directional)
    reach = np.isfinite(V)
    if arrival_bonus > 0:
        V = np.where(reach & ~tgt, V + arrival_bonus, V)
    # extension outside the reachable free region: nearest reachable value + outside_cost per metre; the
    # cost per metre outside is above every cost inside, so that no path outside is cheaper than one in
    # the free region (the extension only slopes back into it)
    oc = 3.0 / v_max if outside_cost is None else float(outside_cost)
    p2 = 0
    if reach.any():
        # the first rings around the free region take their value from the ring inside only (no path
        # along the outside is cheaper than the free cells next to it), the rest by shortest paths
        assigned, Vd = _dilate_rings(V, reach, oc * grid.h, max(1, math.ceil(ring_depth / grid.h)))
        Vext, p2 = cost_to_go(np.full(V.shape, oc), Vd, grid.h, fixed=assigned)
        V = np.where(assigned, Vd, Vext)
        top = float(np.max(V[np.isfinite(V)])) if np.isfinite(V).any() else 0.0
        V = np.where(np.isfinite(V), V, top)
    else:
        V = np.zeros(V.shape)
    t1 = time.perf_counter()
    return GuidanceField(grid=grid, V=V, free=reach, target=tgt, build_ms=(t1 - t0) * 1e3, passes=(p1, p2),
                         outside_cost=oc, info={"raster_ms": (t_raster - t0) * 1e3, "cells": float(V.size),
                                                "h": grid.h})


def _direction_factors(grid: GridFrame, X: np.ndarray, Y: np.ndarray,
                       directions: Sequence[tuple[BaseGeometry, tuple[float, float] | None]],
                       factor: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per family of :data:`FAMILIES`: the cost factors (along, against) of each cell — 1 where some
    area holding the cell allows the move (two-way, or the move at most ~93° off its direction) or no
    area holds it, ``factor`` elsewhere."""
    eu, ev = grid.axes
    steps = {}
    for name, (dc, dr) in FAMILIES:
        e = dc * eu + dr * ev
        steps[name] = e / float(np.hypot(e[0], e[1]))
    covered = np.zeros(X.shape, dtype=bool)
    ok = {name: [np.zeros(X.shape, dtype=bool), np.zeros(X.shape, dtype=bool)] for name in steps}
    for area, d in directions:
        if area is None or area.is_empty:
            continue
        inside = shapely.contains_xy(area, X, Y)
        covered |= inside
        for name, e in steps.items():
            dot = 0.0 if d is None else float(e[0] * d[0] + e[1] * d[1])
            if d is None or dot >= -0.05:
                ok[name][0] |= inside
            if d is None or -dot >= -0.05:
                ok[name][1] |= inside
    return {name: (np.where(a | ~covered, 1.0, factor), np.where(b | ~covered, 1.0, factor))
            for name, (a, b) in ok.items()}


# ------------------------------------------------------------------------------------------------ for the MPC
def keep_halfplanes(area: BaseGeometry, edges: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes ``n·p <= c`` (n (edges, 2) outward unit normals, c (edges,) in m, map frame) of a convex
    polygon with at most ``edges`` sides that contains ``area``: its convex hull if that has few enough
    sides, else the hull's minimum rotated rectangle. Unused rows have n = 0, c = 1 (always true)."""
    hull = area.convex_hull
    if not isinstance(hull, Polygon) or len(hull.exterior.coords) - 1 > edges:
        hull = hull.minimum_rotated_rectangle
    n = np.zeros((edges, 2))
    c = np.ones(edges)
    if not isinstance(hull, Polygon):
        return n, c
    ring = np.asarray(hull.exterior.coords)[:-1]
    if not hull.exterior.is_ccw:
        ring = ring[::-1]
    for k in range(min(edges, len(ring))):
        a, b = ring[k], ring[(k + 1) % len(ring)]
        d = b - a
        length = float(np.hypot(d[0], d[1]))
        if length < 1e-12:
            continue
        n[k] = (d[1] / length, -d[0] / length)    # outward for a counter-clockwise ring
        c[k] = float(n[k] @ a)
    return n, c


@dataclass
class Guidance:
    """What the MPC's CostToGo objective gets each tick (:class:`kgcop.runtime.mpc.CostToGoBuilder`):
    the cost-to-go ``field``, and optionally the half-planes ``keep_n·p <= keep_c`` (map frame, m) of
    the area the robot's centre should stay in (the lane of the route's current leg, grown so that the
    footprint still overlaps it: leaving it would make the drive area, and with it the drive EB's
    objectives, irrelevant)."""

    field: GuidanceField
    keep_n: np.ndarray | None = None
    keep_c: np.ndarray | None = None
    #: carrot distance (m) of the field's drive direction (:meth:`GuidanceField.direction`), the navigator's
    lookahead: float = 1.0

    def direction(self, x: float, y: float) -> tuple[float, float] | None:
        """The field's drive direction at (x, y), with the navigator's look-ahead (the same call, cached,
        that gave the drive BAs their direction this tick)."""
        return self.field.direction(x, y, self.lookahead)

    def sample(self, xy: np.ndarray) -> np.ndarray:
        return self.field.sample(xy)

    def gradient(self, x: float, y: float) -> np.ndarray:
        return self.field.gradient(x, y)
