"""Fleets: several robots, each with its own control loop, in one simulated world (``robots:`` in a scenario).

Every robot's world holds the others as moving discs (its laser sees them, contacts are counted); every
loop gets them as detections, which become ``kg:OtherRobot`` SAs that SBs target (data/behaviors/fleet.ttl).
"""
from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import pytest

from kgcop.errors import InvalidInput
from kgcop.resources import data_dir
from kgcop.sim.runner import run_fleet, run_scenario
from kgcop.sim.scenario import load_scenario
from kgcop.testing import MapBuilder, rect

#: closed-loop runs: left out of the quick subset (-m "not slow"); CI runs everything
pytestmark = pytest.mark.slow

CORRIDOR = rect(0, 0, 20, 3.0)


def _world(tmp_path: Path, robots: str, duration: float = 30.0, extra: str = "") -> Path:
    """A 20 m x 3 m corridor lane with a goal at each end, walls around it, the paper's SBs and the fleet's."""
    (MapBuilder().lane("L1", CORRIDOR).goal("G_west", rect(0.2, 0, 2.2, 3.0)).goal("G_east", rect(17.8, 0, 19.8, 3.0))
     .walls_around(CORRIDOR).write(tmp_path / "corridor.geojson"))
    for name in ("paper_table1.ttl", "fleet.ttl"):
        shutil.copy(data_dir() / "behaviors" / name, tmp_path / name)
    p = tmp_path / "fleet.yaml"
    p.write_text(textwrap.dedent(f"""\
        name: fleet corridor
        map: corridor.geojson
        behaviors: [paper_table1.ttl, fleet.ttl]
        behavior_subset: [SB_1, SB_2, SB_9, SB_12, SB_fleet_slow, SB_fleet_keep_clear]
        priority: [NoDamage, CompleteTask, Safety, Progress]
        duration: {duration}
        dt: 0.1
        laser: {{range_max: 8.0, beams: 181}}
        """) + robots + extra)
    return p


ONE_BEHIND_THE_OTHER = """\
robots:
  - {id: r1, start: [1.2, 1.5, 0.0], radius: 0.3, limits: [1.0, 1.5], goals: [G_east]}
  - {id: r2, start: [4.0, 1.5, 0.0], radius: 0.3, limits: [0.4, 1.5], goals: [G_east]}
"""


def test_a_fleet_sees_its_robots_keeps_them_apart_and_both_arrive(tmp_path):
    scn = load_scenario(_world(tmp_path, ONE_BEHIND_THE_OTHER, duration=45.0))
    assert [m.id for m in scn.members] == ["r1", "r2"]
    seen: set[str] = set()

    def observe(steps):
        for rid, step in steps.items():
            for ba in step.loop.behavior_map.bas:
                if ba.semantic_behavior == "SB_fleet_keep_clear":
                    seen.add(f"{rid} sees {ba.source_sas[0]}")

    res = run_fleet(scn, progress=False, wall_clock=False, observer=observe)
    # r1 (1 m/s) comes up behind r2 (0.4 m/s): both see the other as a kg:OtherRobot and keep clear of it
    assert {"r1 sees other_robot_r2", "r2 sees other_robot_r1"} <= seen
    assert res.summary["robot_contacts"]["ticks"] == 0
    assert all(n == 0 for n in res.summary["collisions"].values())
    reached = {(g["robot"], g["id"]) for g in res.summary["goals_reached"]}
    assert ("r2", "G_east") in reached                        # the one in front arrives
    r1 = res.runs["r1"].records
    gaps = [abs(a.x - b.x) for a, b in zip(r1, res.runs["r2"].records)]
    assert min(gaps) > 0.6                                    # two radii: they never touched


def test_loops_in_their_own_processes_drive_the_same_run(tmp_path):
    scn = load_scenario(_world(tmp_path, ONE_BEHIND_THE_OTHER, duration=6.0))
    a = run_fleet(scn, progress=False, wall_clock=False, stop_when_done=False)
    b = run_fleet(scn, progress=False, wall_clock=False, stop_when_done=False, processes=True)
    assert b.summary["processes"] is True
    for rid in ("r1", "r2"):
        ra, rb = a.runs[rid].records, b.runs[rid].records
        assert len(ra) == len(rb) == 60
        assert [(r.x, r.y, r.theta, r.v, r.omega, r.fallback) for r in ra] == \
            [(r.x, r.y, r.theta, r.v, r.omega, r.fallback) for r in rb]


def test_fleet_scenarios_are_checked(tmp_path):
    with pytest.raises(InvalidInput, match="has no robot"):
        load_scenario(_world(tmp_path, ONE_BEHIND_THE_OTHER, extra=(
            "robot: {start: [1, 1, 0], radius: 0.3, limits: [1, 1]}\n")))
    with pytest.raises(InvalidInput, match="used twice") as e:
        load_scenario(_world(tmp_path, ONE_BEHIND_THE_OTHER.replace("id: r2", "id: r1")))
    assert e.value.problem.node == "robots[1].id"
    scn = load_scenario(_world(tmp_path, ONE_BEHIND_THE_OTHER.replace("[4.0, 1.5, 0.0]", "[1.5, 1.5, 0.0]")))
    with pytest.raises(InvalidInput, match="start overlapping") as e:
        run_fleet(scn, progress=False, wall_clock=False)
    assert e.value.problem.node == "robots[1].start"
    scn = load_scenario(_world(tmp_path, ONE_BEHIND_THE_OTHER.replace("goals: [G_east]}\n", "goals: [G_north]}\n", 1)))
    with pytest.raises(InvalidInput, match="G_north") as e:
        run_fleet(scn, progress=False, wall_clock=False)
    assert e.value.problem.node == "robots[0].goals[0]"
    with pytest.raises(InvalidInput, match="fleet"):
        run_scenario(load_scenario(_world(tmp_path, ONE_BEHIND_THE_OTHER)), progress=False)


def test_simulate_runs_a_fleet_scenario(tmp_path, capsys):
    import json

    from kgcop.cli import main
    scn = _world(tmp_path, ONE_BEHIND_THE_OTHER, duration=3.0)
    assert main(["simulate", str(scn), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "fleet corridor / r1" in out and "fleet corridor / r2" in out and "robot-robot contacts: 0" in out
    for rid in ("r1", "r2"):
        assert (tmp_path / "run" / rid / "trajectory.csv").exists()
    s = json.loads((tmp_path / "run" / "fleet_summary.json").read_text())
    assert s["robots"] == ["r1", "r2"] and s["robot_contacts"]["ticks"] == 0


@pytest.mark.slow
def test_the_fleet_campaign_keeps_every_invariant(tmp_path, capsys):
    """``kgcop campaign --robots 3``: generated worlds with three robots each; no collision, no robot-robot
    contact, no no-enter entry, no out-of-limit command (without wall-clock limits: load-independent)."""
    import json

    from kgcop.cli import main
    from kgcop.tools import campaign

    out = tmp_path / "fleet.json"
    code = main(["campaign", "--runs", "2", "--seed", "3", "--robots", "3", "--no-wall-clock", "--workers", "2",
                 "--out", str(out)])
    s = json.loads(out.read_text())
    assert s["runs"] == 2 and s["robots"] == 3 and s["robot_runs"] == 6, s
    for key in ("collisions", "robot_contacts", "no_enter_entries", "out_of_limit_commands", "errors"):
        assert s[key] == 0, (key, s["failing_runs"])
    assert [r["seed"] for r in s["run_list"]] == [campaign.case_seed(3, i) for i in range(2)]
    assert code == 0 and "robot-robot contacts" in capsys.readouterr().out
