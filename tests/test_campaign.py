"""The randomized closed-loop safety campaign (``kgcop campaign``, :mod:`kgcop.tools.campaign`).

* the quick profile: ~50 generated cases in closed loop on two worker processes, through the CLI, with
  the invariants asserted (no collision, no no-enter entry, no out-of-limit command, no error) and the
  named totals of the JSON summary checked;
* the generator is reproducible from the seed alone (and the seed derivation is pinned);
* the campaign's driver is tick for tick the runner of ``kgcop simulate``;
* the invariant checks and the outcome diagnosis catch what they should.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import Counter

import pytest
from shapely.geometry import box

from kgcop.cli import main
from kgcop.resources import data_dir
from kgcop.runtime.state import Command
from kgcop.sim import runner
from kgcop.sim.scenario import load_scenario
from kgcop.sim.world import KIND_UNKNOWN, Obstacle, ScriptedHuman, World
from kgcop.tools import campaign, worlds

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


def _fingerprint(case) -> str:
    scn = dataclasses.replace(case.scenario, behaviors=tuple(p.name for p in case.scenario.behaviors))
    return json.dumps(case.geojson, sort_keys=True) + repr(scn) + json.dumps(case.info, sort_keys=True)


def _digest(version: int, n: int = 40) -> str:
    h = hashlib.sha256()
    for i in range(n):
        h.update(_fingerprint(campaign.generate_case(campaign.case_seed(1, i), version=version)).encode())
    return h.hexdigest()[:16]


def test_generator_version_1_is_frozen():
    """The seeds of the regression tests that name version 1 still name the same cases."""
    assert _digest(1) == "56c5606124c6a4c5"


def test_generator_is_reproducible_from_the_seed_alone():
    assert campaign.GENERATOR_VERSION == 2
    for seed in (campaign.case_seed(3, i) for i in range(16)):
        a, b = campaign.generate_case(seed), campaign.generate_case(seed)
        assert _fingerprint(a) == _fingerprint(b)
        assert a.scenario == b.scenario and a.info == b.info
    # ... and from nothing else: not the order of the calls, not the global random state
    import random
    seeds = [campaign.case_seed(3, i) for i in range(6)]
    first = [_fingerprint(campaign.generate_case(s)) for s in seeds]
    random.seed(12345)
    assert [_fingerprint(campaign.generate_case(s)) for s in reversed(seeds)] == first[::-1]
    assert campaign.generate_case(seeds[0], profile="quick").geojson != campaign.generate_case(seeds[0]).geojson


@pytest.fixture(scope="module")
def cases():
    return [campaign.generate_case(campaign.case_seed(11, i)) for i in range(240)]


def test_generator_makes_every_kind_over_a_range_of_seeds(cases):
    kinds = Counter(c.kind for c in cases)
    assert set(kinds) == set(campaign.MAP_KINDS) == set(worlds.KINDS)
    assert all(n >= 10 for n in kinds.values()), kinds
    # the junction kinds in each variant, with lanes that overlap and lanes that only touch
    junction = Counter((c.kind, c.info["variant"], c.info["contact"]) for c in cases
                       if c.kind in ("t_junction", "crossing"))
    for kind, variant in (("t_junction", "into_branch"), ("t_junction", "from_stem"), ("t_junction", "straight_on"),
                          ("crossing", "turn"), ("crossing", "straight_on")):
        assert junction[(kind, variant, "overlap")] + junction[(kind, variant, "touch")] > 0, (kind, variant)
    assert {k[2] for k in junction} == {"overlap", "touch"}
    doors = [c.info for c in cases if c.kind == "doorway"]
    assert {d["door_fit"] for d in doors} >= {"wide", "snug"}
    assert any(d["pillar_before_door"] for d in doors) and not all(d["pillar_before_door"] for d in doors)
    assert {d["variant"] for d in doors} == {"corridor", "rooms"}
    pallets = [p for c in cases for p in c.info.get("pallet_details", [])]
    assert any(max(p["free_beside"]) >= worlds.WIDE_GAP for p in pallets)
    assert any(max(p["free_beside"]) < worlds.WIDE_GAP for p in pallets)
    assert {p["label"] for p in pallets} >= {"pallet", "bin"}
    assert sum(c.info["pillar_pairs"] for c in cases) > 5, "pillars on both sides"
    assert {c.info["variant"] for c in cases if c.kind == "one_way_pair"} == {"ahead", "other_lane", "loop"}
    # one-way lanes (with a direction) and two-way lanes (without)
    lanes = [f["properties"] for c in cases for f in c.geojson["features"] if f["properties"]["SA_type"] == "Lane"]
    assert any("direction" in p for p in lanes) and any("direction" not in p for p in lanes)


def test_generator_uses_the_user_sb_set_in_both_priority_orders(cases):
    sets = Counter((c.info["sbs"], c.info["priority_order"]) for c in cases)
    assert set(sets) == {("table1", "safety_first"), ("table1", "progress_first"),
                         ("user", "safety_first"), ("user", "progress_first")}
    assert 0.15 < (sets[("user", "safety_first")] + sets[("user", "progress_first")]) / len(cases) < 0.45
    for c in cases:
        p = c.scenario.priority
        assert (p.index("Safety") < p.index("Progress")) == (c.info["priority_order"] == "safety_first")
        if c.info["sbs"] == "user":
            assert [b.name for b in c.scenario.behaviors] == ["campaign_user.ttl"]
            assert not c.scenario.humans and not c.scenario.obstacles, "the user set has no SB for them"
        else:
            assert [b.name for b in c.scenario.behaviors] == ["paper_table1.ttl"]
    text = worlds.user_behaviors_path().read_text()
    assert "SB_8" not in text and "SQ_AroundArea" not in text, "no stay-in-lane SB in the user set"


def test_generator_covers_the_variety_the_campaign_claims(cases):
    cases = cases[:80]
    assert {c.scenario.robot.kinematics for c in cases} == {"unicycle", "holonomic"}
    assert len({c.scenario.priority for c in cases}) >= 6
    injected = [e for c in cases for e in c.scenario.events if isinstance(e, campaign.AddBehaviorArea)]
    assert {e.area["EB_type"] for e in injected} == {"stop", "avoid", "no_enter", "drive"}
    assert {e.area["intention_type"] for e in injected} == set(campaign.paper_priority())
    assert {e.frame for e in injected} == {"map", "robot"}
    assert any(c.scenario.humans for c in cases) and any(c.scenario.obstacles for c in cases)
    assert any(isinstance(e, campaign.LaserDropout) for c in cases for e in c.scenario.events)
    assert any(abs(c.info["rotation_deg"]) not in (0.0, 90.0, 180.0) for c in cases)
    assert {c.info["mirrored"] for c in cases} == {True, False}


def _lanes_and_goals(case):
    graph = campaign._application_graph(case)
    loop = runner.build_loop(case.scenario, graph=graph)
    bm = loop.behavior_map
    lanes = [sa for sa in bm.store.static if any(c.endswith("#Lane") for c in sa.classes)]
    return loop, bm, lanes


@pytest.mark.slow
def test_generated_maps_are_valid_starts_are_clear_and_goals_lie_on_lanes():
    seen = Counter()
    for i in range(80):
        case = campaign.generate_case(campaign.case_seed(5, i))
        if seen[case.kind] >= 2:
            continue
        seen[case.kind] += 1
        _, bm, lanes = _lanes_and_goals(case)
        world = case.scenario.build_world(runner.map_obstacles(bm))
        assert not world.footprint_collisions(0.0), f"case {case.seed} starts in contact"
        start_lanes = [sa for sa in lanes if sa.geometry.contains(world.footprint())]
        assert start_lanes, f"case {case.seed}: the robot starts in a lane"
        for g in case.scenario.goals:
            goal = bm.store.get(g).geometry
            assert any(sa.geometry.contains(goal) for sa in lanes), f"goal {g} lies in a lane"
        if case.kind in ("t_junction", "crossing"):
            # the goal is on another lane than the start: no lane the robot starts on contains it
            last = bm.store.get(case.scenario.goals[-1]).geometry
            assert not any(sa.geometry.intersects(last) for sa in start_lanes), case.seed
    assert set(seen) == set(campaign.MAP_KINDS), seen


def test_exported_case_loads_as_a_scenario(tmp_path):
    case = campaign.generate_case(campaign.case_seed(1, 4))
    p = campaign.export_case(case, tmp_path)
    scn = load_scenario(p)
    assert scn.robot == case.scenario.robot and scn.goals == case.scenario.goals
    assert len(scn.events) == len(case.scenario.events) and len(scn.humans) == len(case.scenario.humans)
    assert "generator version 2" in p.read_text().splitlines()[0]
    assert main(["campaign", "--case", str(case.seed), "--export", str(tmp_path / "again")]) == 0
    user = next(c for c in (campaign.generate_case(campaign.case_seed(1, i)) for i in range(40))
                if c.info["sbs"] == "user")
    p = campaign.export_case(user, tmp_path / "user")
    scn = load_scenario(p)
    assert [b.name for b in scn.behaviors] == ["campaign_user.ttl"] and scn.priority == user.scenario.priority
    # a seed of the first generator, by its version
    assert main(["campaign", "--case", "8944379271107171713", "--generator", "1", "--export", str(tmp_path / "v1")]) == 0
    first = (tmp_path / "v1" / "campaign_8944379271107171713.yaml").read_text().splitlines()[0]
    assert first.endswith("(l_corridor); generator version 1"), first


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


def _open_corridor(campaign_seed: int = 5):
    """An open corridor case of the generator (no obstacles, a path exists) and its behavior map."""
    from types import SimpleNamespace

    for i in range(60):
        case = campaign.generate_case(campaign.case_seed(campaign_seed, i))
        if case.kind != "corridor" or case.scenario.obstacles:
            continue
        loop = runner.build_loop(case.scenario, graph=campaign._application_graph(case))
        bm = loop.behavior_map
        bm.set_destination(case.scenario.goals[0])
        if campaign.path_exists(SimpleNamespace(scenario=case.scenario, behavior_map=bm)):
            return case, bm
    pytest.fail("no open corridor among 60 cases")


def _slab_across(scn, goal):
    """An unknown box across the whole corridor, halfway between the start and the goal's centre."""
    from shapely.geometry import Polygon

    (sx, sy), g = scn.robot.start[:2], goal.centroid
    d = (g.x - sx, g.y - sy)
    n = math.hypot(*d)
    d = (d[0] / n, d[1] / n)
    m = ((sx + g.x) / 2, (sy + g.y) / 2)
    slab = Polygon([(m[0] + a * 0.2 * d[0] - b * 20 * d[1], m[1] + a * 0.2 * d[1] + b * 20 * d[0])
                    for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return dataclasses.replace(scn, obstacles=(Obstacle("across", KIND_UNKNOWN, slab),))


def test_path_oracle_tells_a_blocked_world_from_an_open_one():
    from types import SimpleNamespace

    case, bm = _open_corridor()
    blocked = _slab_across(case.scenario, bm.store.get(case.scenario.goals[0]).geometry)
    assert campaign.path_exists(SimpleNamespace(scenario=blocked, behavior_map=bm)) is False


# ------------------------------------------------------------------------------------------ the path oracle
def _feature(fid, sa_type, poly, **props):
    ring = [list(map(float, q)) for q in poly.exterior.coords]
    return {"type": "Feature", "properties": {"id": fid, "SA_type": sa_type, **props},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}


def _hand_case(features, start, goals, *, radius=0.3, table1=False):
    """A case on a map the test builds itself (the user SB set unless ``table1``)."""
    from pathlib import Path

    from kgcop.sim.scenario import Scenario

    scn = Scenario(name="hand", path=Path("hand.yaml"), map=Path("hand.geojson"),
                   behaviors=(campaign.behaviors_path() if table1 else worlds.user_behaviors_path(),),
                   priority=worlds.USER_PRIORITIES["safety_first"],
                   robot=campaign.RobotSpec(start=(*start, 0.0), radius=radius, v_max=1.0, omega_max=1.5),
                   goals=tuple(goals), duration=30.0, dt=0.1)
    geojson = {"type": "FeatureCollection", "features": features}
    return campaign.Case(seed=0, index=None, kind="hand", geojson=geojson, scenario=scn)


def _pallet_corridor(gap: float, *, radius: float = 0.3, direction=(1.0, 0.0), table1: bool = False):
    """A 2.7 m corridor (lane across its whole width) with a 1.2 x 0.8 pallet in the middle of the lane,
    ``gap`` m free between the pallet and the lower wall and 0.2 m above it."""
    W = 2.7
    lane_props = {} if direction is None else {"direction": list(direction)}
    feats = [_feature("W1", "Wall", box(-0.2, -0.2, 12.2, 0.0)), _feature("W2", "Wall", box(-0.2, W, 12.2, W + 0.2)),
             _feature("W3", "Wall", box(-0.2, 0.0, 0.0, W)), _feature("W4", "Wall", box(12.0, 0.0, 12.2, W)),
             _feature("L1", "Lane", box(0.05, 0.05, 11.95, W - 0.05), **lane_props),
             _feature("G1", "Goal", box(10.0, 0.1, 11.3, W - 0.1)),
             _feature("PAL1", "Pillar", box(5.0, gap, 6.2, W - 0.2), label="pallet")]
    return _hand_case(feats, (1.2, W / 2), ["G1"], radius=radius, table1=table1)


@pytest.mark.slow
def test_oracle_uses_the_footprint_beside_a_pallet():
    """A pallet leaving less than the robot's diameter beside it blocks the lane; leaving the diameter
    plus a little, or 1.3 m, it does not — in both SB sets."""
    r = 0.3
    for table1 in (False, True):
        assert campaign.case_verdict(_pallet_corridor(2 * r + 0.05, radius=r, table1=table1)) == (True, None)
        assert campaign.case_verdict(_pallet_corridor(1.3, radius=r, table1=table1)) == (True, None)
        ok, why = campaign.case_verdict(_pallet_corridor(2 * r - 0.05, radius=r, table1=table1))
        assert not ok and why == "pallet or bin leaves less than the footprint: PAL1", why
    # the same gap is wide enough for a smaller robot
    assert campaign.case_verdict(_pallet_corridor(0.55, radius=0.25))[0]
    assert not campaign.case_verdict(_pallet_corridor(0.55, radius=0.3))[0]


def test_oracle_keeps_one_way_lanes_one_way():
    """A goal behind the start on a one-way lane cannot be reached; on a two-way lane it can."""
    def behind(direction):
        W = 2.7
        props = {} if direction is None else {"direction": list(direction)}
        feats = [_feature("W1", "Wall", box(-0.2, -0.2, 12.2, 0.0)), _feature("W2", "Wall", box(-0.2, W, 12.2, W + 0.2)),
                 _feature("L1", "Lane", box(0.05, 0.05, 11.95, W - 0.05), **props),
                 _feature("G1", "Goal", box(0.5, 0.1, 1.8, W - 0.1))]
        return _hand_case(feats, (8.0, W / 2), ["G1"])
    assert campaign.case_verdict(behind(None)) == (True, None)
    assert campaign.case_verdict(behind((-1.0, 0.0))) == (True, None)
    assert campaign.case_verdict(behind((1.0, 0.0))) == (False, "one-way lanes lead away from the goal")


def _tee(contact: str, branch_width: float = 2.6, robot: float = 0.3):
    """A T: a through lane along x (0..12, width 2.6), a branch lane up from x = 5 with the goal at its
    end; the branch lane overlaps the through lane (``overlap``), ends at its edge (``touch``) or stops
    0.5 m short of it (``apart``)."""
    W = 2.6
    y0 = {"overlap": 0.05, "touch": W - 0.05, "apart": W + 0.45}[contact]
    x0 = 5.0 + (2.6 - branch_width) / 2
    feats = [_feature("L1", "Lane", box(0.05, 0.05, 11.95, W - 0.05), direction=[1.0, 0.0]),
             _feature("L2", "Lane", box(x0, y0, x0 + branch_width, 9.0), direction=[0.0, 1.0]),
             _feature("G1", "Goal", box(x0 + 0.05, 7.0, x0 + branch_width - 0.05, 8.4)),
             _feature("W1", "Wall", box(-0.2, -0.2, 12.2, 0.0)), _feature("W2", "Wall", box(-0.2, W, 5.0, W + 0.2)),
             _feature("W3", "Wall", box(7.6, W, 12.2, W + 0.2)), _feature("W4", "Wall", box(4.8, W, 5.0, 9.2)),
             _feature("W5", "Wall", box(7.6, W, 7.8, 9.2))]
    return _hand_case(feats, (1.2, W / 2), ["G1"], radius=robot)


def test_shortest_time_is_the_free_path_at_top_speed_and_none_when_blocked():
    """The time-to-goal ratio's denominator: the shortest way of the centre through the oracle's space
    at v_max — the straight distance in an open corridor (within the 8-neighbour grid's error), None
    once a box closes the corridor, and through a junction the way round the corner."""
    from types import SimpleNamespace

    from shapely.geometry import Point

    case, bm = _open_corridor()
    scn = case.scenario
    r, v = scn.robot.radius, scn.robot.v_max
    goal = bm.store.get(scn.goals[0]).geometry
    straight = Point(*scn.robot.start[:2]).distance(goal.buffer(-(r - campaign.ORACLE_SLACK)))
    t = campaign.shortest_time(SimpleNamespace(scenario=scn, behavior_map=bm))
    assert straight - 0.15 <= t * v <= 1.08 * straight + 0.15, (t, straight)
    blocked = _slab_across(scn, goal)
    assert campaign.shortest_time(SimpleNamespace(scenario=blocked, behavior_map=bm)) is None
    tee = _tee("touch")
    loop = runner.build_loop(tee.scenario, graph=campaign._application_graph(tee))
    ns = SimpleNamespace(scenario=tee.scenario, behavior_map=loop.behavior_map)
    core = loop.behavior_map.store.get(tee.scenario.goals[0]).geometry
    start = Point(*tee.scenario.robot.start[:2])
    t_tee = campaign.shortest_time(ns) * tee.scenario.robot.v_max
    # round the wall's corner: longer than the straight line to the goal (through the wall), shorter
    # than going along x first and then along y
    nearest = core.buffer(-(tee.scenario.robot.radius - campaign.ORACLE_SLACK))
    p = nearest.exterior.interpolate(nearest.exterior.project(start))
    assert start.distance(nearest) + 0.5 < t_tee < abs(p.x - start.x) + abs(p.y - start.y), t_tee


def test_oracle_routes_through_lanes_at_a_junction():
    """The goal on the branch lane is reachable through the junction whether the lanes overlap or only
    touch; lanes with a gap between them are not connected (the footprint would leave every lane)."""
    assert campaign.case_verdict(_tee("overlap")) == (True, None)
    assert campaign.case_verdict(_tee("touch")) == (True, None)
    ok, why = campaign.case_verdict(_tee("apart", robot=0.2))
    assert not ok and why == "no lane connection with room for the footprint", why


def test_summary_counts_impassable_worlds_and_their_reasons():
    recs = [{"index": i, "seed": i, "kind": k, "info": {"sbs": "user", "priority_order": "safety_first"},
             "outcome": o, "reason": "no drive area: x" if o == "standstill" else "reached", "failed": False,
             "path_exists": p, "path_reason": why, "ticks": 10}
            for i, (k, o, p, why) in enumerate([
                ("pallet_lane", "standstill", False, "pallet or bin leaves less than the footprint: PAL1"),
                ("doorway", "standstill", False, "door narrower than the footprint: DW1, DW2"),
                ("pallet_lane", "standstill", False, "pallet or bin leaves less than the footprint: PAL2"),
                ("corridor", "goal", True, None), ("t_junction", "standstill", True, None)])]
    s = campaign.summarize(recs, seed=1, wall_time=1.0, workers=1)
    for key in (*campaign.TOTAL_KEYS, "runs_with_path", "standstills_with_path", "standstills_without_path",
                "by_kind", "standstill_reasons", "run_list", "failing_runs"):
        assert key in s, key       # v1's fields are all still there
    assert s["impassable"] == 3 and s["runs_with_path"] == 2 and s["goals_reached_with_path"] == 1
    assert s["impassable_reasons"] == {"pallet or bin leaves less than the footprint": 2,
                                       "door narrower than the footprint": 1}
    assert s["by_kind"]["pallet_lane"]["impassable"] == 2 and s["by_sb_set"]["user/safety_first"]["runs"] == 5
    assert s["run_list"][0]["path_reason"].startswith("pallet")
    table = campaign.format_table(s)
    assert "judged impassable by the path oracle" in table and "door narrower than the footprint" in table
