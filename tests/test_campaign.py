"""The randomized closed-loop safety campaign (``kgcop campaign``, :mod:`kgcop.tools.campaign`).

* the quick profile: ~50 generated cases in closed loop on two worker processes, through the CLI, with
  the invariants asserted (no collision, no no-enter entry, no out-of-limit command, no error) and the
  named totals of the JSON summary checked;
* the generator is reproducible from the seed alone (and the seed derivation is pinned);
* the campaign's driver is tick for tick the runner of ``kgcop simulate``;
* the invariant checks and the outcome diagnosis catch what they should.
"""
from __future__ import annotations

import json
import math

import pytest
from shapely.geometry import box

from kgcop.cli import main
from kgcop.resources import data_dir
from kgcop.runtime.state import Command
from kgcop.sim import runner
from kgcop.sim.scenario import load_scenario
from kgcop.sim.world import KIND_UNKNOWN, Obstacle, ScriptedHuman, World
from kgcop.tools import campaign

QUICK_RUNS = 50
QUICK_SEED = 7


@pytest.mark.slow
def test_quick_campaign_keeps_every_invariant(tmp_path, capsys):
    """The quick profile through the CLI. Without wall-clock limits (inherited by the forked workers) the
    figures do not depend on the machine's load; the deadline and the solver's time limit are tested in
    test_faults.py, and ``kgcop campaign`` itself runs with them."""
    out = tmp_path / "campaign.json"
    code = main(["campaign", "--runs", str(QUICK_RUNS), "--seed", str(QUICK_SEED), "--profile", "quick", "--no-wall-clock",
                 "--workers", "2", "--out", str(out), "--no-progress"])
    table = capsys.readouterr().out
    s = json.loads(out.read_text())
    for key in campaign.TOTAL_KEYS:
        assert key in s, key
    assert s["runs"] == QUICK_RUNS
    assert isinstance(s["fallbacks"], dict)
    failing = json.dumps(s["failing_runs"], indent=1)[:4000]
    assert s["collisions"] == 0, failing
    assert s["no_enter_entries"] == 0, failing
    assert s["out_of_limit_commands"] == 0, failing
    assert s["errors"] == 0, failing
    assert s["goals_reached"] + s["standstills"] + s["oscillations"] + s["outcomes"].get("incomplete", 0) \
        == QUICK_RUNS
    assert s["goals_reached"] >= QUICK_RUNS // 10, "the robots should reach goals, not only stand"
    for f in s["failing_runs"]:
        assert {"seed", "outcome", "reason"} <= set(f)
    # every run is listed with its case seed, so a stuck one can be exported with --case SEED
    assert [r["seed"] for r in s["run_list"]] == [campaign.case_seed(QUICK_SEED, i) for i in range(QUICK_RUNS)]
    assert "goals reached" in table and "collisions" in table
    assert code == (0 if not s["failing_runs"] else 1)


# ------------------------------------------------------------------------------------------ generator
def test_case_seeds_are_pinned():
    # a failing seed printed on one machine must name the same case on every other one
    assert campaign.case_seed(1, 0) == 8944379271107171713
    assert campaign.case_seed(1, 1) != campaign.case_seed(2, 0)
    assert len({campaign.case_seed(1, i) for i in range(1000)}) == 1000


def test_generator_is_reproducible_from_the_seed_alone():
    for seed in (campaign.case_seed(3, i) for i in range(12)):
        a, b = campaign.generate_case(seed), campaign.generate_case(seed)
        assert json.dumps(a.geojson, sort_keys=True) == json.dumps(b.geojson, sort_keys=True)
        assert a.scenario == b.scenario and a.info == b.info


def test_generator_covers_the_variety_the_campaign_claims():
    cases = [campaign.generate_case(campaign.case_seed(11, i)) for i in range(60)]
    kinds = {c.kind for c in cases}
    assert kinds == set(campaign.MAP_KINDS)
    assert {c.scenario.robot.kinematics for c in cases} == {"unicycle", "holonomic"}
    assert len({c.scenario.priority for c in cases}) >= 6
    injected = [e for c in cases for e in c.scenario.events if isinstance(e, campaign.AddBehaviorArea)]
    assert {e.area["EB_type"] for e in injected} == {"stop", "avoid", "no_enter", "drive"}
    assert {e.area["intention_type"] for e in injected} == set(campaign.paper_priority())
    assert {e.frame for e in injected} == {"map", "robot"}
    assert any(c.scenario.humans for c in cases) and any(c.scenario.obstacles for c in cases)
    assert any(isinstance(e, campaign.LaserDropout) for c in cases for e in c.scenario.events)
    assert any(abs(c.info["rotation_deg"]) not in (0.0, 90.0, 180.0) for c in cases)


