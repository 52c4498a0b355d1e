"""Why this command (issue 15): the fate of every term in Algorithm 3, ``kgcop explain`` and
``kgcop simulate --explain``. The §4.2.5 worked example must come out as the paper tells it."""
from __future__ import annotations

import json
import math
import shutil

import pytest
import yaml

from kgcop import resources
from kgcop.analysis.explain import explain_controller
from kgcop.cli import main
from kgcop.knowledge.control import default_spec
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.cop import generate_cop
from kgcop.testing import controller

DATA = resources.data_dir()
LAB = str(DATA / "maps" / "paper_lab.geojson")
TABLE1 = str(DATA / "behaviors" / "paper_table1.ttl")
SPEEDS = ("translational speed limit", "rotational speed limit")
DRIVE = (*SPEEDS, "direction array")
PAPER_PRIORITY = ("NoDamage", "Safety", "Progress")   # §4.2.5: NoDamage > Safety > Progress


def box(ba_id, eb, x0, y0, x1, y1, intention, ptypes=(), values=()):
    return BehaviorArea(id=ba_id, EB_type=eb, EB_parameter_type=ptypes, EB_parameter_value=values,
                        intention_type=intention, coordinates_x=(x0, x1, x1, x0), coordinates_y=(y0, y0, y1, y1),
                        remove_at_every_loop=False)


def figure7(duplicate: bool = False) -> list[BehaviorArea]:
    """The relevant BAs of Figure 7 (right) with the numbers of §4.2.5; ``duplicate`` makes BA_1 an exact
    duplicate of BA_3 (the paper's "remove duplicate constraints, either one of const5 or const6")."""
    ba1 = box("BA_1", "no_enter", 4, 0, 5, 1, "NoDamage") if duplicate else box("BA_1", "no_enter", 4, 3, 5, 4, "NoDamage")
    return [box("BA_0", "drive", 0, 0, 10, 4, "Progress", DRIVE, (5.0, 1.0, (1.0, 0.0))), ba1,
            box("BA_3", "no_enter", 4, 0, 5, 1, "NoDamage"),
            box("BA_4", "avoid", 3, 2.6, 6, 4, "Safety", SPEEDS, (2.0, 0.5))]


def fates(cop):
    return [(f.kind, f.term.function_id, f.term.source_ba, f.fate,
             tuple((b.function_id, b.source_ba) for b in f.by),
             f.replacement.function_id if f.replacement else None) for f in cop.fates]


# ------------------------------------------------------------------------------------------- fates
def test_fates_of_the_worked_example_are_the_papers_dismissal_and_replacement():
    objectives, constraints = default_spec().control_terms(figure7(duplicate=True))
    cop = generate_cop(objectives, constraints, PAPER_PRIORITY, explain=True)
    assert fates(cop) == [
        # line 7: Safety's AvoidArea wins the rotational input; AlignDirection is dismissed ... line 8: replaced
        ("objective", "AlignDirection", "BA_0", "replaced", (("AvoidArea", "BA_4"),), "MaxAngleDiff"),
        ("objective", "MaximizeTranslationalSpeed", "BA_0", "kept", (), None),
        # kgcop's liveness objective of the drive EB (control.ttl, not in the paper): translational, so kept
        ("objective", "CostToGo", "BA_0", "kept", (), None),
        ("objective", "AvoidArea", "BA_4", "kept", (), None),
        # line 9: the lower-priority speed limits of the drive area are dismissed by the avoid area's
        ("constraint", "SpeedLimitTrans", "BA_0", "dismissed", (("SpeedLimitTrans", "BA_4"),), None),
        ("constraint", "SpeedLimitRot", "BA_0", "dismissed", (("SpeedLimitRot", "BA_4"),), None),
        ("constraint", "NoEnterArea", "BA_1", "kept", (), None),
        # ... and one of the duplicate no-enter constraints goes
        ("constraint", "NoEnterArea", "BA_3", "merged", (("NoEnterArea", "BA_1"),), None),
        ("constraint", "SpeedLimitTrans", "BA_4", "kept", (), None),
        ("constraint", "SpeedLimitRot", "BA_4", "kept", (), None),
        ("replacement", "MaxAngleDiff", "BA_0", "kept", (), None),
    ]
    assert cop.fates[-1].origin is cop.fates[0].term
    # the fates do not change the COP: the same objectives and constraints as without explain
    plain = generate_cop(objectives, constraints, PAPER_PRIORITY)
    assert [t.key() for t in plain.objectives] == [t.key() for t in cop.objectives]
    assert [t.key() for t in plain.constraints] == [t.key() for t in cop.constraints]
    assert plain.fates == () and [f.fate for f in plain.explained().fates] == [f.fate for f in cop.fates]
    json.dumps(cop.to_dict())   # plain data


