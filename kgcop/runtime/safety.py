"""Command checks, the safe-stop fallback, and the :class:`Controller` that runs one control tick.

One :meth:`Controller.step` = monitors (§4.2.3) -> control specifications (§4.2.4) -> Algorithm 3
(§4.2.5) -> MPC (Eq. 1) -> safety. Guarantees:

* the returned command is always finite and within the *active limits* (the platform limits tightened
  by the COP's speed limits; zero under a Standstill constraint) — it is clipped, and the clip reported;
* on a solver failure or infeasibility, a missed per-tick deadline (``time_budget``; a budget that is
  already spent when the solver would start counts as a miss, so a zero budget always misses), a
  non-finite state, an error anywhere in the pipeline, or a caller's ``force_stop`` reason, the command
  is a **safe stop**: the last command decelerated at the platform's maximum deceleration (``a_max``,
  ``alpha_max``), ω -> 0, and translational motion cut to zero at once when continuing to brake along the
  current direction would bring the footprint into a no-enter area (the robot never moves toward a
  no-enter area it would reach). The reason is reported in the diagnostics (``fallback``);
* **stop latch**: once a stop area has stopped the robot, the robot stays stopped until the monitors
  release it — until that stop area is gone from the behavior map or no longer overlaps the footprint
  (so that localisation jitter at the border of the area does not let it drive off).

Seams for fault injection and other platforms: the solver is any object with the
:class:`~kgcop.runtime.mpc.MPC` interface (``Controller(mpc=...)``), and the deadline is measured on
``Controller(clock=...)`` (default :func:`time.perf_counter`); ``tests/test_faults.py`` wraps both.

Frames and units: map frame, metres, radians, seconds; commands are (v, ω) for a unicycle and
(v_x, v_y, ω) in the robot frame for a holonomic robot. Timings in diagnostics are milliseconds.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from shapely.geometry import LineString, Polygon

from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.cop import COP, generate_cop
from kgcop.runtime.mpc import MPC, ActiveLimits, MPCResult, MPCSettings, RobotLimits
from kgcop.runtime.spec import ControlSpec, lookahead_region, robot_footprint
from kgcop.runtime.state import STOP, Command


@dataclass(frozen=True)
class MonitorRegions:
    """The regions the monitors test BAs against (shapely polygons, map frame, m): ``footprint`` is the
    ``SA_robot`` region, ``lookahead`` the ``LookAheadRegion``, ``proximity`` the ``ProximityRegion``."""

    footprint: Polygon
    lookahead: Polygon
    proximity: Polygon | None = None


@dataclass(frozen=True)
class SafetySettings:
    """Settings of the safety layer."""

    #: per-tick deadline (s) for the whole tick (from ``Controller.step(started=...)``, the loop's tick start);
    #: exceeded (or already spent before the solve) -> safe stop
    time_budget: float = 0.05
    #: a command beyond the active limits by more than this (m/s, rad/s) is reported as clipped
    limit_tolerance: float = 1e-6
    #: |v| and |ω| below this (m/s, rad/s) count as standing still (for the stop latch)
    stop_speed: float = 1e-3


@dataclass(frozen=True)
class ControllerSettings:
    """Settings of the :class:`Controller`."""

    #: the MPC (horizon, model, footprint radius, solver, weights)
    mpc: MPCSettings = field(default_factory=MPCSettings)
    #: deadline and tolerances
    safety: SafetySettings = field(default_factory=SafetySettings)
    #: platform limits used when :meth:`Controller.step` gets none
    robot: RobotLimits = field(default_factory=RobotLimits)


def clip_command(cmd: Command, limits: ActiveLimits, model: str = "unicycle",
                 reverse_speed_fraction: float = 0.0) -> tuple[Command, bool]:
    """Clip a finite command into the active limits; returns (command, whether anything changed).

    Unicycle: -fraction * v_lim <= v <= v_lim; holonomic: |(v, vy)| <= v_lim and v >= -fraction *
    v_lim (v the forward body speed); always |ω| <= ω_lim.
    Non-finite components become 0.
    """
    v, om, vy = (c if math.isfinite(c) else 0.0 for c in (cmd.v, cmd.omega, cmd.vy))
    vl, wl = max(0.0, limits.v), max(0.0, limits.omega)
    if model == "holonomic":
        sp = math.hypot(v, vy)
        if sp > vl:
            scale = vl / sp if sp > 0 else 0.0
            v, vy = v * scale, vy * scale
        v = max(v, -reverse_speed_fraction * vl)
    else:
        v = min(max(v, -reverse_speed_fraction * vl), vl)
        vy = 0.0
    om = min(max(om, -wl), wl)
    out = Command(float(v), float(om), float(vy))
    changed = not cmd.is_finite() or any(abs(a - b) > 0 for a, b in zip(out.to_list(), cmd.to_list()))
    return out, changed


def within_limits(cmd: Command, limits: ActiveLimits, model: str = "unicycle", tol: float = 1e-9) -> bool:
    """The command is finite and within the active limits (with tolerance ``tol``)."""
    if not cmd.is_finite():
        return False
    if model == "holonomic":
        ok_v = math.hypot(cmd.v, cmd.vy) <= limits.v + tol
    else:
        ok_v = abs(cmd.v) <= limits.v + tol and cmd.vy == 0.0
    return ok_v and abs(cmd.omega) <= limits.omega + tol


def safe_stop(previous: Command, robot: RobotLimits, dt: float, limits: ActiveLimits | None = None,
              pose: Sequence[float] | None = None, no_enter: Iterable[Polygon] = (), radius: float = 0.0,
              model: str = "unicycle") -> Command:
    """The safe-stop command one period ``dt`` (s) after ``previous``.

    Translational speed drops by ``robot.a_max * dt``, ω by ``robot.alpha_max * dt`` toward 0 (never
    accelerating); then clipped to ``limits``. With a known ``pose`` = (x, y, θ): if braking along the
    current direction of motion (distance v dt + v² / (2 a_max)) would sweep the footprint of ``radius``
    into a ``no_enter`` polygon, the translational command is 0 at once.
    """
    prev = previous if previous.is_finite() else STOP
    sp = math.hypot(prev.v, prev.vy)
    new_sp = max(0.0, sp - max(robot.a_max, 0.0) * dt)
    scale = new_sp / sp if sp > 0 else 0.0
    v, vy = prev.v * scale, prev.vy * scale
    om = math.copysign(max(0.0, abs(prev.omega) - max(robot.alpha_max, 0.0) * dt), prev.omega)
    cmd = Command(v, om, vy if model == "holonomic" else 0.0)
    if limits is not None:
        cmd, _ = clip_command(cmd, limits, model, reverse_speed_fraction=1.0)
    sp = math.hypot(cmd.v, cmd.vy)
    if sp > 0 and pose is not None and all(math.isfinite(c) for c in pose[:3]):
        polys = list(no_enter)
        if polys:
            x, y, th = (float(c) for c in pose[:3])
            heading = th + math.atan2(cmd.vy, cmd.v)
            dist = sp * dt + sp * sp / (2 * max(robot.a_max, 1e-6))
            sweep = LineString([(x, y), (x + dist * math.cos(heading), y + dist * math.sin(heading))])
            swept = sweep.buffer(radius, quad_segs=4)
            if any(swept.intersects(p) for p in polys):
                cmd = Command(0.0, cmd.omega, 0.0)
    return cmd


def _pose_of(state: Any) -> np.ndarray:
    """(x, y, θ) of a state object (attributes ``x, y, theta``) or sequence; NaNs when unreadable."""
    try:
        if hasattr(state, "x") and hasattr(state, "theta"):
            return np.array([state.x, state.y, state.theta], dtype=float)
        arr = np.asarray(state, dtype=float).ravel()
    except (TypeError, ValueError):
        return np.full(3, np.nan)
    return arr[:3].copy() if arr.size >= 3 else np.full(3, np.nan)


class Controller:
    """Monitors -> COP -> MPC -> safety, one :meth:`step` per control period ``settings.mpc.dt``."""

    def __init__(self, spec: ControlSpec, settings: ControllerSettings | None = None,
                 mpc: MPC | None = None, clock: Callable[[], float] = time.perf_counter):
        if not isinstance(spec, ControlSpec):
            raise TypeError("Controller needs the ControlSpec of the knowledge (kgcop.knowledge.default_spec() "
                            "or Knowledge.control), got " + type(spec).__name__)
        self.spec = spec
        self._keep_out = spec.keep_out_types
        self._stops = spec.stop_types
        self.settings = settings or ControllerSettings()
        #: the solver: anything with the :class:`~kgcop.runtime.mpc.MPC` interface (``solve``,
        #: ``active_limits``, ``reset``, ``prebuild``, ``settings``), e.g. a wrapper that injects faults
        self.mpc = mpc or MPC(self.settings.mpc)
        #: monotonic clock (s) that measures the per-tick deadline and the stage timings
        self.clock = clock
        self.last_command: Command = STOP
        #: the COP of the last tick (None when it could not be generated)
        self.last_cop: COP | None = None
        #: the MPC result of the last tick (None when the solver did not run)
        self.last_result: MPCResult | None = None
        self._latched: set[str] = set()

    def monitor_regions(self, x: float, y: float, limits: RobotLimits | None = None) -> MonitorRegions:
        """The monitors' regions with the robot at (x, y) (m, map frame): its footprint (``SA_robot``) and
        what it can reach within the horizon at the platform's top speed (``LookAheadRegion``)."""
        ms = self.settings.mpc
        v_max = (limits or self.settings.robot).v_max
        return MonitorRegions(robot_footprint(x, y, ms.radius), lookahead_region(x, y, v_max, ms.horizon, ms.dt, ms.radius),
                              robot_footprint(x, y, ms.radius + ms.monitor_proximity))

    def reset(self) -> None:
        """Forget the previous command, warm start and stop latch."""
        self.last_command = STOP
        self.last_cop = None
        self.last_result = None
        self._latched.clear()
        self.mpc.reset()

    # ----------------------------------------------------------------------------------------------------
    def step(self, state: Any, behavior_areas: Iterable[BehaviorArea], priority: Sequence[str] | None = None,
             limits: RobotLimits | None = None, now: float = 0.0,
             force_stop: str | None = None, started: float | None = None,
             regions: MonitorRegions | None = None, guidance: Any = None) -> tuple[Command, dict[str, Any]]:
        """One control tick at time ``now`` (s).

        ``state``: an object with ``x, y, theta`` (other attributes are ignored; the safe stop decelerates
        from the last command) or a sequence (x, y, θ), map frame (m, rad). ``behavior_areas``: the behavior map's BAs (expired injected BAs, with
        ``expires_at <= now``, are ignored). ``priority``: intention names, highest first (default: the
        spec's default priority). ``limits``: platform limits (default: ``settings.robot``).
        ``force_stop``: a reason from the caller (stale odometry, laser dropout...) that forces a safe stop.
        ``started``: when the caller's tick began, on :attr:`clock` (default: now); the deadline
        (``time_budget``) counts from there, so that work done before the step (perception, the map
        update) spends the same budget. ``regions``: the monitor regions at ``state`` if the caller computed
        them already (:meth:`monitor_regions`; the control loop does, once per tick). ``guidance``: the
        guidance field for the MPC's CostToGo objective (:mod:`kgcop.runtime.navigation`), or None.

        Returns the command and plain-value diagnostics: ``relevant_bas``, ``function_ids``,
        ``objectives``, ``constraints``, ``solver_status``, ``fallback`` (None or the reason),
        ``timings`` (ms per stage), ``active_limits``, ``clipped``, ``latched_stop``, ``predicted``.
        """
        t_start = self.clock() if started is None else started
        s = self.settings
        ms = s.mpc
        robot = limits or s.robot
        priority = tuple(self.spec.default_priority if priority is None else priority)
        timings: dict[str, float] = {}
        diag: dict[str, Any] = {
            "t": now, "relevant_bas": [], "function_ids": [], "objectives": [], "constraints": [],
            "solver_status": "", "solver_iterations": 0, "solver_residual": None, "fallback": None,
            "timings": timings, "active_limits": None, "clipped": False, "latched_stop": [],
            "structure": None, "predicted": [],
        }
        self.last_result = None
        pose = _pose_of(state)
        pose_ok = bool(np.all(np.isfinite(pose)))
        no_enter: list[Polygon] = []
        active = ActiveLimits(v=max(0.0, robot.v_max), omega=max(0.0, robot.omega_max))

        def finish(cmd: Command, reason: str | None) -> tuple[Command, dict[str, Any]]:
            t0 = self.clock()
            if reason is not None:
                cmd = safe_stop(self.last_command, robot, ms.dt, active, pose if pose_ok else None,
                                no_enter, ms.radius, ms.model)
            final, clipped = clip_command(cmd, active, ms.model, ms.reverse_speed_fraction
                                          if reason is None else 1.0)
            if not within_limits(final, active, ms.model, s.safety.limit_tolerance):  # defensive
                final, reason = STOP, reason or "command_check_failed"
            diag["fallback"] = reason
            diag["clipped"] = bool(reason is None and clipped and max(
                abs(a - b) for a, b in zip(final.to_list(), cmd.to_list())) > s.safety.limit_tolerance)
            diag["active_limits"] = active.to_dict()
            diag["command"] = final.to_list()
            self.last_command = final
            timings["safety"] = (self.clock() - t0) * 1e3
            timings["total"] = (self.clock() - t_start) * 1e3
            return final, diag

        if not pose_ok:
            return finish(STOP, "state_not_finite")

        # -- monitors (line 4) and the stop latch
        t0 = self.clock()
        try:
            bas = [b for b in behavior_areas if b.expires_at is None or b.expires_at > now]
            if regions is None:
                regions = self.monitor_regions(float(pose[0]), float(pose[1]), robot)
            footprint = regions.footprint
            relevant = self.spec.monitor(bas, footprint, regions.lookahead, regions.proximity)
            relevant = self._apply_latch(bas, relevant, footprint)
        except Exception as exc:  # noqa: BLE001 - any failure ends in a safe stop
            timings["monitor"] = (self.clock() - t0) * 1e3
            return finish(STOP, f"monitor_failed: {type(exc).__name__}: {exc}")
        timings["monitor"] = (self.clock() - t0) * 1e3
        diag["relevant_bas"] = [b.id for b in relevant]
        no_enter = [b.polygon for b in relevant if b.EB_type in self._keep_out]

        # -- control specifications and Algorithm 3 (lines 5-9)
        t0 = self.clock()
        try:
            objectives, constraints = self.spec.control_terms(relevant)
            cop = generate_cop(objectives, constraints, priority, relevant_bas=diag["relevant_bas"])
            active = self.mpc.active_limits(cop, robot)
        except Exception as exc:  # noqa: BLE001
            timings["cop"] = (self.clock() - t0) * 1e3
            return finish(STOP, f"cop_failed: {type(exc).__name__}: {exc}")
        timings["cop"] = (self.clock() - t0) * 1e3
        self.last_cop = cop
        diag["function_ids"] = list(cop.function_ids)
        diag["objectives"] = [t.function_id for t in cop.objectives]
        diag["constraints"] = [t.function_id for t in cop.constraints]
        no_enter = [t.area for t in cop.constraints if t.function_id == "NoEnterArea" and t.area is not None] \
            or no_enter

        if force_stop:
            return finish(STOP, str(force_stop))
        budget = s.safety.time_budget
        spent = self.clock() - t_start
        if budget <= 0 or spent >= budget:
            return finish(STOP, f"deadline: {spent * 1e3:.1f} ms of the {budget * 1e3:.1f} ms budget spent before "
                                "the solve")

        # -- MPC (line 10)
        t0 = self.clock()
        prev = self.last_command
        u_prev = [prev.v, prev.omega] if ms.model == "unicycle" else [prev.v, prev.vy, prev.omega]
        try:
            res = self.mpc.solve(pose, cop, robot, u_prev, **({"guidance": guidance} if guidance is not None else {}))
        except Exception as exc:  # noqa: BLE001
            timings["mpc"] = (self.clock() - t0) * 1e3
            self.mpc.reset()
            return finish(STOP, f"mpc_failed: {type(exc).__name__}: {exc}")
        timings["mpc"] = (self.clock() - t0) * 1e3
        timings["mpc_solve"] = res.solve_time * 1e3
        timings["mpc_prepare"] = res.prepare_time * 1e3
        if res.build_time:
            timings["mpc_build"] = res.build_time * 1e3
        self.last_result = res
        active = res.limits
        diag["solver_status"] = res.status
        diag["solver_iterations"] = res.iterations
        diag["solver_residual"] = res.residual if math.isfinite(res.residual) else None
        diag["structure"] = [list(p) for p in res.structure[-1]]
        if not res.accepted:
            return finish(STOP, f"solver: {res.reason}")
        diag["predicted"] = res.X[:, :2].tolist()
        u = res.command
        cmd = Command(float(u[0]), float(u[1]), 0.0) if ms.model == "unicycle" else \
            Command(float(u[0]), float(u[2]), float(u[1]))
        if not cmd.is_finite():
            return finish(STOP, "solver: non-finite command")
        if self.clock() - t_start > budget:
            return finish(STOP, f"deadline: step took longer than the {budget * 1e3:.1f} ms budget")
        result = finish(cmd, None)
        self._update_latch(relevant, active, result[0])
        diag["latched_stop"] = sorted(self._latched)
        return result

    # ----------------------------------------------------------------------------------------------------
    def _apply_latch(self, bas: list[BehaviorArea], relevant: list[BehaviorArea],
                     footprint: Polygon) -> list[BehaviorArea]:
        """Keep latched stop areas relevant while they exist and still overlap the footprint."""
        if not self._latched:
            return relevant
        present = {b.id: b for b in bas if b.EB_type in self._stops}
        rel_ids = {b.id for b in relevant}
        out = list(relevant)
        for ba_id in list(self._latched):
            ba = present.get(ba_id)
            if ba is None or not ba.polygon.intersects(footprint):
                self._latched.discard(ba_id)       # the monitors release it
            elif ba_id not in rel_ids:
                out.append(ba)
        return out

    def _update_latch(self, relevant: list[BehaviorArea], active: ActiveLimits, cmd: Command) -> None:
        stop = self.settings.safety.stop_speed
        if active.standstill and abs(cmd.v) < stop and abs(cmd.vy) < stop and abs(cmd.omega) < stop:
            self._latched.update(b.id for b in relevant if b.EB_type in self._stops)