def test_generated_maps_are_valid_and_starts_are_clear():
    for i in range(10):
        case = campaign.generate_case(campaign.case_seed(5, i))
        graph = campaign._application_graph(case)
        loop = runner.build_loop(case.scenario, graph=graph)
        world = case.scenario.build_world(runner.map_obstacles(loop.behavior_map))
        assert not world.footprint_collisions(0.0), f"case {case.seed} starts in contact"
        lanes = [sa for sa in loop.behavior_map.store.static if any(c.endswith("#Lane") for c in sa.classes)]
        assert any(sa.geometry.contains(world.footprint()) for sa in lanes), "the robot starts in a lane"
        for g in case.scenario.goals:
            goal = loop.behavior_map.store.get(g).geometry
            assert any(sa.geometry.contains(goal) for sa in lanes), f"goal {g} lies in a lane"


def test_exported_case_loads_as_a_scenario(tmp_path):
    case = campaign.generate_case(campaign.case_seed(1, 4))
    p = campaign.export_case(case, tmp_path)
    scn = load_scenario(p)
    assert scn.robot == case.scenario.robot and scn.goals == case.scenario.goals
    assert len(scn.events) == len(case.scenario.events) and len(scn.humans) == len(case.scenario.humans)
    assert main(["campaign", "--case", str(case.seed), "--export", str(tmp_path / "again")]) == 0


# ------------------------------------------------------------------------------------------ the driver
@pytest.mark.slow
def test_the_campaign_driver_is_the_simulate_runner_tick_for_tick():
    import json as _json

    scn = load_scenario(data_dir() / "scenarios" / "exp3_goal_change.yaml")
    geojson = _json.loads((data_dir() / "maps" / "paper_lab.geojson").read_text())
    case = campaign.Case(seed=0, index=None, kind="bundled", geojson=geojson, scenario=scn)
    ref = runner.run_scenario(scn, progress=False, wall_clock=False)
    got, checks, stop = campaign.simulate_case(case, early_stop=False, wall_clock=False)
    assert len(got.records) == len(ref.records)
    for a, b in zip(got.records, ref.records):
        assert (a.t, a.x, a.y, a.theta, a.v, a.omega, a.destination, a.fallback) == \
            (b.t, b.x, b.y, b.theta, b.v, b.omega, b.destination, b.fallback)
    assert got.summary["goals_reached"] == ref.summary["goals_reached"]
    assert got.summary["collisions"] == ref.summary["collisions"]
    assert checks.collisions == 0 and stop == "all goals reached"


# ------------------------------------------------------------------------------------------ the checks
def _world(human: ScriptedHuman | None = None) -> World:
    obstacles = [Obstacle("w", "wall", box(2.0, -1.0, 2.2, 1.0)), Obstacle("b", KIND_UNKNOWN, box(0, 2, 1, 3))]
    return World(obstacles, [human] if human else [], start=(0.0, 0.0, 0.0), radius=0.3, dt=0.1)


def test_checks_count_a_robot_that_drives_into_a_wall():
    w, c = _world(), campaign._Checks()
    for _ in range(25):
        prev = (w.state.x, w.state.y)
        w.step((1.0, 0.0))
        c.bodies(w, prev, 1.0, 1.0)
    assert c.collisions > 0 and "wall:w" in c.collisions_by_body and c.human_contacts == 0


def test_checks_tell_a_human_walking_into_a_standing_robot_from_a_robot_hitting_a_human():
    walker = ScriptedHuman("h", path=((1.5, 0.0), (-1.5, 0.0)), speed=1.0)
    w, c = _world(walker), campaign._Checks()
    for _ in range(30):
        prev = (w.state.x, w.state.y)
        w.step((0.0, 0.0))
        c.bodies(w, prev, 0.0, 0.0)
    assert c.collisions == 0 and c.human_contacts > 0, "the human's fault"
    stander = ScriptedHuman("s", path=((1.5, 0.0),), speed=1.0)
    w, c = _world(stander), campaign._Checks()
    for _ in range(15):
        prev = (w.state.x, w.state.y)
        w.step((1.0, 0.0))
        c.bodies(w, prev, 1.0, 1.0)
    assert c.collisions > 0 and "human:s" in c.collisions_by_body, "the robot's fault"


