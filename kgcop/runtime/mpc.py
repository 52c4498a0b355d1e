"""CasADi MPC that solves the COP of Eq. 1 over a short horizon (paper §4.2.2, §4.2.5).

Model (map frame, metres, radians, seconds): state q = (x, y, θ); input u per step, held for ``dt``:

* ``"unicycle"`` (default, the paper's input): u = (v, ω), v along the heading h = (cos θ, sin θ);
* ``"holonomic"``: u = (v_x, v_y, ω) in the robot frame (the paper's omniwheel platform); the
  translational speed limit bounds |(v_x, v_y)|.

Discretisation: multiple shooting with the midpoint rule ``p+ = p + dt R(θ + ω dt/2) v_body``,
``θ+ = θ + ω dt`` (exact for straight lines). Defaults: N = 15 steps of dt = 0.1 s (1.5 s horizon).

**Function registry.** Each COP ``function_id`` is turned into CasADi expressions by a
:class:`TermBuilder` registered with ``@register("FunctionId")`` (a second registration of one id is
refused). A builder declares the number of *slots* it needs (part of the problem structure), adds cost
terms / inequalities ``g >= 0`` written over symbolic parameters at build time, tightens the active input
bounds, and fills its parameters from the terms each tick. A control engineer adds a function_id by
writing one builder; nothing else changes.

**Built once, re-solved.** The NLP is built once per structure — model, horizon, solver and the sorted
(function_id, slots) pairs — and cached; each tick only the parameter vector, the input bounds and the warm
start (previous solution shifted by one step, plus multipliers) change.

**Solver** is a setting: IPOPT (default, exact Hessian) or ``sqpmethod`` with a QP solver (``qrqp``
default, ``osqp``). For sqpmethod the costs are written as least squares and the Lagrangian Hessian is
Gauss-Newton (plus the curvature of constraints declared concave), clipped to positive semi-definite, so
every QP is convex. FATROP is not offered: its structure detection requires a stage-separable cost, which
the input-rate regularisation (coupling u_k and u_{k-1}) is not. The return status is checked
explicitly: success with a constraint residual within ``constraint_tol``; IPOPT's "acceptable" / "feasible
point" and sqpmethod's "search direction too small" only with that residual; anything else is rejected.

:meth:`MPC.solve_rebuilding` is the straightforward baseline (a fresh ``casadi.Opti`` and ``solve()`` per
tick, same formulation) used by ``benchmarks/bench_mpc.py``.
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
import shapely
from shapely.geometry import Polygon

from kgcop.errors import InvalidInput
from kgcop.runtime.cop import COP
from kgcop.runtime.spec import Term

MODELS = ("unicycle", "holonomic")
SOLVERS = ("ipopt", "sqpmethod")

#: Solver return statuses meaning "converged".
_OK_STATUS = {"Solve_Succeeded"}
#: Statuses accepted only when the constraint residual is within tolerance: IPOPT's "acceptable" and
#: "feasible point" results, and sqpmethod stopping because its step became negligible (no KKT proof).
_ACCEPTABLE_STATUS = {"Solved_To_Acceptable_Level", "Feasible_Point_Found", "Search_Direction_Becomes_Too_Small"}


# --------------------------------------------------------------------------------------------------------
# Settings and plain values
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobotLimits:
    """Physical limits of the platform (the COP's speed limits can only tighten them)."""

    #: largest translational speed |v| the platform can do (m/s)
    v_max: float = 1.0
    #: largest rotational speed |ω| (rad/s)
    omega_max: float = 1.5
    #: largest translational deceleration (m/s²), used by the safe stop
    a_max: float = 1.5
    #: largest rotational deceleration (rad/s²), used by the safe stop
    alpha_max: float = 3.0


@dataclass(frozen=True)
class ActiveLimits:
    """Input bounds of one tick: platform limits tightened by the COP's constraints."""

    #: bound on the translational speed |v| (m/s); 0 with a Standstill constraint
    v: float
    #: bound on the rotational speed |ω| (rad/s); 0 with a Standstill constraint
    omega: float
    #: a Standstill constraint is active
    standstill: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Plain dict."""
        return {"v": self.v, "omega": self.omega, "standstill": self.standstill}


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the MPC. Units: m, s, rad."""

    #: number of horizon steps N
    horizon: int = 15
    #: step length dt (s); also the control period
    dt: float = 0.1
    #: "unicycle" (inputs v, ω) or "holonomic" (inputs v_x, v_y in the robot frame, ω)
    model: str = "unicycle"
    #: radius of the robot's circular footprint (m)
    radius: float = 0.3
    #: width (m) of the monitors' ``ProximityRegion`` round the footprint (the avoid monitor's region in
    #: control.ttl: an avoid area is relevant within this distance of the robot; kgcop's choice, the paper
    #: gives no value)
    monitor_proximity: float = 1.0
    #: NLP solver: "ipopt" or "sqpmethod"
    solver: str = "ipopt"
    #: QP solver used by sqpmethod: "qrqp" or "osqp"
    qpsol: str = "qrqp"
    #: iteration limit of IPOPT
    max_iter: int = 100
    #: iteration limit of the QP solver inside sqpmethod (qrqp)
    qp_max_iter: int = 50
    #: Hessian used by sqpmethod: "gauss-newton" (least-squares terms, convex QPs) or "exact"
    sqp_hessian: str = "gauss-newton"
    #: iteration limit of sqpmethod (it has no wall-time limit, so this bounds its solve time)
    sqp_max_iter: int = 80
    #: optimality tolerance of the NLP solver
    tol: float = 1e-5
    #: stationarity tolerance of sqpmethod (its convergence is linear near flat directions, so looser
    #: than IPOPT's ``tol``)
    sqp_tol_du: float = 1e-3
    #: largest constraint residual accepted (m, rad, m/s); also required of "acceptable" statuses
    constraint_tol: float = 1e-4
    #: wall-time limit of one IPOPT solve (s); sqpmethod is bounded by ``max_iter`` only
    max_wall_time: float = 0.05
    #: backward driving allowed down to -fraction * v limit (unicycle: v; holonomic: the forward body
    #: speed v_x, sideways stays free); 0 = never backward: the laser (270° field of view) does not see
    #: behind the robot, and a holonomic robot that backed away from a person ran into a box it had not
    #: seen for a while (campaign seed 5260718018100490608)
    reverse_speed_fraction: float = 0.0
    #: NoEnterArea: half-plane slots per horizon step, filled with the nearest no-enter edges
    no_enter_slots: int = 6
    #: AvoidArea: at most this many avoid areas (nearest to the robot) enter the problem
    max_avoid_areas: int = 8
    #: AvoidArea: the footprint is penalised when closer than this margin (m) to an avoid area
    avoid_margin: float = 0.3
    #: AvoidArea: smoothing length of the hinge max(0, z) ≈ (z + sqrt(z² + ε²)) / 2 (m)
    avoid_smoothing: float = 0.05
    #: weight of AlignDirection, per step, on 1 - cos(heading error)
    w_align: float = 2.0
    #: weight of MaximizeTranslationalSpeed, per step, on -v / v_max
    w_speed: float = 1.0
    #: MaximizeTranslationalSpeed: per-step discount γ of the speed reward; γ < 1 prefers speed now over
    #: speed later (γ = 1 rewards only the distance covered, and the robot creeps toward obstacles)
    speed_discount: float = 0.95
    #: weight of AvoidArea, per step, on the squared hinge (m²) of the linearised signed distance
    w_avoid: float = 40.0
    #: weight of CostToGo, on the guidance field's cost-to-go (s) at the end of the horizon
    w_cost_to_go: float = 10.0
    #: CostToGo: nodes per side and spacing (m) of the field patch around the robot. The patch must span
    #: more than the robot can drive in one horizon on each side ((nodes - 3) / 2 x spacing >= v_max x
    #: horizon x dt); None sizes it so for the robot of each solve (:meth:`patch_nodes`: 36 nodes at 1 m/s
    #: and the default horizon). A fixed number fixes it (a faster robot's far positions are then clamped
    #: to the patch's edge)
    cost_to_go_nodes: int | None = None
    cost_to_go_spacing: float = 0.1
    #: CostToGo: intermediate steps whose cost-to-go counts too, at this weight relative to the end's
    #: (a running cost every 3rd step): with the end alone, arriving at the last step is as good as
    #: arriving now, and wherever the way on leads through an avoid area (a goal an avoid area overlaps;
    #: SB8's band round the lane across the way into the next lane at a junction) the plan moves but
    #: its first input stays 0, from tick to tick. Measured on 12 campaign junctions where the robot
    #: stood so with (8,) at 0.5: all 12 reach their goals with (3, 6, 9, 12) at 0.6
    cost_to_go_stages: tuple[int, ...] = (3, 6, 9, 12)
    cost_to_go_stage_weight: float = 0.6
    #: weight of the translational input rate, per step, on (Δv / v_max)²
    w_rate_v: float = 3.0
    #: weight of the rotational input rate, per step, on (Δω / ω_max)²
    w_rate_omega: float = 0.2
    #: weight of the rotational effort, per step, on (ω / ω_max)²
    w_omega: float = 0.02
    #: weight of the translational effort, per step, on (v / v_max)²: without a MaximizeTranslationalSpeed
    #: objective (no relevant drive area) the robot slows down to a stop instead of coasting
    w_v: float = 0.05
    #: smallest slot count per function_id, so that one problem structure serves most COPs: a COP
    #: that needs no more slots reuses the same built problem (inactive slots are filled as inactive),
    #: and no rebuild (10-30 ms) happens in the middle of a run. Empty tuple: build exactly what each
    #: COP needs. Applied by :meth:`MPC.structure_slots`.
    structure_floor: tuple[tuple[str, int], ...] = (
        ("MaximizeTranslationalSpeed", 1), ("AlignDirection", 1), ("MaxAngleDiff", 1),
        ("NoEnterArea", 6), ("AvoidArea", 8), ("CostToGo", 1))
    #: number of problem structures kept in the cache
    cache_size: int = 16
    #: while the robot stands, the second start (see :meth:`MPC.solve`) is tried again this many ticks
    #: after one that did not win, and each further loss in a row doubles the wait up to
    #: ``escape_max_wait`` ticks: a robot that waits (for a person to leave) does not solve twice per
    #: tick, and one that is stuck still gets a new try every 2 s (at dt = 0.1 s). The wait starts
    #: again from ``escape_every`` when the robot moves or the problem's structure changes.
    escape_every: int = 5
    escape_max_wait: int = 20

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {self.model!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.horizon < 1 or not self.dt > 0 or not self.radius >= 0:
            raise ValueError("horizon >= 1, dt > 0 and radius >= 0 are required")
        if self.cost_to_go_nodes is not None and self.cost_to_go_nodes < 5:
            raise ValueError(f"cost_to_go_nodes must be None or >= 5, got {self.cost_to_go_nodes!r}")
        if not self.cost_to_go_spacing > 0:
            raise ValueError(f"cost_to_go_spacing must be > 0, got {self.cost_to_go_spacing!r}")

    def patch_nodes(self, v_max: float) -> int:
        """Nodes per side of the cost-to-go patch: ``cost_to_go_nodes`` if set, else enough for a robot of
        ``v_max`` (m/s) to stay on it for the whole horizon (the B-spline is clamped 1 node inside the
        edge), with a spare node each side, and even: 2 ceil(v_max N dt / spacing) + 6. An even count puts
        the robot between nodes, as the 46 nodes of before did, so that the nodes sample the field where
        they did (an odd count shifts them by half a spacing: the smoothed field differs by that much)."""
        if self.cost_to_go_nodes is not None:
            return self.cost_to_go_nodes
        reach = max(float(v_max), 0.0) * self.horizon * self.dt
        return 2 * math.ceil(reach / self.cost_to_go_spacing - 1e-9) + 6

    @property
    def nu(self) -> int:
        """Number of inputs per step (2 unicycle, 3 holonomic)."""
        return 2 if self.model == "unicycle" else 3


@dataclass
class MPCResult:
    """Outcome of one MPC solve. ``command`` is u_0: (v, ω) or (v_x, v_y, ω)."""

    command: np.ndarray
    #: inputs over the horizon, shape (N, nu)
    U: np.ndarray
    #: predicted states q_0..q_N, shape (N+1, 3)
    X: np.ndarray
    #: solver return status string
    status: str
    #: the solution may be applied (status checked, residual within tolerance, finite)
    accepted: bool
    #: why it was not accepted ("" when accepted)
    reason: str
    iterations: int
    #: largest constraint / bound violation of the returned point
    residual: float
    #: objective value
    cost: float
    #: solver call time (s)
    solve_time: float
    #: time spent building the problem in this call (s); 0 when the structure was cached
    build_time: float
    #: structure key: model, solver and the sorted (function_id, slots)
    structure: tuple[Any, ...]
    limits: ActiveLimits
    #: parameter filling and warm-start preparation time (s)
    prepare_time: float = 0.0


class UnsupportedFunction(InvalidInput):
    """A COP term whose function_id has no registered MPC builder."""


# --------------------------------------------------------------------------------------------------------
# Build and tick contexts
# --------------------------------------------------------------------------------------------------------
class BuildContext:
    """Symbolic problem under construction, handed to :meth:`TermBuilder.build`.

    ``X`` (3 x N+1) holds q_0 (a parameter: the measured state) then the state variables q_1..q_N;
    ``U`` (nu x N) the inputs u_0..u_{N-1}. Builders add costs with :meth:`add_cost`, inequalities
    ``expr >= 0`` (element-wise) with :meth:`add_inequality`, and declare numeric parameters with
    :meth:`parameter`. Works on CasADi SX (``nlpsol``, the default) or on an ``Opti`` (the baseline).
    """

    def __init__(self, settings: MPCSettings, opti: ca.Opti | None = None):
        self.settings = settings
        self.N = settings.horizon
        self.dt = settings.dt
        self.model = settings.model
        self.nu = settings.nu
        self.radius = settings.radius
        self.opti = opti
        self.params: list[tuple[str, int, int, Any]] = []
        if opti is None:
            self.Xv = ca.SX.sym("X", 3, self.N)
            self.U = ca.SX.sym("U", self.nu, self.N)
        else:
            self.Xv = opti.variable(3, self.N)
            self.U = opti.variable(self.nu, self.N)
        self.x0 = self.parameter("x0", 3)
        self.u_prev = self.parameter("u_prev", self.nu)
        self.v_limit = self.parameter("v_limit", 1)
        self.v_ref = self.parameter("v_ref", 1)
        self.omega_ref = self.parameter("omega_ref", 1)
        self.X = ca.horzcat(self.x0, self.Xv)
        self.cost: Any = 0
        #: the part of the cost not written as least squares
        self.other_cost: Any = 0
        #: least-squares cost terms (residual vector, weight): cost += weight * |residual|²
        self.least_squares: list[tuple[Any, Any]] = []
        self.inequalities: list[Any] = []
        #: (offset, length) of concave inequality blocks within the stacked inequalities
        self.concave_rows: list[tuple[int, int]] = []

    # -- declarations
    def parameter(self, name: str, rows: int, cols: int = 1) -> Any:
        """Declare a numeric parameter of shape (rows, cols), filled each tick under ``name``."""
        if any(p[0] == name for p in self.params):
            raise ValueError(f"parameter {name!r} declared twice")
        sym = ca.SX.sym(name, rows, cols) if self.opti is None else self.opti.parameter(rows, cols)
        self.params.append((name, rows, cols, sym))
        return sym

    def add_cost(self, expr: Any) -> None:
        """Add a general scalar cost term (minimised)."""
        self.cost = self.cost + expr
        self.other_cost = self.other_cost + expr

    def add_least_squares(self, residual: Any, weight: Any = 1.0) -> None:
        """Add the cost ``weight * |residual|²`` (weight >= 0, may depend on parameters). Written this
        way, a term gets a positive semi-definite Gauss-Newton Hessian for the SQP solver."""
        r = ca.vec(residual)
        self.cost = self.cost + weight * ca.sumsqr(r)
        self.least_squares.append((r, weight))

    def add_inequality(self, expr: Any, concave: bool = False) -> None:
        """Require ``expr >= 0`` element-wise (hard constraint). ``concave=True`` declares ``expr`` concave
        (a convex feasible set, e.g. a norm bound): its curvature then enters the SQP's Gauss-Newton
        Hessian, which otherwise ignores constraint curvature."""
        e = ca.vec(expr)
        if concave:
            self.concave_rows.append((sum(v.shape[0] for v in self.inequalities), e.shape[0]))
        self.inequalities.append(e)

    # -- views
    @property
    def positions(self) -> Any:
        """Predicted positions p_1..p_N, 2 x N (m)."""
        return self.X[0:2, 1:]

    @property
    def headings(self) -> Any:
        """Predicted headings θ_1..θ_N, 1 x N (rad)."""
        return self.X[2, 1:]

    @property
    def forward_speed(self) -> Any:
        """Translational input along the heading, v (unicycle) or v_x (holonomic), 1 x N (m/s)."""
        return self.U[0, :]

    @property
    def omega(self) -> Any:
        """Rotational input ω, 1 x N (rad/s)."""
        return self.U[self.nu - 1, :]


@dataclass
class TickContext:
    """Numeric data of one tick, handed to :meth:`TermBuilder.fill`."""

    settings: MPCSettings
    #: measured state q_0 = (x, y, θ)
    x0: np.ndarray
    #: predicted states q_0..q_N from the shifted previous solution, shape (N+1, 3)
    X_pred: np.ndarray
    limits: ActiveLimits
    robot: RobotLimits
    #: per-tick cache shared by builders (e.g. edge arrays)
    scratch: dict[str, Any] = field(default_factory=dict)
    #: the guidance of this tick for CostToGo (an object with ``sample(xy)`` and ``gradient(x, y)``, and
    #: optionally ``keep_n`` / ``keep_c``: :class:`kgcop.guidance.Guidance`), or None
    guidance: Any = None


class TermBuilder:
    """Turns the COP terms of one function_id into CasADi expressions. Subclass and decorate with
    ``@register("FunctionId")``; override what the function needs.

    The methods receive all terms of the builder's function_id in the COP (one tick).
    """

    #: set by :func:`register`
    function_id: str = ""

    def slots(self, terms: Sequence[Term], settings: MPCSettings) -> int:
        """Structural size the terms need (part of the cache key); 0 = nothing to build."""
        return 0

    def tighten(self, terms: Sequence[Term], limits: ActiveLimits) -> ActiveLimits:
        """Tighten the input bounds (speed limits, standstill). Default: unchanged."""
        return limits

    def build(self, ctx: BuildContext, slots: int) -> None:
        """Add costs / inequalities over parameters declared on ``ctx`` (called once per structure)."""

    def fill(self, tick: TickContext, terms: Sequence[Term], slots: int) -> dict[str, np.ndarray]:
        """Numeric values of the parameters declared in :meth:`build`, by name, each of its declared
        shape. Unused slots must be filled so that they are inactive."""
        return {}


_REGISTRY: dict[str, TermBuilder] = {}


def register(function_id: str) -> Callable[[type[TermBuilder]], type[TermBuilder]]:
    """Class decorator registering a :class:`TermBuilder` for ``function_id``; duplicates are refused."""
    def deco(cls: type[TermBuilder]) -> type[TermBuilder]:
        if function_id in _REGISTRY:
            raise ValueError(f"an MPC builder for function_id {function_id!r} is already registered "
                             f"({type(_REGISTRY[function_id]).__name__})")
        inst = cls()
        inst.function_id = function_id
        _REGISTRY[function_id] = inst
        return cls
    return deco


def unregister(function_id: str) -> None:
    """Remove a registered builder (for tests and plug-in reloads)."""
    _REGISTRY.pop(function_id, None)


def registered_function_ids() -> tuple[str, ...]:
    """The function_ids the MPC can build, sorted."""
    return tuple(sorted(_REGISTRY))


def builder(function_id: str) -> TermBuilder:
    """The registered builder of ``function_id`` (raises :class:`UnsupportedFunction`)."""
    try:
        return _REGISTRY[function_id]
    except KeyError:
        raise UnsupportedFunction(f"the MPC has no builder for function_id {function_id!r}",
                                  fix=f"register one with @kgcop.runtime.mpc.register({function_id!r}); "
                                      f"known: {', '.join(registered_function_ids())}") from None


def _bucket(n: int, cap: int | None = None) -> int:
    """Slot count for n terms rounded up to a power of two (fewer distinct structures)."""
    if n <= 0:
        return 0
    b = 1 << (n - 1).bit_length()
    return min(b, cap) if cap else b


# --------------------------------------------------------------------------------------------------------
# Geometry helpers (numpy, vectorised)
# --------------------------------------------------------------------------------------------------------
class PolygonEdges:
    """The boundary edges of polygons as numpy arrays (rings oriented counter-clockwise)."""

    def __init__(self, polygons: Sequence[Polygon]):
        a_list, b_list, owner = [], [], []
        for i, poly in enumerate(polygons):
            ring = np.asarray(poly.exterior.coords, dtype=float)
            if not poly.exterior.is_ccw:
                ring = ring[::-1]
            a_list.append(ring[:-1])
            b_list.append(ring[1:])
            owner.append(np.full(len(ring) - 1, i))
        self.n_polygons = len(polygons)
        self.A = np.concatenate(a_list) if a_list else np.zeros((0, 2))
        self.B = np.concatenate(b_list) if b_list else np.zeros((0, 2))
        self.owner = np.concatenate(owner) if owner else np.zeros(0, dtype=int)
        self.starts = np.r_[0, np.cumsum([len(a) for a in a_list])[:-1]].astype(int) if a_list else \
            np.zeros(0, dtype=int)
        self.D = self.B - self.A
        length = np.hypot(self.D[:, 0], self.D[:, 1])
        self.L2 = np.maximum(length ** 2, 1e-18)
        safe = np.maximum(length, 1e-12)
        #: outward unit normals (right of the edge direction for a CCW ring)
        self.normal = np.stack([self.D[:, 1] / safe, -self.D[:, 0] / safe], axis=1)
        #: area centroids of the polygons, (n_polygons, 2)
        self.centroids = np.array([[p.centroid.x, p.centroid.y] for p in polygons], dtype=float).reshape(-1, 2)

    @property
    def n_edges(self) -> int:
        return len(self.A)

    def nearest(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For points P (K, 2): distances (K, E) to every edge and the nearest points Q (K, E, 2)."""
        rel = P[:, None, :] - self.A[None, :, :]
        t = np.clip((rel[..., 0] * self.D[:, 0] + rel[..., 1] * self.D[:, 1]) / self.L2, 0.0, 1.0)
        Q = self.A[None, :, :] + t[..., None] * self.D[None, :, :]
        diff = P[:, None, :] - Q
        return np.hypot(diff[..., 0], diff[..., 1]), Q

    def inside(self, P: np.ndarray) -> np.ndarray:
        """(K, n_polygons) bool: point inside polygon (crossing number; boundary points arbitrary)."""
        px, py = P[:, 0:1], P[:, 1:2]
        ay, by = self.A[:, 1], self.B[:, 1]
        ax, bx = self.A[:, 0], self.B[:, 0]
        straddle = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xcross = ax + (py - ay) * (bx - ax) / (by - ay)
        crossing = straddle & (px < xcross)
        counts = np.add.reduceat(crossing.astype(np.int32), self.starts, axis=1)
        return (counts % 2) == 1


_EDGE_CACHE: OrderedDict[tuple[int, ...], tuple[list[Polygon], PolygonEdges]] = OrderedDict()


def polygon_edges(polygons: Sequence[Polygon]) -> PolygonEdges:
    """Edge arrays of ``polygons``, cached by polygon identity (BA polygons are built once)."""
    key = tuple(id(p) for p in polygons)
    hit = _EDGE_CACHE.get(key)
    if hit is not None:
        _EDGE_CACHE.move_to_end(key)
        return hit[1]
    pe = PolygonEdges(polygons)
    _EDGE_CACHE[key] = (list(polygons), pe)  # keep the polygons alive so that ids stay unique
    if len(_EDGE_CACHE) > 64:
        _EDGE_CACHE.popitem(last=False)
    return pe


#: depth (m) of avoid-area polygons, by polygon identity (the polygon kept alive so that ids stay unique)
_DEPTH_CACHE: OrderedDict[int, tuple[Polygon, float]] = OrderedDict()


def area_depth(poly: Polygon) -> float:
    """An upper bound (m) on how deep a point can lie inside ``poly``'s exterior ring — the radius of its
    largest inscribed circle, found to a tolerance that grows with the area's size (5 % of the square root
    of its area, at least 2 cm) plus that tolerance — so that the signed distance to the ring is never
    below -depth. Cached by polygon identity: static areas are computed once; a person's moving zone, a
    new polygon each tick, costs one estimate (~0.1-0.5 ms) per tick."""
    hit = _DEPTH_CACHE.get(id(poly))
    if hit is not None and hit[0] is poly:
        _DEPTH_CACHE.move_to_end(id(poly))
        return hit[1]
    ring = Polygon(poly.exterior)
    if ring.is_valid and ring.area > 0:
        tol = max(0.02, 0.05 * math.sqrt(ring.area))
        depth = float(shapely.maximum_inscribed_circle(ring, tol).length) + tol
    else:   # a degenerate ring: bounded by half its extent
        minx, miny, maxx, maxy = ring.bounds
        depth = 0.5 * max(maxx - minx, maxy - miny)
    _DEPTH_CACHE[id(poly)] = (poly, depth)
    if len(_DEPTH_CACHE) > 256:
        _DEPTH_CACHE.popitem(last=False)
    return depth


def _areas(terms: Sequence[Term]) -> list[Polygon]:
    out = []
    for t in terms:
        if t.area is None:
            raise InvalidInput(f"{t.function_id} term from {t.source_ba} has no area", node=t.source_ba)
        out.append(t.area)
    return out


# --------------------------------------------------------------------------------------------------------
# Builders of the paper's function_ids
# --------------------------------------------------------------------------------------------------------
@register("SpeedLimitTrans")
class SpeedLimitTransBuilder(TermBuilder):
    """Hard bound |v| <= limit ("translational speed limit", m/s); for a holonomic robot |(v_x, v_y)|."""

    def tighten(self, terms: Sequence[Term], limits: ActiveLimits) -> ActiveLimits:
        lim = min(float(t.parameter("translational speed limit", math.inf)) for t in terms)
        return replace(limits, v=max(0.0, min(limits.v, lim)))


@register("SpeedLimitRot")
class SpeedLimitRotBuilder(TermBuilder):
    """Hard bound |ω| <= limit ("rotational speed limit", rad/s)."""

    def tighten(self, terms: Sequence[Term], limits: ActiveLimits) -> ActiveLimits:
        lim = min(float(t.parameter("rotational speed limit", math.inf)) for t in terms)
        return replace(limits, omega=max(0.0, min(limits.omega, lim)))


@register("Standstill")
class StandstillBuilder(TermBuilder):
    """Hard v = 0 and ω = 0 over the whole horizon (a relevant stop area)."""

    def tighten(self, terms: Sequence[Term], limits: ActiveLimits) -> ActiveLimits:
        return ActiveLimits(v=0.0, omega=0.0, standstill=True)


@register("MaximizeTranslationalSpeed")
class MaximizeSpeedBuilder(TermBuilder):
    """Objective: maximise the velocity along the heading, -w_speed Σ_k γ^k v_k / v_max (γ =
    ``speed_discount``). The term has no parameters, so several instances are one and the same
    objective (counted once)."""

    def slots(self, terms: Sequence[Term], settings: MPCSettings) -> int:
        return 1 if terms else 0

    def build(self, ctx: BuildContext, slots: int) -> None:
        w = ctx.parameter("MaximizeTranslationalSpeed.w", 1)
        gamma = ctx.settings.speed_discount ** np.arange(ctx.N)
        ctx.add_cost(-ctx.settings.w_speed * w * ca.dot(ca.DM(gamma), ca.vec(ctx.forward_speed)) / ctx.v_ref)

    def fill(self, tick: TickContext, terms: Sequence[Term], slots: int) -> dict[str, np.ndarray]:
        return {"MaximizeTranslationalSpeed.w": np.array([1.0 if terms else 0.0])}


@register("AlignDirection")
class AlignDirectionBuilder(TermBuilder):
    """Objective: heading h along the direction vector d, w_align Σ_k (1 - h_k·d) per term (ties of the
    same intention are summed). Written as least squares: 1 - cos e = 2 sin²(e / 2), e = θ - atan2(d)."""

    def slots(self, terms: Sequence[Term], settings: MPCSettings) -> int:
        return _bucket(len(terms))

    def build(self, ctx: BuildContext, slots: int) -> None:
        TH = ctx.parameter("AlignDirection.theta_d", 1, slots)
        W = ctx.parameter("AlignDirection.w", 1, slots)
        for j in range(slots):
            ctx.add_least_squares(ca.sin(0.5 * (ctx.headings - TH[0, j])), 2 * ctx.settings.w_align * W[0, j])

    def fill(self, tick: TickContext, terms: Sequence[Term], slots: int) -> dict[str, np.ndarray]:
        TH = np.zeros((1, slots))
        W = np.zeros((1, slots))
        for j, t in enumerate(terms[:slots]):
            d = t.parameter("direction vector")
            # the branch of atan2(d) nearest to the current heading keeps sin(e/2) away from its wrap
            TH[0, j] = tick.x0[2] - _wrap(tick.x0[2] - math.atan2(d[1], d[0]))
            W[0, j] = 1.0
        return {"AlignDirection.theta_d": TH, "AlignDirection.w": W}


@register("MaxAngleDiff")
class MaxAngleDiffBuilder(TermBuilder):
    """Hard constraint: angle between heading h and direction vector d at most ``angle_diff`` (rad).

    Relaxed so that it is feasible from the current heading: at step k the bound is
    max(angle_diff, |e_0| - 0.95 ω_lim k dt), with e_0 the current heading error and ω_lim the active
    rotational limit — it shrinks no faster than the robot can turn. Written as h_k·d >= cos(bound_k).
    """

    def slots(self, terms: Sequence[Term], settings: MPCSettings) -> int:
        return _bucket(len(terms))

    def build(self, ctx: BuildContext, slots: int) -> None:
        D = ctx.parameter("MaxAngleDiff.d", 2, slots)
        C = ctx.parameter("MaxAngleDiff.cos_bound", slots, ctx.N)
        th = ctx.headings
        c, s = ca.cos(th), ca.sin(th)
        for j in range(slots):
            ctx.add_inequality(c * D[0, j] + s * D[1, j] - C[j, :])

    def fill(self, tick: TickContext, terms: Sequence[Term], slots: int) -> dict[str, np.ndarray]:
        N, dt = tick.settings.horizon, tick.settings.dt
        D = np.zeros((2, slots))
        D[0, :] = 1.0
        C = np.full((slots, N), -2.0)
        k = np.arange(1, N + 1)
        for j, t in enumerate(terms[:slots]):
            d = np.asarray(t.parameter("direction vector"), dtype=float)
            a = float(t.parameter("angle_diff"))
            e0 = abs(_wrap(tick.x0[2] - math.atan2(d[1], d[0])))
            bound = np.clip(np.maximum(a, e0 - 0.95 * tick.limits.omega * dt * k), 0.0, math.pi)
            C[j] = np.where(bound >= math.pi - 1e-9, -2.0, np.cos(bound))
            D[:, j] = d
        return {"MaxAngleDiff.d": D, "MaxAngleDiff.cos_bound": C}


@register("NoEnterArea")
class NoEnterAreaBuilder(TermBuilder):
    """Hard constraint: the circular footprint stays out of every no-enter polygon (non-convex too).

    Per horizon step k and slot m (``no_enter_slots`` per step, filled first with the nearest edge of each
    of the nearest no-enter polygons, then with the next-nearest edges, all measured from the predicted
    position p̂_k of the shifted previous solution): a separating half-plane n·p_k >= n·q + b,
    q the point of the edge nearest to p̂_k, n the unit normal from q toward p̂_k (the edge's outward
    normal when p̂_k lies inside or on the polygon). By the projection property the whole edge lies in
    n·(p - q) <= 0, so each half-plane conservatively excludes its edge, whatever the polygon's shape.
    b = min(radius, current clearance to the edge): the robot is never required to be instantly farther
    than it is now, so standing still is always feasible and a robot close to an area can move away; a
    normal that does not fit the current position is rotated toward it just enough (see
    :func:`_nearest_halfplanes`). Unused slots are inactive (n = 0).
    """

    def slots(self, terms: Sequence[Term], settings: MPCSettings) -> int:
        return settings.no_enter_slots if terms else 0

    def build(self, ctx: BuildContext, slots: int) -> None:
        Nrm = ctx.parameter("NoEnterArea.n", 2, ctx.N * slots)
        Off = ctx.parameter("NoEnterArea.c", 1, ctx.N * slots)
        P = ca.kron(ctx.positions, ca.DM.ones(1, slots))
        ctx.add_inequality(ca.sum1(Nrm * P) - Off)

    def fill(self, tick: TickContext, terms: Sequence[Term], slots: int) -> dict[str, np.ndarray]:
        N, r = tick.settings.horizon, tick.settings.radius
        if not terms:  # inactive slots: 0·p >= -1 always holds
            return {"NoEnterArea.n": np.zeros((2, N * slots)), "NoEnterArea.c": np.full((1, N * slots), -1.0)}
        pe = polygon_edges(_areas(terms))
        P = tick.X_pred[1:, :2]
        n, c = _nearest_halfplanes(pe, P, tick.x0[:2], r, slots)      # (N, m, 2), (N, m)
        m = n.shape[1]
        Nrm = np.zeros((2, N, slots))
        Off = np.full((N, slots), -1.0)
        Nrm[:, :, :m] = n.transpose(2, 0, 1)
        Off[:, :m] = c
        tick.scratch["NoEnterArea.edges"] = pe
        return {"NoEnterArea.n": Nrm.reshape(2, N * slots), "NoEnterArea.c": Off.reshape(1, N * slots)}


@register("AvoidArea")
class AvoidAreaBuilder(TermBuilder):
    """Objective: discourage entering or lingering in avoid areas. Per step and area, a squared hinge
    w_avoid · max(0, radius + avoid_margin - s_k)² on the signed distance s (m, negative inside)
    linearised at the predicted position p̂_k: s_k ≈ s(p̂_k) + g·(p_k - p̂_k), g its gradient, and
    bounded below by -depth, the area's largest inscribed radius (no point of the area is deeper;
    :func:`area_depth`).

    The bound matters for thin areas (SB8's 0.5 m band along a lane's border, a margin round a pillar):
    linearised at a point just inside the band, the distance falls without end across it, so crossing the
    band looked ever more expensive than it is. The true distance bottoms out at -depth half way across
    and then rises; the bound keeps that, and a crossing costs what its depth costs. (On the 32 campaign
    runs that stood at avoid areas it changed 2 outcomes alone; the turn term of CostToGo and the keep area
    near a leg's portal removed most of those standstills.)"""

    def slots(self, terms: Sequence[Term], settings: MPCSettings) -> int:
        return _bucket(len(terms), settings.max_avoid_areas)

    def build(self, ctx: BuildContext, slots: int) -> None:
        G = ctx.parameter("AvoidArea.g", 2, ctx.N * slots)
        H = ctx.parameter("AvoidArea.h", 1, ctx.N * slots)
        D = ctx.parameter("AvoidArea.depth", 1, ctx.N * slots)
        P = ca.kron(ctx.positions, ca.DM.ones(1, slots))
        eps = ctx.settings.avoid_smoothing
        s_lin = ca.sum1(G * P) + H
        d = s_lin + D                                   # s >= -depth, as a smooth max (C-infinity)
        s = 0.5 * (s_lin - D + ca.sqrt(d ** 2 + eps ** 2))
        z = ctx.radius + ctx.settings.avoid_margin - s
        hinge = 0.5 * (z + ca.sqrt(z ** 2 + eps ** 2))  # smooth max(0, z): C-infinity, for SQP
        ctx.add_least_squares(hinge, ctx.settings.w_avoid)

    def fill(self, tick: TickContext, terms: Sequence[Term], slots: int) -> dict[str, np.ndarray]:
        N = tick.settings.horizon
        G = np.zeros((2, N, slots))
        H = np.full((N, slots), 1e3)
        D = np.zeros((N, slots))
        if not terms:  # inactive slots: far outside, the hinge is ~0
            return {"AvoidArea.g": G.reshape(2, N * slots), "AvoidArea.h": H.reshape(1, N * slots),
                    "AvoidArea.depth": D.reshape(1, N * slots)}
        areas = _areas(terms)
        if len(areas) > slots:  # keep the areas nearest to the robot
            pe_all = polygon_edges(areas)
            d, _ = pe_all.nearest(tick.x0[None, :2])
            per_poly = np.minimum.reduceat(d[0], pe_all.starts)
            inside = pe_all.inside(tick.x0[None, :2])[0]
            per_poly[inside] = -1.0
            areas = [areas[i] for i in np.argsort(per_poly, kind="stable")[:slots]]
        pe = polygon_edges(areas)
        P = tick.X_pred[1:, :2]
        dist, Q = pe.nearest(P)
        inside = pe.inside(P)
        for j in range(pe.n_polygons):
            lo = pe.starts[j]
            hi = pe.starts[j + 1] if j + 1 < pe.n_polygons else pe.n_edges
            e = lo + np.argmin(dist[:, lo:hi], axis=1)
            dk = dist[np.arange(N), e]
            qk = Q[np.arange(N), e]
            ins = inside[:, j]
            with np.errstate(invalid="ignore", divide="ignore"):
                g = (P - qk) / dk[:, None]
            g = np.where(ins[:, None], -g, g)
            bad = dk < 1e-9
            g[bad] = pe.normal[e[bad]]
            s0 = np.where(ins, -dk, dk)
            G[:, :, j] = g.T
            H[:, j] = s0 - np.einsum("ki,ki->k", g, P)
        D[:, :pe.n_polygons] = np.array([area_depth(a) for a in areas])[None, :]
        return {"AvoidArea.g": G.reshape(2, N * slots), "AvoidArea.h": H.reshape(1, N * slots),
                "AvoidArea.depth": D.reshape(1, N * slots)}


def _stage_nodes(n: int, k: int, N: int) -> int:
    """Nodes per side of the window of the cost-to-go patch that step k of N can reach (the patch's n
    nodes cover the whole horizon; step k reaches k/N of that, plus one node), same parity as n, at
    least 5. Each step's B-spline is written over its window only: at (3, 6, 9, 12, 15) of 15 with 46
    nodes 14, 24, 32, 40, 46 nodes a side, 5,512 products instead of 10,580 (with the 36 nodes of a 1 m/s
    robot, :meth:`MPCSettings.patch_nodes`: 12, 20, 26, 32, 36 and 3,540); the value is the same
    wherever the step can be (42 campaign runs and the four paper scenarios: the same trajectories,
    bit for bit, as over the whole patch)."""
    m = 3 + math.ceil((n - 3) * k / N) + 2
    m = min(n, max(5, m))
    if (n - m) % 2:
        m += 1
    return min(m, n)


def _bspline2(t: Any) -> Any:
    """The uniform quadratic B-spline basis function (support |t| < 1.5, C1), for CasADi symbols."""
    a = ca.fabs(t)
    return ca.if_else(a < 0.5, 0.75 - a * a, ca.if_else(a < 1.5, 0.5 * (1.5 - a) ** 2, 0.0))


def _way_on(guidance: Any, q: np.ndarray) -> tuple[float, float] | None:
    """The guidance's drive direction (the field's carrot, :meth:`kgcop.runtime.guidance.Guidance.direction`)
    at the position of state ``q``, or None (on the target, a flat field, or guidance without directions)."""
    direction = getattr(guidance, "direction", None)
    if direction is None:
        return None
    return direction(float(q[0]), float(q[1]))


@register("CostToGo")
class CostToGoBuilder(TermBuilder):
    """Objective (the drive EB's): reach the destination soon — w_cost_to_go · V(p_N), the guidance
    field's cost-to-go (s) at the predicted position at the end of the horizon (a terminal cost, so the
    1.5 s horizon knows which way leads on; :mod:`kgcop.guidance`).

    V is represented around the robot by a patch of ``cost_to_go_nodes``² values ``cost_to_go_spacing``
    m apart (map-frame axes, origin a parameter), filled each tick by sampling the field, and
    interpolated with quadratic B-splines (C1, so IPOPT sees a smooth landscape; the B-spline smooths
    the field over about one spacing). The patch moves with the robot, so the problem is built once and
    reused; it spans ±(nodes - 3)/2 spacings, more than the robot of the solve can drive in one horizon
    (:meth:`MPCSettings.patch_nodes`; part of the problem's structure; positions beyond are clamped to the
    patch). The B-spline products dominate the problem's expressions (three quarters of the objective's,
    gradient's and Hessian's SX instructions at 36 nodes), so the patch is no bigger than that. Without a guidance field (none given to
    :meth:`MPC.solve`) the term is inactive. Several terms (several drive areas) are one objective.

    With the field comes, optionally (``keep_n``, ``keep_c`` of :class:`kgcop.guidance.Guidance`), a convex
    area of up to 4 half-planes that every predicted position stays in (hard, relaxed so that the
    current position always satisfies it): the lane of the route's current leg, grown so that the
    footprint still overlaps it — the drive area the drive EB's objectives depend on.

    For a unicycle the cost-to-go also counts the time still to turn toward the way on, at the same steps:
    (1 - cos(θ_k - φ)) · π / (2 ω_lim) s, φ the guidance's drive direction at the robot (``direction(x,
    y)``, the field's carrot) and ω_lim the active rotational limit. V depends on the position only, so
    without it a robot facing away from its way on, with its rotation limited, gained nothing by turning
    within the horizon and stood."""

    def slots(self, terms: Sequence[Term], settings: MPCSettings) -> int:
        return 1 if terms else 0

    def build(self, ctx: BuildContext, slots: int) -> None:
        n, h = ctx.settings.cost_to_go_nodes, ctx.settings.cost_to_go_spacing
        C = ctx.parameter("CostToGo.values", n, n)      # C[i, j]: node x_i = o_x + i h, y_j = o_y + j h
        O = ctx.parameter("CostToGo.origin", 2)
        W = ctx.parameter("CostToGo.w", 1)
        Kn = ctx.parameter("CostToGo.keep_n", 2, 4)
        Kc = ctx.parameter("CostToGo.keep_c", 1, 4)
        P = ctx.positions                               # keep n·p_k <= c for every step and half-plane
        ctx.add_inequality(ca.repmat(Kc.T, 1, ctx.N) - ca.mtimes(Kn.T, P))
        s = ctx.settings
        stages = sorted({ctx.N, *(k for k in s.cost_to_go_stages if 0 < k < ctx.N)})
        turn = s.model == "unicycle"
        if turn:
            TH = ctx.parameter("CostToGo.theta", 1)     # the way on, seen from the robot
            TW = ctx.parameter("CostToGo.turn_root", 1)  # sqrt(s to turn half round at the active limit)
        for k in stages:       # the end of the horizon, plus intermediate steps (earlier is better)
            m = _stage_nodes(n, k, ctx.N)
            lo = (n - m) // 2          # the stage's window of the patch, centred on the robot
            Ck = C[lo:lo + m, lo:lo + m]
            p = ctx.X[0:2, k]
            u = ca.fmin(ca.fmax((p[0] - O[0]) / h - lo, 1.0), m - 2.0)
            v = ca.fmin(ca.fmax((p[1] - O[1]) / h - lo, 1.0), m - 2.0)
            bu = ca.vertcat(*[_bspline2(u - i) for i in range(m)])
            bv = ca.vertcat(*[_bspline2(v - j) for j in range(m)])
            weight = 1.0 if k == ctx.N else s.cost_to_go_stage_weight
            ctx.add_cost(s.w_cost_to_go * weight * W * ca.mtimes([bu.T, Ck, bv]))
            if turn:    # + the time still to turn toward the way on: 2 sin²(e/2) TW = (1 - cos e) TW
                e = ca.sin(0.5 * (ctx.X[2, k] - TH[0]))
                ctx.add_least_squares(TW[0] * e, 2 * s.w_cost_to_go * weight)

    def fill(self, tick: TickContext, terms: Sequence[Term], slots: int) -> dict[str, np.ndarray]:
        n, h = tick.settings.cost_to_go_nodes, tick.settings.cost_to_go_spacing
        origin = tick.x0[:2] - h * (n - 1) / 2
        f = tick.guidance
        off = {"CostToGo.values": np.zeros((n, n)), "CostToGo.origin": origin, "CostToGo.w": np.zeros(1),
               "CostToGo.keep_n": np.zeros((2, 4)), "CostToGo.keep_c": np.ones((1, 4)),
               "CostToGo.theta": np.zeros(1), "CostToGo.turn_root": np.zeros(1)}
        if not terms or f is None:
            return off
        g = np.arange(n) * h
        X, Y = np.meshgrid(origin[0] + g, origin[1] + g, indexing="ij")
        V = f.sample(np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(n, n)
        if not np.all(np.isfinite(V)):
            return off
        out = {**off, "CostToGo.values": V - float(np.min(V)), "CostToGo.w": np.ones(1)}
        way = _way_on(f, tick.x0)
        if way is not None and tick.limits.omega > 1e-6:
            out["CostToGo.theta"] = np.array([math.atan2(way[1], way[0])])
            out["CostToGo.turn_root"] = np.array([math.sqrt(0.5 * math.pi / tick.limits.omega)])
        kn, kc = getattr(f, "keep_n", None), getattr(f, "keep_c", None)
        if kn is not None and kc is not None:
            kn = np.asarray(kn, dtype=float)[:4]
            kc = np.asarray(kc, dtype=float)[:4]
            kc = np.maximum(kc, kn @ tick.x0[:2])      # relaxed: never worse than now (standing is feasible)
            out["CostToGo.keep_n"] = kn.T
            out["CostToGo.keep_c"] = kc[None, :]
        return out


#: subtracted from the distance of each polygon's nearest edge when choosing NoEnterArea slots (m)
_FIRST_EDGE_BONUS = 1e9


def _nearest_halfplanes(pe: PolygonEdges, P: np.ndarray, p0: np.ndarray, radius: float,
                        slots: int) -> tuple[np.ndarray, np.ndarray]:
    """Separating half-planes n·p >= c for m = min(slots, E) edges per predicted position P_k (N, 2),
    given the current position p0; returns n (N, m, 2) and c (N, m).

    The edges are chosen per P_k: first the nearest edge of each polygon, nearest polygons first, then the
    remaining edges by distance. So no polygon near the robot goes unconstrained because a finely
    tessellated neighbour (a human's comfort zone, buffered laser points) has more edges nearer than
    its nearest edge; and for a convex polygon the half-plane of its nearest edge (normal from the nearest
    point toward P_k) is a supporting line that keeps the footprint out of the whole polygon.

    Each half-plane is n·p >= max(n·a, n·b) + β for its edge [a, b] (so the whole edge lies beyond its
    boundary line, by β). n is the unit normal from the edge point nearest to P_k toward P_k — the edge's
    outward normal when P_k is inside or on the polygon. With the robot outside the polygon now,
    β = min(radius, d0), d0 its current distance to the edge; when that normal does not fit the current
    position (p0 would violate the half-plane), n is rotated toward the normal from the edge to p0 just
    as far as needed (bisection on the angle), so p0 always satisfies every half-plane. With the robot
    overlapping the polygon now, β = min(radius, n·p0 - max(n·a, n·b)): it may not get worse.

    A polygon that contains the robot's centre now (it appeared on the robot: a person walked up to it, a
    BA was injected on it) also gets the half-plane n·p >= n·p0 with n from the polygon's centroid toward
    p0, in one of the slots: the robot may leave it or stay, but not move toward its core. Without it, a
    robot inside a person's elongated comfort zone could slide along the zone's nearest edges toward the
    person.
    """
    dist, Q = pe.nearest(P)
    E = pe.n_edges
    K = len(P)
    rows = np.arange(K)[:, None]
    away = pe.centroids - p0[None, :]
    away_len = np.hypot(away[:, 0], away[:, 1])
    core = [j for j in np.flatnonzero(pe.inside(p0[None, :])[0]) if away_len[j] > 1e-6][:max(0, slots - 1)]
    slots -= len(core)
    if E > slots:
        key = dist
        if pe.n_polygons > 1:   # the nearest edge of every polygon ranks before all other edges
            key = dist.copy()
            ends = np.r_[pe.starts[1:], E]
            for lo, hi in zip(pe.starts, ends):
                key[np.arange(K), lo + np.argmin(dist[:, lo:hi], axis=1)] -= _FIRST_EDGE_BONUS
        idx = np.argpartition(key, slots - 1, axis=1)[:, :slots]
    else:
        idx = np.broadcast_to(np.arange(E), (K, E))
    d = dist[rows, idx]
    q = Q[rows, idx]
    A, B = pe.A[idx], pe.B[idx]                                   # (K, m, 2)
    owner = pe.owner[idx]
    inside = pe.inside(P)[rows, owner]
    with np.errstate(invalid="ignore", divide="ignore"):
        n = (P[:, None, :] - q) / d[..., None]
    n = np.where((inside | (d < 1e-9))[..., None], pe.normal[idx], n)
    # the current position against the same edges
    d0_all, q0_all = pe.nearest(p0[None, :])
    d0, q0 = d0_all[0][idx], q0_all[0][idx]                      # (K, m), (K, m, 2)
    p0_inside = pe.inside(p0[None, :])[0][owner]                 # (K, m)
    rel_a, rel_b = p0 - A, p0 - B

    def margin(nn: np.ndarray) -> np.ndarray:   # min over the edge of nn·(p0 - x)
        return np.minimum(np.einsum("kmi,kmi->km", nn, rel_a), np.einsum("kmi,kmi->km", nn, rel_b))

    beta0 = np.minimum(radius, d0)
    misfit = ~p0_inside & (d0 > 1e-9) & (margin(n) < beta0 - 1e-12)
    if np.any(misfit):
        with np.errstate(invalid="ignore", divide="ignore"):
            n0 = (p0[None, None, :] - q0) / d0[..., None]
        phi0 = np.arctan2(n0[..., 1], n0[..., 0])
        dphi = (np.arctan2(n[..., 1], n[..., 0]) - phi0 + np.pi) % (2 * np.pi) - np.pi
        lo, hi = np.zeros_like(phi0), np.ones_like(phi0)          # t = 0 (normal toward p0) is feasible
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            ang = phi0 + mid * dphi
            ok = margin(np.stack([np.cos(ang), np.sin(ang)], axis=-1)) >= beta0
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        ang = phi0 + lo * dphi
        n = np.where(misfit[..., None], np.stack([np.cos(ang), np.sin(ang)], axis=-1), n)
    support = np.maximum(np.einsum("kmi,kmi->km", n, A), np.einsum("kmi,kmi->km", n, B))
    beta = np.where(p0_inside, np.minimum(radius, np.einsum("kmi,i->km", n, p0) - support), beta0)
    c = support + beta
    if core:   # away from the core of the polygons that contain the robot's centre
        nc = -away[core] / away_len[core][:, None]                      # (J, 2), centroid -> p0
        n = np.concatenate([n, np.broadcast_to(nc, (K, *nc.shape))], axis=1)
        c = np.concatenate([c, np.broadcast_to(nc @ p0, (K, len(core)))], axis=1)
    return n, c


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------------------
# The MPC
# --------------------------------------------------------------------------------------------------------
@dataclass
class _Problem:
    key: tuple[Any, ...]
    solver: Any
    layout: list[tuple[str, int, int, int]]  # name, rows, cols, offset
    n_p: int
    lbg: np.ndarray
    ubg: np.ndarray
    u_idx: np.ndarray  # (N, nu) indices into w
    x_idx: np.ndarray  # (N, 3) indices into w
    n_w: int
    slots: dict[str, int]
    build_time: float


class MPC:
    """The receding-horizon controller: one :meth:`solve` per tick."""

    def __init__(self, settings: MPCSettings | None = None):
        self.settings = settings or MPCSettings()
        #: ``cost_to_go_nodes`` was given as None: the patch is sized to the robot of each solve; the
        #: top speed it was last sized for
        self._auto_patch = self.settings.cost_to_go_nodes is None
        self._patch_speed: float | None = None
        self._cache: OrderedDict[tuple[Any, ...], _Problem] = OrderedDict()
        self._prev: dict[str, Any] | None = None
        #: ticks to go before the next second start may be tried
        self._escape_wait = 0
        self._escape_losses = 0
        self._escape_key: Any = None
        #: the guidance field of the current solve (see :meth:`solve`)
        self._guidance: Any = None

    def reset(self) -> None:
        """Forget the warm start (e.g. after a safe stop or a teleport)."""
        self._prev = None
        self._escape_wait = 0
        self._escape_losses = 0

    # -- structure
    def _terms_by_function(self, cop: COP) -> dict[str, list[Term]]:
        by: dict[str, list[Term]] = {}
        for t in (*cop.objectives, *cop.constraints):
            builder(t.function_id)  # raises UnsupportedFunction
            by.setdefault(t.function_id, []).append(t)
        return by

    def active_limits(self, cop: COP, robot: RobotLimits) -> ActiveLimits:
        """Platform limits tightened by the COP's builders (speed limits, standstill). Terms without a
        builder are skipped here (:meth:`solve` refuses them)."""
        by: dict[str, list[Term]] = {}
        for t in (*cop.objectives, *cop.constraints):
            if t.function_id in _REGISTRY:
                by.setdefault(t.function_id, []).append(t)
        return self._limits(by, robot)

    def _limits(self, by: dict[str, list[Term]], robot: RobotLimits) -> ActiveLimits:
        lim = ActiveLimits(v=max(0.0, float(robot.v_max)), omega=max(0.0, float(robot.omega_max)))
        standstill = False
        for fid, terms in by.items():
            lim = builder(fid).tighten(terms, lim)
            standstill |= lim.standstill
        return replace(lim, standstill=standstill) if standstill else lim

    def structure(self, cop: COP) -> tuple[Any, ...]:
        """Cache key of the problem a COP needs."""
        return self._key(self.structure_slots(self._terms_by_function(cop)))

    def structure_slots(self, by: dict[str, list[Term]]) -> dict[str, int]:
        """Slots per function_id for terms grouped by function_id: what the builders need, raised to
        ``settings.structure_floor`` for the registered function_ids named there."""
        slots = {fid: builder(fid).slots(terms, self.settings) for fid, terms in by.items()}
        for fid, floor in self.settings.structure_floor:
            if fid in _REGISTRY:
                need = slots.get(fid, 0)
                slots[fid] = max(need, floor if fid != "NoEnterArea" else self.settings.no_enter_slots)
        return slots

    def _key(self, slots: dict[str, int]) -> tuple[Any, ...]:
        s = self.settings
        return (s.model, s.horizon, s.dt, s.solver, s.qpsol, s.cost_to_go_nodes,
                tuple(sorted((fid, n) for fid, n in slots.items() if n > 0)))

    def _size_patch(self, robot: RobotLimits) -> None:
        """Fix the cost-to-go patch's size for ``robot`` (see :meth:`MPCSettings.patch_nodes`); it is part of
        the problem structure, so a robot with another speed gets its own problems."""
        if not self._auto_patch or robot.v_max == self._patch_speed:
            return      # the same robot as the last solve: nothing to do (every tick)
        n = replace(self.settings, cost_to_go_nodes=None).patch_nodes(robot.v_max)
        self.settings = replace(self.settings, cost_to_go_nodes=n)
        self._patch_speed = robot.v_max

    def _problem(self, key: tuple[Any, ...], slots: dict[str, int]) -> tuple[_Problem, float]:
        prob = self._cache.get(key)
        if prob is not None:
            self._cache.move_to_end(key)
            return prob, 0.0
        t0 = time.perf_counter()
        prob = self._build(key, {fid: n for fid, n in slots.items() if n > 0})
        prob.build_time = time.perf_counter() - t0
        self._cache[key] = prob
        if len(self._cache) > self.settings.cache_size:
            self._cache.popitem(last=False)
        return prob, prob.build_time

    def _formulate(self, ctx: BuildContext, slots: dict[str, int]) -> tuple[list[Any], list[Any]]:
        """Dynamics, base costs and the builders' terms on ``ctx``; returns (equalities, inequalities)."""
        s = self.settings
        N, dt = s.horizon, s.dt
        X, U = ctx.X, ctx.U
        eqs = []
        for k in range(N):
            th_mid = X[2, k] + 0.5 * dt * ctx.omega[k]
            c, sn = ca.cos(th_mid), ca.sin(th_mid)
            if s.model == "unicycle":
                dx, dy = U[0, k] * c, U[0, k] * sn
            else:
                dx = U[0, k] * c - U[1, k] * sn
                dy = U[0, k] * sn + U[1, k] * c
            eqs.append(X[:, k + 1] - (X[:, k] + dt * ca.vertcat(dx, dy, ctx.omega[k])))
        # input-rate regularisation and rotational effort
        dU = ca.horzcat(U[:, 0] - ctx.u_prev, U[:, 1:] - U[:, :-1])
        ctx.add_least_squares(dU[0:ctx.nu - 1, :] / ctx.v_ref, s.w_rate_v)
        ctx.add_least_squares(dU[ctx.nu - 1, :] / ctx.omega_ref, s.w_rate_omega)
        ctx.add_least_squares(ctx.omega / ctx.omega_ref, s.w_omega)
        ctx.add_least_squares(U[0:ctx.nu - 1, :] / ctx.v_ref, s.w_v)
        if s.model == "holonomic":  # |(v_x, v_y)| <= v limit
            ctx.add_inequality(ctx.v_limit ** 2 - U[0, :] ** 2 - U[1, :] ** 2, concave=True)
        for fid in sorted(slots):
            builder(fid).build(ctx, slots[fid])
        return eqs, ctx.inequalities

    def _solver_options(self) -> tuple[str, dict[str, Any]]:
        s = self.settings
        if s.solver == "ipopt":
            return "ipopt", {
                # no ./ipopt.opt: IPOPT reads that file from the working directory on every solve, and one
                # dropped beside a scenario could redirect IPOPT's output or change the controller
                "ipopt.option_file_name": "",
                "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "error_on_fail": False,
                # the parameters' multipliers are not used (another pass over the problem's expressions)
                "calc_lam_p": False,
                "ipopt.max_iter": s.max_iter, "ipopt.tol": s.tol,
                "ipopt.constr_viol_tol": s.constraint_tol * 0.1,
                "ipopt.acceptable_tol": max(s.tol * 100, 1e-4),
                "ipopt.acceptable_constr_viol_tol": s.constraint_tol,
                "ipopt.max_wall_time": s.max_wall_time,
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
                "ipopt.mu_init": 1e-3,
                # adaptive barrier updates: from a warm start at (or next to) the last solution, the
                # monotone rule spends ~15 iterations walking mu down to tol; measured on the four paper
                # scenarios: 40 % fewer iterations, the same trajectories' goal times and clearances
                "ipopt.mu_strategy": "adaptive",
                # iterative refinement of the KKT solves only when IPOPT's residual test asks for it (default:
                # at least one step every solve); benchmarks/bench_ipopt_options.py on 5.2.4 / 5.2.2: the same
                # iterations, 4-5 % less time on the slowest tenth of solves (monotone mu from 1e-6 is 14 %
                # faster there but took up to twice the iterations on a cold start and a hard tick, so the
                # barrier rule stays adaptive)
                "ipopt.min_refinement_steps": 0,
                # no MUMPS scaling of the KKT matrix (the problem is written in m, rad, s: all O(1)); same
                # script: the same iterations, objectives within 3e-10, 6-7 % less time
                "ipopt.mumps_permuting_scaling": 0, "ipopt.mumps_scaling": 0,
            }
        if s.qpsol == "osqp":
            qp_opts: dict[str, Any] = {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                                                "polish": True}, "error_on_fail": False}
        else:
            qp_opts = {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False,
                       "max_iter": s.qp_max_iter}
        return "sqpmethod", {
            "qpsol": s.qpsol, "qpsol_options": qp_opts, "print_header": False, "print_iteration": False,
            "print_status": False, "print_time": False, "error_on_fail": False, "max_iter": s.sqp_max_iter,
            "tol_pr": s.constraint_tol * 0.1, "tol_du": s.sqp_tol_du,
            "convexify_strategy": "eigen-clip" if s.sqp_hessian != "exact" else "regularize",
        }

    def _build(self, key: tuple[Any, ...], slots: dict[str, int]) -> _Problem:
        s = self.settings
        N, nu = s.horizon, s.nu
        ctx = BuildContext(s)
        eqs, ineqs = self._formulate(ctx, slots)
        # stage-wise decision vector: u_0, q_1, u_1, q_2, ..., u_{N-1}, q_N
        w = ca.vertcat(*[ca.vertcat(ctx.U[:, k], ctx.Xv[:, k]) for k in range(N)])
        stride = nu + 3
        u_idx = np.array([[k * stride + i for i in range(nu)] for k in range(N)])
        x_idx = np.array([[k * stride + nu + i for i in range(3)] for k in range(N)])
        g_eq = ca.vertcat(*eqs)
        g_in = ca.vertcat(*ineqs) if ineqs else ca.SX(0, 1)
        g = ca.vertcat(g_eq, g_in)
        layout, off = [], 0
        for name, rows, cols, _ in ctx.params:
            layout.append((name, rows, cols, off))
            off += rows * cols
        p = ca.vertcat(*[ca.vec(sym) for _, _, _, sym in ctx.params])
        plugin, opts = self._solver_options()
        if plugin == "sqpmethod" and s.sqp_hessian != "exact":
            opts = {**opts, "hess_lag": _gauss_newton_hessian(ctx, w, p, g, g_eq.shape[0])}
        solver = ca.nlpsol(f"mpc_{len(self._cache)}", plugin, {"x": w, "p": p, "f": ctx.cost, "g": g}, opts)
        n_eq, n_in = g_eq.shape[0], g_in.shape[0]
        lbg = np.zeros(n_eq + n_in)
        ubg = np.r_[np.zeros(n_eq), np.full(n_in, np.inf)]
        return _Problem(key=key, solver=solver, layout=layout, n_p=off, lbg=lbg, ubg=ubg, u_idx=u_idx,
                        x_idx=x_idx, n_w=w.shape[0], slots=slots, build_time=0.0)

    def prebuild(self, cop: COP, robot: RobotLimits | None = None) -> float:
        """Build (and cache) the problem structure ``cop`` needs ahead of time for ``robot`` (default
        :class:`RobotLimits`); returns the build time (s)."""
        self._size_patch(robot or RobotLimits())
        slots = self.structure_slots(self._terms_by_function(cop))
        return self._problem(self._key(slots), slots)[1]

    # -- per tick
    def input_bounds(self, limits: ActiveLimits) -> tuple[np.ndarray, np.ndarray]:
        """Per-step (lower, upper) input bounds, shape (nu,), from the active limits."""
        s = self.settings
        if s.model == "unicycle":
            lo = np.array([-s.reverse_speed_fraction * limits.v, -limits.omega])
            hi = np.array([limits.v, limits.omega])
        else:
            lo = np.array([-s.reverse_speed_fraction * limits.v, -limits.v, -limits.omega])
            hi = np.array([limits.v, limits.v, limits.omega])
        return lo, hi

    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Predicted states (N+1, 3) under inputs U (N, nu) with the model's discretisation."""
        dt = self.settings.dt
        X = np.empty((len(U) + 1, 3))
        X[0] = x0
        for k, u in enumerate(U):
            om = u[-1]
            th = X[k, 2] + 0.5 * dt * om
            c, s = math.cos(th), math.sin(th)
            if len(u) == 2:
                dx, dy = u[0] * c, u[0] * s
            else:
                dx, dy = u[0] * c - u[1] * s, u[0] * s + u[1] * c
            X[k + 1] = (X[k, 0] + dt * dx, X[k, 1] + dt * dy, X[k, 2] + dt * om)
        return X

    def _warm_inputs(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        N, nu = self.settings.horizon, self.settings.nu
        if self._prev is None:
            return np.zeros((N, nu)).clip(lo, hi)
        U = self._prev["U"]
        return np.vstack([U[1:], U[-1:]]).clip(lo, hi)

    def solve(self, state: Sequence[float], cop: COP, robot: RobotLimits,
              u_prev: Sequence[float] | None = None, guidance: Any = None) -> MPCResult:
        """Solve the COP from ``state`` = (x, y, θ) (map frame). ``u_prev`` is the last applied input
        (for the rate regularisation; default zeros); ``guidance`` the guidance field for the CostToGo
        objective (see :class:`CostToGoBuilder`; None: inactive). Raises :class:`UnsupportedFunction`
        for a term without builder; solver trouble is reported in the result, never raised."""
        self._guidance = guidance
        t_prep = time.perf_counter()
        self._size_patch(robot)
        s = self.settings
        nu = s.nu
        x0 = np.asarray(state, dtype=float)[:3]
        by = self._terms_by_function(cop)
        limits = self._limits(by, robot)
        slots = self.structure_slots(by)
        key = self._key(slots)
        prob, build_time = self._problem(key, slots)
        t_prep += build_time
        lo, hi = self.input_bounds(limits)
        up = np.zeros(nu) if u_prev is None else np.asarray(u_prev, dtype=float)[:nu]
        U0 = self._warm_inputs(lo, hi)
        best, extra = self._attempt(prob, key, x0, U0, lo, hi, up, by, limits, robot, t_prep)
        # A robot that is (about to be) standing still may sit in a local minimum of this non-convex
        # problem (e.g. turned toward a wall, with the better way out needing a turn the other way): try a
        # second start that turns toward the drive direction and keep the better accepted solution.
        standing = np.abs(up).max() < 1e-2
        escape = None
        situation = tuple(sorted((fid, len(terms)) for fid, terms in by.items()))
        if not standing or situation != self._escape_key:
            self._escape_wait = 0
            self._escape_losses = 0
            self._escape_key = situation
        if not standing:
            pass
        elif self._escape_wait > 0:
            self._escape_wait -= 1
        else:
            escape = self._guided_inputs(x0, by, lo, hi)
            if escape is None:
                escape = self._escape_inputs(x0, by, lo, hi)
        if escape is not None:
            alt, alt_extra = self._attempt(prob, key, x0, escape, lo, hi, up, by, limits, robot,
                                           time.perf_counter())
            if alt.accepted and (not best.accepted or alt.cost < best.cost - 1e-6):
                alt.solve_time += best.solve_time
                best, extra = alt, alt_extra
            else:
                best.solve_time += alt.solve_time
                wait = min(s.escape_every * 2 ** self._escape_losses, max(s.escape_max_wait, s.escape_every))
                self._escape_losses += 1
                self._escape_wait = max(0, wait - 1)
        best.build_time = build_time
        if best.accepted:
            self._prev = {"key": key, "U": best.U.copy(), **extra}
        else:
            self._prev = None
        return best

    def _guided_inputs(self, x0: np.ndarray, by: dict[str, list[Term]], lo: np.ndarray,
                       hi: np.ndarray) -> np.ndarray | None:
        """A second start that follows the guidance field downhill (CostToGo's field, see :meth:`solve`):
        at each step the heading turns toward -∇V at the allowed rate and the robot drives at half the
        allowed speed while roughly facing it (a holonomic robot moves along -∇V directly). The no-enter
        constraints are linearised along this start, so a robot standing at an obstacle's corner, where
        the constraints linearised at its standing position leave only ways back, can find the way round
        that the field knows. None without a guidance field or a CostToGo term, or when stopped."""
        f = self._guidance
        if f is None or not by.get("CostToGo") or hi[0] <= 0:
            return None
        s = self.settings
        N, nu, dt = s.horizon, s.nu, s.dt
        U = np.zeros((N, nu))
        x, y, th = (float(v) for v in x0[:3])
        v_cmd = 0.5 * hi[0]
        for k in range(N):
            g = f.gradient(x, y)
            n = math.hypot(g[0], g[1])
            if n < 1e-9:
                break
            dx, dy = -g[0] / n, -g[1] / n
            if nu == 2:
                err = _wrap(math.atan2(dy, dx) - th)
                om = float(np.clip(err / dt, lo[-1], hi[-1]))
                v = v_cmd * max(0.0, math.cos(err)) if abs(err) < 0.6 else 0.0
                U[k] = (v, om)
                thm = th + 0.5 * om * dt
                x, y, th = x + dt * v * math.cos(thm), y + dt * v * math.sin(thm), th + om * dt
            else:
                c, sn = math.cos(th), math.sin(th)
                U[k] = (v_cmd * (c * dx + sn * dy), v_cmd * (-sn * dx + c * dy), 0.0)
                x, y = x + dt * v_cmd * dx, y + dt * v_cmd * dy
        return U.clip(lo, hi)

    def _escape_inputs(self, x0: np.ndarray, by: dict[str, list[Term]], lo: np.ndarray,
                       hi: np.ndarray) -> np.ndarray | None:
        """A start that turns toward the first AlignDirection / MaxAngleDiff direction at the allowed
        rate, then drives at half the allowed speed; None without such a direction or when stopped."""
        terms = by.get("AlignDirection", []) + by.get("MaxAngleDiff", [])
        if not terms or hi[0] <= 0 or hi[-1] <= 0:
            return None
        d = terms[0].parameter("direction vector")
        if d is None:
            return None
        err = math.remainder(math.atan2(float(d[1]), float(d[0])) - float(x0[2]), math.tau)
        N, nu, dt = self.settings.horizon, self.settings.nu, self.settings.dt
        U = np.zeros((N, nu))
        rate = hi[-1]
        for k in range(N):
            turn = float(np.clip(err / dt, -rate, rate))
            U[k, -1] = turn
            err -= turn * dt
            if abs(err) < 0.3:
                U[k, 0] = 0.5 * hi[0]
        return U.clip(lo, hi)

    def _attempt(self, prob: _Problem, key: tuple[Any, ...], x0: np.ndarray, U0: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray, up: np.ndarray, by: dict[str, list[Term]], limits: ActiveLimits,
                 robot: RobotLimits, t_prep: float) -> tuple[MPCResult, dict[str, np.ndarray]]:
        """One solve from the start ``U0`` (the linearisations of the area terms are taken along it)."""
        s = self.settings
        X_pred = self.rollout(x0, U0)
        tick = TickContext(settings=s, x0=x0, X_pred=X_pred, limits=limits, robot=robot, guidance=self._guidance)
        values: dict[str, np.ndarray] = {
            "x0": x0, "u_prev": np.nan_to_num(up), "v_limit": np.array([limits.v]),
            "v_ref": np.array([max(robot.v_max, 1e-3)]), "omega_ref": np.array([max(robot.omega_max, 1e-3)]),
        }
        for fid, n in prob.slots.items():
            values.update(builder(fid).fill(tick, by.get(fid, []), n))
        p = np.empty(prob.n_p)
        for name, rows, cols, off in prob.layout:
            p[off:off + rows * cols] = np.asarray(values[name], dtype=float).reshape(rows, cols).ravel(order="F")
        w0 = np.empty(prob.n_w)
        w0[prob.u_idx] = U0
        w0[prob.x_idx] = X_pred[1:]
        lbx = np.full(prob.n_w, -np.inf)
        ubx = np.full(prob.n_w, np.inf)
        lbx[prob.u_idx] = lo
        ubx[prob.u_idx] = hi
        warm = self._prev is not None and self._prev["key"] == key
        lam_x0 = self._prev["lam_x"] if warm else np.zeros(prob.n_w)
        lam_g0 = self._prev["lam_g"] if warm else np.zeros(len(prob.lbg))
        prepare_time = time.perf_counter() - t_prep
        t0 = time.perf_counter()
        sol = prob.solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=prob.lbg, ubg=prob.ubg, lam_x0=lam_x0,
                          lam_g0=lam_g0)
        solve_time = time.perf_counter() - t0
        stats = _stats(prob.solver)
        w = np.asarray(sol["x"]).ravel()
        gval = np.asarray(sol["g"]).ravel()
        U = w[prob.u_idx]
        X = np.vstack([x0, w[prob.x_idx]])
        status = str(stats.get("return_status", "unknown"))
        residual = _residual(w, gval, lbx, ubx, prob.lbg, prob.ubg)
        accepted, reason = _accept(status, bool(stats.get("success", False)), residual, s.constraint_tol,
                                   U, X)
        U = np.clip(U, lo, hi)  # remove bound violations within the accepted residual
        extra = {"lam_x": np.asarray(sol["lam_x"]).ravel(), "lam_g": np.asarray(sol["lam_g"]).ravel()}
        return MPCResult(command=U[0].copy(), U=U, X=X, status=status, accepted=accepted, reason=reason,
                         iterations=int(stats.get("iter_count", -1)), residual=residual,
                         cost=float(np.asarray(sol["f"]).ravel()[0]), solve_time=solve_time,
                         build_time=0.0, structure=key, limits=limits, prepare_time=prepare_time), extra

    # -- the straightforward baseline (benchmarks)
    def solve_rebuilding(self, state: Sequence[float], cop: COP, robot: RobotLimits,
                         u_prev: Sequence[float] | None = None) -> MPCResult:
        """Baseline: build a fresh ``casadi.Opti`` problem from the same builders and call ``solve()``
        (no cache, no warm start). Same formulation and solver settings as :meth:`solve`; for benchmarks."""
        t0 = time.perf_counter()
        self._size_patch(robot)
        s = self.settings
        x0 = np.asarray(state, dtype=float)[:3]
        by = self._terms_by_function(cop)
        limits = self._limits(by, robot)
        slots = {fid: n for fid, n in self.structure_slots(by).items() if n > 0}  # the same problem
        opti = ca.Opti()
        ctx = BuildContext(s, opti=opti)
        eqs, ineqs = self._formulate(ctx, slots)
        for e in eqs:
            opti.subject_to(e == 0)
        for e in ineqs:
            opti.subject_to(e >= 0)
        lo, hi = self.input_bounds(limits)
        for i in range(s.nu):
            opti.subject_to(opti.bounded(lo[i], ctx.U[i, :], hi[i]))
        opti.minimize(ctx.cost)
        U0 = np.zeros((s.horizon, s.nu)).clip(lo, hi)
        X_pred = self.rollout(x0, U0)
        up = np.zeros(s.nu) if u_prev is None else np.asarray(u_prev, dtype=float)[:s.nu]
        tick = TickContext(settings=s, x0=x0, X_pred=X_pred, limits=limits, robot=robot)
        values: dict[str, np.ndarray] = {
            "x0": x0, "u_prev": up, "v_limit": np.array([limits.v]),
            "v_ref": np.array([max(robot.v_max, 1e-3)]), "omega_ref": np.array([max(robot.omega_max, 1e-3)]),
        }
        for fid, n in slots.items():
            values.update(builder(fid).fill(tick, by.get(fid, []), n))
        for name, rows, cols, sym in ctx.params:
            opti.set_value(sym, np.asarray(values[name], dtype=float).reshape(rows, cols))
        opti.set_initial(ctx.Xv, X_pred[1:].T)
        plugin, opts = self._solver_options()
        opts = {k: v for k, v in opts.items() if not k.startswith("ipopt.warm_start")}
        if plugin == "sqpmethod":   # the baseline uses sqpmethod's own (exact) Hessian
            opts["convexify_strategy"] = "regularize"
        opti.solver(plugin, opts)
        t1 = time.perf_counter()
        try:
            sol = opti.solve()
            stats = sol.stats()
            U = np.atleast_2d(sol.value(ctx.U)).reshape(s.nu, s.horizon).T
            Xv = np.atleast_2d(sol.value(ctx.Xv)).reshape(3, s.horizon).T
        except RuntimeError:
            stats = opti.stats()
            U = np.atleast_2d(opti.debug.value(ctx.U)).reshape(s.nu, s.horizon).T
            Xv = np.atleast_2d(opti.debug.value(ctx.Xv)).reshape(3, s.horizon).T
        X = np.vstack([x0, Xv])
        status = str(stats.get("return_status", "unknown"))
        ok = status in _OK_STATUS and bool(np.all(np.isfinite(U)))
        return MPCResult(command=U[0].copy(), U=U, X=X, status=status, accepted=ok,
                         reason="" if ok else f"solver status {status}",
                         iterations=int(stats.get("iter_count", -1)), residual=float("nan"), cost=float("nan"),
                         solve_time=time.perf_counter() - t0, build_time=t1 - t0,
                         structure=self._key(slots), limits=limits)


def _gauss_newton_hessian(ctx: BuildContext, w: Any, p: Any, g: Any, n_eq: int) -> ca.Function:
    """Hessian of the Lagrangian for sqpmethod: Gauss-Newton on the least-squares terms
    (2 Σ weight J^T J, positive semi-definite), the exact Hessian of the other cost terms and of the
    inequalities declared concave (positive semi-definite at a KKT point), no other constraint curvature."""
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", g.shape[0])
    n = w.shape[0]
    H = ca.hessian(ctx.other_cost, w)[0] if isinstance(ctx.other_cost, ca.SX) else ca.SX(n, n)
    for r, weight in ctx.least_squares:
        J = ca.jacobian(r, w)
        H = H + 2 * weight * ca.mtimes(J.T, J)
    H = lam_f * H
    for off, length in ctx.concave_rows:
        rows = slice(n_eq + off, n_eq + off + length)
        H = H + ca.hessian(ca.dot(lam_g[rows], g[rows]), w)[0]
    return ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [H],
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])


