"""Progress bars through tqdm (issue 17): shown on request, silent otherwise, lines printed above them."""
from __future__ import annotations

import shutil

from kgcop import progress, resources
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario

SCENARIO = """
name: progress test
map: paper_lab.geojson
behaviors: [paper_table1.ttl]
behavior_subset: [SB_1, SB_2, SB_9, SB_10]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [2.5, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G1]
duration: 1.0
dt: 0.1
laser: {range_max: 8.0, beams: 91}
"""


def test_run_scenario_shows_a_tqdm_bar_only_when_asked(tmp_path, capsys):
    data = resources.data_dir()
    shutil.copy(data / "maps" / "paper_lab.geojson", tmp_path)
    shutil.copy(data / "behaviors" / "paper_table1.ttl", tmp_path)
    (tmp_path / "s.yaml").write_text(SCENARIO, encoding="utf-8")
    scn = load_scenario(tmp_path / "s.yaml")
    run_scenario(scn, progress=True, wall_clock=False)
    err = capsys.readouterr().err
    assert "progress test" in err and "10/10" in err and "tick" in err and "100%" in err
    run_scenario(scn, progress=False, wall_clock=False)
    assert capsys.readouterr().err == ""


def test_bar_disabled_is_silent_and_write_prints(capsys):
    with progress.bar(3, enabled=False) as b:
        b.update(1, t="x")
        b.set_description("y")
    assert capsys.readouterr().err == ""
    with progress.bar(2, desc="job", unit="run") as b:
        progress.write("a line")
        b.update(2, last="ok")
    err = capsys.readouterr().err
    assert "a line" in err and "job" in err and "2/2" in err
