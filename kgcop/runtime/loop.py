"""The control loop: robot state and perception in, a safe command and diagnostics out.

One :meth:`ControlLoop.tick` runs, in order (paper §4.2, Algorithms 2-3):

1. **state watchdog** — a non-finite state, a stale one (odometry older than ``max_state_age``), or a
   frozen one (a stamp that does not advance; or fresh stamps with a pose that does not change although
   the robot was commanded to move ``frozen_motion`` m) forces a safe stop;
2. **localisation → robot SA** — the robot's footprint is placed on the semantic map;
3. **perception → displaceable SAs** — detected humans become ``kg:Human`` SAs; laser points that are
   explained neither by a known, static no-enter area of the map nor by the body of a detected human
   become one ``kg:UnclassifiedLaserpoint`` SA (§5.2.4). A missing, stale or all-invalid scan (laser
   dropout) forces a safe stop: without it, unknown obstacles are invisible;
4. **behavior map update** — only continuous SBs are re-evaluated (:meth:`BehaviorMap.tick`);
5. **monitors → control specifications → Algorithm 3 → MPC → safety** — :class:`kgcop.runtime.safety.Controller`.

Faults and what the loop does about them (``docs/reliability.md`` has the whole matrix):

* a fault found in steps 1-4 is passed to the controller as its ``force_stop`` reason: the command is the
  safe stop (decelerate at the platform's limits, never toward a known no-enter area) and
  :attr:`TickDiagnostics.fallback` names the cause. The loop resumes by itself at the first tick at which
  the cause is gone (a fresh, finite, moving state; a fresh scan; a map update that succeeds);
* if the behavior map update throws, the controller gets the last behavior areas that were computed
  without error (so the safe stop still knows the no-enter areas around the robot);
* a detected person who touches the robot's footprint is a safe stop as well (``human_contact``): the
  laser cannot see past a person that close, so the robot must not move off blindly;
* a robot that keeps moving without getting anywhere — at least ``progress_min_motion`` m of path (turning
  counted as footprint radius x angle) in the last ``progress_window`` s, less than ``progress_min_gain`` m
  closer to its destination (without a destination: never more than that far from where the window
  started), and still moving — is stopped (``no_progress``): a composition of behaviors that makes the
  MPC dither at the border of an area (the paper's §6 warns of such compositions) ends in a reported
  standstill instead of an endless oscillation. Like Nav2's progress checker, it does not retry by
  itself: it is released by a new destination, a new priority, or a change of what the map holds (a
  regeneration, an injected BA added, removed or expired, a person or an unknown obstacle appearing or
  leaving);
* a detection or BA that cannot be used (non-finite human position, non-finite laser points, a BA
  refused by :meth:`inject`) is dropped and named in :attr:`TickDiagnostics.rejected`; a known human whose
  detection is invalid keeps its last position instead of vanishing.

The loop does not know whether it drives a simulator or a robot: a caller (the simulator runner, a ROS 2
node) passes :class:`RobotState` and :class:`Perception` values and applies the returned :class:`Command`.
Nothing in here does file I/O, SPARQL or plotting.
"""
from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point

from kgcop.errors import InvalidInput
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.behavior_map import BehaviorMap
from kgcop.runtime.perception import scan_surfaces
from kgcop.runtime.safety import Controller
from kgcop.runtime.state import Command, DetectedHuman, Perception, RobotState

