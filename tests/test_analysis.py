"""``kgcop analyze`` (issue 15): where a composition of semantic behaviors works, on small maps the tests
build themselves. Classes (progress, zero input, no drive area, ...), regions, conflicts between SBs,
reachability of the goal and the exit codes, the solver-free consistency checks, and the outputs."""
from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.image import imread

from kgcop.analysis.composability import AnalysisSettings, analyze
from kgcop.cli import main
from kgcop.testing import MapBuilder, rect

PREFIX = """\
@prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
:SA_lane kg:SA_type kg:Lane ; kg:displaceable false .
:SA_robot kg:SA_type kg:Robot ; kg:displaceable true .
:SA_destination kg:SA_type kg:Destination ; kg:displaceable false .
:SA_wall kg:SA_type kg:Wall ; kg:displaceable false .
:SA_pillar kg:SA_type kg:Pillar ; kg:displaceable false .
:SA_marking kg:SA_type kg:StopMarking ; kg:displaceable false .
:lane_robot kg:filter_SQ kg:Intersects ; kg:first_argument :SA_lane ; kg:second_argument :SA_robot .
:lane_to_goal kg:filter_SQ kg:Contains ; kg:first_argument :SA_lane ; kg:second_argument :SA_destination .
:own_lane kg:filter_SQ kg:Intersects ; kg:first_argument :lane_to_goal ; kg:second_argument :SA_robot .
:pillars_in_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_pillar ; kg:second_argument :SA_lane .
:SB_walls rdfs:label "never touch walls" ; kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ;
    kg:EB_parameter_value () ; kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_wall ; kg:transformation_parameter_value () ] .
:SB_goal rdfs:label "stop at the goal" ; kg:execute_EB kg:EB_stop ; kg:intention_type kg:CompleteTask ;
    kg:EB_parameter_value () ; kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_destination ; kg:transformation_parameter_value () ] .
"""
DRIVE_ON = """
:SB_drive rdfs:label "drive on the lane" ; kg:execute_EB kg:EB_drive ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "1.0 m/s" "40 deg/s" "toward_destination" ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :{target} ; kg:transformation_parameter_value () ] .
"""
MARKING = """
:SB_marking rdfs:label "stop at markings" ; kg:execute_EB kg:EB_stop ; kg:intention_type kg:NoDamage ;
    kg:EB_parameter_value () ; kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_marking ; kg:transformation_parameter_value () ] .
"""
PILLAR_AVOID = """
:SB_pillar rdfs:label "slow down in front of pillars" ; kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ;
    kg:EB_parameter_value ( 0.3 0.5 ) ; kg:description_geometry_BA [ kg:transformation_query kg:SQ_AreaInDirection ;
        kg:execute_transformation_on :pillars_in_lanes ; kg:transformation_parameter_value ( ( -1 0 ) 1.5 1.0 ) ] .
"""
FAST = AnalysisSettings(resolution=0.5, headings=(0.0, 45.0), stride=1)


def write(tmp_path, m: MapBuilder, sbs: str, name: str = "app") -> list[str]:
    mp = m.write(tmp_path / f"{name}.geojson")
    sb = tmp_path / f"{name}.ttl"
    sb.write_text(sbs)
    return [str(mp), str(sb)]


def lane_with_marking(marking: bool = True, width: float = 1.5) -> MapBuilder:
    m = MapBuilder()
    m.lane("L1", rect(0, 0, 12, 2.5), direction=(1, 0)).goal("G1", rect(10, 0, 11.5, 2.5))
    if marking:
        m.add("M1", "StopMarking", rect(5, 0, 5 + width, 2.5))
    return m.walls_around(rect(0, 0, 12, 2.5))


