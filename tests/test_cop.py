"""Control specifications, monitors and Algorithm 3 (paper §4.2.3-4.2.5), including the worked example."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import shapely
from rdflib import Graph

from kgcop import resources
from kgcop.errors import InvalidInput
from kgcop.knowledge.control import default_spec, load_control_spec
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.cop import COP, build_cop, generate_cop
from kgcop.runtime.mpc import registered_function_ids
from kgcop.runtime.spec import (
    STRTREE_THRESHOLD,
    Term,
    lookahead_region,
    robot_footprint,
)

SPEEDS = ("translational speed limit", "rotational speed limit")
DRIVE = (*SPEEDS, "direction array")
PAPER_PRIORITY = ("NoDamage", "Safety", "Progress")


def box(ba_id: str, eb: str, x0: float, y0: float, x1: float, y1: float, intention: str,
        ptypes: tuple[str, ...] = (), values: tuple = ()) -> BehaviorArea:
    return BehaviorArea(id=ba_id, EB_type=eb, EB_parameter_type=ptypes, EB_parameter_value=values,
                        intention_type=intention, coordinates_x=(x0, x1, x1, x0),
                        coordinates_y=(y0, y0, y1, y1), remove_at_every_loop=False)


def paper_bas() -> list[BehaviorArea]:
    """The relevant BAs of Figure 7 (right) with the numbers of §4.2.5."""
    return [
        box("BA_0", "drive", 0, 0, 10, 4, "Progress", DRIVE, (5.0, 1.0, (1.0, 0.0))),
        box("BA_1", "no_enter", 4, 3, 5, 4, "NoDamage"),
        box("BA_3", "no_enter", 4, 0, 5, 1, "NoDamage"),
        box("BA_4", "avoid", 3, 2.6, 6, 4, "Safety", SPEEDS, (2.0, 0.5)),
    ]


def summary(terms) -> list[tuple]:
    return [(t.function_id, t.intention_type, t.source_ba) for t in terms]


# --------------------------------------------------------------------------------------------------------
# §4.2.5 worked example
# --------------------------------------------------------------------------------------------------------
def test_control_specifications_of_the_worked_example_match_the_paper_lists():
    objectives, constraints = default_spec().control_terms(paper_bas())
    # list_objectives = [objective_1 (MaximizeSpeed, BA_0), objective_2 (AlignDirection, BA_0),
    #                    objective_3 (AvoidArea, BA_4)], plus kgcop's guidance objective of the drive EB
    #                    (CostToGo, BA_0; not in the paper, inactive without a guidance field)
    assert sorted(summary(objectives)) == sorted([
        ("MaximizeTranslationalSpeed", "Progress", "BA_0"), ("AlignDirection", "Progress", "BA_0"),
        ("CostToGo", "Progress", "BA_0"), ("AvoidArea", "Safety", "BA_4")])
    ctg = next(t for t in objectives if t.function_id == "CostToGo")
    assert ctg.input_type == "translational velocity" and ctg.constraint_replacement_fid is None
    align = next(t for t in objectives if t.function_id == "AlignDirection")
    assert align.input_type == "rotational velocity"
    assert align.parameter_type == ("direction vector",) and align.parameter_value == ((1.0, 0.0),)
    assert align.constraint_replacement_fid == "MaxAngleDiff"
    assert align.constraint_replacement_par_type == ("angle_diff",)
    assert align.constraint_replacement_par_value == pytest.approx((math.radians(60),))
    speed = next(t for t in objectives if t.function_id == "MaximizeTranslationalSpeed")
    assert speed.input_type == "translational velocity" and speed.constraint_replacement_fid is None
    avoid = next(t for t in objectives if t.function_id == "AvoidArea")
    assert avoid.input_type == "rotational velocity" and avoid.area is not None
    # const1..const6
    got = sorted((t.function_id, t.parameter_value, t.intention_type, t.source_ba) for t in constraints)
    assert got == sorted([
        ("SpeedLimitTrans", (5.0,), "Progress", "BA_0"), ("SpeedLimitRot", (1.0,), "Progress", "BA_0"),
        ("SpeedLimitTrans", (2.0,), "Safety", "BA_4"), ("SpeedLimitRot", (0.5,), "Safety", "BA_4"),
        ("NoEnterArea", (), "NoDamage", "BA_1"), ("NoEnterArea", (), "NoDamage", "BA_3")])


def test_worked_example_nodamage_safety_progress():
    objectives, constraints = default_spec().control_terms(paper_bas())
    cop = generate_cop(objectives, constraints, PAPER_PRIORITY)
    # filtered list of objectives = [objective_1 (MaximizeSpeed, Progress), objective_3 (AvoidArea, Safety)]
    # (+ CostToGo, translational like objective_1, so kept with it)
    assert summary(cop.objectives) == [("MaximizeTranslationalSpeed", "Progress", "BA_0"),
                                       ("CostToGo", "Progress", "BA_0"), ("AvoidArea", "Safety", "BA_4")]
    assert summary(cop.dismissed) == [("AlignDirection", "Progress", "BA_0")]
    # list of constraints = [const3, const4, const5 (+ const6: no no-enter area is ever dropped), const7]
    c = cop.constraints
    assert [t.function_id for t in c] == ["SpeedLimitTrans", "SpeedLimitRot", "NoEnterArea", "NoEnterArea",
                                          "MaxAngleDiff"]
    assert (c[0].parameter_value, c[0].intention_type, c[0].source_ba) == ((2.0,), "Safety", "BA_4")
    assert (c[1].parameter_value, c[1].intention_type, c[1].source_ba) == ((0.5,), "Safety", "BA_4")
    assert {t.source_ba for t in c[2:4]} == {"BA_1", "BA_3"}
    assert all(t.intention_type == "NoDamage" for t in c[2:4])
    assert c[2].area.equals(paper_bas()[1].polygon) or c[2].area.equals(paper_bas()[2].polygon)
    angle = c[4]
    assert angle.intention_type == "Progress" and angle.source_ba == "BA_0"
    assert angle.parameter("angle_diff") == pytest.approx(math.radians(60))
    assert angle.parameter("direction vector") == (1.0, 0.0)   # the dismissed objective's direction


def test_worked_example_with_progress_above_safety_changes_as_the_paper_says():
    objectives, constraints = default_spec().control_terms(paper_bas())
    cop = generate_cop(objectives, constraints, ("NoDamage", "Progress", "Safety"))
    # AlignDirection now wins the rotational input; AvoidArea is dismissed and has no replacement
    assert summary(cop.objectives) == [("AlignDirection", "Progress", "BA_0"),
                                       ("MaximizeTranslationalSpeed", "Progress", "BA_0"),
                                       ("CostToGo", "Progress", "BA_0")]
    assert summary(cop.dismissed) == [("AvoidArea", "Safety", "BA_4")]
    # "if progress would be temporarily more important, then the robot would dismiss the 2 m/s limit"
    c = {t.function_id: t for t in cop.constraints if t.function_id != "NoEnterArea"}
    assert set(c) == {"SpeedLimitTrans", "SpeedLimitRot"}
    assert c["SpeedLimitTrans"].parameter_value == (5.0,) and c["SpeedLimitRot"].parameter_value == (1.0,)
    assert all(t.intention_type == "Progress" for t in c.values())
    assert sorted(t.source_ba for t in cop.constraints if t.function_id == "NoEnterArea") == ["BA_1", "BA_3"]


def test_worked_example_through_the_monitors():
    """Figure 7: far BAs (behind and in front) are filtered out by the monitors."""
    far = [box("BA_5", "no_enter", 20, 0, 21, 1, "NoDamage"),
           box("BA_6", "avoid", 20, 3, 22, 4, "Safety", SPEEDS, (2.0, 0.5)),
           box("BA_7", "no_enter", -12, 0, -11, 1, "NoDamage"),
           box("BA_8", "drive", -12, 0, -6, 4, "Progress", DRIVE, (5.0, 1.0, (1.0, 0.0)))]
    x, y = 3.0, 2.0
    cop = build_cop([*paper_bas(), *far], robot_footprint(x, y, 0.3), lookahead_region(x, y, 1.0, 15, 0.1, 0.3),
                    PAPER_PRIORITY, default_spec())
    assert cop.relevant_bas == ("BA_0", "BA_1", "BA_3", "BA_4")
    assert [t.function_id for t in cop.objectives] == ["MaximizeTranslationalSpeed", "CostToGo", "AvoidArea"]


# --------------------------------------------------------------------------------------------------------
# Monitors
# --------------------------------------------------------------------------------------------------------
def test_default_monitors_are_the_papers():
    mons = {m.eb_type: m for m in default_spec().monitors}
    assert str(mons["drive"]) == "{FSQ: Intersects, first_argument: BA_drive, second_argument: SA_robot}"
    assert (mons["stop"].fsq, mons["stop"].region) == ("Contains", "SA_robot")
    # the paper states only the drive monitor; kgcop's avoid monitor looks 1 m round the footprint
    assert (mons["avoid"].fsq, mons["avoid"].region) == ("Intersects", "ProximityRegion")
    assert (mons["no_enter"].fsq, mons["no_enter"].region) == ("Intersects", "LookAheadRegion")
    assert default_spec().default_priority == ("NoDamage", "CompleteTask", "Safety", "Progress")


def test_avoid_area_is_relevant_within_the_proximity_distance_only():
    """A wall's avoid area 1.25 m beside the robot's centre (0.95 m from its footprint) is relevant, one
    1.5 m beside it is not, although both lie within the 1.8 m look-ahead region (§5.2.1's lane L1)."""
    spec = default_spec()
    near = box("near", "avoid", 1.25, -5, 1.5, 5, "Safety")
    far = box("far", "avoid", 1.55, -5, 1.8, 5, "Safety")
    fp, la = robot_footprint(0.0, 0.0, 0.3), lookahead_region(0, 0, 1.0, 15, 0.1, 0.3)
    assert la.intersects(far.polygon)
    assert spec.monitor([near, far], fp, la, robot_footprint(0.0, 0.0, 1.3)) == [near]
    assert spec.monitor([near, far], fp, la) == [near]          # the default proximity is 1 m


def test_stop_area_is_relevant_only_when_the_robot_is_fully_inside():
    stop = box("S", "stop", 0, 0, 2, 2, "CompleteTask")
    spec = default_spec()
    region = lookahead_region(1, 1, 1.0, 15, 0.1, 0.3)
    assert spec.monitor([stop], robot_footprint(1.0, 1.0, 0.3), region) == [stop]
    assert spec.monitor([stop], robot_footprint(1.8, 1.0, 0.3), region) == []   # overlaps, not inside
    assert spec.monitor([stop], robot_footprint(5.0, 1.0, 0.3), region) == []


def test_lookahead_region_is_what_the_robot_reaches_within_the_horizon():
    region = lookahead_region(0, 0, 1.0, 15, 0.1, 0.3)
    # a polygon around the disc of radius v_max N dt + r = 1.8 m, no more than 0.5 % larger
    assert region.contains(shapely.Point(0, 0).buffer(1.8, quad_segs=64).buffer(-1e-9))
    assert region.bounds[2] == pytest.approx(1.8, rel=5e-3)
    spec = default_spec()
    near = box("near", "no_enter", 1.7, -0.1, 2.0, 0.1, "NoDamage")
    far = box("far", "no_enter", 1.9, -0.1, 2.2, 0.1, "NoDamage")
    assert spec.monitor([near, far], robot_footprint(0, 0, 0.3), region) == [near]


def test_monitors_with_many_bas_use_an_strtree_with_the_same_result():
    spec = default_spec()
    bas = [box(f"n{i}", "no_enter", i * 0.5, 0, i * 0.5 + 0.3, 0.3, "NoDamage") for i in range(3 * STRTREE_THRESHOLD)]
    bas += [box(f"s{i}", "stop", -1 + i * 0.01, -1, 1 + i * 0.01, 1, "CompleteTask") for i in range(2 * STRTREE_THRESHOLD)]
    fp, region = robot_footprint(0, 0, 0.3), lookahead_region(0, 0, 1.0, 15, 0.1, 0.3)
    got = [b.id for b in spec.monitor(bas, fp, region)]
    want = [b.id for b in bas if (b.EB_type == "no_enter" and b.polygon.intersects(region))
            or (b.EB_type == "stop" and b.polygon.contains(fp))]
    assert got == want and len(want) > 5


def _spec_with(edit_from: str, edit_to: str):
    text = resources.control_path().read_text()
    assert edit_from in text
    g = Graph()
    g.parse(resources.ontology_path(), format="turtle")
    g.parse(data=text.replace(edit_from, edit_to), format="turtle")
    return load_control_spec(g)


def test_changing_a_monitor_is_editing_data():
    drive = box("D", "drive", 0, 0, 2, 2, "Progress", DRIVE, (1.0, 1.0, (1.0, 0.0)))
    fp, region = robot_footprint(1.9, 1.0, 0.3), lookahead_region(1.9, 1.0, 1.0, 15, 0.1, 0.3)
    assert default_spec().monitor([drive], fp, region) == [drive]
    strict = _spec_with("kg:FSQ kg:Intersects ;\n    kg:first_argument kg:BA_drive",
                        "kg:FSQ kg:Contains ;\n    kg:first_argument kg:BA_drive")
    assert strict.monitor([drive], fp, region) == []


def test_changing_a_control_specification_is_editing_data():
    spec = _spec_with('kg:constraint_replacement_par_value ( "60 deg" )',
                      'kg:constraint_replacement_par_value ( "45 deg" )')
    objectives, _ = spec.control_terms(paper_bas()[:1])
    align = next(t for t in objectives if t.function_id == "AlignDirection")
    assert align.constraint_replacement_par_value == pytest.approx((math.pi / 4,))


def test_every_function_id_in_control_ttl_has_an_mpc_builder():
    assert set(default_spec().functions) <= set(registered_function_ids())


def test_missing_parameter_is_reported_with_the_ba():
    bad = box("BAD", "drive", 0, 0, 1, 1, "Progress", SPEEDS, (1.0, 1.0))
    with pytest.raises(InvalidInput, match="BAD"):
        default_spec().control_terms([bad])


def test_unresolved_direction_token_is_refused():
    bad = box("TOK", "drive", 0, 0, 1, 1, "Progress", DRIVE, (1.0, 1.0, "toward_destination"))
    with pytest.raises(InvalidInput, match="two numbers"):
        default_spec().control_terms([bad])


# --------------------------------------------------------------------------------------------------------
# Algorithm 3 details
# --------------------------------------------------------------------------------------------------------
def t_(fid, intention, value=(), ptype=(), input_type=None, src="X", area=None, **kw) -> Term:
    return Term(function_id=fid, parameter_type=ptype, parameter_value=value, intention_type=intention,
                input_type=input_type, source_ba=src, area=area, **kw)


def test_speed_limits_of_one_intention_merge_to_the_most_restrictive():
    cons = [t_("SpeedLimitTrans", "Safety", (2.0,), ("translational speed limit",), src="A"),
            t_("SpeedLimitTrans", "Safety", (0.7,), ("translational speed limit",), src="B"),
            t_("SpeedLimitTrans", "Progress", (0.1,), ("translational speed limit",), src="C")]
    cop = generate_cop([], cons, PAPER_PRIORITY)
    assert [(t.parameter_value, t.source_ba) for t in cop.constraints] == [((0.7,), "B")]


def test_no_enter_areas_are_all_kept_and_exact_duplicates_dropped():
    a, b = box("A", "no_enter", 0, 0, 1, 1, "NoDamage"), box("B", "no_enter", 2, 0, 3, 1, "NoDamage")
    dup = box("A2", "no_enter", 0, 0, 1, 1, "NoDamage")
    _, cons = default_spec().control_terms([a, b, dup])
    cop = generate_cop([], cons, PAPER_PRIORITY)
    assert [t.source_ba for t in cop.constraints] == ["A", "B"]


def test_objective_ties_keep_all_of_the_highest_priority():
    d1 = box("D1", "drive", 0, 0, 2, 2, "Progress", DRIVE, (1.0, 1.0, (1.0, 0.0)))
    d2 = box("D2", "drive", 1, 0, 3, 2, "Progress", DRIVE, (1.0, 1.0, (0.0, 1.0)))
    objectives, constraints = default_spec().control_terms([d1, d2])
    cop = generate_cop(objectives, constraints, PAPER_PRIORITY)
    assert [(t.function_id, t.source_ba) for t in cop.objectives if t.function_id == "AlignDirection"] == \
        [("AlignDirection", "D1"), ("AlignDirection", "D2")]
    assert not cop.dismissed and not any(t.function_id == "MaxAngleDiff" for t in cop.constraints)


def test_only_lower_priority_objectives_of_the_same_input_type_are_dismissed():
    objs = [t_("A", "Progress", input_type="rotational velocity"),
            t_("B", "Safety", input_type="rotational velocity"),
            t_("C", "Progress", input_type="translational velocity"),
            t_("D", "Progress")]   # no input type: competes with nothing
    cop = generate_cop(objs, [], PAPER_PRIORITY)
    assert [t.function_id for t in cop.objectives] == ["B", "C", "D"]
    assert [t.function_id for t in cop.dismissed] == ["A"]


def test_unlisted_intentions_rank_lowest():
    cons = [t_("SpeedLimitRot", "Mystery", (0.1,), ("rotational speed limit",)),
            t_("SpeedLimitRot", "Progress", (0.9,), ("rotational speed limit",))]
    cop = generate_cop([], cons, PAPER_PRIORITY)
    assert [t.intention_type for t in cop.constraints] == ["Progress"]


def test_cop_is_a_printable_json_serialisable_value():
    objectives, constraints = default_spec().control_terms(paper_bas())
    cop = generate_cop(objectives, constraints, PAPER_PRIORITY, relevant_bas=[b.id for b in paper_bas()])
    d = json.loads(json.dumps(cop.to_dict()))
    assert d["priority"] == list(PAPER_PRIORITY)
    assert [o["function_id"] for o in d["objectives"]] == ["MaximizeTranslationalSpeed", "CostToGo", "AvoidArea"]
    assert d["constraints"][0] == {**d["constraints"][0], "function_id": "SpeedLimitTrans",
                                   "parameter_value": [2.0], "intention_type": "Safety", "source_ba": "BA_4"}
    assert d["constraints"][2]["area"]["coordinates_x"]
    assert set(d["objectives"][0]) >= {"function_id", "parameter_type", "parameter_value", "intention_type",
                                       "constraint_replacement_fid", "constraint_replacement_par_type",
                                       "constraint_replacement_par_value", "input_type", "source_ba"}
    text = str(cop)
    assert "NoDamage > Safety > Progress" in text and "MaxAngleDiff" in text and "from BA_4" in text
    assert isinstance(cop, COP) and cop.function_ids[:3] == ("MaximizeTranslationalSpeed", "CostToGo", "AvoidArea")


# --------------------------------------------------------------------------------------------------------
# kgcop cop
# --------------------------------------------------------------------------------------------------------
DATA = Path(resources.data_dir())


@pytest.mark.skipif(not (DATA / "maps" / "paper_lab.geojson").exists(), reason="bundled paper_lab data missing")
def test_cli_prints_the_cop_on_paper_lab(capsys):
    from kgcop.cli import main
    args = ["cop", "--map", str(DATA / "maps" / "paper_lab.geojson"),
            "--behaviors", str(DATA / "behaviors" / "paper_table1.ttl"), "--robot", "8.0,11.25,0",
            "--goal", "G1", "--format", "json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["destination"] == "G1"
    fids = [o["function_id"] for o in out["objectives"]] + [c["function_id"] for c in out["constraints"]]
    assert "NoEnterArea" in fids and "SpeedLimitTrans" in fids
    assert all(c["source_ba"] for c in out["constraints"])
    assert out["priority"] == ["NoDamage", "CompleteTask", "Safety", "Progress"]


def test_cli_refuses_bad_pose_and_priority(capsys):
    from kgcop.cli import main
    from kgcop.runtime.priority import parse_priority
    assert main(["cop", "--map", "m.geojson", "--behaviors", "b.ttl", "--robot", "1,2"]) == 1
    assert "X,Y,THETA" in capsys.readouterr().err
    known = ("NoDamage", "CompleteTask", "Safety", "Progress")
    assert parse_priority("NoDamage, Progress,Safety,CompleteTask", known) == \
        ("NoDamage", "Progress", "Safety", "CompleteTask")
    for bad in ("Nonsense", "Safety,Safety", "", "NoDamage,Progress,Safety"):   # the last misses one
        with pytest.raises(InvalidInput):
            parse_priority(bad, known)