#: Id of the displaceable SA that holds the unclassified laser points.
LASER_SA_ID = "unclassified_laserpoints"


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
    #: inputs refused or dropped since the previous tick (invalid detections, refused injected BAs)
    rejected: list[str] = field(default_factory=list)
    #: what the navigator did (route, leg, status, guidance rebuild time); empty without a navigator
    navigation: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LoopSettings:
    """Watchdog and perception settings of the loop."""

    #: a robot state older than this (s) is stale and forces a safe stop
    max_state_age: float = 0.25
    #: the pose counts as frozen once it stayed bit-for-bit the same while the commands sent meanwhile
    #: should have moved the robot this far (m; turning counts as footprint radius x angle)
    frozen_motion: float = 0.05
    #: a scan older than this (s) counts as a laser dropout
    max_scan_age: float = 0.25
    #: laser points closer than this (m) to a known no-enter area count as explained by it
    classification_margin: float = 0.08
    #: keep at most this many unclassified points (nearest to the robot first) per tick
    max_unclassified_points: int = 200
    #: perception input per tick is bounded: at most this many human detections and laser points are used,
    #: the nearest to the robot (the rest is dropped and named in ``rejected``), so that a flood of input
    #: cannot make every tick late
    max_humans: int = 32
    max_scan_points: int = 10_000
    #: progress monitor: window (s; 0 disables it), path in it that counts as moving (m; turning counted
    #: as footprint radius x angle), and the gain toward the destination (m) that counts as progress
    progress_window: float = 15.0
    progress_min_motion: float = 2.0
    progress_min_gain: float = 0.5


