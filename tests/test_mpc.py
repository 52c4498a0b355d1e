"""The CasADi MPC (every function_id, non-convex no-enter areas, caching) and the safety layer (fallbacks by
fault injection, limits, stop latch)."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rdflib import Graph
from shapely.geometry import Point, Polygon

from kgcop import resources
from kgcop.knowledge.control import default_spec, load_control_spec
from kgcop.runtime import mpc as M
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.mpc import MPC, MPCSettings, RobotLimits, TermBuilder, cop_from_terms, register
from kgcop.runtime.safety import (
    Command,
    Controller,
    ControllerSettings,
    SafetySettings,
    clip_command,
    safe_stop,
    within_limits,
)
from kgcop.runtime.spec import Term


def untimed(**kwargs) -> MPCSettings:
    """MPC settings without IPOPT's wall-time limit, so that solutions do not depend on the machine's load
    (tests that check the deadline set their own budget)."""
    return MPCSettings(**{"max_wall_time": 10.0, **kwargs})

ROBOT = RobotLimits(v_max=1.0, omega_max=1.5, a_max=1.5, alpha_max=3.0)
SOLVERS = ("ipopt", "sqpmethod")
DRIVE = ("translational speed limit", "rotational speed limit", "direction array")
R = 0.3
ROT, TRANS = "rotational velocity", "translational velocity"
#: generous deadline so that closed-loop results do not depend on machine load (the deadline has its own test)
RELAXED = SafetySettings(time_budget=1.0)


def T(fid: str, ptypes=(), values=(), intention="Progress", input_type=None, area=None, src="t") -> Term:
    return Term(function_id=fid, parameter_type=tuple(ptypes), parameter_value=tuple(values),
                intention_type=intention, input_type=input_type, source_ba=src, area=area)


def speed():
    return T("MaximizeTranslationalSpeed", input_type=TRANS)


def align(dx: float, dy: float):
    n = math.hypot(dx, dy)
    return T("AlignDirection", ["direction vector"], [(dx / n, dy / n)], input_type=ROT)


def rect(x0, y0, x1, y1) -> Polygon:
    return Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def ba(ba_id: str, eb: str, poly: Polygon, intention: str, ptypes=(), values=()) -> BehaviorArea:
    return BehaviorArea.from_polygon(ba_id, poly, EB_type=eb, EB_parameter_type=tuple(ptypes),
                                     EB_parameter_value=tuple(values), intention_type=intention,
                                     remove_at_every_loop=False)


def lane(poly: Polygon, direction=(1.0, 0.0), v=1.0, w=1.5, ba_id="lane") -> BehaviorArea:
    return ba(ba_id, "drive", poly, "Progress", DRIVE, (v, w, direction))


def integrate(x: np.ndarray, cmd: Command, dt: float = 0.1, substeps: int = 20) -> tuple[np.ndarray, list]:
    """Unicycle / holonomic kinematics with fine Euler substeps; returns the new state and the substeps."""
    pts = []
    h = dt / substeps
    for _ in range(substeps):
        th = x[2]
        vx = cmd.v * math.cos(th) - cmd.vy * math.sin(th)
        vy = cmd.v * math.sin(th) + cmd.vy * math.cos(th)
        x = x + h * np.array([vx, vy, cmd.omega])
        pts.append(x[:2].copy())
    return x, pts


# --------------------------------------------------------------------------------------------------------
# every function_id
# --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("solver", SOLVERS)
def test_speed_limits_bound_every_input(solver):
    mpc = MPC(untimed(solver=solver))
    cop = cop_from_terms([speed(), align(0, 1), T("SpeedLimitTrans", ["translational speed limit"], [0.4]),
                          T("SpeedLimitRot", ["rotational speed limit"], [0.3])])
    res = mpc.solve([0, 0, 0], cop, ROBOT, u_prev=[0.4, 0.3])
    assert res.accepted, res.reason
    assert res.command[0] == pytest.approx(0.4, abs=1e-3)        # MaximizeTranslationalSpeed at the limit
    assert res.command[1] == pytest.approx(0.3, abs=1e-3)        # turning left toward +y at the limit
    assert np.all(np.abs(res.U[:, 0]) <= 0.4 + 1e-6) and np.all(np.abs(res.U[:, 1]) <= 0.3 + 1e-6)
    assert (res.limits.v, res.limits.omega) == (0.4, 0.3)


@pytest.mark.parametrize("solver", SOLVERS)
def test_standstill_forces_zero_input(solver):
    mpc = MPC(untimed(solver=solver))
    res = mpc.solve([0, 0, 0], cop_from_terms([speed(), align(0, 1), T("Standstill")]), ROBOT, u_prev=[1, 1])
    assert res.accepted and res.limits.standstill
    assert np.all(res.U == 0.0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_maximize_translational_speed(solver):
    mpc = MPC(untimed(solver=solver))
    res = mpc.solve([0, 0, 0], cop_from_terms([speed()]), ROBOT, u_prev=[1.0, 0.0])
    assert res.accepted and res.command[0] == pytest.approx(ROBOT.v_max, abs=1e-3)
    # from standstill it accelerates (the input-rate regularisation spreads it over a few steps)
    start = MPC(untimed(solver=solver)).solve([0, 0, 0], cop_from_terms([speed()]), ROBOT)
    assert 0.2 < start.command[0] < 1.0 and start.U[-1, 0] == pytest.approx(1.0, abs=1e-3)
    # without any objective (no relevant drive area) the robot slows down instead of coasting
    idle = MPC(untimed(solver=solver)).solve([0, 0, 0], cop_from_terms([]), ROBOT, u_prev=[1.0, 0.0])
    assert idle.accepted and idle.command[0] < 1.0 and idle.U[-1, 0] < 0.5


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("d, sign", [((0, 1), 1), ((0, -1), -1), ((-1, 0.2), 1)])
def test_align_direction_turns_toward_the_direction(solver, d, sign):
    mpc = MPC(untimed(solver=solver))
    res = mpc.solve([0, 0, 0], cop_from_terms([align(*d)]), ROBOT)
    assert res.accepted
    assert np.sign(res.command[1]) == sign
    target = math.atan2(d[1], d[0])
    assert abs(M._wrap(res.X[-1, 2] - target)) < abs(M._wrap(0 - target))


@pytest.mark.parametrize("solver", SOLVERS)
def test_max_angle_diff_limits_the_heading_error(solver):
    mpc = MPC(untimed(solver=solver))
    mad = T("MaxAngleDiff", ["angle_diff", "direction vector"], [math.radians(60), (1.0, 0.0)])
    free = mpc.solve([0, 0, 0], cop_from_terms([align(0, 1)]), ROBOT)
    bounded = MPC(untimed(solver=solver)).solve([0, 0, 0], cop_from_terms([align(0, 1), mad]), ROBOT)
    assert free.accepted and bounded.accepted
    assert free.X[-1, 2] > math.radians(75)
    assert np.all(np.abs(bounded.X[:, 2]) <= math.radians(60) + 1e-4)
    # relaxed from a heading outside the bound: feasible, and the bound shrinks no faster than the robot turns
    start = math.radians(120)
    relaxed = MPC(untimed(solver=solver)).solve([0, 0, start], cop_from_terms([speed(), mad]), ROBOT)
    assert relaxed.accepted, relaxed.reason
    k = np.arange(1, 16)
    bound = np.maximum(math.radians(60), start - 0.95 * ROBOT.omega_max * 0.1 * k)
    assert np.all(np.abs(relaxed.X[1:, 2]) <= bound + 1e-4)
    assert relaxed.command[1] < 0


@pytest.mark.parametrize("solver", SOLVERS)
def test_no_enter_area_stops_the_robot_before_a_wall(solver):
    wall = rect(1.5, -1.0, 2.0, 1.0)
    terms = [speed(), align(1, 0), T("NoEnterArea", intention="NoDamage", area=wall)]
    mpc = MPC(untimed(solver=solver))
    x, u = np.array([0.0, 0.0, 0.0]), None
    for _ in range(40):
        res = mpc.solve(x, cop_from_terms(terms), ROBOT, u_prev=u)
        u = res.command
        assert res.accepted, res.reason
        assert min(Point(p).distance(wall) for p in res.X[1:, :2]) >= R - 1e-4
        x, pts = integrate(x, Command(float(res.command[0]), float(res.command[1])))
        assert min(Point(p).distance(wall) for p in pts) >= R - 1e-3
    assert x[0] == pytest.approx(1.5 - R, abs=0.02)


@pytest.mark.parametrize("solver", SOLVERS)
def test_avoid_area_discourages_entering(solver):
    avoid = rect(1.0, -1.0, 3.0, -0.1)   # overlaps the straight path's footprint by 0.2 m

    def penetration(p) -> float:   # how deep the footprint reaches into the avoid area (m)
        pt = Point(p)
        return R + avoid.exterior.distance(pt) if avoid.contains(pt) else max(0.0, R - avoid.distance(pt))

    def run(with_avoid: bool) -> float:
        terms = [speed(), T("SpeedLimitTrans", ["translational speed limit"], [0.5]),
                 T("MaxAngleDiff", ["angle_diff", "direction vector"], [math.radians(60), (1.0, 0.0)])]
        if with_avoid:
            terms.append(T("AvoidArea", intention="Safety", input_type=ROT, area=avoid))
        mpc, x, worst, u = MPC(untimed(solver=solver)), np.array([0.0, 0.0, 0.0]), 0.0, None
        for _ in range(80):
            res = mpc.solve(x, cop_from_terms(terms), ROBOT, u_prev=u)
            u = res.command
            assert res.accepted, res.reason
            x, pts = integrate(x, Command(float(res.command[0]), float(res.command[1])))
            worst = max(worst, *(penetration(p) for p in pts))
        assert math.hypot(x[0], x[1]) > 2.5   # it keeps driving (steering away, not stopping)
        return worst

    plain, avoiding = run(False), run(True)
    assert plain == pytest.approx(0.2, abs=0.01)
    assert avoiding < 0.05


def test_every_registered_function_id_is_exercised_here():
    assert set(M.registered_function_ids()) >= {"SpeedLimitTrans", "SpeedLimitRot", "Standstill",
                                                "MaximizeTranslationalSpeed", "AlignDirection", "MaxAngleDiff",
                                                "NoEnterArea", "AvoidArea"}


# --------------------------------------------------------------------------------------------------------
# registry, cache, models, baseline
# --------------------------------------------------------------------------------------------------------
def test_registry_refuses_duplicates_and_accepts_new_functions():
    with pytest.raises(ValueError, match="already registered"):
        @register("SpeedLimitTrans")
        class Again(TermBuilder):
            pass

    @register("StayInDisc")
    class StayInDisc(TermBuilder):
        """Test-only constraint: |p - c| <= radius ("radius", "direction" abused as the centre)."""

        def slots(self, terms, settings):
            return 1 if terms else 0

        def build(self, ctx, slots):
            c = ctx.parameter("StayInDisc.c", 2)
            rr = ctx.parameter("StayInDisc.r", 1)
            ctx.add_inequality(rr ** 2 - (ctx.positions[0, :] - c[0]) ** 2 - (ctx.positions[1, :] - c[1]) ** 2)

        def fill(self, tick, terms, slots):
            return {"StayInDisc.c": np.array(terms[0].parameter("direction")),
                    "StayInDisc.r": np.array([terms[0].parameter("radius")])}
    try:
        cop = cop_from_terms([speed(), T("StayInDisc", ["radius", "direction"], [0.5, (0.0, 0.0)])])
        res = MPC(untimed()).solve([0, 0, 0], cop, ROBOT)
        assert res.accepted and np.all(np.hypot(res.X[:, 0], res.X[:, 1]) <= 0.5 + 1e-4)
    finally:
        M.unregister("StayInDisc")
    with pytest.raises(M.UnsupportedFunction):
        MPC(untimed()).solve([0, 0, 0], cop, ROBOT)


def test_problem_is_built_once_per_structure_and_warm_started():
    mpc = MPC(untimed())
    wall = rect(3, -1, 4, 1)
    cop = cop_from_terms([speed(), align(1, 0), T("NoEnterArea", area=wall, intention="NoDamage")])
    first = mpc.solve([0, 0, 0], cop, ROBOT)
    again = mpc.solve([0, 0, 0], cop, ROBOT)        # warm start from the previous (shifted) solution
    second = mpc.solve([0.1, 0, 0], cop, ROBOT, u_prev=first.command)
    assert first.build_time > 0 and again.build_time == 0.0 and second.build_time == 0.0
    assert len(mpc._cache) == 1 and second.structure == first.structure
    assert again.iterations <= first.iterations
    # a second no-enter area or an avoid area fit the structure floor (no rebuild mid-run) ...
    cop2 = cop_from_terms([*cop.objectives, *cop.constraints, T("NoEnterArea", area=rect(3, 2, 4, 3)),
                           T("AvoidArea", input_type=ROT, area=rect(5, -1, 6, 1))])
    assert mpc.structure(cop2) == first.structure
    # ... two tied AlignDirection objectives need a second slot: a new structure
    cop3 = cop_from_terms([*cop.objectives, align(0, 1), *cop.constraints])
    assert mpc.structure(cop3) != first.structure
    mpc.solve([0.2, 0, 0], cop3, ROBOT)
    assert len(mpc._cache) == 2
    # without a floor every COP gets exactly the structure it needs
    bare = MPC(untimed(structure_floor=()))
    assert bare.structure(cop2) != bare.structure(cop)


@pytest.mark.parametrize("solver", SOLVERS)
def test_holonomic_model(solver):
    mpc = MPC(untimed(model="holonomic", solver=solver))
    cop = cop_from_terms([speed(), align(0, 1), T("SpeedLimitTrans", ["translational speed limit"], [0.5]),
                          T("NoEnterArea", area=rect(0.6, -1, 1.0, 1), intention="NoDamage")])
    res = mpc.solve([0, 0, 0], cop, ROBOT)
    assert res.accepted and res.U.shape == (15, 3)
    assert np.all(np.hypot(res.U[:, 0], res.U[:, 1]) <= 0.5 + 1e-4)
    assert min(Point(p).distance(rect(0.6, -1, 1.0, 1)) for p in res.X[1:, :2]) >= R - 1e-4


def test_rebuilding_baseline_solves_the_same_problem():
    mpc = MPC(untimed())
    cop = cop_from_terms([speed(), align(0.5, 1), T("SpeedLimitTrans", ["translational speed limit"], [0.7]),
                          T("NoEnterArea", area=rect(1, -1, 2, 0.2), intention="NoDamage")])
    moving = [0.3, 0.0]  # a moving robot: one start each (a standing one also gets the escape start)
    a = mpc.solve([0, 0, 0], cop, ROBOT, u_prev=moving)
    b = MPC(untimed()).solve_rebuilding([0, 0, 0], cop, ROBOT, u_prev=moving)
    assert a.accepted and b.accepted
    assert np.allclose(a.command, b.command, atol=1e-3)


# --------------------------------------------------------------------------------------------------------
# non-convex (U-shaped) no-enter polygon in the way
# --------------------------------------------------------------------------------------------------------
U_SHAPE = Polygon([(3, -1.5), (5, -1.5), (5, 1.5), (3, 1.5), (3, 0.8), (4.5, 0.8), (4.5, -0.8), (3, -0.8)])


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("start", [(0, 0, 0), (0, 0.5, 0.3), (6.5, 0.1, math.pi), (1.5, 1.6, 0.0)])
def test_u_shaped_no_enter_area_is_never_entered(solver, start):
    bas = [lane(rect(-2, -4, 10, 4)), ba("U", "no_enter", U_SHAPE, "NoDamage")]
    ctl = Controller(default_spec(), settings=ControllerSettings(mpc=untimed(solver=solver), safety=RELAXED))
    x = np.array(start, dtype=float)
    relevant = fallbacks = 0
    for k in range(60):
        cmd, diag = ctl.step(x, bas, limits=ROBOT, now=k * 0.1)
        relevant += "NoEnterArea" in diag["constraints"]
        fallbacks += diag["fallback"] is not None
        if diag["predicted"]:
            assert min(Point(p).distance(U_SHAPE) for p in diag["predicted"][1:]) >= R - 1e-3
        x, pts = integrate(x, cmd)
        assert min(Point(p).distance(U_SHAPE) for p in pts) >= R - 2e-3
    assert relevant > 10
    # IPOPT never fails here; sqpmethod may now and then (a safe stop that also keeps out of the area)
    assert fallbacks == 0 if solver == "ipopt" else fallbacks <= 3


# --------------------------------------------------------------------------------------------------------
# fallbacks by fault injection
# --------------------------------------------------------------------------------------------------------
def test_infeasible_problem_is_detected_and_reported():
    opposed = [T("MaxAngleDiff", ["angle_diff", "direction vector"], [math.radians(5), (1.0, 0.0)]),
               T("MaxAngleDiff", ["angle_diff", "direction vector"], [math.radians(5), (-1.0, 0.0)])]
    for solver in SOLVERS:
        res = MPC(untimed(solver=solver)).solve([0, 0, 0], cop_from_terms([speed(), *opposed]), ROBOT)
        assert not res.accepted and res.reason


def _spec_with_replacement(angle: str):
    g = Graph()
    g.parse(resources.ontology_path(), format="turtle")
    g.parse(data=resources.control_path().read_text().replace('"60 deg"', f'"{angle}"'), format="turtle")
    return load_control_spec(g)


def test_infeasible_cop_falls_back_to_a_safe_stop():
    """Two opposite drive lanes overlap an avoid area: both AlignDirection objectives are replaced by
    MaxAngleDiff constraints (here 5°, by editing the data) that no heading satisfies."""
    spec = _spec_with_replacement("5 deg")
    bas = [lane(rect(-5, -3, 5, 3), (1.0, 0.0), ba_id="east"), lane(rect(-5, -3, 5, 3), (-1.0, 0.0), ba_id="west"),
           ba("avoid", "avoid", rect(0.5, 0.5, 1.5, 1.5), "Safety", DRIVE[:2], (0.8, 0.8))]
    ctl = Controller(spec, settings=ControllerSettings(mpc=untimed(), safety=RELAXED))
    ctl.last_command = Command(0.8, 0.5)
    cmd, diag = ctl.step((0.0, 0.0, 0.0), bas, limits=ROBOT)
    assert diag["constraints"].count("MaxAngleDiff") == 2
    assert diag["fallback"].startswith("solver:")
    assert cmd == Command(pytest.approx(0.8 - ROBOT.a_max * 0.1), pytest.approx(0.5 - ROBOT.alpha_max * 0.1), 0.0)


def test_nan_state_falls_back_to_a_safe_stop():
    ctl = Controller(default_spec(), settings=ControllerSettings(mpc=untimed(), safety=RELAXED))
    ctl.last_command = Command(1.0, -1.0)
    bas = [lane(rect(-5, -3, 5, 3))]
    for state in [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0)]:
        cmd, diag = ctl.step(state, bas, limits=ROBOT)
        assert diag["fallback"] == "state_not_finite" and cmd.is_finite()
    assert cmd.v == pytest.approx(1.0 - 3 * 0.15) and cmd.omega == pytest.approx(-1.0 + 3 * 0.3)


def test_zero_time_budget_is_a_missed_deadline():
    ctl = Controller(default_spec(), settings=ControllerSettings(mpc=untimed(), safety=SafetySettings(time_budget=0.0)))
    ctl.last_command = Command(0.5, 0.0)
    cmd, diag = ctl.step((0.0, 0.0, 0.0), [lane(rect(-5, -3, 5, 3))], limits=ROBOT)
    assert diag["fallback"].startswith("deadline") and cmd.v == pytest.approx(0.35)
    assert diag["objectives"] == ["AlignDirection", "MaximizeTranslationalSpeed", "CostToGo"]


def test_pipeline_errors_and_forced_stops_fall_back():
    spec = _spec_with_replacement("60 deg")
    # a control specification naming a function the MPC cannot build
    g = Graph()
    g.parse(resources.ontology_path(), format="turtle")
    g.parse(data=resources.control_path().read_text().replace('kg:function_id "Standstill"',
                                                              'kg:function_id "Hover"'), format="turtle")
    ctl = Controller(load_control_spec(g), settings=ControllerSettings(mpc=untimed(), safety=RELAXED))
    _, diag = ctl.step((1.0, 1.0, 0.0), [ba("stop", "stop", rect(0, 0, 2, 2), "CompleteTask")], limits=ROBOT)
    assert diag["fallback"].startswith("mpc_failed: UnsupportedFunction")
    ctl = Controller(spec, settings=ControllerSettings(mpc=untimed(), safety=RELAXED))
    _, diag = ctl.step((0.0, 0.0, 0.0), [lane(rect(-5, -3, 5, 3))], limits=ROBOT, force_stop="laser_dropout")
    assert diag["fallback"] == "laser_dropout"


def test_safe_stop_decelerates_and_never_drives_into_a_no_enter_area():
    wall = rect(0.9, -1, 1.2, 1)
    prev = Command(1.0, 0.8)
    far = safe_stop(prev, ROBOT, 0.1, pose=(-5.0, 0.0, 0.0), no_enter=[wall], radius=R)
    assert far.v == pytest.approx(0.85) and far.omega == pytest.approx(0.5)
    near = safe_stop(prev, ROBOT, 0.1, pose=(0.4, 0.0, 0.0), no_enter=[wall], radius=R)
    assert near.v == 0.0   # braking from 0.85 m/s needs 0.33 m: it would reach the wall
    away = safe_stop(prev, ROBOT, 0.1, pose=(0.4, 0.0, math.pi), no_enter=[wall], radius=R)
    assert away.v == pytest.approx(0.85)   # moving away from the area may continue to brake smoothly
    ctl = Controller(default_spec(), settings=ControllerSettings(mpc=untimed(), safety=RELAXED))
    ctl.last_command = Command(1.0, 0.0)
    cmd, diag = ctl.step((0.4, 0.0, 0.0), [lane(rect(-5, -3, 5, 3)), ba("w", "no_enter", wall, "NoDamage")],
                         limits=ROBOT, force_stop="test")
    assert diag["fallback"] == "test" and cmd.v == 0.0


def test_stopped_robot_stays_until_the_monitors_release_it():
    stop = ba("goal", "stop", rect(-1, -1, 1, 1), "CompleteTask")
    bas = [lane(rect(-5, -3, 5, 3)), stop]
    ctl = Controller(default_spec(), settings=ControllerSettings(mpc=untimed(), safety=RELAXED))
    cmd, diag = ctl.step((0.0, 0.0, 0.0), bas, limits=ROBOT)
    assert cmd == Command(0.0, 0.0) and "Standstill" in diag["constraints"] and diag["latched_stop"] == ["goal"]
    # localisation jitter: footprint no longer fully inside (Contains fails) but still overlapping
    cmd, diag = ctl.step((0.85, 0.0, 0.0), bas, limits=ROBOT)
    assert cmd == Command(0.0, 0.0) and "goal" in diag["relevant_bas"]
    # the stop area disappears (e.g. a temporary stop area expires): the robot drives on
    cmd, diag = ctl.step((0.85, 0.0, 0.0), bas[:1], limits=ROBOT)
    assert cmd.v > 0.3 and diag["latched_stop"] == []
    # expired injected stop area is ignored
    timed = ba("tmp", "stop", rect(-1, -1, 1, 1), "NoDamage")
    timed.expires_at = 4.0
    _, diag = Controller(default_spec(), settings=ControllerSettings(mpc=untimed(), safety=RELAXED)).step((0, 0, 0), [bas[0], timed],
                                                                          limits=ROBOT, now=5.0)
    assert "tmp" not in diag["relevant_bas"]


def test_clip_command():
    lim = M.ActiveLimits(v=0.5, omega=0.2)
    out, changed = clip_command(Command(2.0, -1.0, 0.3), lim)
    assert changed and out == Command(0.5, -0.2, 0.0)
    out, changed = clip_command(Command(0.3, 0.4, 0.4), lim, model="holonomic")
    assert changed and math.hypot(out.v, out.vy) == pytest.approx(0.5) and out.omega == 0.2
    out, _ = clip_command(Command(math.nan, math.inf), lim)
    assert out == Command(0.0, 0.0)
    assert within_limits(Command(0.5, -0.2), lim) and not within_limits(Command(0.51, 0.0), lim)


# --------------------------------------------------------------------------------------------------------
# output always finite and within limits
# --------------------------------------------------------------------------------------------------------
POOL = [lane(rect(-3, -2, 6, 2)), lane(rect(0, -4, 2, 4), (0.0, 1.0), 0.6, 0.8, ba_id="cross"),
        ba("avoid", "avoid", rect(1, -1, 3, 0.5), "Safety", DRIVE[:2], (0.3, 0.4)),
        ba("pillar", "no_enter", rect(2.5, 0.6, 3.0, 1.2), "NoDamage"),
        ba("U", "no_enter", Polygon([(4, -1), (5, -1), (5, 1), (4, 1), (4, 0.6), (4.6, 0.6), (4.6, -0.6),
                                     (4, -0.6)]), "NoDamage"),
        ba("goal", "stop", rect(-3, -2, -1, 0), "CompleteTask")]
_CONTROLLERS = {s: Controller(default_spec(), settings=ControllerSettings(mpc=untimed(solver=s), safety=RELAXED))
                for s in SOLVERS}
coord = st.one_of(st.floats(-3.5, 6.5), st.sampled_from([math.nan, math.inf]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=coord, y=st.floats(-3, 3), th=st.floats(-7, 7), v0=st.floats(-1, 1), w0=st.floats(-2, 2),
       vmax=st.floats(0.0, 1.5), wmax=st.floats(0.0, 2.0), subset=st.lists(st.booleans(), min_size=6, max_size=6),
       solver=st.sampled_from(SOLVERS),
       prio=st.sampled_from([None, ("NoDamage", "CompleteTask", "Progress", "Safety")]))
def test_commands_are_always_finite_and_within_limits(x, y, th, v0, w0, vmax, wmax, subset, solver, prio):
    ctl = _CONTROLLERS[solver]
    ctl.last_command = Command(v0, w0)
    robot = RobotLimits(v_max=vmax, omega_max=wmax)
    bas = [b for b, keep in zip(POOL, subset) if keep]
    cmd, diag = ctl.step((x, y, th), bas, prio, robot)
    assert cmd.is_finite()
    lim = M.ActiveLimits(**diag["active_limits"])
    assert lim.v <= vmax + 1e-12 and lim.omega <= wmax + 1e-12
    assert within_limits(cmd, lim, tol=1e-9)
    if diag["fallback"] is None and "Standstill" in diag["constraints"]:
        assert cmd == Command(0.0, 0.0)


def test_second_start_is_rate_limited_while_the_robot_stands(monkeypatch):
    """A standing robot gets a second start (a way out of local minima); after one that did not win, the
    next is tried ``escape_every`` ticks later, each further loss in a row doubles the wait up to
    ``escape_max_wait``, and moving again resets it."""
    mpc = MPC(untimed(escape_every=5, escape_max_wait=20))
    attempts = []
    real = MPC._attempt

    def counting(self, *args, **kwargs):
        attempts.append(1)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(MPC, "_attempt", counting)
    cop = cop_from_terms([align(1, 0)])   # aligned and nothing to gain: the second start never wins

    def per_solve(u_prev, n):
        out = []
        for _ in range(n):
            attempts.clear()
            assert mpc.solve([0, 0, 0], cop, ROBOT, u_prev=u_prev).accepted
            out.append(len(attempts))
        return out

    counts = per_solve([0, 0], 80)
    tried = [i for i, c in enumerate(counts) if c == 2]
    assert set(counts) == {1, 2} and tried[0] == 0
    assert [b - a for a, b in itertools.pairwise(tried)] == [5, 10, 20, 20, 20], counts
    assert per_solve([0.5, 0], 2) == [1, 1], "no second start while moving"
    assert per_solve([0, 0], 1) == [2], "standing again: tried at once"


# --------------------------------------------------------------------------------------------------------
# the cost-to-go with a guidance field: turning toward the way on, thin avoid areas
# --------------------------------------------------------------------------------------------------------
def _east_field():
    from kgcop.runtime.guidance import Guidance, arrival_region, build_field
    return Guidance(build_field(rect(0, 0, 14, 4), arrival_region(rect(12, 1, 13.5, 3), R), v_max=1.0, radius=R))


def test_a_robot_facing_away_from_the_way_on_turns_toward_it_although_turning_alone_gains_nothing_in_the_horizon():
    """Standing with the way on behind it, rotation limited so that turning round takes 6 s (four
    horizons), no AlignDirection (an avoid area dismissed it) and no reversing: the field's value depends
    on the position only, so a plan that only turns gained nothing and the robot stood. The cost-to-go of
    a unicycle counts the time still to turn toward the field's way on, and the robot turns round and
    drives on."""
    guidance = _east_field()
    mpc = MPC(untimed())
    cop = cop_from_terms([speed(), T("CostToGo", input_type=TRANS),
                          T("SpeedLimitRot", ["rotational speed limit"], [0.5])])
    x = np.array([4.0, 2.0, math.pi])          # facing west; the goal is 8 m east
    v0 = float(guidance.sample(x[None, :2])[0])
    for _ in range(100):
        res = mpc.solve(x, cop, ROBOT, u_prev=None, guidance=guidance)
        assert res.accepted
        assert abs(res.command[1]) <= 0.5 + 1e-6
        x, _ = integrate(x, Command(float(res.command[0]), float(res.command[1]), 0.0))
    assert float(guidance.sample(x[None, :2])[0]) < v0 - 4.0      # well on the way east
    assert math.cos(x[2]) > 0.9                                    # and facing it


def test_avoid_area_distance_is_bounded_by_its_inscribed_radius():
    """The signed distance the AvoidArea term linearises never goes below -depth, the area's largest
    inscribed radius: crossing a 0.4 m band costs what 0.2 m of depth costs, not an ever deeper hinge."""
    band, square = rect(0, 0, 10, 0.4), rect(0, 2, 3, 5)
    # an upper bound, within the estimate's tolerance (5 % of the square root of the area, >= 2 cm)
    assert 0.2 - 1e-9 <= M.area_depth(band) <= 0.2 + 0.05 * math.sqrt(band.area) + 1e-9
    assert 1.5 - 1e-9 <= M.area_depth(square) <= 1.5 + 0.05 * math.sqrt(square.area) + 1e-9
    s = MPCSettings()
    X = np.zeros((s.horizon + 1, 3))
    X[:, 1] = 0.1                                                      # inside the band
    tick = M.TickContext(settings=s, x0=X[0], X_pred=X, limits=M.ActiveLimits(v=1.0, omega=1.0), robot=ROBOT)
    out = M.builder("AvoidArea").fill(tick, [T("AvoidArea", area=band, intention="Safety")], 8)
    depth = out["AvoidArea.depth"].reshape(s.horizon, 8)
    assert np.all(depth[:, 0] == M.area_depth(band)) and np.all(depth[:, 1:] == 0.0)


def test_the_cost_to_go_patch_covers_what_the_robot_can_reach_in_one_horizon():
    """The patch of field values the MPC interpolates is sized to the robot of the solve
    (MPCSettings.patch_nodes): a 2 m/s robot drives 3 m in the 1.5 s horizon, beyond the 2.15 m a fixed
    46-node patch spanned (positions beyond are clamped to its edge, where the field's slope is lost); a
    1 m/s robot gets 36 nodes instead of 46 (the tick's B-spline products fall by 36 %), an even number
    like 46, so the nodes sit where they did. A fixed number is kept as given."""
    s = MPCSettings()
    for v in (0.3, 1.0, 1.43, 2.0, 3.5):
        n = s.patch_nodes(v)
        assert (n - 3) / 2 * s.cost_to_go_spacing >= v * s.horizon * s.dt - 1e-9
        assert (n - 6) / 2 * s.cost_to_go_spacing < v * s.horizon * s.dt + s.cost_to_go_spacing
        assert n % 2 == 0
    assert s.patch_nodes(1.0) == 36 and MPCSettings(cost_to_go_nodes=46).patch_nodes(2.0) == 46
    with pytest.raises(ValueError):
        MPCSettings(cost_to_go_nodes=3)

    from kgcop.runtime.guidance import Guidance, arrival_region, build_field
    guidance = Guidance(build_field(rect(0, 0, 30, 4), arrival_region(rect(27, 1, 28.5, 3), R), v_max=2.0, radius=R))
    fast = RobotLimits(v_max=2.0, omega_max=1.5)
    mpc = MPC(untimed())
    cop = cop_from_terms([speed(), T("CostToGo", input_type=TRANS)])
    x = np.array([3.0, 2.0, 0.0])
    for _ in range(15):
        res = mpc.solve(x, cop, fast, u_prev=None, guidance=guidance)
        assert res.accepted
        x, _ = integrate(x, Command(float(res.command[0]), float(res.command[1]), 0.0))
    n = mpc.settings.cost_to_go_nodes
    assert n == s.patch_nodes(2.0)
    span = (n - 3) / 2 * s.cost_to_go_spacing
    assert np.max(np.abs(res.X[-1, :2] - res.X[0, :2])) <= span       # the plan's end is on the patch
    assert res.command[0] > 1.5          # and driving fast pays (1.72 m/s; 1.17 m/s with a fixed 46-node patch)
