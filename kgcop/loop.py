"""The control loop: robot state and perception in, a safe command and diagnostics out.

One :meth:`ControlLoop.tick` runs, in order (paper §4.2, Algorithms 2-3):

1. **state check** — a non-finite or stale robot state (odometry older than ``max_state_age``, or a stamp
   that does not advance: frozen odometry) forces a safe stop;
2. **localisation → robot SA** — the robot's footprint is placed on the semantic map;
3. **perception → displaceable SAs** — detected humans become ``kg:Human`` SAs; laser points that are not
   inside a known no-enter area become one ``kg:UnclassifiedLaserpoint`` SA (§5.2.4). A missing or stale
   scan (laser dropout) forces a safe stop: without it, unknown obstacles are invisible;
4. **behavior map update** — only continuous SBs are re-evaluated (:meth:`BehaviorMap.tick`);
5. **monitors → control specifications → Algorithm 3 → MPC → safety** — :class:`kgcop.control.safety.Controller`.

The loop does not know whether it drives a simulator or a robot: a caller (the simulator runner, a ROS 2
node) passes :class:`RobotState` and :class:`Perception` values and applies the returned :class:`Command`.
Nothing in here does file I/O, SPARQL or plotting.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import shapely
from shapely.geometry import Point

from kgcop.behavior_map import BehaviorMap
from kgcop.control.safety import Command, Controller
from kgcop.perception import scan_surfaces

#: Id of the displaceable SA that holds the unclassified laser points.
LASER_SA_ID = "unclassified_laserpoints"


@dataclass(frozen=True)
class RobotState:
    """Localisation and odometry at time ``stamp`` (s). Pose in the map frame (m, rad); v, ω measured."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    omega: float = 0.0
    stamp: float = 0.0
    vy: float = 0.0


@dataclass(frozen=True)
class DetectedHuman:
    """A person reported by perception, position in the map frame (m)."""

    id: str
    x: float
    y: float
    radius: float = 0.25


@dataclass(frozen=True)
class Perception:
    """What the sensors report at ``stamp`` (s).

    ``scan`` is an (n, 2) array of laser hit points in the map frame, or None when the laser delivered
    nothing (dropout). ``humans`` is the list of people detected now; a person not listed has left.
    """

    stamp: float
    scan: np.ndarray | None
    humans: Sequence[DetectedHuman] = ()


@dataclass
class TickDiagnostics:
    """What one tick saw and decided; every field is a plain value."""

    t: float
    relevant_bas: list[str] = field(default_factory=list)
    function_ids: list[str] = field(default_factory=list)
    solver_status: str = ""
    fallback: str | None = None
    timings: dict[str, float] = field(default_factory=dict)
    unclassified_points: int = 0
    controller: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LoopSettings:
    """Watchdog and perception settings of the loop."""

    #: a robot state older than this (s) is stale and forces a safe stop
    max_state_age: float = 0.25
    #: a scan older than this (s) counts as a laser dropout
    max_scan_age: float = 0.25
    #: laser points closer than this (m) to a known no-enter area count as explained by it
    classification_margin: float = 0.08
    #: keep at most this many unclassified points (nearest to the robot first) per tick
    max_unclassified_points: int = 200