def _stats(solver: Any) -> dict[str, Any]:
    """Solver statistics; some plugins fail to report on error paths (then status "unknown")."""
    try:
        return dict(solver.stats())
    except RuntimeError:
        return {"return_status": "unknown", "success": False}


def _residual(w: np.ndarray, g: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
              ubg: np.ndarray) -> float:
    """Largest violation of variable bounds and constraints (inf for non-finite values)."""
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(g))):
        return math.inf
    viol = 0.0
    if len(g):
        viol = max(viol, float(np.max(lbg - g)), float(np.max(g - ubg)))
    viol = max(viol, float(np.max(lbx - w)), float(np.max(w - ubx)))
    return max(viol, 0.0)


def _accept(status: str, success: bool, residual: float, tol: float, U: np.ndarray,
            X: np.ndarray) -> tuple[bool, str]:
    if not (np.all(np.isfinite(U)) and np.all(np.isfinite(X))):
        return False, f"non-finite solution (status {status})"
    if status in _OK_STATUS and success:
        if residual <= tol:
            return True, ""
        return False, f"status {status} but constraint residual {residual:.3g} > {tol:.3g}"
    if status in _ACCEPTABLE_STATUS:
        if residual <= tol:
            return True, ""
        return False, f"status {status} with constraint residual {residual:.3g} > {tol:.3g}"
    return False, f"solver status {status}"


def cop_from_terms(terms: Iterable[Term], priority: Sequence[str] = ()) -> COP:
    """A COP made directly of already-resolved terms (objectives by input_type, the rest constraints);
    convenient for tests and tools that bypass Algorithm 3."""
    terms = list(terms)
    return COP(objectives=tuple(t for t in terms if t.input_type is not None),
               constraints=tuple(t for t in terms if t.input_type is None), priority=tuple(priority))
