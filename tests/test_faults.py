"""Fault injection in the closed loop: each fault leads to a safe stop (or a safe degraded mode), is named
in ``TickDiagnostics.fallback`` (or ``rejected``), lasts exactly as long as its cause, and the loop resumes
by itself once the cause is gone.

Faults are injected from outside, through the loop's and controller's own seams: a wrapper around the
MPC (``Controller(mpc=...)``), the controller's clock (``Controller.clock``), the state and perception
values a caller passes to ``ControlLoop.tick``, a wrapper around the behavior map, and the mission-level
``ControlLoop.inject``. Nothing in kgcop knows it is being tested.

The rig is scenario 5.2.3 of the paper (all Table 1 SBs, paper_lab map): the robot starts on lane L1 and
drives toward G1; faults start once it is cruising.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from kgcop.assembly import compile_sources
from kgcop.errors import InvalidInput
from kgcop.resources import data_dir
from kgcop.runtime.behavior_map import BehaviorMap
from kgcop.runtime.loop import ControlLoop
from kgcop.runtime.mpc import MPC, MPCResult, MPCSettings, RobotLimits
from kgcop.runtime.safety import Controller, ControllerSettings
from kgcop.runtime.state import DetectedHuman, Perception, RobotState
from kgcop.sim.runner import map_obstacles
from kgcop.sim.scenario import load_scenario

SCENARIO = data_dir() / "scenarios" / "exp3_goal_change.yaml"
CRUISE_TICKS = 25          # ticks driven before a fault starts
A_MAX, DT = 1.5, 0.1       # the platform's deceleration (RobotLimits default) and the control period


class FakeClock:
    """A monotonic clock the test advances by hand (s)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 1e-6     # every reading takes a microsecond
        return self.t