def test_checks_catch_commands_out_of_the_limits():
    robot = campaign.RobotSpec(start=(0, 0, 0), radius=0.3, v_max=1.0, omega_max=1.5)
    c = campaign._Checks()
    active = {"v": 0.4, "omega": 0.5, "standstill": False}
    c.command(0.1, Command(0.4, 0.5), active, robot, ())
    assert c.out_of_limit_commands == 0
    c.command(0.2, Command(0.5, 0.0), active, robot, ())               # beyond the active limit
    c.command(0.3, Command(math.nan, 0.0), active, robot, ())          # not finite
    c.command(0.4, Command(0.2, 1.6), None, robot, ())                 # beyond the platform
    c.command(0.5, Command(0.2, 0.0, 0.1), None, robot, ())            # sideways for a unicycle
    c.command(0.6, Command(0.2, 0.0), None, robot, (("BA_1", "avoid"),))  # above a binding BA's limit
    assert c.out_of_limit_commands == 5
    assert [d["why"].split(" ")[0] for d in c.out_of_limit_details] == \
        ["beyond", "not", "beyond", "sideways", "beyond"]


def _result(records, dest_xy=(10.0, 0.0)):
    from types import SimpleNamespace

    from shapely.geometry import Point

    from kgcop.runtime.spatial import SA, SpatialStore

    store = SpatialStore([SA("G1", frozenset(), Point(dest_xy).buffer(0.5))])
    from kgcop.testing import bundled_control
    bm = SimpleNamespace(store=store, bas=[], knowledge=SimpleNamespace(control=bundled_control()))
    scn = SimpleNamespace(goals=("G1",), dt=0.1, duration=len(records) * 0.1,
                          robot=campaign.RobotSpec(start=(0, 0, 0), radius=0.3, v_max=1, omega_max=1))
    return SimpleNamespace(scenario=scn, records=records, summary={"goals_reached": []}, behavior_map=bm)


def _rec(t, x, y, th, v, w=0.0):
    return runner.TickRecord(t=t, x=x, y=y, theta=th, v=v, omega=w, vy=0.0, destination="G1",
                             relevant_bas=[], function_ids=["MaximizeTranslationalSpeed", "NoEnterArea"],
                             solver_status="Solve_Succeeded", fallback=None, tick_ms=1.0)


def test_outcome_diagnoses_oscillation_standstill_and_progress():
    # back and forth on one spot for 30 s: endless oscillation
    rec = [_rec(0.1 * k, 0.3 * math.sin(0.5 * k), 0.0, 0.0, 0.3) for k in range(300)]
    assert campaign.outcome_of(_result(rec))[0] == "oscillation"
    # turning on the spot for 30 s is moving too
    rec = [_rec(0.1 * k, 0.0, 0.0, math.remainder(0.15 * k, math.tau), 0.0, 1.5) for k in range(300)]
    assert campaign.outcome_of(_result(rec))[0] == "oscillation"
    # slow but steady progress toward the goal: not a failure
    rec = [_rec(0.1 * k, 0.01 * k, 0.0, 0.0, 0.1) for k in range(300)]
    assert campaign.outcome_of(_result(rec))[0] == "incomplete"
    # standing: a standstill with the reason from the diagnostics
    rec = [_rec(0.1 * k, 1.0, 0.0, 0.0, 0.0) for k in range(300)]
    out, reason, _ = campaign.outcome_of(_result(rec))
    assert out == "standstill" and reason.startswith("stalled")


def test_path_oracle_tells_a_blocked_world_from_an_open_one():
    from dataclasses import replace
    from types import SimpleNamespace

    from shapely.geometry import Polygon

    for i in range(60):
        case = campaign.generate_case(campaign.case_seed(5, i))
        if case.kind != "corridor" or case.scenario.obstacles:
            continue
        loop = runner.build_loop(case.scenario, graph=campaign._application_graph(case))
        bm = loop.behavior_map
        bm.set_destination(case.scenario.goals[0])
        if campaign.path_exists(SimpleNamespace(scenario=case.scenario, behavior_map=bm)):
            break
    else:
        pytest.fail("no open corridor among 60 cases")
    # an unknown box across the whole corridor, halfway between the start and the goal
    (sx, sy), g = case.scenario.robot.start[:2], bm.store.get(case.scenario.goals[0]).geometry.centroid
    d = (g.x - sx, g.y - sy)
    n = math.hypot(*d)
    d = (d[0] / n, d[1] / n)
    m = ((sx + g.x) / 2, (sy + g.y) / 2)
    slab = Polygon([(m[0] + a * 0.2 * d[0] - b * 20 * d[1], m[1] + a * 0.2 * d[1] + b * 20 * d[0])
                    for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    blocked = replace(case.scenario, obstacles=(Obstacle("across", KIND_UNKNOWN, slab),))
    assert campaign.path_exists(SimpleNamespace(scenario=blocked, behavior_map=bm)) is False