def test_with_progress_above_safety_the_avoid_objective_is_dismissed_without_replacement():
    objectives, constraints = default_spec().control_terms(figure7())
    cop = generate_cop(objectives, constraints, ("NoDamage", "Progress", "Safety"), explain=True)
    by = {(f.term.function_id, f.term.source_ba): f for f in cop.fates}
    assert by[("AvoidArea", "BA_4")].fate == "dismissed" and by[("AvoidArea", "BA_4")].replacement is None
    assert by[("AlignDirection", "BA_0")].fate == "kept"
    assert by[("SpeedLimitTrans", "BA_4")].fate == "dismissed"     # "the robot would dismiss the 2 m/s limit"
    assert by[("SpeedLimitTrans", "BA_4")].by[0].parameter_value == (5.0,)


def test_the_per_tick_path_does_not_compute_fates():
    ctl = controller(wall_clock=False)
    ctl.step((3.0, 2.0, 0.0), figure7(), PAPER_PRIORITY)
    assert ctl.last_cop.fates == () and ctl.last_cop.inputs is not None
    assert len(ctl.last_cop.explained().fates) == 11     # the 10 of the worked example + CostToGo


# ------------------------------------------------------------------------------------------- explanations
def test_explanation_of_the_worked_example_reads_like_section_4_2_5():
    ctl = controller(wall_clock=False)
    pose = (3.0, 2.0, 0.0)
    bas = figure7()
    _, diag = ctl.step(pose, bas, PAPER_PRIORITY)
    ex = explain_controller(ctl, pose, bas, diag)
    text = ex.to_text()
    # the paper's three objectives, with kgcop's CostToGo (control.ttl) after the drive EB's two
    assert [t.function_id for t in ex.objectives] == ["AlignDirection", "MaximizeTranslationalSpeed", "CostToGo",
                                                       "AvoidArea"]
    assert ex.term("objective_1").fate == "replaced" and ex.term("objective_1").replacement == "const7"
    assert ex.term("const7").function_id == "MaxAngleDiff" and ex.term("const7").origin == "objective_1"
    assert "'Safety' is more important than 'Progress'; thus f_ω = objective_4 with f_ω,dis = objective_1" in text
    assert "objective_1 is replaced by const7 (MaxAngleDiff, angle_diff 60 deg)" in text
    assert "const1 (Progress, by const5), const2 (Progress, by const6)" in text
    assert "objectives = [objective_2, objective_3, objective_4]" in text
    assert "constraints = [const5, const6, const3, const4, const7]" in text
    # every relevant BA with the monitor that selected it
    assert [b.id for b in ex.bas] == ["BA_0", "BA_1", "BA_3", "BA_4"]
    assert ex.bas[0].selected_by == "monitor {FSQ: Intersects, first_argument: BA_drive, second_argument: SA_robot}"
    # activity at the solution: the kept terms have a verdict, the dismissed ones none
    assert all(t.active is None for t in ex.terms(fate="dismissed"))
    assert all(t.active is not None for t in ex.terms() if t.name in ex.cop_constraints)
    no_enter = ex.terms("NoEnterArea")
    assert all(t.value is not None and t.value > 0 for t in no_enter)     # clearance of the predicted footprint
    assert ex.command == pytest.approx({"v": diag["command"][0], "omega": diag["command"][1], "vy": 0.0})
    json.dumps(ex.to_dict(), allow_nan=False)


