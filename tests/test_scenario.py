"""Scenario YAML files: loading, the JSON Schema and its error messages, the path policy, expectations."""
from __future__ import annotations

import json
import math
import os
import textwrap
from pathlib import Path

import jsonschema
import pytest

from kgcop.assembly import compile_sources
from kgcop.errors import EXIT_INVALID, EXIT_UNREADABLE, InvalidInput, KgcopError, UnreadableInput, UnsafeInput
from kgcop.resources import schema_path
from kgcop.sim.metrics import RunMetrics
from kgcop.sim.runner import build_loop
from kgcop.sim.scenario import (
    MAX_SCENARIO_BYTES,
    AddBehaviorArea,
    LaserDropout,
    RemoveBehaviorArea,
    SetGoal,
    SetPriority,
    load_scenario,
    yaml_path,
)
from kgcop.sim.world import KIND_UNKNOWN, Obstacle
from kgcop.testing import MapBuilder, rect

BASE = """\
name: pillar passage
description: the robot passes a pillar on its lane
map: maps/lab.geojson
behaviors: [behaviors/sb.ttl, sb_local.jsonld]
behavior_subset: [SB1, SB2, SB4]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [0.5, 1.0, 0.0], radius: 0.3, limits: [0.8, 1.0], kinematics: unicycle}
goals: [G1, G2]
events:
  - {at: 10.0, set_priority: [NoDamage, CompleteTask, Progress, Safety]}
  - at: 3.0
    add_behavior_area:
      id: T1
      EB_type: avoid
      EB_parameter_type: [translational speed limit, rotational speed limit]
      EB_parameter_value: [0.2 m/s, 0.35]
      intention_type: Safety
      coordinates_x: [-0.5, 0.5, 0.5, -0.5]
      coordinates_y: [-0.5, -0.5, 0.5, 0.5]
      remove_at_every_loop: false
    frame: robot
  - at: 6.0
    add_behavior_area:
      EB_type: stop
      EB_parameter_type: []
      EB_parameter_value: []
      intention_type: NoDamage
      coordinates_x: [2, 3, 3, 2]
      coordinates_y: [0, 0, 2, 2]
    duration: 4.0
  - {at: 12.0, remove_behavior_area: T1}
  - {at: 15.0, set_goal: G2}
  - {at: 1.0, laser_dropout: {duration: 0.5}}
humans: [{path: [[6, 1], [1, 1]], speed: 1.0, start: 2.0}]
obstacles: [{id: bin, polygon: [[4, 0.2], [4.4, 0.2], [4.4, 0.6], [4, 0.6]]}]
laser: {beams: 181, fov_deg: 270, range_max: 8.0, noise_std: 0.01, seed: 7}
expect: {goals_reached: [G1, G2], max_time: 50, no_collision: true, no_no_enter_entry: true,
         min_clearance: {pillar: 0.1}}
duration: 60.0
dt: 0.1
"""


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A scenario folder holding its map and behavior folders (a scenario reads its own folder only)."""
    for rel in ("scenarios/maps/lab.geojson", "scenarios/behaviors/sb.ttl", "scenarios/sb_local.jsonld"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("{}\n")
    return tmp_path


def write(tree: Path, text: str, name: str = "s.yaml") -> Path:
    p = tree / "scenarios" / name
    p.write_text(text)
    return p


def edit(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def fails(tree: Path, text: str, kind: type[KgcopError] = InvalidInput) -> KgcopError:
    """The error the scenario gets from ``kgcop simulate``: from loading it, or from the checks against its
    knowledge before the first tick (the placeholder files of ``tree`` stand for :func:`knowledge`)."""
    with pytest.raises(kind) as info:
        build_loop(load_scenario(write(tree, text)), graph=KNOWLEDGE())
    return info.value


SBS = """\
@prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
:SB1 kg:execute_EB kg:EB_stop ; kg:intention_type kg:CompleteTask ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
        kg:execute_transformation_on [ kg:SA_type kg:Destination ; kg:displaceable false ] ] .