class ControlLoop:
    """Ties the behavior map and the controller together for a real or simulated robot."""

    def __init__(self, behavior_map: BehaviorMap, controller: Controller, priority: Sequence[str],
                 settings: LoopSettings | None = None, navigator: Any = None):
        self.behavior_map = behavior_map
        self.controller = controller
        #: routing and guidance (:class:`kgcop.navigation.Navigator`), or None for the paper's method alone
        self.navigator = navigator
        #: footprint radius (m), from the controller's MPC settings
        self.radius = controller.settings.mpc.radius
        self.priority = tuple(priority)
        self.settings = settings or LoopSettings()
        self._known_humans: set[str] = set()
        self._known_robots: set[str] = set()
        self._laser_sa_present = False
        self._last_state_stamp: float | None = None
        self._last_pose: tuple[float, float, float] | None = None
        self._last_now: float | None = None
        self._expected_motion = 0.0
        self._frozen_pose: tuple[float, float, float] | None = None
        self._noenter_cache_key: Any = None
        self._noenter_static: Any = None
        self._human_bodies: list[tuple[float, float, float]] = []
        #: the behavior areas of the last tick whose map update succeeded
        self._last_good_bas: list[BehaviorArea] = []
        self._rejected: list[str] = []
        #: progress monitor: samples (t, x, y, cumulative motion, distance to the destination or None)
        self._progress: deque[tuple[float, float, float, float, float | None]] = deque()
        self._progress_last: tuple[float, float, float] | None = None
        self._progress_motion = 0.0
        #: with a navigator: the sum of the per-tick gains toward the goal (m), see _check_progress
        self._progress_gain = 0.0
        #: the no_progress reason while the stop is latched, and the map's state it was latched in
        self._no_progress: str | None = None
        self._no_progress_key: Any = None
        self.warm_up()

    def warm_up(self) -> float:
        """Build the MPC problem before the first tick (so the first tick meets its deadline); returns
        the build time (s). COPs that fit the controller's structure floor reuse this problem."""
        from kgcop.runtime.mpc import cop_from_terms
        return self.controller.mpc.prebuild(cop_from_terms([]), self.controller.settings.robot)

    # --- mission-level calls (between ticks) ---------------------------------------------------------
    def set_priority(self, priority: Sequence[str]) -> None:
        """Change the priority between intentions (highest first); takes effect at the next tick."""
        self.priority = tuple(priority)
        self.reset_progress()

    def set_destination(self, goal_id: str) -> None:
        """Make ``goal_id`` the current destination (regenerates the behavior map). With a navigator, the
        goal is reached through a route: its legs become the destination one after the other."""
        if self.navigator is not None:
            self.navigator.set_goal(self.behavior_map, goal_id)
        else:
            self.behavior_map.set_destination(goal_id)
        self.reset_progress()

    def reset_progress(self) -> None:
        """Forget the progress monitor's history and release its ``no_progress`` stop (done by
        :meth:`set_destination` and :meth:`set_priority`; a mission layer may call it to retry)."""
        self._progress.clear()
        self._progress_last = None
        self._progress_motion = 0.0
        self._progress_gain = 0.0
        self._no_progress = None
        self._no_progress_key = None

    def inject(self, ba: Any, lifetime: float | None = None, now: float | None = None, *,
               frame: Sequence[float] | None = None) -> str:
        """Inject a BA in the paper's structure into the behavior map (:meth:`BehaviorMap.inject`) and
        return its id. An invalid BA (NaN coordinates, unknown EB, ...) raises
        :class:`~kgcop.errors.InvalidInput`, leaves the map unchanged and is named in the next tick's
        :attr:`TickDiagnostics.rejected`; the loop carries on."""
        try:
            return self.behavior_map.inject(ba, lifetime=lifetime, now=now, frame=frame)
        except InvalidInput as exc:
            self._rejected.append(f"injected BA refused: {exc.problem.message}")
            raise

    def remove_injected(self, ba_id: str) -> None:
        """Remove the injected BA ``ba_id`` (:meth:`BehaviorMap.remove_injected`)."""
        self.behavior_map.remove_injected(ba_id)

    # --- the tick --------------------------------------------------------------------------------------
    def tick(self, state: RobotState, perception: Perception | None, now: float) -> tuple[Command, TickDiagnostics]:
        """Run one control period at time ``now`` (s) and return the command to apply and diagnostics."""
        started = self.controller.clock()   # the deadline covers the whole tick, perception included
        diag = TickDiagnostics(t=now, rejected=self._rejected)
        self._rejected = []
        t0 = time.perf_counter()
        doubt = self._check_state(state, now)
        bas = self._last_good_bas
        regions = None
        if doubt is None:
            try:
                self.behavior_map.set_robot_pose(state.x, state.y, state.theta, self.radius)
                t1 = time.perf_counter()
                doubt = self._apply_perception(perception, state, now, diag)
                if self.navigator is not None:   # route legs -> destination, guidance field
                    t2 = time.perf_counter()
                    diag.navigation = self.navigator.update(self.behavior_map, state.x, state.y, now,
                                                            self.priority)
                    diag.timings["navigation"] = (time.perf_counter() - t2) * 1e3
                    if "guidance_build_ms" in diag.navigation:   # built off the control thread: not in the tick
                        diag.timings["guidance_build"] = float(diag.navigation["guidance_build_ms"])
                self.behavior_map.update(now)   # the BAs near the robot below, not the whole list
                # only the BAs the robot can reach within the horizon: the monitors select among these
                # (a superset of every monitor's selection), so the cost does not grow with the map
                regions = self.controller.monitor_regions(state.x, state.y)
                bas = self.behavior_map.bas_near(regions.lookahead)
                if self.navigator is not None:   # toward_destination -> the field's descent direction
                    bas = self.navigator.directions(self.behavior_map, bas, state.x, state.y)
                self._last_good_bas = bas
                diag.timings["behavior_map"] = (time.perf_counter() - t1) * 1e3
            except Exception as exc:  # noqa: BLE001 - any failure of the map update must end in a safe stop
                doubt = f"behavior_map_update_failed: {type(exc).__name__}: {exc}"
                bas = self._last_good_bas
            if doubt is None:
                doubt = self._check_progress(state, now)
            else:
                self._progress.clear()   # a gap in the history: start the window again
                self._progress_last = None
        guidance = self.navigator.terminal_guidance if self.navigator is not None else None
        command, info = self.controller.step(state, bas, self.priority, now=now, force_stop=doubt, started=started,
                                             regions=regions, guidance=guidance)
        diag.relevant_bas = list(info.get("relevant_bas", []))
        diag.function_ids = list(info.get("function_ids", []))
        diag.solver_status = str(info.get("solver_status", ""))
        diag.fallback = info.get("fallback")
        for k, v in info.get("timings", {}).items():
            diag.timings[k] = v
        diag.timings["tick"] = (time.perf_counter() - t0) * 1e3
        diag.controller = info
        return command, diag

    def _map_key(self) -> tuple[Any, ...]:
        """What the map holds, as far as releasing a ``no_progress`` stop is concerned."""
        bm = self.behavior_map
        return (bm.destination, bm.generation, bm.injected_ids, frozenset(self._known_humans),
                frozenset(self._known_robots),
                self._laser_sa_present)

    def _check_progress(self, state: RobotState, now: float) -> str | None:
        """The progress monitor: None, or the ``no_progress`` reason while the robot must stand."""
        st = self.settings
        if st.progress_window <= 0:
            return None
        if self._no_progress is not None:
            if self._map_key() == self._no_progress_key:
                return self._no_progress
            self.reset_progress()          # the situation changed: try again
        pose = (state.x, state.y, state.theta)
        step = 0.0
        last = self._progress_last
        if last is not None:
            lx, ly, lth = last
            step = math.hypot(state.x - lx, state.y - ly) + self.radius * abs(math.remainder(state.theta - lth, math.tau))
            self._progress_motion += step
        self._progress_last = pose
        bm = self.behavior_map
        dest = bm.destination
        dist = None
        if self.navigator is not None:
            # with a navigator, progress is the sum over the ticks of the decrease of the distance still to
            # go (the guidance field's cost-to-go, else the distance to the destination), each measured with
            # the field and destination of its tick: a route may lead away from the goal first, and its
            # destination changes from leg to leg. "dist" is then minus that sum.
            if last is not None:
                self._progress_gain += self._gain_step(last[0], last[1], state.x, state.y)
            dist = -self._progress_gain
        elif dest is not None and dest in bm.store:
            dist = float(bm.store.get(dest).geometry.distance(Point(state.x, state.y)))
        samples = self._progress
        samples.append((now, state.x, state.y, self._progress_motion, dist))
        while len(samples) > 2 and samples[1][0] <= now - st.progress_window:
            samples.popleft()
        t0, x0, y0, m0, d0 = samples[0]
        if now - t0 < st.progress_window - 1e-9:
            return None
        motion = self._progress_motion - m0
        if motion < st.progress_min_motion or step < 1e-3:
            return None    # not moving enough, or standing now (then it stands for another reason)
        if dist is not None and d0 is not None:
            gain = d0 - dist
            if gain >= st.progress_min_gain or dist == 0.0:
                return None
            what = f"{gain:.2f} m closer to {dest}" if self.navigator is None else \
                f"{gain:.2f} m closer to {self.navigator.state.goal} along its way"
        else:
            far = max(math.hypot(x - x0, y - y0) for _, x, y, _, _ in samples)
            if far >= st.progress_min_gain:
                return None
            what = f"at most {far:.2f} m away from where it was"
        self._no_progress = (f"no_progress: {motion:.1f} m of motion in the last {now - t0:.0f} s left the robot "
                             f"{what}; standing until the destination, the priority or the map changes")
        self._no_progress_key = self._map_key()
        return self._no_progress

    def _gain_step(self, x0: float, y0: float, x1: float, y1: float) -> float:
        """How much closer (m) the move from (x0, y0) to (x1, y1) took the robot to where it is going:
        the navigator's distance to go, else the distance to the current destination."""
        togo = self.navigator.distance_to_go if self.navigator is not None else None
        if togo is not None:
            a, b = togo(x0, y0), togo(x1, y1)
            if a is not None and b is not None:
                return a - b
        bm = self.behavior_map
        dest = bm.destination
        if dest is None or dest not in bm.store:
            return 0.0
        g = bm.store.get(dest).geometry
        return float(g.distance(Point(x0, y0)) - g.distance(Point(x1, y1)))

    def _check_state(self, state: RobotState, now: float) -> str | None:
        """The state watchdog: None if the state can be trusted, else the reason for a safe stop."""
        vals = (state.x, state.y, state.theta, state.v, state.omega, state.vy, state.stamp)
        if not math.isfinite(now):
            return "clock_not_finite: the loop was given a non-finite time"
        if not all(math.isfinite(v) for v in vals):
            return "state_not_finite"
        if now - state.stamp > self.settings.max_state_age:
            return f"stale_state: odometry is {now - state.stamp:.2f} s old"
        if self._last_state_stamp is not None and state.stamp <= self._last_state_stamp and \
                now > self._last_state_stamp and now - state.stamp > self.settings.max_state_age / 2:
            # a stamp that does not advance while time does: frozen odometry
            return "frozen_state: odometry stamp does not advance"
        pose = (state.x, state.y, state.theta)
        if self._frozen_pose is not None:
            if pose == self._frozen_pose:
                return "frozen_state: the pose does not change although the robot was commanded to move"
            self._frozen_pose = None          # the odometry lives again
            self._expected_motion = 0.0
        if self._last_pose is not None and pose == self._last_pose and self._last_now is not None:
            last = self.controller.last_command
            dt = max(0.0, now - self._last_now)
            self._expected_motion += dt * (math.hypot(last.v, last.vy) + self.radius * abs(last.omega))
            if self._expected_motion > self.settings.frozen_motion:
                self._frozen_pose = pose
                return "frozen_state: the pose does not change although the robot was commanded to move"
        else:
            self._expected_motion = 0.0
        self._last_pose = pose
        self._last_now = now
        self._last_state_stamp = state.stamp
        return None

    def _apply_perception(self, perception: Perception | None, state: RobotState, now: float,
                          diag: TickDiagnostics) -> str | None:
        bm = self.behavior_map
        if perception is None:
            return "no_perception"
        # humans; a known human with an invalid detection keeps its last position
        humans = self._nearest_humans(perception.humans, state, diag)
        seen = set()
        bodies = []
        for h in humans:
            sa_id = f"human_{h.id}"
            if not (math.isfinite(h.x) and math.isfinite(h.y) and math.isfinite(h.radius) and h.radius > 0):
                diag.rejected.append(f"human {h.id}: non-finite or non-positive detection dropped")
                if sa_id in self._known_humans:
                    seen.add(sa_id)
                    c = bm.store.get(sa_id).geometry
                    bodies.append((c.centroid.x, c.centroid.y, math.sqrt(c.area / math.pi)))
                continue
            geom = Point(h.x, h.y).buffer(h.radius, quad_segs=8)
            seen.add(sa_id)
            bodies.append((h.x, h.y, h.radius))
            if sa_id in self._known_humans:
                bm.update_displaceable(sa_id, geom)
            else:
                bm.add_displaceable(sa_id, "Human", geom)
                self._known_humans.add(sa_id)
        for gone in self._known_humans - seen:
            bm.remove_displaceable(gone)
        self._known_humans = seen
        self._human_bodies = bodies
        robot_contact = self._apply_robots(perception, state, diag, bodies)
        touching = [h.id for h in humans if (h.x, h.y, h.radius) in bodies
                    and math.hypot(h.x - state.x, h.y - state.y) < h.radius + self.radius]
        if touching:
            # a person in contact with the footprint: stop; the laser cannot see past a person that close
            # and the person's comfort zone, which now contains the robot, no longer bounds its way out
            return f"human_contact: {', '.join(touching)} touches the robot"
        if robot_contact:
            return f"robot_contact: {', '.join(robot_contact)} touches the robot"
        # laser
        if perception.scan is None or not math.isfinite(perception.stamp) or \
                now - perception.stamp > self.settings.max_scan_age:
            return "laser_dropout"
        pts = np.asarray(perception.scan, dtype=float).reshape(-1, 2)
        finite = np.isfinite(pts).all(axis=1)
        if not finite.all():
            if not finite.any():
                return "laser_dropout: no finite point in the scan"
            diag.rejected.append(f"laser: {int((~finite).sum())} non-finite point(s) dropped")
            pts = pts[finite]
        n = self.settings.max_scan_points
        if len(pts) > n:
            d2 = (pts[:, 0] - state.x) ** 2 + (pts[:, 1] - state.y) ** 2
            keep = np.sort(np.argpartition(d2, n - 1)[:n])   # the nearest n, still in beam order
            diag.rejected.append(f"laser: {len(pts) - n} point(s) beyond the {n} nearest dropped")
            pts = pts[keep]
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

    def _apply_robots(self, perception: Perception, state: RobotState, diag: TickDiagnostics,
                      bodies: list[tuple[float, float, float]]) -> list[str]:
        """The other robots of a fleet as ``kg:OtherRobot`` SAs (``other_robot_<id>``; at most
        ``settings.max_humans``, the nearest, like people); their bodies explain laser points (appended to
        ``bodies``). Returns the ids of robots whose footprint touches this one's."""
        bm = self.behavior_map
        valid = [r for r in perception.robots
                 if math.isfinite(r.x) and math.isfinite(r.y) and math.isfinite(r.radius) and r.radius > 0]
        if len(valid) < len(perception.robots):
            diag.rejected.append(f"robots: {len(perception.robots) - len(valid)} non-finite detection(s) dropped")
        valid.sort(key=lambda r: (r.x - state.x) ** 2 + (r.y - state.y) ** 2)
        valid = valid[:self.settings.max_humans]
        seen: set[str] = set()
        for r in valid:
            sa_id = f"other_robot_{r.id}"
            geom = Point(r.x, r.y).buffer(r.radius, quad_segs=8)
            seen.add(sa_id)
            bodies.append((r.x, r.y, r.radius))
            if sa_id in self._known_robots:
                bm.update_displaceable(sa_id, geom)
            else:
                bm.add_displaceable(sa_id, "OtherRobot", geom)
                self._known_robots.add(sa_id)
        for gone in self._known_robots - seen:
            bm.remove_displaceable(gone)
        self._known_robots = seen
        return [r.id for r in valid if math.hypot(r.x - state.x, r.y - state.y) < r.radius + self.radius]

    def _nearest_humans(self, humans: Sequence[DetectedHuman], state: RobotState,
                        diag: TickDiagnostics) -> Sequence[DetectedHuman]:
        """At most ``settings.max_humans`` detections, the nearest to the robot (a known person with an
        invalid detection counts at its last position, an unknown one last); the others are dropped and
        named in ``diag.rejected``."""
        n = self.settings.max_humans
        if len(humans) <= n:
            return humans
        store = self.behavior_map.store

        def distance(h: DetectedHuman) -> float:
            d = math.hypot(h.x - state.x, h.y - state.y)
            if math.isfinite(d):
                return d
            sa_id = f"human_{h.id}"
            if sa_id in self._known_humans:
                return float(store.get(sa_id).geometry.distance(Point(state.x, state.y)))
            return math.inf
        kept = sorted(humans, key=distance)[:n]
        diag.rejected.append(f"humans: {len(humans) - n} detection(s) beyond the {n} nearest dropped")
        return kept

    def _unclassified(self, pts: np.ndarray, state: RobotState) -> np.ndarray:
        """Scan points that nothing known explains: not within ``classification_margin`` of a static
        no-enter BA (one of a non-continuous SB: walls, pillars, ...) nor of a detected human's body.

        Areas derived from displaceable SAs (a human's comfort zone, earlier laser points) and injected
        BAs explain nothing: they protect only their own interior, and an obstacle that happens to lie
        partly inside one (a bin a person walks past) must stay visible as a whole."""
        if len(pts) == 0:
            return pts
        margin = self.settings.classification_margin
        bm = self.behavior_map
        # the static no-enter BAs that can explain a point: those within the margin of the scan's bounding
        # box (the behavior map's index), so that the cost does not grow with the map; their union is kept
        # while the map does not regenerate (the BAs of non-continuous SBs change only then) and the same
        # BAs are near
        reach = shapely.box(*pts.min(axis=0), *pts.max(axis=0)).buffer(margin + 1e-6, join_style="mitre")
        keep_out = self.controller.spec.keep_out_types
        static = [ba for ba in bm.bas_near(reach) if ba.EB_type in keep_out and ba.semantic_behavior is not None
                  and not bm.is_continuous(ba.semantic_behavior)]
        key = (bm.generation, tuple(ba.id for ba in static))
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
        for hx, hy, hr in self._human_bodies:
            explained |= (pts[:, 0] - hx) ** 2 + (pts[:, 1] - hy) ** 2 <= (hr + margin) ** 2
        rest = pts[~explained]
        n = self.settings.max_unclassified_points
        if len(rest) > n:
            d2 = (rest[:, 0] - state.x) ** 2 + (rest[:, 1] - state.y) ** 2
            rest = rest[np.sort(np.argsort(d2)[:n])]  # the nearest n, still in beam order
        return rest
