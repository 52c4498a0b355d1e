"""The simulated world: static obstacles, a robot with a circular footprint, scripted humans.

This module is the simulator's ground truth. It knows nothing about kgcop's controller (it imports only the value
types of :mod:`kgcop.runtime.state`, never the loop, the controller or the behavior map): the control loop sees it only through the robot
state and the simulated laser scan, and the run metrics (:mod:`kgcop.sim.metrics`) measure collisions and
clearances from its geometry, not from what the controller believes.

Frames and units
----------------
* All positions are metres in the **map frame** (the frame of the semantic map's WKT / GeoJSON coordinates).
* ``theta`` is the robot heading in radians, counter-clockwise from the map's +x axis, wrapped to (-pi, pi].
* Commands are velocities in the **robot frame** (x forward, y left): unicycle ``(v, omega)`` in m/s and
  rad/s; holonomic ``(vx, vy, omega)``.
* Time is seconds of simulated time.

Integration is exact for a command held constant over the step (zero-order hold): the robot-frame velocity
rotates with the heading, so the displacement is ``dt * sinc(omega*dt/2) * R(theta + omega*dt/2) @ (vx, vy)``,
which for a unicycle (``vy = 0``) is the exact circular arc, with no Euler error at any ``omega``.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon
from shapely.geometry.base import BaseGeometry

from kgcop.runtime.state import RobotState

#: Conventional obstacle kinds. ``kind`` is a free lower-case string; these are the ones kgcop's scenarios use.
KIND_WALL = "wall"
KIND_PILLAR = "pillar"
#: an obstacle unknown to the semantic map: only the laser sees it (e.g. the trash bin of §5.2.4).
KIND_UNKNOWN = "unknown"
#: the kind under which scripted humans are reported by :meth:`World.clearance` and collisions.
KIND_HUMAN = "human"
#: kind of another robot of a fleet (a moving disc; contacts with it are robot-robot contacts)
KIND_ROBOT = "robot"

Kinematics = Literal["unicycle", "holonomic"]
KINEMATICS: tuple[str, ...] = ("unicycle", "holonomic")

#: default radius of a scripted human's disc (m).
HUMAN_RADIUS = 0.25


def wrap_angle(a: float) -> float:
    """``a`` (rad) wrapped to the interval (-pi, pi]."""
    w = math.remainder(a, math.tau)
    return math.pi if w == -math.pi else w


def _sinc(u: float) -> float:
    """sin(u)/u, stable near 0."""
    if abs(u) < 1e-4:
        return 1.0 - u * u / 6.0
    return math.sin(u) / u


def integrate_pose(x: float, y: float, theta: float, vx: float, vy: float, omega: float,
                   dt: float) -> tuple[float, float, float]:
    """Exact pose after holding robot-frame velocity ``(vx, vy, omega)`` for ``dt`` seconds.

    ``(x, y)`` in m (map frame), ``theta`` in rad, ``vx, vy`` in m/s (robot frame), ``omega`` in rad/s.
    A unicycle is ``vy = 0``: the result is the point on the circular arc of radius ``vx/omega``.
    Returns ``(x, y, theta)`` with theta wrapped to (-pi, pi].
    """
    half = 0.5 * omega * dt
    k = dt * _sinc(half)
    c, s = math.cos(theta + half), math.sin(theta + half)
    return (x + k * (c * vx - s * vy), y + k * (s * vx + c * vy), wrap_angle(theta + omega * dt))


@dataclass(frozen=True)
class OtherRobot:
    """Another robot of a fleet as this robot's world sees it: id, centre (m, map frame), footprint radius."""

    id: str
    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle: an id, a kind (``"wall"``, ``"pillar"``, ``"unknown"``, ...) and a polygon (map frame, m).

    A :class:`~shapely.geometry.MultiPolygon` is accepted and kept as is (e.g. a wall SA in several pieces).
    """

    id: str
    kind: str
    polygon: Polygon | MultiPolygon

    def __post_init__(self) -> None:
        if not isinstance(self.polygon, (Polygon, MultiPolygon)):
            raise TypeError(f"obstacle {self.id}: geometry must be a shapely Polygon or MultiPolygon, "
                            f"got {type(self.polygon).__name__}")
        if self.polygon.is_empty or self.polygon.area <= 0.0:
            raise ValueError(f"obstacle {self.id}: polygon is empty or has no area")
        if not self.polygon.is_valid:
            raise ValueError(f"obstacle {self.id}: polygon is not valid ({shapely.is_valid_reason(self.polygon)})")
        if not self.kind or not isinstance(self.kind, str):
            raise ValueError(f"obstacle {self.id}: kind must be a non-empty string")


@dataclass(frozen=True)
class HumanState:
    """A scripted human at one instant: centre ``(x, y)`` (m, map frame), velocity ``(vx, vy)`` (m/s, map
    frame) and disc radius (m)."""

    id: str
    x: float
    y: float
    vx: float
    vy: float
    radius: float

    @property
    def disc(self) -> Polygon:
        """The human's disc as a polygon (32 segments per circle)."""
        return Point(self.x, self.y).buffer(self.radius, quad_segs=8)