:SB2 kg:execute_EB kg:EB_drive ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "0.8 m/s" "40 deg/s" "toward_destination" ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
        kg:execute_transformation_on [ kg:SA_type kg:Lane ; kg:displaceable false ] ] .
:SB4 kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
        kg:execute_transformation_on [ kg:SA_type kg:Pillar ; kg:displaceable false ] ] .
"""


@pytest.fixture(scope="module", autouse=True)
def _knowledge(tmp_path_factory: pytest.TempPathFactory):
    """The knowledge the scenarios of these tests run on: a lane with goals G1, G2 and a pillar, SB1/2/4."""
    d = tmp_path_factory.mktemp("knowledge")
    m = (MapBuilder().lane("L1", rect(0, 0, 12, 2.5), direction=(1, 0)).goal("G1", rect(8, 0, 9, 2.5))
         .goal("G2", rect(10, 0, 11, 2.5)).pillar("P1", rect(5, 2.0, 5.5, 2.5)).write(d / "lab.geojson"))
    (d / "sb.ttl").write_text(SBS)
    KNOWLEDGE.value = compile_sources([str(m), str(d / "sb.ttl")])


class _Holder:
    value = None

    def __call__(self):
        return self.value


KNOWLEDGE = _Holder()


# ---------------------------------------------------------------------------------------------- valid files
def test_valid_file_loads(tree: Path) -> None:
    sc = load_scenario(write(tree, BASE))
    assert sc.name == "pillar passage" and sc.path == (tree / "scenarios" / "s.yaml").resolve()
    assert sc.map == (tree / "scenarios" / "maps" / "lab.geojson").resolve() and sc.map.is_absolute()
    assert sc.behaviors == ((tree / "scenarios/behaviors/sb.ttl").resolve(), (tree / "scenarios/sb_local.jsonld").resolve())
    assert sc.priority == ("NoDamage", "CompleteTask", "Safety", "Progress")
    assert sc.robot.start == (0.5, 1.0, 0.0) and sc.robot.limits == (0.8, 1.0) and sc.robot.kinematics == "unicycle"
    assert sc.behavior_subset == ("SB1", "SB2", "SB4")
    assert sc.goals == ("G1", "G2") and sc.duration == 60.0 and sc.dt == 0.1 and sc.n_ticks == 600
    # events sorted by time, typed
    assert [type(e) for e in sc.events] == [LaserDropout, AddBehaviorArea, AddBehaviorArea, SetPriority,
                                            RemoveBehaviorArea, SetGoal]
    avoid, stop = sc.events[1], sc.events[2]
    assert isinstance(avoid, AddBehaviorArea) and isinstance(stop, AddBehaviorArea)
    assert avoid.area["id"] == "T1" and avoid.area["EB_parameter_value"] == ["0.2 m/s", 0.35]
    assert avoid.expires_at is None and avoid.frame == "robot"
    assert stop.area["id"] == "event2_stop" and stop.expires_at == 10.0 and stop.frame == "map"
    assert [e.at for e in sc.events_between(2.95, 3.05)] == [3.0]
    # the behavior map converts it (SI) and, in the robot frame, places it on the robot, rotated with it
    bm = build_loop(sc, graph=KNOWLEDGE()).behavior_map
    placed = bm.check_injection(avoid.area, frame=(2.0, 1.0, math.pi / 2))
    assert placed.polygon.centroid.coords[0] == pytest.approx((2.0, 1.0))
    assert placed.coordinates_x[0] == pytest.approx(2.5) and placed.coordinates_y[0] == pytest.approx(0.5)
    assert placed.EB_type == "avoid" and placed.EB_parameter_value == pytest.approx((0.2, 0.35))
    ba = bm.check_injection(stop.area, lifetime=stop.duration, now=stop.at)
    assert (ba.id, ba.EB_type, ba.expires_at, ba.semantic_behavior) == ("event2_stop", "stop", 10.0, None)
    assert ba.polygon.area == pytest.approx(2.0)
    (human,) = sc.humans
    assert (human.id, human.speed, human.start, human.radius) == ("human1", 1.0, 2.0, 0.25)
    (obstacle,) = sc.obstacles
    assert obstacle.id == "bin" and obstacle.kind == KIND_UNKNOWN and obstacle.polygon.area == pytest.approx(0.16)
    assert (sc.laser.beams, sc.laser.range_max, sc.laser.noise_std, sc.laser.seed) == (181, 8.0, 0.01, 7)
    assert sc.expect is not None and sc.expect.min_clearance == (("pillar", 0.1),)


def test_build_world_and_laser(tree: Path) -> None:
    from shapely.geometry import box
    sc = load_scenario(write(tree, BASE))
    world = sc.build_world([Obstacle("W1", "wall", box(-1, -1, 10, -0.5))])
    assert [o.id for o in world.obstacles] == ["W1", "bin"] and world.radius == 0.3 and world.limits == (0.8, 1.0)
    assert (world.state.x, world.state.y, world.dt) == (0.5, 1.0, 0.1)
    laser = sc.build_laser()
    assert laser.config.beams == 181 and laser.dropped(1.2) and not laser.dropped(1.5)


def test_minimal_file_and_defaults(tree: Path) -> None:
    text = textwrap.dedent("""\
        name: m
        map: maps/lab.geojson
        behaviors: [behaviors/sb.ttl]
        priority: [NoDamage, CompleteTask, Safety, Progress]
        robot: {start: [0, 0, 0], radius: 0.3, limits: [1, 1]}
        goals: [G1]
        duration: 5
        dt: 0.1
        """)
    sc = load_scenario(write(tree, text))
    assert sc.robot.kinematics == "unicycle" and sc.events == () and sc.humans == () and sc.expect is None
    assert sc.behavior_subset is None and sc.description == ""
    assert sc.laser.beams == 541 and sc.laser.fov_deg == 270.0 and sc.laser.range_max == 30.0


def test_schema_is_shipped_and_valid() -> None:
    schema = json.loads(schema_path("scenario").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"].endswith("2020-12/schema")
    assert set(schema["required"]) == {"name", "behaviors", "priority", "duration", "dt"}
    conditions = {json.dumps(c["if"], sort_keys=True): c["then"] for c in schema["allOf"]}
    assert conditions['{"not": {"required": ["store"]}}'] == {"required": ["map"]}  # unless store: names a database
    assert conditions['{"not": {"required": ["robots"]}}'] == {"required": ["robot", "goals"]}  # unless a fleet
    for key, sub in schema["properties"].items():
        assert sub.get("description") or "$ref" in sub, key


# ---------------------------------------------------------------------------------------------- unknown keys, types
def test_unknown_key_suggests_the_nearest_valid_key(tree: Path) -> None:
    err = fails(tree, edit("robot:", "robto:"))
    assert err.exit_code == EXIT_INVALID
    assert "unknown key 'robto'" in str(err) and "did you mean 'robot'?" in str(err)
    assert err.problem.line == 7 and err.problem.column == 1 and err.problem.node == "robto"
    assert "missing key 'robot'" not in str(err)    # the suggestion covers it


def test_nested_unknown_keys(tree: Path) -> None:
    err = fails(tree, edit("kinematics: unicycle", "kinematic: unicycle"))
    assert err.problem.node == "robot.kinematic" and "'kinematics'" in str(err)
    err = fails(tree, edit("laser: {beams: 181", "laser: {beam: 181"))
    assert err.problem.node == "laser.beam" and "'beams'" in str(err)
    err = fails(tree, edit("intention_type: Safety", "intension_type: Safety"))
    assert err.problem.node == "events[1].add_behavior_area.intension_type" and "'intention_type'" in str(err)


def test_wrong_type_names_the_yaml_path(tree: Path) -> None:
    err = fails(tree, edit("limits: [0.8, 1.0]", "limits: [0.8, fast]"))
    assert err.problem.node == "robot.limits[1]"
    assert "expected a number, got 'fast' (text)" in str(err)
    assert err.problem.line == 7
    err = fails(tree, edit("duration: 60.0", "duration: '60'"))
    assert err.problem.node == "duration" and "remove the quotes" in err.problem.fix
    err = fails(tree, edit("start: [0.5, 1.0, 0.0]", "start: [0.5, 1.0]"))
    assert err.problem.node == "robot.start" and "exactly 3" in str(err) and "theta" in err.problem.fix


def test_several_problems_are_reported_together(tree: Path) -> None:
    err = fails(tree, edit("dt: 0.1", "dt: -1", edit("radius: 0.3", "radius: zero")))
    assert len(err.problems) == 2 and [p.node for p in err.problems] == ["robot.radius", "dt"]
    assert "also:" in str(err)


def test_missing_key_and_not_a_mapping(tree: Path) -> None:
    err = fails(tree, edit("[SB1, SB2, SB4]", "[SB1, SB1]"))
    assert err.problem.node == "behavior_subset[1]"
    err = fails(tree, BASE.replace("goals: [G1, G2]\n", ""))
    assert "missing key 'goals'" in str(err) and "Goal SAs" in err.problem.fix
    assert "must be a mapping" in str(fails(tree, "- just\n- a list\n"))
    assert "empty" in str(fails(tree, "# nothing\n"))


def test_non_finite_numbers_are_refused(tree: Path) -> None:
    err = fails(tree, edit("radius: 0.3", "radius: .nan"))
    assert err.problem.node == "robot.radius" and "finite" in str(err)


# ---------------------------------------------------------------------------------------------- files and YAML
def test_missing_map_file_is_an_exit_2_error_naming_it(tree: Path) -> None:
    err = fails(tree, edit("maps/lab.geojson", "maps/nope.geojson"), UnreadableInput)
    assert err.exit_code == EXIT_UNREADABLE
    assert err.problem.node == "map" and "nope.geojson" in str(err) and err.problem.line == 3
    err = fails(tree, edit("behaviors/sb.ttl", "behaviors/gone.ttl"), UnreadableInput)
    assert err.problem.node == "behaviors[0]"


def test_path_policy(tree: Path) -> None:
    err = fails(tree, edit("maps/lab.geojson", str(tree / "scenarios" / "maps" / "lab.geojson")), UnsafeInput)
    assert "absolute" in str(err) and err.exit_code == EXIT_UNREADABLE
    assert "outside" in str(fails(tree, edit("maps/lab.geojson", "../../outside.geojson"), UnsafeInput))
    assert "URL" in str(fails(tree, edit("maps/lab.geojson", "https://example.org/m.ttl"), UnsafeInput))
    assert "extension" in str(fails(tree, edit("maps/lab.geojson", "maps/lab.yaml")))
    # a symbolic link that leads out of the allowed folder is refused too
    outside = tree.parent / f"{tree.name}_secret.ttl"
    outside.write_text("")
    os.symlink(outside, tree / "scenarios" / "maps" / "link.ttl")
    assert "outside" in str(fails(tree, edit("maps/lab.geojson", "maps/link.ttl"), UnsafeInput))


def test_paths_stay_in_the_scenarios_own_folder(tree: Path) -> None:
    """Issue 13: paths used to be allowed anywhere below the parent of the scenario's folder, so a scenario
    could read a neighbouring project's files (and one at the top of a temp folder almost any file)."""
    (tree / "neighbour").mkdir()
    (tree / "neighbour" / "map.geojson").write_text("{}\n")
    err = fails(tree, edit("maps/lab.geojson", "../neighbour/map.geojson"), UnsafeInput)
    assert err.problem.node == "map" and "outside the scenario's folder" in str(err)
    assert str(tree / "scenarios") in str(err)
    # kgcop's bundled data may be named (its own scenarios name ../maps/...)
    from kgcop.resources import data_dir

    bundled = data_dir().resolve() / "maps" / "paper_lab.geojson"
    rel = os.path.relpath(bundled, tree / "scenarios")
    sc = load_scenario(write(tree, edit("maps/lab.geojson", rel)))
    assert sc.map == bundled