# ------------------------------------------------------------------------------------------------ classes
@pytest.mark.slow
def test_a_lane_crossed_by_a_stop_area_of_the_highest_intention_is_zero_input_there_and_progress_elsewhere(tmp_path):
    files = write(tmp_path, lane_with_marking(), PREFIX + DRIVE_ON.format(target="lane_robot") + MARKING)
    a = analyze(files, goal="G1", settings=FAST)
    assert a.classify(5.75, 1.25) == "zero_input"          # the footprint fits in the marking: Standstill
    for x in (1.75, 3.25, 7.25, 8.75):
        assert a.classify(x, 1.25) == "progress", x
    assert a.classify(10.75, 1.25) == "at_goal"            # the goal's own stop area is the goal, not a failure
    zero = [r for r in a.regions if r.cls == "zero_input"]
    assert len(zero) == 1 and zero[0].polygon.within(rect(5, 0, 6.5, 2.5))
    assert "SB_marking" in zero[0].cause and "NoDamage" in zero[0].cause
    assert 0.5 < a.composability < 1.0
    # every route from the start of the lane to the goal crosses the marking: a deadlock cuts them all
    err = [f for f in a.findings if f["severity"] == "error"]
    assert [f["check"] for f in err] == ["deadlock cuts every route"] and a.exit_code == 1
    assert zero[0].id in err[0]["regions"] and "G1" in err[0]["message"]
    assert a.reach["positions_reaching_goal"] > 0 and a.reach["cut_off_area_m2"] > 5