@dataclass(frozen=True)
class ScriptedHuman:
    """A human that walks a polyline once at constant speed, then stays at its last point.

    ``path``: vertices (m, map frame); ``speed``: m/s along the path; ``start``: time (s) at which walking
    begins. Before ``start`` the human stands at ``path[0]``, visible and collidable if
    ``present_before_start`` (the default), absent otherwise. A one-point path is a standing human.
    ``waits``: optional dwell time (s) at each vertex, one per vertex (e.g. a person who stops to talk).
    """

    id: str
    path: tuple[tuple[float, float], ...]
    speed: float = 1.0
    start: float = 0.0
    radius: float = HUMAN_RADIUS
    present_before_start: bool = True
    waits: tuple[float, ...] = ()
    _cum: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        path = tuple((float(p[0]), float(p[1])) for p in self.path)
        if not path:
            raise ValueError(f"human {self.id}: path needs at least one point")
        if not all(math.isfinite(c) for p in path for c in p):
            raise ValueError(f"human {self.id}: path coordinates must be finite")
        if not (self.speed > 0 and math.isfinite(self.speed)):
            raise ValueError(f"human {self.id}: speed must be a positive number of m/s")
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise ValueError(f"human {self.id}: radius must be a positive number of m")
        if not math.isfinite(self.start):
            raise ValueError(f"human {self.id}: start must be a finite time in s")
        waits = tuple(float(w) for w in self.waits)
        if waits and (len(waits) != len(path) or not all(math.isfinite(w) and w >= 0 for w in waits)):
            raise ValueError(f"human {self.id}: waits needs one finite time >= 0 (s) per path vertex")
        object.__setattr__(self, "waits", waits)
        cum = [0.0]
        for (x0, y0), (x1, y1) in itertools.pairwise(path):
            cum.append(cum[-1] + math.hypot(x1 - x0, y1 - y0))
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "_cum", tuple(cum))

    @property
    def length(self) -> float:
        """Length of the path (m)."""
        return self._cum[-1]

    @property
    def end_time(self) -> float:
        """Time (s) at which the human reaches the end of its path (dwell times included)."""
        return self.start + self.length / self.speed + sum(self.waits[:-1])

    def present(self, t: float) -> bool:
        """Whether the human exists in the world at time ``t`` (s)."""
        return self.present_before_start or t >= self.start

    def walking(self, t: float) -> bool:
        """Whether the human is moving at time ``t`` (s)."""
        return self._progress(t)[1]

    def _progress(self, t: float) -> tuple[float, bool]:
        """Arc length walked (m) at time ``t`` (s) and whether the human is moving then."""
        tau = t - self.start
        if tau <= 0.0:
            return 0.0, False
        if not self.waits:
            s = self.speed * tau
            return min(s, self.length), s < self.length
        clock = 0.0
        for i, w in enumerate(self.waits):
            if tau < clock + w:
                return self._cum[i], False
            clock += w
            if i == len(self.path) - 1:
                break
            seg_t = (self._cum[i + 1] - self._cum[i]) / self.speed
            if tau < clock + seg_t:
                return self._cum[i] + (tau - clock) * self.speed, True
            clock += seg_t
        return self.length, False

    def _locate(self, t: float) -> tuple[float, float, float, float]:
        s, moving = self._progress(t)
        i = int(np.searchsorted(self._cum, s, side="right")) - 1
        i = min(max(i, 0), len(self.path) - 2) if len(self.path) > 1 else 0
        if len(self.path) == 1:
            return (*self.path[0], 0.0, 0.0)
        (x0, y0), (x1, y1) = self.path[i], self.path[i + 1]
        seg = self._cum[i + 1] - self._cum[i]
        if seg <= 0.0:
            return (x0, y0, 0.0, 0.0)
        f = (s - self._cum[i]) / seg
        ux, uy = (x1 - x0) / seg, (y1 - y0) / seg
        return (x0 + f * (x1 - x0), y0 + f * (y1 - y0),
                ux * self.speed if moving else 0.0, uy * self.speed if moving else 0.0)

    def position(self, t: float) -> tuple[float, float]:
        """Centre (m, map frame) at time ``t`` (s)."""
        x, y, _, _ = self._locate(t)
        return (x, y)

    def state(self, t: float) -> HumanState:
        """Position and velocity at time ``t`` (s)."""
        x, y, vx, vy = self._locate(t)
        return HumanState(self.id, x, y, vx, vy, self.radius)