class FaultySolver:
    """Wraps the controller's MPC; while ``mode`` is set, ``solve`` raises ("raise"), returns a rejected
    result as IPOPT does on its time limit ("timeout"), or takes ``slow`` s on the controller's clock."""

    def __init__(self, mpc: Any, clock: FakeClock):
        self._mpc = mpc
        self.clock = clock
        self.mode: str | None = None
        self.calls = 0
        self.dither = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._mpc, name)

    def solve(self, state: Any, cop: Any, robot: Any, u_prev: Any = None) -> MPCResult:
        self.calls += 1
        if self.mode == "raise":
            raise RuntimeError("injected solver crash")
        res = self._mpc.solve(state, cop, robot, u_prev)
        if self.mode == "timeout":
            res.accepted, res.status = False, "Maximum_WallTime_Exceeded"
            res.reason = "solver status Maximum_WallTime_Exceeded"
        elif self.mode == "slow":
            self.clock.t += 0.2     # four times the 50 ms budget
        elif self.mode == "dither":  # turning 1.5 s left, 1.5 s right on the spot: moving without progress
            self.dither += 1
            res.command = np.array([0.0, 1.0 if (self.dither // 15) % 2 == 0 else -1.0])
        return res


class FlakyMap:
    """Wraps the behavior map; while ``failing``, ``update`` (the control loop's per-tick call) raises;
    with a ``clock`` and ``slow`` > 0 it takes ``slow`` s on that clock (a perception flood, a map update
    that takes long)."""

    def __init__(self, bm: Any, clock: FakeClock | None = None):
        self._bm = bm
        self.failing = False
        self.clock = clock
        self.slow = 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bm, name)

    def update(self, now: float | None = None) -> None:
        if self.failing:
            raise RuntimeError("injected behavior map failure")
        if self.clock is not None:
            self.clock.t += self.slow
        self._bm.update(now)


class Rig:
    """The closed loop of SCENARIO, one :meth:`tick` at a time, with hooks to falsify its inputs.

    The controller runs on a :class:`FakeClock` and IPOPT without a practical wall-time limit, so that
    the machine's load cannot cause a fallback: only the injected faults do."""

    def __init__(self, clock: FakeClock | None = None):
        self.scn = load_scenario(SCENARIO)
        r = self.scn.robot
        self.bm = BehaviorMap(compile_sources([self.scn.map, *self.scn.behaviors]), robot_radius=r.radius)
        self.clock = clock or FakeClock()
        settings = ControllerSettings(mpc=MPCSettings(dt=self.scn.dt, radius=r.radius, max_wall_time=5.0),
                                      robot=RobotLimits(v_max=r.v_max, omega_max=r.omega_max))
        self.solver = FaultySolver(MPC(settings.mpc), self.clock)
        self.loop = ControlLoop(self.bm, Controller(self.bm.knowledge.control, settings=settings, mpc=self.solver,
                                                    clock=self.clock),
                                self.scn.priority)
        self.world = self.scn.build_world(map_obstacles(self.bm))
        self.laser = self.scn.build_laser()
        self.loop.set_destination(self.scn.goals[0])
        self.state_fault = None     # RobotState -> RobotState
        self.perception_fault = None  # Perception -> Perception | None
        self.history: list[tuple[Any, Any]] = []

    def tick(self) -> tuple[Any, Any]:
        w = self.world
        s = w.state
        t = w.t
        scan = self.laser.scan(w)
        humans = [DetectedHuman(h.id, h.x, h.y, h.radius) for h in w.visible_humans(max_range=8.0)]
        state = RobotState(x=s.x, y=s.y, theta=s.theta, v=s.v, omega=s.omega, stamp=t)
        perception = Perception(stamp=t, scan=None if scan is None else scan.points, humans=humans)
        if self.state_fault is not None:
            state = self.state_fault(state)
        if self.perception_fault is not None:
            perception = self.perception_fault(perception)
        cmd, diag = self.loop.tick(state, perception, t)
        assert cmd.is_finite()
        w.step(cmd, DT)
        assert not w.footprint_collisions(1e-3), "the robot hit something"
        self.history.append((cmd, diag))
        return cmd, diag

    def run(self, n: int) -> list[tuple[Any, Any]]:
        return [self.tick() for _ in range(n)]

    def cruise(self) -> float:
        """Drive until cruising; returns the speed."""
        out = self.run(CRUISE_TICKS)
        assert all(d.fallback is None for _, d in out), [d.fallback for _, d in out]
        v = out[-1][0].v
        assert v > 0.2, f"the robot should be cruising, v = {v}"
        return v


def assert_safe_stop(ticks: list[tuple[Any, Any]], cause: str, v0: float) -> None:
    """Every tick is a fallback with ``cause``; the speed never grows, drops by at most a_max dt per tick
    (the safe stop brakes, it does not jerk), and is zero once braking from v0 is over."""
    assert ticks
    prev = v0
    for k, (cmd, diag) in enumerate(ticks):
        assert diag.fallback is not None and diag.fallback.startswith(cause), (k, diag.fallback)
        assert abs(cmd.v) <= prev + 1e-9, "a safe stop never accelerates"
        assert abs(cmd.omega) <= 1.5 + 1e-9
        prev = abs(cmd.v)
    braking = math.ceil(v0 / (A_MAX * DT)) + 1
    if len(ticks) > braking:
        assert all(abs(c.v) < 1e-9 for c, _ in ticks[braking:]), "stopped once braking is over"


def assert_resumes(rig: Rig, ticks: int = 25) -> None:
    """Once the cause is gone the loop drops the fallback at the first tick and drives on."""
    out = rig.run(ticks)
    assert all(d.fallback is None for _, d in out), [d.fallback for _, d in out]
    assert max(c.v for c, _ in out) > 0.2, "the robot drives again"


# --------------------------------------------------------------------------------------------- solver
@pytest.mark.parametrize("mode, cause", [("raise", "mpc_failed"), ("timeout", "solver")])
def test_solver_failure_is_a_safe_stop_until_the_solver_works(mode, cause):
    rig = Rig()
    v0 = rig.cruise()
    rig.solver.mode = mode
    during = rig.run(15)
    assert_safe_stop(during, cause, v0)
    assert "Maximum_WallTime_Exceeded" in during[0][1].fallback or mode == "raise"
    rig.solver.mode = None
    assert_resumes(rig)


def test_solver_overrunning_the_deadline_is_a_safe_stop():
    rig = Rig()
    v0 = rig.cruise()
    rig.solver.mode = "slow"
    during = rig.run(10)
    assert_safe_stop(during, "deadline", v0)
    rig.solver.mode = None
    assert_resumes(rig)


def test_a_slow_map_update_spends_the_deadline_too():
    """Issue 13: the deadline was measured around the controller only, so a tick that spent 124 ms on
    perception (1,000 people) sent its command as if on time. The budget now counts from the loop's tick
    start: 60 ms spent before the controller is a missed deadline, the solver is not even asked."""
    rig = Rig()
    v0 = rig.cruise()
    slow = FlakyMap(rig.bm, rig.clock)
    rig.loop.behavior_map = slow
    calls = rig.solver.calls
    slow.slow = 0.06
    during = rig.run(10)
    assert_safe_stop(during, "deadline", v0)
    assert "spent before the solve" in during[0][1].fallback and rig.solver.calls == calls
    slow.slow = 0.0
    assert_resumes(rig)


def test_an_exhausted_budget_skips_the_solver():
    rig = Rig()
    clock = rig.clock
    rig.cruise()
    real = rig.loop.controller.clock
    calls = rig.solver.calls

    def late() -> float:   # every reading is 30 ms later: the budget is gone before the solve
        clock.t += 0.03
        return real()

    rig.loop.controller.clock = late
    _, diag = rig.tick()
    assert diag.fallback.startswith("deadline") and rig.solver.calls == calls
    rig.loop.controller.clock = clock
    assert_resumes(rig)


# --------------------------------------------------------------------------------------------- odometry
@pytest.mark.parametrize("field", ["x", "theta", "v", "stamp"])
def test_non_finite_odometry_is_a_safe_stop(field):
    rig = Rig()
    v0 = rig.cruise()
    rig.state_fault = lambda s: replace(s, **{field: math.nan})
    assert_safe_stop(rig.run(10), "state_not_finite", v0)
    rig.state_fault = None
    assert_resumes(rig)


def test_stale_odometry_is_a_safe_stop():
    rig = Rig()
    v0 = rig.cruise()
    rig.state_fault = lambda s: replace(s, stamp=s.stamp - 0.5)   # half a second of latency
    assert_safe_stop(rig.run(10), "stale_state", v0)
    rig.state_fault = None
    assert_resumes(rig)


def test_odometry_whose_stamp_stops_advancing_is_a_safe_stop():
    rig = Rig()
    rig.cruise()
    frozen: list[RobotState] = []

    def stuck(s: RobotState) -> RobotState:
        if not frozen:
            frozen.append(s)
        return frozen[0]                 # the driver redelivers its last message

    rig.state_fault = stuck
    out = rig.run(12)
    # the first tick still has a current stamp; from the second on the watchdog stops the robot
    # (frozen stamp, and once the message is older than max_state_age, stale)
    causes = {d.fallback.split(":")[0] for _, d in out[2:]}
    assert causes <= {"frozen_state", "stale_state"} and "frozen_state" in causes
    assert_safe_stop(out[2:], "", abs(out[1][0].v))
    rig.state_fault = None
    assert_resumes(rig)


def test_odometry_frozen_at_one_pose_with_fresh_stamps_is_a_safe_stop():
    rig = Rig()
    v0 = rig.cruise()
    pose: list[tuple[float, float, float]] = []

    def stuck(s: RobotState) -> RobotState:
        if not pose:
            pose.append((s.x, s.y, s.theta))
        x, y, th = pose[0]
        return replace(s, x=x, y=y, theta=th)   # fresh stamps, the pose never changes

    rig.state_fault = stuck
    out = rig.run(20)
    # detected once the commands should have moved the robot more than LoopSettings.frozen_motion
    first = next(k for k, (_, d) in enumerate(out) if d.fallback)
    assert first <= math.ceil(0.05 / (v0 * DT)) + 1
    assert_safe_stop(out[first:], "frozen_state", abs(out[first - 1][0].v) if first else v0)
    assert all(abs(c.v) < 1e-9 for c, _ in out[-5:])   # it stays stopped while the pose is stuck
    rig.state_fault = None
    assert_resumes(rig)


# --------------------------------------------------------------------------------------------- laser
@pytest.mark.parametrize("kind", ["missing", "stale", "all_nan", "no_perception"])
def test_laser_dropout_is_a_safe_stop(kind):
    rig = Rig()
    v0 = rig.cruise()
    if kind == "missing":
        rig.perception_fault = lambda p: replace(p, scan=None)
    elif kind == "stale":
        rig.perception_fault = lambda p: replace(p, stamp=p.stamp - 1.0)
    elif kind == "all_nan":
        rig.perception_fault = lambda p: replace(p, scan=np.full((541, 2), np.nan))
    else:
        rig.perception_fault = lambda p: None
    cause = "no_perception" if kind == "no_perception" else "laser_dropout"
    assert_safe_stop(rig.run(12), cause, v0)
    rig.perception_fault = None
    assert_resumes(rig)


def test_laser_dropout_keeps_the_last_unknown_obstacle():
    """During a dropout the last scan's unknown obstacle stays in the map (the safe stop respects it)."""
    from shapely.geometry import box

    from kgcop.sim.world import KIND_UNKNOWN, Obstacle

    rig = Rig()
    rig.world.add_obstacle(Obstacle("bin", KIND_UNKNOWN, box(17.0, 10.8, 17.4, 11.2)))
    rig.run(10)
    assert "unclassified_laserpoints" in rig.bm.store
    before = rig.bm.store.get("unclassified_laserpoints").geometry
    rig.perception_fault = lambda p: replace(p, scan=None)
    out = rig.run(5)
    assert all(d.fallback == "laser_dropout" for _, d in out)
    assert rig.bm.store.get("unclassified_laserpoints").geometry.equals(before)


def test_some_non_finite_laser_points_are_dropped_and_reported():
    rig = Rig()
    rig.cruise()

    def spoil(p: Perception) -> Perception:
        scan = np.array(p.scan, dtype=float)
        scan[::7] = np.nan
        return replace(p, scan=scan)

    rig.perception_fault = spoil
    cmd, diag = rig.tick()
    assert diag.fallback is None and cmd.v > 0.2
    assert any("non-finite point" in r for r in diag.rejected)


def test_an_invalid_human_detection_keeps_the_known_human():
    rig = Rig()
    rig.cruise()
    person = DetectedHuman("p1", 18.0, 11.25, 0.25)
    rig.perception_fault = lambda p: replace(p, humans=[person])
    rig.tick()
    assert "human_p1" in rig.bm.store
    rig.perception_fault = lambda p: replace(p, humans=[replace(person, x=math.nan)])
    _, diag = rig.tick()
    assert "human_p1" in rig.bm.store, "an invalid detection does not make a known person vanish"
    assert any("human p1" in r for r in diag.rejected)


def test_a_person_touching_the_robot_is_a_safe_stop():
    rig = Rig()
    v0 = rig.cruise()
    rig.perception_fault = lambda p: replace(p, humans=[DetectedHuman("p2", rig.world.state.x,
                                                                      rig.world.state.y + 0.4, 0.25)])
    assert_safe_stop(rig.run(8), "human_contact", v0)
    rig.perception_fault = None
    assert_resumes(rig)


# --------------------------------------------------------------------------------------------- liveness
@pytest.mark.slow
def test_moving_without_progress_is_a_reported_standstill_until_the_mission_retries():
    """A controller that dithers (turning back and forth on the spot) is stopped by the progress monitor once the
    window is full, stays stopped while nothing changes, and drives again after a new destination."""
    rig = Rig()
    rig.cruise()
    rig.solver.mode = "dither"
    window = rig.loop.settings.progress_window
    out = rig.run(int(window / DT) + 40)
    first = next(k for k, (_, d) in enumerate(out) if d.fallback)
    assert out[first][1].fallback.startswith("no_progress"), out[first][1].fallback
    assert (CRUISE_TICKS + first + 1) * DT >= window, "not before the window is full"
    assert first * DT <= window, "at the latest one window after the dithering started"
    assert "closer to G1" in out[first][1].fallback
    assert all(d.fallback and d.fallback.startswith("no_progress") for _, d in out[first:])
    assert all(abs(c.v) < 1e-9 for c, _ in out[first + 5:]), "standing"
    rig.solver.mode = None
    still = rig.run(10)
    assert all(d.fallback.startswith("no_progress") for _, d in still), "nothing changed: it keeps standing"
    rig.loop.set_destination("G1")   # the mission layer sets the destination again: a retry
    out = rig.run(30)
    assert all(d.fallback is None for _, d in out), "setting the destination releases the stop"
    assert max(abs(c.v) + abs(c.omega) for c, _ in out) > 0.2, "the robot moves again"


def test_steady_driving_and_waiting_are_not_taken_for_a_lack_of_progress():
    rig = Rig()
    rig.cruise()
    rig.run(int(rig.loop.settings.progress_window / DT) + 20)
    assert not any(d.fallback for _, d in rig.history)


# --------------------------------------------------------------------------------------------- behavior map
def test_a_ba_with_nan_coordinates_is_refused_and_the_loop_carries_on():
    rig = Rig()
    rig.cruise()
    before = [(b.id, b.polygon.wkb) for b in rig.bm.bas]
    bad = {"id": "BA_nan", "EB_type": "no_enter", "EB_parameter_type": [], "EB_parameter_value": [],
           "intention_type": "NoDamage", "coordinates_x": [17.0, math.nan, 18.0, 17.0],
           "coordinates_y": [10.5, 10.5, 12.0, 12.0], "remove_at_every_loop": False}
    with pytest.raises(InvalidInput):
        rig.loop.inject(bad, now=rig.world.t)
    assert [(b.id, b.polygon.wkb) for b in rig.bm.bas] == before, "the map is unchanged"
    cmd, diag = rig.tick()
    assert diag.fallback is None and cmd.v > 0.2, "the loop keeps running"
    assert any("injected BA refused" in r for r in diag.rejected)
    assert not rig.tick()[1].rejected, "reported once"
    # a valid BA is still accepted afterwards
    good = dict(bad, id="BA_ok", coordinates_x=[30.0, 31.0, 31.0, 30.0])
    assert rig.loop.inject(good, now=rig.world.t) == "BA_ok"


def test_a_failing_behavior_map_update_is_a_safe_stop_with_the_last_good_areas():
    rig = Rig()
    v0 = rig.cruise()
    flaky = FlakyMap(rig.bm)
    rig.loop.behavior_map = flaky
    good = [b.id for b in rig.bm.bas]
    flaky.failing = True
    during = rig.run(10)
    assert_safe_stop(during, "behavior_map_update_failed", v0)
    assert "injected behavior map failure" in during[0][1].fallback
    # the controller still saw the last good behavior areas (the monitors found the robot's lane)
    assert any(b.startswith("SB_2/") for b in during[-1][1].relevant_bas), during[-1][1].relevant_bas
    assert set(during[-1][1].relevant_bas) <= set(good)
    flaky.failing = False
    assert_resumes(rig)


def test_faults_never_let_a_command_out_of_the_limits():
    """Every fault of this file, one after the other, in one run: all commands finite and within the
    platform limits, and the robot still reaches G1 afterwards."""
    rig = Rig()
    rig.cruise()
    flaky = FlakyMap(rig.bm)
    rig.loop.behavior_map = flaky
    faults = [("solver", "raise"), ("solver", "timeout"), ("solver", "slow"),
              ("state", lambda s: replace(s, y=math.inf)), ("state", lambda s: replace(s, stamp=s.stamp - 1)),
              ("perception", lambda p: replace(p, scan=None)), ("map", True)]
    for kind, how in faults:
        if kind == "solver":
            rig.solver.mode = how
        elif kind == "state":
            rig.state_fault = how
        elif kind == "perception":
            rig.perception_fault = how
        else:
            flaky.failing = how
        rig.run(4)
        rig.solver.mode, rig.state_fault, rig.perception_fault, flaky.failing = None, None, None, False
        rig.run(4)
    for cmd, diag in rig.history:
        lim = diag.controller.get("active_limits") or {"v": 1.0, "omega": 1.5}
        assert abs(cmd.v) <= min(1.0, lim["v"]) + 1e-9 and abs(cmd.omega) <= min(1.5, lim["omega"]) + 1e-9
    goal = rig.bm.store.get("G1").geometry
    for _ in range(300):
        cmd, _ = rig.tick()
        if rig.world.inside(goal) and abs(cmd.v) < 0.02:
            break
    assert rig.world.inside(goal), "after the faults the robot still reaches G1"