def test_missing_scenario_file(tmp_path: Path) -> None:
    with pytest.raises(UnreadableInput, match="not found"):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(UnreadableInput, match="not a regular file"):
        load_scenario(tmp_path)


def test_bad_yaml_reports_line_and_column(tree: Path) -> None:
    err = fails(tree, edit("goals: [G1, G2]", "goals: [G1, G2"), UnreadableInput)
    assert "YAML syntax error" in str(err) and err.problem.line == 9 and err.problem.column is not None
    assert "started at line 8" in str(err)
    err = fails(tree, edit("name: pillar passage", "name: pillar: passage"), UnreadableInput)
    assert err.problem.line == 1


def test_yaml_hazards(tree: Path) -> None:
    err = fails(tree, edit("goals: [G1, G2]", "goals: &g [G1, G2]\nalias: *g"), UnsafeInput)
    assert "aliases" in str(err) and (err.problem.line, err.problem.column) == (9, 8)
    err = fails(tree, BASE + "on: 3\n")
    assert "is not text (YAML reads it as bool)" in str(err) and err.problem.fix == "quote it: 'on':"
    err = fails(tree, BASE + "? [a, b]\n: 3\n")
    assert "key must be text" in str(err)
    err = fails(tree, BASE + "dt: 0.2\n")
    assert "appears twice" in str(err) and err.problem.node == "dt"
    big = write(tree, "name: x\n" + "#" * MAX_SCENARIO_BYTES)
    with pytest.raises(UnreadableInput, match="limit"):
        load_scenario(big)
    bad = tree / "scenarios" / "latin1.yaml"
    bad.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(UnreadableInput, match="UTF-8"):
        load_scenario(bad)
    with pytest.raises(UnsafeInput, match="tag not accepted"):  # safe_load semantics: no Python objects
        load_scenario(write(tree, edit("name: pillar passage", "name: !!python/object/apply:os.getcwd []")))