@pytest.mark.slow
def test_the_same_lane_without_the_marking_works_everywhere(tmp_path, capsys):
    files = write(tmp_path, lane_with_marking(marking=False), PREFIX + DRIVE_ON.format(target="lane_robot"))
    out = tmp_path / "out"
    rc = main(["analyze", "--map", files[0], "--behaviors", files[1], "--goal", "G1", "--resolution", "0.5",
               "--headings", "0,45", "--stride", "1", "--workers", "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["composability"] == 1.0 and doc["counts"]["zero_input"] == 0
    assert doc["samples"] == 2 * doc["positions"] and doc["resolution"] == 0.5
    assert doc["priority"] == ["NoDamage", "CompleteTask", "Safety", "Progress"] and doc["goal"] == "G1"
    assert {"composability", "counts", "samples", "conflicts", "regions", "findings", "reachability"} <= set(doc)
    regions = json.loads((out / "regions.geojson").read_text())
    assert regions["type"] == "FeatureCollection"
    assert [f["properties"]["class"] for f in regions["features"]] == ["at_goal"]
    img = imread(out / "analysis.png")
    assert img.shape[0] > 200 and img.shape[1] > 600
    assert "composability 1.000" in text


@pytest.mark.slow
def test_the_picture_draws_each_area_once_with_its_sb_and_no_direction(tmp_path):
    from kgcop.analysis.figure import picture_bas
    from kgcop.plot import ba_label
    files = write(tmp_path, lane_with_marking(), PREFIX + DRIVE_ON.format(target="lane_robot") + MARKING)
    a = analyze(files, goal="G1", settings=AnalysisSettings(resolution=0.5, headings=(0.0,), workers=1))
    drawn = picture_bas(a)
    keys = [(b.EB_type, b.coordinates_x, b.coordinates_y) for b in drawn]
    assert len(keys) == len(set(keys)) and {b.EB_type for b in drawn} >= {"drive", "stop"}
    drive = [b for b in drawn if b.EB_type == "drive"]
    assert all("direction array" not in b.EB_parameter_type for b in drive)
    # labelled with the SB that made it, not as an injected area
    assert {ba_label(b) for b in drive} == {"SBdrive"} and all(b.source_sas == ("L1",) for b in drive)


@pytest.mark.slow
def test_an_unreachable_goal_exits_1(tmp_path, capsys):
    m = MapBuilder()
    m.lane("L1", rect(0, 0, 10, 2.5), direction=(1, 0)).goal("G_off", rect(4, 5, 6, 7))
    m.walls_around(rect(0, 0, 10, 2.5))
    files = write(tmp_path, m, PREFIX + DRIVE_ON.format(target="lane_robot"))
    rc = main(["analyze", "--map", files[0], "--behaviors", files[1], "--goal", "G_off", "--resolution", "0.5",
               "--headings", "0", "--workers", "1", "--out", str(tmp_path / "out")])
    text = capsys.readouterr().out
    assert rc == 1
    assert "error: goal G_off: no sampled pose lies in it" in text
    assert "goal G_off at (5.00, 6.00) lies on no lane or drive area" in text


@pytest.mark.slow
def test_a_lane_without_a_drive_area_is_no_drive(tmp_path):
    # the drive SB applies to the lane that contains the goal and the robot: L1, without the goal, has no
    # drive area anywhere (the robot stands there); L2 leads into the goal
    m = MapBuilder()
    m.lane("L1", rect(0, 0, 10, 2.5), direction=(1, 0)).lane("L2", rect(0, 4, 10, 6.5), direction=(1, 0))
    m.goal("G2", rect(8, 4, 9.5, 6.5)).wall("W_mid", rect(0, 2.7, 10, 3.8)).walls_around(rect(0, 0, 10, 6.5))
    files = write(tmp_path, m, PREFIX + DRIVE_ON.format(target="own_lane"))
    a = analyze(files, goal="G2", settings=FAST)
    assert a.classify(3.0, 1.25) == "no_drive" and a.classify(3.0, 5.25) == "progress"
    no_drive = [r for r in a.regions if r.cls == "no_drive"]
    assert no_drive and "SB_drive yields none here" in no_drive[0].cause
    assert a.exit_code == 0        # L2 reaches its goal; L1 is idle, which is a warning-level matter


# ------------------------------------------------------------------------------------------------ conflicts
@pytest.mark.slow
def test_conflicts_name_the_sbs_and_who_wins_for_both_priority_orders(tmp_path):
    m = MapBuilder()
    m.lane("L1", rect(0, 0, 12, 2.5), direction=(1, 0)).goal("G1", rect(10, 0, 11.5, 2.5))
    m.pillar("P1", rect(6, 2.0, 6.6, 2.6)).walls_around(rect(0, 0, 12, 2.5))
    files = write(tmp_path, m, PREFIX + DRIVE_ON.format(target="lane_robot") + PILLAR_AVOID)
    safety = analyze(files, goal="G1", priority="NoDamage,CompleteTask,Safety,Progress",
                     settings=AnalysisSettings(resolution=0.5, headings=(0.0,), stride=1))
    texts = [c["text"] for c in safety.conflicts]
    assert "SB_drive's AlignDirection (Progress) is dismissed by SB_pillar's AvoidArea (Safety) and replaced by " \
           "MaxAngleDiff" in texts
    assert "SB_drive's SpeedLimitTrans (Progress) is dismissed by SB_pillar's SpeedLimitTrans (Safety)" in texts
    c = next(c for c in safety.conflicts if c["loser"]["function_id"] == "AlignDirection")
    x0, _, x1, _ = c["where"]["bbox"]
    assert x0 < 6 and x1 > 3 and c["where"]["area_m2"] > 0     # where the pillar's avoid area is in reach
    progress = analyze(files, goal="G1", priority="NoDamage,CompleteTask,Progress,Safety",
                       settings=AnalysisSettings(resolution=0.5, headings=(0.0,), stride=1))
    texts = [c["text"] for c in progress.conflicts]
    assert "SB_pillar's AvoidArea (Safety) is dismissed by SB_drive's AlignDirection (Progress)" in texts
    assert not any(c["winner"]["sb"] == "SB_pillar" for c in progress.conflicts)


# ------------------------------------------------------------------------------------------------ consistency
CHECKED = PREFIX + DRIVE_ON.format(target="lane_robot") + PILLAR_AVOID + """
:SA_fa kg:SA_type kg:FunctionalArea ; kg:displaceable false .
:fa_in_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_fa ; kg:second_argument :SA_lane .
:SB_tables rdfs:label "avoid tables in lanes" ; kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ;
    kg:EB_parameter_value ( 0.3 0.5 ) ; kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :fa_in_lanes ; kg:transformation_parameter_value () ] .
:SB_slow rdfs:label "crawl over markings" ; kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ;
    kg:EB_parameter_value ( 0.0 0.5 ) ; kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_marking ; kg:transformation_parameter_value () ] .
:SB_thin_stop rdfs:label "stop at thin markings" ; kg:execute_EB kg:EB_stop ; kg:intention_type kg:NoDamage ;
    kg:EB_parameter_value () ; kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_marking ; kg:transformation_parameter_value () ] .
:SB_back rdfs:label "drive back on the lane" ; kg:execute_EB kg:EB_drive ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "1.0 m/s" "40 deg/s" ( -1 0 ) ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :lane_robot ; kg:transformation_parameter_value () ] .
"""


@pytest.mark.slow
def test_consistency_checks_without_a_solver(tmp_path):
    m = MapBuilder()
    m.lane("L1", rect(0, 0, 8, 2.5), direction=(1, 0)).goal("G1", rect(6, 0, 7.5, 2.5)).goal("G9", rect(3, 5, 4, 6))
    m.add("M1", "StopMarking", rect(3, 0, 3.4, 2.5)).functional_area("FA1", rect(3, 4, 5, 5))
    m.pillar("P1", rect(5.0, 1.0, 5.4, 1.4))        # inside the lane: its avoid areas leave a way round
    m.walls_around(rect(0, 0, 8, 2.5))
    files = write(tmp_path, m, CHECKED)
    a = analyze(files, goal="G1", settings=AnalysisSettings(resolution=0.5, headings=(0.0,), stride=1))
    by = {}
    for f in a.findings:
        by.setdefault(f["check"], []).append(f["message"])
    assert any("Intersects(FunctionalArea, Lane) is empty: no FunctionalArea intersects a Lane" in m
               for m in by["SB never yields a BA"])
    assert any("SB_thin_stop" in m and "cannot contain the footprint" in m for m in by["stop area narrower than the robot"])
    assert any("SB_slow" in m and "spans the whole width of lane L1" in m for m in by["avoid area spans a lane"])
    assert not any("SB_pillar" in m for m in by["avoid area spans a lane"])
    assert any("SB_slow" in m and "0 m/s" in m for m in by["speed limit trap"])
    assert any("point opposite ways" in m for m in by["opposing drive directions"])
    assert any("goal G9" in m for m in by["goal no lane reaches"])
    assert all(f["severity"] in ("warning", "info", "error") for f in a.findings)


# ------------------------------------------------------------------------------------------------ the command
def test_analyze_errors_are_clear(tmp_path, capsys):
    files = write(tmp_path, lane_with_marking(marking=False), PREFIX + DRIVE_ON.format(target="lane_robot"))
    base = ["analyze", "--map", files[0], "--behaviors", files[1], "--out", str(tmp_path / "o")]
    assert main([*base, "--goal", "G7"]) == 1
    assert "--goal 'G7' is not a Goal SA" in capsys.readouterr().err
    assert main([*base, "--priority", "Progress,Safety"]) == 1
    assert main(["analyze", "--map", str(tmp_path / "missing.geojson"), "--behaviors", files[1],
                 "--out", str(tmp_path / "o")]) == 2
    bad = tmp_path / "bad.ttl"
    bad.write_text("@prefix : <x> . :a :b")
    assert main(["analyze", "--map", files[0], "--behaviors", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.ttl" in err and "Traceback" not in err
    with pytest.raises(SystemExit) as exc:
        main([*base, "--resolution", "-1"])
    assert exc.value.code == 2
    capsys.readouterr()
    (tmp_path / "a_file").write_text("")
    assert main(["analyze", "--map", files[0], "--behaviors", files[1], "--out", str(tmp_path / "a_file")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err     # refused before any sample is solved


@pytest.mark.slow
def test_workers_and_the_lattice_give_the_same_classes(tmp_path):
    files = write(tmp_path, lane_with_marking(), PREFIX + DRIVE_ON.format(target="lane_robot") + MARKING)
    one = analyze(files, goal="G1", settings=AnalysisSettings(resolution=0.5, headings=(0.0,), stride=1))
    two = analyze(files, goal="G1", settings=AnalysisSettings(resolution=0.5, headings=(0.0,), stride=1, workers=2))
    assert one.classes == two.classes
    lattice = analyze(files, goal="G1", settings=AnalysisSettings(resolution=0.25, headings=(0.0,), stride=4))
    full = analyze(files, goal="G1", settings=AnalysisSettings(resolution=0.25, headings=(0.0,), stride=1))
    agree = np.mean([lattice.classes[i] == full.classes[i] for i in full.classes])
    assert agree >= 0.98 and lattice.solves < full.solves and lattice.inferred


def test_without_a_goal_the_routes_are_not_analysed(tmp_path, capsys):
    m = MapBuilder()
    m.lane("L1", rect(0, 0, 6, 2.5), direction=(1, 0)).walls_around(rect(0, 0, 6, 2.5))
    drive = DRIVE_ON.format(target="lane_robot").replace('"toward_destination"', "( 1 0 )")
    files = write(tmp_path, m, PREFIX + drive)
    rc = main(["analyze", "--map", files[0], "--behaviors", files[1], "--resolution", "0.5", "--headings", "0",
               "--workers", "1", "--format", "json", "--out", str(tmp_path / "out")])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["goal"] is None and doc["composability"] > 0.9
    assert any(f["check"] == "goal" and "no goal" in f["message"] for f in doc["findings"])
    assert any("SB_goal" in f["message"] and "no goal is the destination" in f["message"] for f in doc["findings"])