class ControlLoop:
    """Ties the behavior map and the controller together for a real or simulated robot."""

    def __init__(self, behavior_map: BehaviorMap, controller: Controller, priority: Sequence[str],
                 settings: LoopSettings | None = None):
        self.behavior_map = behavior_map
        self.controller = controller
        #: footprint radius (m), from the controller's MPC settings
        self.radius = controller.settings.mpc.radius
        self.priority = tuple(priority)
        self.settings = settings or LoopSettings()
        self._known_humans: set[str] = set()
        self._laser_sa_present = False
        self._last_state_stamp: float | None = None
        self._noenter_cache_key: Any = None
        self._noenter_static: Any = None
        self.warm_up()

    def warm_up(self) -> float:
        """Build the MPC problem before the first tick (so the first tick meets its deadline); returns
        the build time (s). COPs that fit the controller's structure floor reuse this problem."""
        from kgcop.control.mpc import cop_from_terms
        return self.controller.mpc.prebuild(cop_from_terms([]))

    # --- mission-level calls (between ticks) ---------------------------------------------------------
    def set_priority(self, priority: Sequence[str]) -> None:
        """Change the priority between intentions (highest first); takes effect at the next tick."""
        self.priority = tuple(priority)

    def set_destination(self, goal_id: str) -> None:
        """Make ``goal_id`` the current destination (regenerates the behavior map)."""
        self.behavior_map.set_destination(goal_id)

    # --- the tick --------------------------------------------------------------------------------------
    def tick(self, state: RobotState, perception: Perception | None, now: float) -> tuple[Command, TickDiagnostics]:
        """Run one control period at time ``now`` (s) and return the command to apply and diagnostics."""
        diag = TickDiagnostics(t=now)
        t0 = time.perf_counter()
        doubt = self._check_state(state, now)
        if doubt is None:
            try:
                self.behavior_map.set_robot_pose(state.x, state.y, state.theta, self.radius)
                t1 = time.perf_counter()
                doubt = self._apply_perception(perception, state, now, diag)
                self.behavior_map.tick(now)
                diag.timings["behavior_map"] = (time.perf_counter() - t1) * 1e3
            except Exception as exc:  # noqa: BLE001 - any failure of the map update must end in a safe stop
                doubt = f"behavior_map_update_failed: {type(exc).__name__}: {exc}"
        command, info = self.controller.step(state, self.behavior_map.bas, self.priority, now=now,
                                             force_stop=doubt)
        diag.relevant_bas = list(info.get("relevant_bas", []))
        diag.function_ids = list(info.get("function_ids", []))
        diag.solver_status = str(info.get("solver_status", ""))
        diag.fallback = info.get("fallback")
        for k, v in info.get("timings", {}).items():
            diag.timings[k] = v
        diag.timings["tick"] = (time.perf_counter() - t0) * 1e3
        diag.controller = info
        return command, diag

    def _check_state(self, state: RobotState, now: float) -> str | None:
        vals = (state.x, state.y, state.theta, state.v, state.omega, state.stamp)
        if not all(math.isfinite(v) for v in vals):
            return "state_not_finite"
        if now - state.stamp > self.settings.max_state_age:
            return f"stale_state: odometry is {now - state.stamp:.2f} s old"
        if self._last_state_stamp is not None and state.stamp <= self._last_state_stamp and \
                now - state.stamp > 1e-9 and now > self._last_state_stamp:
            # a stamp that does not advance while time does: frozen odometry
            if now - state.stamp > self.settings.max_state_age / 2:
                return "frozen_state: odometry stamp does not advance"
        self._last_state_stamp = state.stamp
        return None

    def _apply_perception(self, perception: Perception | None, state: RobotState, now: float,
                          diag: TickDiagnostics) -> str | None:
        bm = self.behavior_map
        if perception is None:
            return "no_perception"
        # humans
        seen = set()
        for h in perception.humans:
            if not (math.isfinite(h.x) and math.isfinite(h.y) and math.isfinite(h.radius) and h.radius > 0):
                continue
            geom = Point(h.x, h.y).buffer(h.radius, quad_segs=8)
            sa_id = f"human_{h.id}"
            seen.add(sa_id)
            if sa_id in self._known_humans:
                bm.update_displaceable(sa_id, geom)
            else:
                bm.add_displaceable(sa_id, "Human", geom)
                self._known_humans.add(sa_id)
        for gone in self._known_humans - seen:
            bm.remove_displaceable(gone)
        self._known_humans = seen
        # laser
        if perception.scan is None or now - perception.stamp > self.settings.max_scan_age:
            return "laser_dropout"
        pts = np.asarray(perception.scan, dtype=float).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        unclassified = self._unclassified(pts, state)
        diag.unclassified_points = len(unclassified)
        if len(unclassified):
            geom = scan_surfaces(unclassified)  # the faces the laser saw, in beam order
            if self._laser_sa_present:
                bm.update_displaceable(LASER_SA_ID, geom)
            else:
                bm.add_displaceable(LASER_SA_ID, "UnclassifiedLaserpoint", geom)
                self._laser_sa_present = True
        elif self._laser_sa_present:
            bm.remove_displaceable(LASER_SA_ID)
            self._laser_sa_present = False
        return None

    def _unclassified(self, pts: np.ndarray, state: RobotState) -> np.ndarray:
        """Scan points not inside (or within a margin of) a no-enter BA that does not come from the laser."""
        if len(pts) == 0:
            return pts
        margin = self.settings.classification_margin
        static, dynamic = [], []
        for ba in self.behavior_map.bas:
            if ba.EB_type != "no_enter" or LASER_SA_ID in ba.source_sas:
                continue
            (dynamic if ba.remove_at_every_loop or ba.expires_at is not None else static).append(ba)
        key = (self.behavior_map.stats.get("regenerations"), tuple(id(b) for b in static))
        if key != self._noenter_cache_key:
            self._noenter_cache_key = key
            if static:
                union = shapely.union_all([b.polygon.buffer(margin, quad_segs=2) for b in static])
                shapely.prepare(union)
                self._noenter_static = union
            else:
                self._noenter_static = None
        explained = np.zeros(len(pts), dtype=bool)
        if self._noenter_static is not None:
            explained |= shapely.contains_xy(self._noenter_static, pts[:, 0], pts[:, 1])
        for b in dynamic:
            poly = b.polygon.buffer(margin, quad_segs=2)
            explained |= shapely.contains_xy(poly, pts[:, 0], pts[:, 1])
        rest = pts[~explained]
        n = self.settings.max_unclassified_points
        if len(rest) > n:
            d2 = (rest[:, 0] - state.x) ** 2 + (rest[:, 1] - state.y) ** 2
            rest = rest[np.sort(np.argsort(d2)[:n])]  # the nearest n, still in beam order
        return rest