# ---------------------------------------------------------------------------------------------- priorities
def test_duplicate_intentions(tree: Path) -> None:
    err = fails(tree, edit("[NoDamage, CompleteTask, Safety, Progress]", "[NoDamage, CompleteTask, Safety, Safety]"))
    assert err.problem.node == "priority[3]" and '"Safety" appears more than once' in str(err)
    err = fails(tree, edit("[NoDamage, CompleteTask, Safety, Progress]", "[NoDamage, CompleteTask, Safety]"))
    assert "each intention exactly once" in str(err) and "missing: Progress" in str(err)
    err = fails(tree, edit("[NoDamage, CompleteTask, Safety, Progress]", "[NoDamage, CompleteTask, Safty, Progress]"))
    assert err.problem.node == "priority[2]" and "did you mean 'Safety'" in str(err)
    err = fails(tree, edit("set_priority: [NoDamage, CompleteTask, Progress, Safety]",
                           "set_priority: [NoDamage, NoDamage, Progress, Safety]"))
    assert err.problem.node == "events[0].set_priority[1]"


# ---------------------------------------------------------------------------------------------- events
@pytest.mark.parametrize("old, new, node, words", [
    ("coordinates_y: [0, 0, 2, 2]", "coordinates_y: [0, 0, 2]", "events[2].add_behavior_area.coordinates_y",
     "coordinates_x has 4 values but coordinates_y has 3"),
    ("coordinates_y: [0, 0, 2, 2]", "coordinates_y: [0, 2]", "events[2].add_behavior_area.coordinates_y",
     "at least 3"),
    ("coordinates_y: [0, 0, 2, 2]", "coordinates_y: [0, 2, 0, 1]", "events[2].add_behavior_area.coordinates_x",
     "not simple"),
    ("coordinates_y: [0, 0, 2, 2]", "coordinates_y: [0, 2, 0, 2]", "events[2].add_behavior_area.coordinates_x",
     "not simple"),  # a symmetric bow tie: its signed area is 0, but it is not degenerate
    ("coordinates_y: [0, 0, 2, 2]", "coordinates_y: [1, 1, 1, 1]", "events[2].add_behavior_area.coordinates_x",
     "no area"),
    ("coordinates_x: [2, 3, 3, 2]", "coordinates_x: [2, 3, x, 2]", "events[2].add_behavior_area.coordinates_x[2]",
     "expected a number"),
    ("EB_type: stop", "EB_type: stopp", "events[2].add_behavior_area.EB_type", "did you mean 'stop'"),
    ("EB_parameter_value: [0.2 m/s, 0.35]", "EB_parameter_value: [0.2 m/s]",
     "events[1].add_behavior_area.EB_parameter_value", "1 value(s) for 2 parameter type(s)"),
    ("EB_parameter_value: [0.2 m/s, 0.35]", "EB_parameter_value: [fast, 0.35]",
     "events[1].add_behavior_area.EB_parameter_value[0]", "not an EB parameter value"),
    ("EB_parameter_value: [0.2 m/s, 0.35]", "EB_parameter_value: [[1, 0], 0.35]",
     "events[1].add_behavior_area.EB_parameter_value[0]", "is a speed"),
    ("EB_parameter_value: [0.2 m/s, 0.35]", "EB_parameter_value: [-0.2, 0.35]",
     "events[1].add_behavior_area.EB_parameter_value[0]", "cannot be negative"),
    ("EB_parameter_value: [0.2 m/s, 0.35]", "EB_parameter_value: [0.2 m, 0.35]",
     "events[1].add_behavior_area.EB_parameter_value[0]", "a speed is expected"),
    ("EB_parameter_value: [0.2 m/s, 0.35]", "EB_parameter_value: [0.2 m/s, 20 grad/s]",
     "events[1].add_behavior_area.EB_parameter_value[1]", "unknown unit"),
    ("EB_parameter_type: []\n      EB_parameter_value: []",
     "EB_parameter_type: [translational speed limit]\n      EB_parameter_value: [0.2]",
     "events[2].add_behavior_area.EB_parameter_type[0]", "EB stop has no parameter"),
    ("EB_parameter_type: [translational speed limit, rotational speed limit]",
     "EB_parameter_type: [translational speed limit, rotational speedlimit]",
     "events[1].add_behavior_area.EB_parameter_type[1]", "did you mean 'rotational speed limit'"),
    ("intention_type: NoDamage", "intention_type: Damage", "events[2].add_behavior_area.intention_type",
     "did you mean 'NoDamage'"),
    ("    duration: 4.0", "    duration: -4.0", "events[2].duration", "must be > 0"),
    ("{at: 15.0, set_goal: G2}", "{at: 15.0, set_goal: G2, set_priority: [NoDamage, CompleteTask, Progress, Safety]}",
     "events[4]", "exactly one action; this one has set_priority and set_goal"),
    ("{at: 15.0, set_goal: G2}", "{at: 15.0}", "events[4]", "no action"),
    ("{at: 15.0, set_goal: G2}", "{at: 15.0, set_goal: G2, duration: 2}", "events[4].duration",
     "only applies to add_behavior_area"),
    ("{at: 12.0, remove_behavior_area: T1}", "{at: 12.0, remove_behavior_area: T2}",
     "events[3].remove_behavior_area", "did you mean 'T1'"),
    ("{at: 12.0, remove_behavior_area: T1}", "{at: 2.0, remove_behavior_area: T1}",
     "events[3].remove_behavior_area", "earlier event"),
    ("{at: 15.0, set_goal: G2}", "{at: 75.0, set_goal: G2}", "events[4].at", "after the end of the run"),
    ("    frame: robot", "    frame: world", "events[1].frame", "not one of: map, robot"),
    ("      id: T1", "      id: 'T 1'", "events[1].add_behavior_area.id", "not a valid id"),
])
def test_behavior_area_and_event_errors(tree: Path, old: str, new: str, node: str, words: str) -> None:
    err = fails(tree, edit(old, new))
    assert err.problem.node == node, str(err)
    assert words in str(err), str(err)
    assert err.problem.line is not None