@dataclass(frozen=True)
class Contact:
    """An overlap of the robot footprint with an obstacle or a human.

    ``depth`` (m, > 0) is how far the footprint penetrates: ``radius - signed distance(centre, body)``.
    """

    id: str
    kind: str
    depth: float


@dataclass(frozen=True)
class BodyClearance:
    """Signed clearance (m) between the robot footprint and one body (obstacle or human): the distance
    between the footprint disc and the body, negative when they overlap (minus the penetration depth)."""

    id: str
    kind: str
    clearance: float


def _command_components(command: Any, kinematics: str) -> tuple[float, float, float]:
    """(vx, vy, omega) from a sequence or an object with attributes, for the given kinematics."""
    if isinstance(command, (Sequence, np.ndarray)) and not isinstance(command, str):
        vals = [float(c) for c in command]
        if kinematics == "unicycle":
            if len(vals) != 2:
                raise ValueError(f"a unicycle command is (v, omega); got {len(vals)} values")
            return (vals[0], 0.0, vals[1])
        if len(vals) != 3:
            raise ValueError(f"a holonomic command is (vx, vy, omega) in the robot frame; got {len(vals)} values")
        return (vals[0], vals[1], vals[2])
    omega = float(command.omega)
    if kinematics == "unicycle":
        if float(getattr(command, "vy", 0.0) or 0.0) != 0.0:
            raise ValueError("a unicycle robot cannot follow a command with a sideways component vy")
        return (float(command.v), 0.0, omega)
    vx = float(command.vx) if hasattr(command, "vx") else float(command.v)
    return (vx, float(getattr(command, "vy", 0.0) or 0.0), omega)


