"""Per-run metrics measured from the simulator's geometry, not from the controller's belief.

Use one :class:`RunMetrics` per run. After every :meth:`World.step <kgcop.sim.world.World.step>` call
:meth:`RunMetrics.record_tick` with the world, the behavior areas the controller used for that step, the
command it sent and its diagnostics; call :meth:`RunMetrics.record_goal` when a goal counts as reached. At
the end :meth:`RunMetrics.summary` returns a JSON-serialisable dict with stable keys.

What is measured on each tick
-----------------------------
* **collisions**: the robot's footprint disc overlaps a static obstacle or a human by more than
  ``contact_tolerance`` (m), at the pose after the step.
* **no-enter entries**: the footprint overlaps a ``no_enter`` BA (by more than ``contact_tolerance``) after
  the step but did not overlap that same polygon at the pose before the step: the robot's motion took it in.
  A no-enter area that appears on top of the robot (it overlaps both poses, e.g. a human walking into a
  standing robot, or the robot starting inside one) is counted as ``appeared_on_robot``, not as an entry.
* **speed-limit excesses**: for every ``avoid`` or ``drive`` BA that contains the robot's centre at the pose
  before the step (the one the controller acted on), the velocity actually applied during the step exceeds
  the BA's ``translational speed limit`` (m/s, compared with ``|(vx, vy)|``) or ``rotational speed limit``
  (rad/s, compared with ``|omega|``) by more than the tolerance. The same check on the commanded velocity,
  if given, is reported as ``commanded_ticks``. All avoid/drive BAs passed in are checked, including ones
  Algorithm 3 dismissed for their lower-priority intention: pass only the BAs that should bind if you want
  a pass/fail figure.
* **clearance**: the signed distance between footprint and each kind of body (negative = overlap).

Summary keys (format ``kgcop-run-metrics/1``)
---------------------------------------------
Times are s of simulated time, "first" times are null when the event never happened, lengths m.

* ``format``: ``"kgcop-run-metrics/1"``.
* ``ticks``: number of recorded ticks; ``sim_time``: time of the last one; ``distance``: path length of the
  robot's centre, from the pose before the first recorded step.
* ``goals_reached``: ``[{"id", "t"}, ...]`` in the order reached.
* ``collisions``: ``ticks``, ``first_time``, ``max_depth``, ``by_kind`` {kind: {``ticks``, ``first_time``,
  ``max_depth``}}, ``by_id`` {body id: ticks}.
* ``no_enter``: ``entries``, ``first_time``, ``ticks_inside`` (ticks overlapping any no-enter BA),
  ``appeared_on_robot``, ``events`` (the first ``max_events`` of ``{"t", "id", "what"}``, ``what`` being
  ``"entry"`` or ``"appeared_on_robot"``).
* ``speed_limit_excess``: ``avoid`` and ``drive``, each ``ticks``, ``commanded_ticks``, ``first_time``,
  ``max_excess_v`` (m/s), ``max_excess_omega`` (rad/s), ``by_area`` {BA id: ticks}.
* ``min_clearance`` {kind: m} and ``min_clearance_time`` {kind: s}: kinds are ``wall``, ``pillar``,
  ``unknown``, ``human``, ... (only kinds present in the world).
* ``tick_time_ms``: ``n``, ``median``, ``p95``, ``max``, ``mean`` (wall clock, ms; null if never recorded);
  ``stage_time_ms`` {stage: the same statistics}.
* ``solver``: ``solves``, ``failures``, ``first_failure_time``, ``failures_by_status`` {status: count},
  ``fallbacks``, ``fallbacks_by_cause`` {cause: count}.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from kgcop.sim.world import Contact, World

FORMAT = "kgcop-run-metrics/1"

TRANSLATIONAL_LIMIT = "translational speed limit"
ROTATIONAL_LIMIT = "rotational speed limit"
#: the bundled knowledge's roles (kgcop.runtime.spec.ControlSpec): EB types whose areas must not be entered,
#: and those whose speed limits are checked; the runner passes the roles of the knowledge it runs
KEEP_OUT_EB_TYPES = ("no_enter",)
LIMITED_EB_TYPES = ("avoid", "drive")


class AreaLike(Protocol):
    """What metrics need of a behavior area (satisfied by :class:`kgcop.runtime.behavior_area.BehaviorArea`)."""

    id: str
    EB_type: str

    @property
    def polygon(self) -> BaseGeometry: ...

    def parameter(self, ptype: str, default: Any = None) -> Any: ...


@dataclass(frozen=True)
class TickRecord:
    """What one tick measured: ``t`` (s), footprint ``contacts``, ids of no-enter BAs entered, and
    ``(BA id, EB_type)`` of the speed limits exceeded. Handy for per-tick CSV columns."""

    t: float
    contacts: tuple[Contact, ...]
    no_enter_entries: tuple[str, ...]
    speed_excess: tuple[tuple[str, str], ...]


def _penetration(poly: BaseGeometry, x: float, y: float, r: float) -> float:
    """How far (m) a disc of radius ``r`` at ``(x, y)`` penetrates ``poly`` (<= 0: no overlap)."""
    p = Point(x, y)
    d = poly.distance(p)
    if d == 0.0 and poly.area > 0:
        d = -poly.boundary.distance(p)
    return r - d


def _stats_ms(values: Sequence[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "median": None, "p95": None, "max": None, "mean": None}
    a = np.asarray(values, dtype=float) * 1e3
    return {"n": int(a.size), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max()), "mean": float(a.mean())}


def _num(v: Any) -> float | None:
    """A JSON-safe float: None for None, inf or nan."""
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


class _Excess:
    def __init__(self) -> None:
        self.ticks = 0
        self.commanded_ticks = 0
        self.first_time: float | None = None
        self.max_v = 0.0
        self.max_w = 0.0
        self.by_area: Counter[str] = Counter()

    def to_dict(self) -> dict[str, Any]:
        return {"ticks": self.ticks, "commanded_ticks": self.commanded_ticks, "first_time": self.first_time,
                "max_excess_v": self.max_v, "max_excess_omega": self.max_w, "by_area": dict(self.by_area)}


class RunMetrics:
    """Accumulates the metrics of one run (see the module docstring for definitions and summary keys).

    ``contact_tolerance`` (m): penetration below this is not a collision or no-enter overlap (controllers
    that keep the footprint exactly on a boundary touch it within solver tolerance).
    ``speed_tolerance`` (m/s) and ``omega_tolerance`` (rad/s): allowed excess over a BA's limits.
    ``max_events``: how many individual no-enter events the summary lists.
    """

    def __init__(self, *, contact_tolerance: float = 1e-3, speed_tolerance: float = 1e-3,
                 omega_tolerance: float = 1e-3, max_events: int = 100,
                 keep_out_types: Iterable[str] = KEEP_OUT_EB_TYPES,
                 limited_types: Iterable[str] = LIMITED_EB_TYPES) -> None:
        self.keep_out_types = frozenset(keep_out_types)
        self.limited_types = tuple(sorted(set(limited_types) - self.keep_out_types))
        self.contact_tolerance = contact_tolerance
        self.speed_tolerance = speed_tolerance
        self.omega_tolerance = omega_tolerance
        self.max_events = max_events
        self.ticks = 0
        self.sim_time = 0.0
        self.distance = 0.0
        self._last_xy: tuple[float, float] | None = None
        self.goals: list[tuple[str, float]] = []
        # collisions
        self.collision_ticks = 0
        self.collision_first: float | None = None
        self.collision_depth = 0.0
        self.by_kind: dict[str, dict[str, Any]] = {}
        self.by_id: Counter[str] = Counter()
        # no-enter
        self.entries = 0
        self.entry_first: float | None = None
        self.ticks_inside = 0
        self.appeared = 0
        self.no_enter_events: list[dict[str, Any]] = []
        self._inside_ids: set[str] = set()
        # speed limits
        self.excess = {eb: _Excess() for eb in self.limited_types}
        # clearance
        self.min_clearance: dict[str, float] = {}
        self.min_clearance_time: dict[str, float] = {}
        # timing and solver
        self.tick_times: list[float] = []
        self.stage_times: dict[str, list[float]] = {}
        self.solves = 0
        self.failures = 0
        self.failure_first: float | None = None
        self.failures_by_status: Counter[str] = Counter()
        self.fallbacks: Counter[str] = Counter()

    def record_goal(self, goal_id: str, t: float) -> None:
        """Record that goal ``goal_id`` counts as reached at time ``t`` (s)."""
        self.goals.append((goal_id, float(t)))

    def record_tick(self, world: World, *, behavior_areas: Iterable[AreaLike] = (),
                    command: Sequence[float] | None = None, tick_time: float | None = None,
                    stage_times: Mapping[str, float] | None = None, solver_ok: bool | None = None,
                    solver_status: str | None = None, fallback: str | None = None) -> TickRecord:
        """Measure the tick that just ended (call right after ``world.step``).

        ``behavior_areas``: the BAs the controller used for that step (any objects with ``id``, ``EB_type``,
        ``polygon`` and ``parameter(label)``); ``command``: the commanded ``(v, omega)`` or
        ``(vx, vy, omega)`` (robot frame) before saturation; ``tick_time``: wall-clock time of the
        controller's tick (s); ``stage_times``: wall-clock time per stage (s); ``solver_ok`` /
        ``solver_status``: whether the MPC solve succeeded and its status string (None = no solve this
        tick); ``fallback``: the cause if the safety layer replaced the command (None = no fallback).
        """
        s, prev = world.state, world.previous_state
        t = s.stamp
        self.ticks += 1
        self.sim_time = t
        if self._last_xy is None and prev is not None:
            self._last_xy = (prev.x, prev.y)  # the first recorded step counts too
        if self._last_xy is not None:
            self.distance += math.hypot(s.x - self._last_xy[0], s.y - self._last_xy[1])
        self._last_xy = (s.x, s.y)
        r, tol = world.radius, self.contact_tolerance

        # clearance and collisions, from one pass over all bodies
        contacts: list[Contact] = []
        for c in world.clearances():
            if c.clearance < self.min_clearance.get(c.kind, math.inf):
                self.min_clearance[c.kind] = c.clearance
                self.min_clearance_time[c.kind] = t
            if -c.clearance > tol:
                contacts.append(Contact(c.id, c.kind, -c.clearance))
        if contacts:
            self.collision_ticks += 1
            if self.collision_first is None:
                self.collision_first = t
            for kind in {c.kind for c in contacts}:
                depth = max(c.depth for c in contacts if c.kind == kind)
                k = self.by_kind.setdefault(kind, {"ticks": 0, "first_time": t, "max_depth": 0.0})
                k["ticks"] += 1
                k["max_depth"] = max(k["max_depth"], depth)
            for c in contacts:
                self.by_id[c.id] += 1
                self.collision_depth = max(self.collision_depth, c.depth)

        # no-enter entries and speed limits
        entered: list[str] = []
        excess: list[tuple[str, str]] = []
        inside_now: set[str] = set()
        ref = prev if prev is not None else s
        centre = Point(ref.x, ref.y)
        speed, w = s.speed, abs(s.omega)
        cmd_speed = cmd_w = None
        if command is not None:
            vals = [float(c) for c in command]
            cmd_speed = abs(vals[0]) if len(vals) == 2 else math.hypot(vals[0], vals[1])
            cmd_w = abs(vals[-1])
        types_exceeded: set[str] = set()
        for ba in behavior_areas:
            poly = ba.polygon
            if ba.EB_type in self.keep_out_types:
                if _penetration(poly, s.x, s.y, r) <= tol:
                    continue
                inside_now.add(ba.id)
                if ba.id in self._inside_ids:
                    continue
                before = prev is not None and _penetration(poly, prev.x, prev.y, r) <= tol
                what = "entry" if before else "appeared_on_robot"
                if before:
                    self.entries += 1
                    entered.append(ba.id)
                    if self.entry_first is None:
                        self.entry_first = t
                else:
                    self.appeared += 1
                if len(self.no_enter_events) < self.max_events:
                    self.no_enter_events.append({"t": t, "id": ba.id, "what": what})
            elif ba.EB_type in self.excess and poly.covers(centre):
                lv = _num(ba.parameter(TRANSLATIONAL_LIMIT))
                lw = _num(ba.parameter(ROTATIONAL_LIMIT))
                ev = speed - lv if lv is not None else -math.inf
                ew = w - lw if lw is not None else -math.inf
                acc = self.excess[ba.EB_type]
                if ev > self.speed_tolerance or ew > self.omega_tolerance:
                    excess.append((ba.id, ba.EB_type))
                    acc.by_area[ba.id] += 1
                    acc.max_v = max(acc.max_v, ev)
                    acc.max_w = max(acc.max_w, ew)
                    if ba.EB_type not in types_exceeded:
                        types_exceeded.add(ba.EB_type)
                        acc.ticks += 1
                        if acc.first_time is None:
                            acc.first_time = t
                if cmd_speed is not None and cmd_w is not None and (
                        (lv is not None and cmd_speed - lv > self.speed_tolerance)
                        or (lw is not None and cmd_w - lw > self.omega_tolerance)):
                    acc.commanded_ticks += 1
        if inside_now:
            self.ticks_inside += 1
        self._inside_ids = inside_now

        # timing and solver
        if tick_time is not None:
            self.tick_times.append(float(tick_time))
        for stage, dt in (stage_times or {}).items():
            self.stage_times.setdefault(stage, []).append(float(dt))
        if solver_ok is not None:
            self.solves += 1
            if not solver_ok:
                self.failures += 1
                self.failures_by_status[solver_status or "unknown"] += 1
                if self.failure_first is None:
                    self.failure_first = t
        if fallback:
            self.fallbacks[fallback] += 1
        return TickRecord(t, tuple(contacts), tuple(entered), tuple(excess))

    def summary(self) -> dict[str, Any]:
        """The run's metrics as a JSON-serialisable dict (keys documented in the module docstring)."""
        return {
            "format": FORMAT,
            "ticks": self.ticks,
            "sim_time": self.sim_time,
            "distance": self.distance,
            "goals_reached": [{"id": g, "t": t} for g, t in self.goals],
            "collisions": {
                "ticks": self.collision_ticks,
                "first_time": self.collision_first,
                "max_depth": self.collision_depth,
                "by_kind": {k: dict(v) for k, v in sorted(self.by_kind.items())},
                "by_id": dict(sorted(self.by_id.items())),
            },
            "no_enter": {
                "entries": self.entries,
                "first_time": self.entry_first,
                "ticks_inside": self.ticks_inside,
                "appeared_on_robot": self.appeared,
                "events": list(self.no_enter_events),
            },
            "speed_limit_excess": {eb: acc.to_dict() for eb, acc in self.excess.items()},
            "min_clearance": {k: float(v) for k, v in sorted(self.min_clearance.items())},
            "min_clearance_time": {k: float(v) for k, v in sorted(self.min_clearance_time.items())},
            "tick_time_ms": _stats_ms(self.tick_times),
            "stage_time_ms": {k: _stats_ms(v) for k, v in sorted(self.stage_times.items())},
            "solver": {
                "solves": self.solves,
                "failures": self.failures,
                "first_failure_time": self.failure_first,
                "failures_by_status": dict(sorted(self.failures_by_status.items())),
                "fallbacks": sum(self.fallbacks.values()),
                "fallbacks_by_cause": dict(sorted(self.fallbacks.items())),
            },
        }