def test_direction_array_values(tree: Path) -> None:
    drive = edit("EB_type: avoid", "EB_type: drive", edit(
        "EB_parameter_type: [translational speed limit, rotational speed limit]",
        "EB_parameter_type: [translational speed limit, rotational speed limit, direction array]", edit(
            "EB_parameter_value: [0.2 m/s, 0.35]", "EB_parameter_value: [0.2 m/s, 40 deg/s, [0, 1]]")))
    sc = load_scenario(write(tree, drive))
    bm = build_loop(sc, graph=KNOWLEDGE()).behavior_map
    ev = next(e for e in sc.events if isinstance(e, AddBehaviorArea) and e.area["id"] == "T1")
    v, w, d = bm.check_injection(ev.area).EB_parameter_value
    assert (v, w, d) == (pytest.approx(0.2), pytest.approx(math.radians(40)), (0.0, 1.0))
    # robot frame: the direction turns with the robot
    assert bm.check_injection(ev.area, frame=(0, 0, math.pi / 2)).EB_parameter_value[2] == \
        pytest.approx((-1.0, 0.0))
    sc = load_scenario(write(tree, drive.replace("[0, 1]]", "[3, 4]]")))
    ev = next(e for e in sc.events if e.index == 1)
    assert bm.check_injection(ev.area).EB_parameter_value[2] == pytest.approx((0.6, 0.8))
    build_loop(load_scenario(write(tree, drive.replace("[0, 1]]", "toward_destination]"))), graph=KNOWLEDGE())
    err = fails(tree, drive.replace("[0, 1]]", "[0, 0]]"))
    assert "non-zero" in str(err) and err.problem.node == "events[1].add_behavior_area.EB_parameter_value[2]"


