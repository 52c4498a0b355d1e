"""Closed loop without a simulator: monitors -> COP -> MPC -> safety -> unicycle integration.

A robot drives along a drive area (lane), past a no-enter pillar and an avoid area, to a stop area, and
stops there (paper §5.2.1: with Safety above Progress it slows down and keeps away from the avoid area;
with Progress above Safety it ignores the avoid area and arrives sooner).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from kgcop.knowledge.control import default_spec
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.mpc import MPCSettings, RobotLimits
from kgcop.runtime.safety import Controller, ControllerSettings, SafetySettings
from kgcop.runtime.spec import robot_footprint
from kgcop.runtime.state import Command


def untimed(**kwargs) -> MPCSettings:
    """MPC settings without IPOPT's wall-time limit, so that solutions do not depend on the machine's load
    (tests that check the deadline set their own budget)."""
    return MPCSettings(**{"max_wall_time": 10.0, **kwargs})

R = 0.3
DT = 0.1
ROBOT = RobotLimits(v_max=1.0, omega_max=1.5)
DRIVE = ("translational speed limit", "rotational speed limit", "direction array")


def rect(x0, y0, x1, y1) -> Polygon:
    return Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def area(ba_id, eb, poly, intention, ptypes=(), values=()) -> BehaviorArea:
    return BehaviorArea.from_polygon(ba_id, poly, EB_type=eb, EB_parameter_type=ptypes, EB_parameter_value=values,
                                     intention_type=intention, remove_at_every_loop=False)


LANE = area("lane", "drive", rect(-1, -3, 22, 3), "Progress", DRIVE, (1.0, 1.5, (1.0, 0.0)))
PILLAR = area("pillar", "no_enter", rect(3, 0.5, 4, 2), "NoDamage")
AVOID = area("puddle", "avoid", rect(6, -2, 9, -0.4), "Safety", DRIVE[:2], (0.4, 0.5))
GOAL = area("goal", "stop", rect(15, -3, 19, 3), "CompleteTask")
BAS = [LANE, PILLAR, AVOID, GOAL]


def run(priority, solver="ipopt", seconds=30.0):
    ctl = Controller(default_spec(), settings=ControllerSettings(mpc=untimed(solver=solver),
                                                 safety=SafetySettings(time_budget=1.0)))
    x = np.array([0.0, 0.0, 0.0])
    log = []
    for k in range(int(seconds / DT)):
        cmd, diag = ctl.step(x, BAS, priority, ROBOT, now=k * DT)
        log.append((x.copy(), cmd, diag))
        for _ in range(10):   # Euler substeps of the unicycle
            th = x[2]
            x = x + DT / 10 * np.array([cmd.v * math.cos(th), cmd.v * math.sin(th), cmd.omega])
            assert Point(x[:2]).distance(PILLAR.polygon) >= R - 2e-3, f"entered the no-enter area at t={k * DT}"
    return x, log


def arrival(log) -> float:
    return next(d["t"] for _, _, d in log if "goal" in d["relevant_bas"])


@pytest.mark.parametrize("solver", ["ipopt", "sqpmethod"])
def test_safety_first_drives_past_the_avoid_area_and_stops_in_the_stop_area(solver):
    x, log = run(("NoDamage", "CompleteTask", "Safety", "Progress"), solver)
    assert all(d["fallback"] is None for _, _, d in log), [d["fallback"] for _, _, d in log if d["fallback"]]
    # it stopped fully inside the stop area and stays stopped
    assert GOAL.polygon.contains(robot_footprint(x[0], x[1], R))
    t_stop = arrival(log)
    after = [c for _, c, d in log if d["t"] >= t_stop]
    assert len(after) > 20 and all(c == Command(0.0, 0.0) for c in after)
    # near the avoid area the Safety objective and limits took over (Algorithm 3)
    near = [(c, d) for _, c, d in log if "puddle" in d["relevant_bas"] and "goal" not in d["relevant_bas"]]
    assert near
    for c, d in near:
        # (CostToGo, kgcop's guidance objective of the drive EB, is kept like MaximizeTranslationalSpeed)
        assert d["objectives"] == ["MaximizeTranslationalSpeed", "CostToGo", "AvoidArea"]
        assert "MaxAngleDiff" in d["constraints"] and "NoEnterArea" not in d["objectives"]
        assert abs(c.v) <= 0.4 + 1e-9 and abs(c.omega) <= 0.5 + 1e-9
    # the pillar was relevant while passing it, and never entered (checked at every substep)
    assert any("NoEnterArea" in d["constraints"] for _, _, d in log)
    # it kept its footprint out of the avoid area
    assert min(Point(p[:2]).distance(AVOID.polygon) for p, _, _ in log) >= R


@pytest.mark.slow
def test_progress_first_ignores_the_avoid_area_and_arrives_sooner():
    _, safe = run(("NoDamage", "CompleteTask", "Safety", "Progress"))
    x, fast = run(("NoDamage", "CompleteTask", "Progress", "Safety"))
    assert GOAL.polygon.contains(robot_footprint(x[0], x[1], R))
    assert arrival(fast) < arrival(safe) - 3.0          # paper: 16 s vs 24 s
    near = [d for _, _, d in fast if "puddle" in d["relevant_bas"] and "goal" not in d["relevant_bas"]]
    assert near and all(d["objectives"] == ["AlignDirection", "MaximizeTranslationalSpeed", "CostToGo"]
                        for d in near)
    assert max(abs(p[1]) for p, _, _ in fast) < max(abs(p[1]) for p, _, _ in safe)