class World:
    """The simulated world: static obstacles, scripted humans and one robot with a circular footprint.

    Parameters
    ----------
    obstacles:
        static obstacles (walls and pillars of the map, plus obstacles unknown to the map).
    humans:
        scripted humans.
    start:
        initial pose ``(x, y, theta)`` (m, m, rad; map frame).
    radius:
        radius of the robot's circular footprint (m).
    kinematics:
        ``"unicycle"`` (command ``(v, omega)``) or ``"holonomic"`` (command ``(vx, vy, omega)``, robot frame).
    limits:
        optional ``(v_max, omega_max)`` (m/s, rad/s): the drives saturate the command there (a holonomic
        robot's ``|(vx, vy)|`` is scaled down to ``v_max``); ``None`` applies commands as given.
    dt:
        default step (s) of :meth:`step`.
    t0:
        initial time (s).
    """

    def __init__(self, obstacles: Iterable[Obstacle] = (), humans: Iterable[ScriptedHuman] = (), *,
                 start: Sequence[float] = (0.0, 0.0, 0.0), radius: float = 0.3,
                 kinematics: Kinematics = "unicycle", limits: Sequence[float] | None = None,
                 dt: float = 0.1, t0: float = 0.0) -> None:
        if kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, got {kinematics!r}")
        if not (radius > 0 and math.isfinite(radius)):
            raise ValueError("robot radius must be a positive number of m")
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError("dt must be a positive number of s")
        if limits is not None:
            limits = (float(limits[0]), float(limits[1]))
            if not all(v > 0 and math.isfinite(v) for v in limits):
                raise ValueError("limits (v_max, omega_max) must be positive numbers")
        self.radius = float(radius)
        self.kinematics: str = kinematics
        self.limits: tuple[float, float] | None = limits
        self.dt = float(dt)
        self._obstacles: list[Obstacle] = []
        self._humans: list[ScriptedHuman] = []
        self._ids: set[str] = set()   # of obstacles and humans: a map of 100,000 bodies is added in O(n)
        self.geometry_version = 0
        self._t_base = float(t0)
        self._k = 0
        x, y, th = (float(v) for v in start)
        self._state = RobotState(x, y, wrap_angle(th), stamp=self._t_base)
        self._previous: RobotState | None = None
        self._cache: tuple[int, np.ndarray, np.ndarray, list[Obstacle]] | None = None
        #: the other robots of a fleet, as moving discs (set by the fleet runner before each step)
        self._others: list[OtherRobot] = []
        for o in obstacles:
            self.add_obstacle(o)
        for h in humans:
            self.add_human(h)

    # ------------------------------------------------------------------ contents
    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The static obstacles, in insertion order."""
        return tuple(self._obstacles)

    @property
    def humans(self) -> tuple[ScriptedHuman, ...]:
        """The scripted humans, in insertion order."""
        return tuple(self._humans)

    def _check_new_id(self, id_: str) -> None:
        if id_ in self._ids:
            raise ValueError(f"the world already has a body with id {id_!r}")
        self._ids.add(id_)

    def add_obstacle(self, obstacle: Obstacle) -> None:
        """Add a static obstacle (ids are unique across obstacles and humans)."""
        self._check_new_id(obstacle.id)
        self._obstacles.append(obstacle)
        self.geometry_version += 1

    def remove_obstacle(self, obstacle_id: str) -> None:
        """Remove the obstacle with this id (KeyError if there is none)."""
        for i, o in enumerate(self._obstacles):
            if o.id == obstacle_id:
                del self._obstacles[i]
                self._ids.discard(obstacle_id)
                self.geometry_version += 1
                return
        raise KeyError(obstacle_id)

    def add_human(self, human: ScriptedHuman) -> None:
        """Add a scripted human (ids are unique across obstacles and humans)."""
        self._check_new_id(human.id)
        self._humans.append(human)

    def _obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray, list[Obstacle]]:
        """(geometries, kinds, obstacles) as arrays, rebuilt when the obstacle set changes; prepared for speed."""
        if self._cache is None or self._cache[0] != self.geometry_version:
            geoms = np.array([o.polygon for o in self._obstacles], dtype=object)
            shapely.prepare(geoms)
            kinds = np.array([o.kind for o in self._obstacles], dtype=object)
            self._cache = (self.geometry_version, geoms, kinds, list(self._obstacles))
        return self._cache[1], self._cache[2], self._cache[3]

    # ------------------------------------------------------------------ time and state
    @property
    def t(self) -> float:
        """Current simulated time (s)."""
        return self._state.stamp

    @property
    def state(self) -> RobotState:
        """The robot's current state (pose in the map frame, last applied velocity in the robot frame)."""
        return self._state

    @property
    def previous_state(self) -> RobotState | None:
        """The state before the last :meth:`step` (the pose the controller acted on), or None before any step."""
        return self._previous

    def set_pose(self, x: float, y: float, theta: float) -> None:
        """Teleport the robot (m, m, rad; map frame) without advancing time; velocities are reset to 0 and
        :attr:`previous_state` is cleared (a teleport is not a motion)."""
        self._state = RobotState(float(x), float(y), wrap_angle(float(theta)), stamp=self.t)
        self._previous = None

    def saturate(self, vx: float, vy: float, omega: float) -> tuple[float, float, float]:
        """The robot-frame velocity the drives actually apply for a command (limits, if any)."""
        if self.limits is None:
            return (vx, vy, omega)
        v_max, w_max = self.limits
        speed = math.hypot(vx, vy)
        if speed > v_max:
            vx, vy = vx * v_max / speed, vy * v_max / speed
        return (vx, vy, min(max(omega, -w_max), w_max))

    def step(self, command: Any, dt: float | None = None) -> RobotState:
        """Hold ``command`` for ``dt`` seconds (default :attr:`dt`), advance time and move the humans.

        ``command`` is a sequence ``(v, omega)`` (unicycle) or ``(vx, vy, omega)`` (holonomic), robot frame,
        m/s and rad/s, or an object with attributes ``v``/``omega`` (resp. ``vx``, ``vy``, ``omega``). It is
        saturated at :attr:`limits` if set. The robot moves through obstacles: collisions are measured, not
        prevented. Returns the new state, whose ``vx, vy, omega`` are the velocities actually applied.
        Raises ``ValueError`` for a non-finite command or a non-positive ``dt``.
        """
        dt = self.dt if dt is None else float(dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of s, got {dt!r}")
        vx, vy, omega = _command_components(command, self.kinematics)
        if not all(math.isfinite(c) for c in (vx, vy, omega)):
            raise ValueError(f"command must be finite, got {(vx, vy, omega)} (vx, vy, omega)")
        vx, vy, omega = self.saturate(vx, vy, omega)
        s = self._state
        x, y, th = integrate_pose(s.x, s.y, s.theta, vx, vy, omega, dt)
        if dt == self.dt:
            self._k += 1
        else:
            self._t_base, self._k = s.stamp + dt, 0
        t = self._t_base + self._k * self.dt
        self._previous = s
        self._state = RobotState(x, y, th, v=vx, omega=omega, stamp=t, vy=vy)
        return self._state

    # ------------------------------------------------------------------ geometry truth
    def footprint(self, quad_segs: int = 16) -> Polygon:
        """The robot's footprint disc as a polygon (``4*quad_segs`` segments). Exact distance queries below
        use the true disc, not this polygon."""
        return Point(self._state.x, self._state.y).buffer(self.radius, quad_segs=quad_segs)

    def set_other_robots(self, others: Iterable[OtherRobot]) -> None:
        """The other robots of a fleet now (their footprint discs): the laser sees them, the clearances and
        contacts count them (kind :data:`KIND_ROBOT`)."""
        self._others = list(others)

    @property
    def other_robots(self) -> tuple[OtherRobot, ...]:
        """The other robots of a fleet, as last set."""
        return tuple(self._others)

    def visible_robots(self, max_range: float = 8.0, occlusion: bool = True) -> list[OtherRobot]:
        """Ground-truth detection of the other robots (centre within ``max_range`` m and, with
        ``occlusion``, in sight of the robot's centre past the static obstacles)."""
        s = self._state
        geoms, _, _ = self._obstacle_arrays()
        out = []
        for o in self._others:
            if math.hypot(o.x - s.x, o.y - s.y) > max_range:
                continue
            if occlusion and len(geoms) and shapely.intersects(geoms, LineString([(s.x, s.y), (o.x, o.y)])).any():
                continue
            out.append(o)
        return out

    def human_states(self, t: float | None = None) -> list[HumanState]:
        """States of the humans present at time ``t`` (s; default now)."""
        t = self.t if t is None else t
        return [h.state(t) for h in self._humans if h.present(t)]

    def clearances(self) -> list[BodyClearance]:
        """Signed clearance (m) of the robot footprint to every obstacle and present human, in the order
        obstacles then humans. Negative values are overlaps (penetration depth)."""
        s, r = self._state, self.radius
        out: list[BodyClearance] = []
        geoms, _, obstacles = self._obstacle_arrays()
        if len(geoms):
            d = shapely.distance(geoms, Point(s.x, s.y))
            inside = d == 0.0
            if inside.any():
                # centre inside: signed distance is minus the distance to the boundary
                for i in np.flatnonzero(inside):
                    d[i] = -shapely.distance(geoms[i].boundary, Point(s.x, s.y))
            out.extend(BodyClearance(o.id, o.kind, float(di) - r) for o, di in zip(obstacles, d))
        for h in self.human_states():
            out.append(BodyClearance(h.id, KIND_HUMAN, math.hypot(h.x - s.x, h.y - s.y) - h.radius - r))
        for o in self._others:
            out.append(BodyClearance(o.id, KIND_ROBOT, math.hypot(o.x - s.x, o.y - s.y) - o.radius - r))
        return out

    def footprint_collisions(self, tolerance: float = 0.0) -> list[Contact]:
        """Bodies the robot footprint overlaps now by more than ``tolerance`` (m) of penetration."""
        return [Contact(c.id, c.kind, -c.clearance) for c in self.clearances() if -c.clearance > tolerance]

    def clearance(self, kinds: Iterable[str] | None = None) -> dict[str, float]:
        """Minimum signed clearance (m) from the footprint to each kind of body (``"wall"``, ``"pillar"``,
        ``"unknown"``, ``"human"``, ...), restricted to ``kinds`` if given. Kinds with no body present are
        absent from the result. Negative = overlap."""
        want = None if kinds is None else set(kinds)
        best: dict[str, float] = {}
        for c in self.clearances():
            if want is not None and c.kind not in want:
                continue
            if c.clearance < best.get(c.kind, math.inf):
                best[c.kind] = c.clearance
        return best

    def inside(self, polygon: BaseGeometry, *, centre_only: bool = False) -> bool:
        """Whether the robot footprint lies entirely inside ``polygon`` (map frame), or only its centre when
        ``centre_only``. The footprint test is exact for the disc: centre inside and at least ``radius`` from
        the boundary."""
        s = self._state
        p = Point(s.x, s.y)
        if not polygon.covers(p):
            return False
        return centre_only or polygon.boundary.distance(p) >= self.radius

    def overlaps(self, polygon: BaseGeometry, tolerance: float = 0.0) -> bool:
        """Whether the footprint disc overlaps ``polygon`` by more than ``tolerance`` (m) of penetration."""
        s = self._state
        p = Point(s.x, s.y)
        d = polygon.distance(p)
        if d == 0.0 and polygon.area > 0:
            d = -polygon.boundary.distance(p)
        return self.radius - d > tolerance

    def visible_humans(self, max_range: float = 8.0, fov: float = math.tau,
                       occlusion: bool = True) -> list[HumanState]:
        """Ground-truth human detection: present humans whose centre is within ``max_range`` (m) and within
        the field of view ``fov`` (rad, centred on the heading), and, if ``occlusion``, whose centre can be
        seen from the robot's centre without crossing a static obstacle. A stand-in for the paper's camera
        detector (YOLO); the controller receives these as Human SAs."""
        s = self._state
        out = []
        geoms, _, _ = self._obstacle_arrays()
        for h in self.human_states():
            dx, dy = h.x - s.x, h.y - s.y
            if math.hypot(dx, dy) > max_range:
                continue
            if fov < math.tau and abs(wrap_angle(math.atan2(dy, dx) - s.theta)) > fov / 2:
                continue
            if occlusion and len(geoms):
                sight = LineString([(s.x, s.y), (h.x, h.y)])
                if shapely.intersects(geoms, sight).any():
                    continue
            out.append(h)
        return out