# ---------------------------------------------------------------------------------------------- bodies, expect
def test_humans_obstacles_and_expect_errors(tree: Path) -> None:
    err = fails(tree, edit("[[4, 0.2], [4.4, 0.2], [4.4, 0.6], [4, 0.6]]", "[[4, 0.2], [4.4, 0.2], [4.8, 0.2]]"))
    assert err.problem.node == "obstacles[0].polygon" and "no area" in str(err)
    err = fails(tree, edit("speed: 1.0, start: 2.0", "speed: 0, start: 2.0"))
    assert err.problem.node == "humans[0].speed"
    err = fails(tree, edit("humans: [{path", "humans: [{id: bin, path"))
    assert "used twice" in str(err)
    err = fails(tree, edit("goals_reached: [G1, G2]", "goals_reached: [G1, G3]"))
    assert err.problem.node == "expect.goals_reached[1]" and "did you mean 'G1'" in str(err) or "G3" in str(err)
    err = fails(tree, edit("max_time: 50", "max_time: 500"))
    assert err.problem.node == "expect.max_time"
    err = fails(tree, edit("min_clearance: {pillar: 0.1}", "min_clearance: {Pillar: 0.1}"))
    assert err.problem.node == "expect.min_clearance"


def test_expectations_check_against_metrics_summary(tree: Path) -> None:
    sc = load_scenario(write(tree, BASE))
    m = RunMetrics()
    m.record_goal("G1", 20.0)
    summary = m.summary()
    summary["min_clearance"] = {"pillar": 0.05}
    failures = sc.expect.check(summary)
    assert failures == ["goal G2 was not reached", "minimum clearance to pillar was 0.050 m, below 0.1 m"]
    m.record_goal("G2", 45.0)
    ok = m.summary()
    ok["min_clearance"] = {"pillar": 0.3}
    assert sc.expect.check(ok) == []
    ok["collisions"]["ticks"], ok["collisions"]["first_time"] = 2, 7.5
    assert sc.expect.check(ok) == ["collision during 2 tick(s), first at 7.5 s (with ?)"]


def test_yaml_path_formatting() -> None:
    assert yaml_path(("robot", "limits", 1)) == "robot.limits[1]"
    assert yaml_path(()) == "(top level)"
    assert yaml_path(("expect", "min_clearance", "a b")) == 'expect.min_clearance["a b"]'


def test_a_goal_typo_is_reported_at_the_goal_not_at_the_correct_expectation(tree: Path) -> None:
    err = fails(tree, edit("goals: [G1, G2]", "goals: [G1, Gg2]"))
    assert err.problem.node == "goals[1]", str(err)
    assert "'Gg2' is not in the map" in str(err) and "did you mean 'G2'" in str(err)
    assert "G1, G2" in err.problem.fix            # the map's own goals, not an example from elsewhere