def test_binding_speed_limit_and_the_duplicate_at_the_solution():
    ctl = controller(wall_clock=False)
    pose = (4.5, 2.8, 0.0)        # in the avoid area (0.2 m/s, Safety) and near the duplicate no-enter areas
    bas = figure7(duplicate=True)
    bas[3] = box("BA_4", "avoid", 3, 2.6, 6, 4, "Safety", SPEEDS, (0.2, 0.5))
    _, diag = ctl.step(pose, bas, PAPER_PRIORITY)
    ex = explain_controller(ctl, pose, bas, diag)
    lim = next(t for t in ex.terms("SpeedLimitTrans") if t.fate == "kept")
    assert lim.parameter_value == (0.2,) and lim.active is True and lim.value == pytest.approx(0.2, abs=1e-3)
    assert ex.term("const4").fate == "merged" and ex.term("const4").by == ("const3",)
    assert "merges const4 into const3 (its duplicate)" in ex.to_text()


# ------------------------------------------------------------------------------------------- the commands
def test_kgcop_explain_on_the_paper_map(capsys):
    args = ["explain", "--map", LAB, "--behaviors", TABLE1, "--goal", "G1", "--robot", "8,11.0,0",
            "--priority", "NoDamage,CompleteTask,Safety,Progress"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "SB_6/P_B/0" in text and 'SB_2 "SB2: Drive on lane to goal", from L1' in text
    assert "f_ω,dis = objective_1" in text and "replaced by" in text and "MaxAngleDiff" in text
    assert main([*args, "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["command"]) == {"v", "omega", "vy"} and doc["destination"] == "G1"
    align = next(t for t in doc["list_objectives"] if t["function_id"] == "AlignDirection")
    assert align["fate"] == "replaced" and align["by"]
    rep = next(t for t in doc["list_constraints"] if t["name"] == align["replacement"])
    assert rep["kind"] == "replacement" and rep["parameter_value"][0] == pytest.approx(math.radians(60))
    kept = {t["name"] for t in doc["list_constraints"] if t["fate"] == "kept"}
    assert set(doc["cop"]["constraints"]) == kept
    # with Progress above Safety nothing dismisses AlignDirection; a holonomic robot reports v_y
    assert main(["explain", "--map", LAB, "--behaviors", TABLE1, "--goal", "G1", "--robot", "8,11.0,0",
                 "--kinematics", "holonomic", "--priority", "NoDamage,CompleteTask,Progress,Safety",
                 "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["kinematics"] == "holonomic"
    assert next(t for t in doc["list_objectives"] if t["function_id"] == "AlignDirection")["fate"] == "kept"


def test_kgcop_explain_errors_are_clear(capsys):
    assert main(["explain", "--map", LAB, "--behaviors", TABLE1, "--robot", "1,2"]) == 1
    err = capsys.readouterr().err
    assert "'1,2' is not X,Y,THETA" in err and "Traceback" not in err
    assert main(["explain", "--map", LAB, "--behaviors", TABLE1, "--robot", "1,2,nan"]) == 1
    assert "'nan' is not a finite number" in capsys.readouterr().err
    assert main(["explain", "--map", LAB, "--behaviors", TABLE1, "--robot", "1,2,0", "--radius", "-1"]) == 1
    assert "--radius, --v-max or --omega-max is out of range" in capsys.readouterr().err
    assert main(["explain", "--map", LAB, "--behaviors", TABLE1, "--robot", "1,2,0", "--goal", "G9"]) == 1
    assert "G9" in capsys.readouterr().err
    assert main(["explain", "--map", "/nonexistent.geojson", "--behaviors", TABLE1, "--robot", "1,2,0"]) == 2


def test_simulate_explain_writes_one_line_per_tick(tmp_path):
    scn = yaml.safe_load((DATA / "scenarios" / "exp1_pillar_passage.yaml").read_text())
    for f in (LAB, TABLE1):
        shutil.copy(f, tmp_path)
    scn.update(map="paper_lab.geojson", behaviors=["paper_table1.ttl"], duration=1.5)
    scn.pop("expect")
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(scn))
    out = tmp_path / "run"
    assert main(["simulate", str(path), "--out", str(out), "--explain", "--no-progress"]) == 0
    lines = (out / "explain.jsonl").read_text().splitlines()
    rows = (out / "trajectory.csv").read_text().splitlines()[1:]
    assert len(lines) == len(rows) == 15
    for i, (line, row) in enumerate(zip(lines, rows)):
        d = json.loads(line)
        assert d["tick"] == i
        v = float(row.split(",")[4])
        assert d["command"]["v"] == pytest.approx(v, abs=1e-4)
        assert {b["id"] for b in d["relevant_bas"]} == set(row.split(",")[8].split(";"))
        assert all(t["fate"] in ("kept", "dismissed", "replaced", "merged")
                   for t in d["list_objectives"] + d["list_constraints"])


def _two_robot_scenario(tmp_path):
    """Two robots on a 12 m corridor lane, 1 s of simulated time."""
    from kgcop.testing import MapBuilder, rect
    corridor = rect(0, 0, 12, 3.0)
    (MapBuilder().lane("L1", corridor).goal("G_east", rect(10, 0, 11.8, 3.0)).walls_around(corridor)
     .write(tmp_path / "corridor.geojson"))
    for name in ("paper_table1.ttl", "fleet.ttl"):
        shutil.copy(DATA / "behaviors" / name, tmp_path / name)
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump({
        "name": "two robots", "map": "corridor.geojson", "behaviors": ["paper_table1.ttl", "fleet.ttl"],
        "behavior_subset": ["SB_1", "SB_2", "SB_9", "SB_12", "SB_fleet_slow", "SB_fleet_keep_clear"],
        "priority": ["NoDamage", "CompleteTask", "Safety", "Progress"], "duration": 1.0, "dt": 0.1,
        "robots": [{"id": "r1", "start": [1.2, 1.5, 0.0], "radius": 0.3, "limits": [1.0, 1.5], "goals": ["G_east"]},
                   {"id": "r2", "start": [3.0, 1.5, 0.0], "radius": 0.3, "limits": [1.0, 1.5], "goals": ["G_east"]}]}))
    return path


def test_simulate_explain_on_a_fleet_writes_one_file_per_robot(tmp_path, capsys):
    path = _two_robot_scenario(tmp_path)
    out = tmp_path / "run"
    assert main(["simulate", str(path), "--out", str(out), "--explain", "--no-progress"]) == 0
    for rid in ("r1", "r2"):
        lines = (out / rid / "explain.jsonl").read_text().splitlines()
        rows = (out / rid / "trajectory.csv").read_text().splitlines()[1:]
        assert len(lines) == len(rows) == 10
        first = json.loads(lines[0])
        assert first["tick"] == 0
        # each robot's own chain: r1 has r2 ahead of it, within the fleet SBs' reach
        sbs = {b["semantic_behavior"] for b in first["relevant_bas"]}
        assert "SB_2" in sbs
    r1 = [json.loads(line) for line in (out / "r1" / "explain.jsonl").read_text().splitlines()]
    assert any((b["semantic_behavior"] or "").startswith("SB_fleet") for d in r1 for b in d["relevant_bas"])
    assert str(out / "r2" / "explain.jsonl") in capsys.readouterr().out


def test_simulate_explain_refuses_loops_in_other_processes(tmp_path, capsys):
    path = _two_robot_scenario(tmp_path)
    rc = main(["simulate", str(path), "--out", str(tmp_path / "run"), "--explain", "--processes", "--no-progress"])
    err = capsys.readouterr().err
    assert rc != 0 and "--explain" in err and "--processes" in err and "Traceback" not in err
    assert not (tmp_path / "run" / "r1" / "explain.jsonl").exists()
