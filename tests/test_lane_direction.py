"""Lane-relative directions of AreaInDirection: "against_lane_direction" / "along_lane_direction", resolved per
SA from the direction of the lane it overlaps most (Table 1's SB6/SB7 "in front of"), on maps the tests build."""
from __future__ import annotations

import warnings

import pytest

from kgcop import resources
from kgcop.errors import InvalidInput
from kgcop.knowledge.compiler import compile_knowledge
from kgcop.knowledge.graph import load_application
from kgcop.knowledge.validate import validate
from kgcop.runtime import spatial
from kgcop.runtime.behavior_map import BehaviorMap, BehaviorMapWarning
from kgcop.runtime.compiled import KG
from kgcop.testing import MapBuilder, rect

TABLE1 = resources.data_dir() / "behaviors" / "paper_table1.ttl"
TABLE1_JSONLD = resources.data_dir() / "behaviors" / "paper_table1.jsonld"
LAB = resources.data_dir() / "maps" / "paper_lab.geojson"
PILLAR = rect(9.7, 0.0, 10.3, 0.6)     # on the lane's south edge, intruding 0.6 m


def _one_lane(tmp_path, direction, name="m.geojson"):
    m = MapBuilder().lane("L", rect(0, 0, 20, 2.5), direction=direction).pillar("P", PILLAR)
    m.functional_area("FA", rect(14.0, 2.1, 15.0, 2.5))
    return m.write(tmp_path / name)


def _bm(paths) -> BehaviorMap:
    return BehaviorMap(compile_knowledge(load_application(paths)))


def _sb_file(tmp_path, direction: str, target: str = ":pillars_on_lanes", name="sb.ttl"):
    p = tmp_path / name
    p.write_text(f"""
@prefix :   <https://w3id.org/kgcop/app/> .
@prefix kg: <https://w3id.org/kgcop#> .
:SA_pillar kg:SA_type kg:Pillar ; kg:displaceable false .
:SA_lane kg:SA_type kg:Lane ; kg:displaceable false .
:pillars_on_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_pillar ; kg:second_argument :SA_lane .
:SB_front kg:execute_EB kg:EB_avoid ; kg:EB_parameter_value ( 0.4 "30 deg/s" ) ; kg:intention_type kg:Safety ;
    kg:description_geometry_BA :AE_front .
:AE_front kg:transformation_query kg:SQ_AreaInDirection ; kg:execute_transformation_on {target} ;
    kg:transformation_parameter_value ( {direction} 1.5 1.0 ) .
""")
    return p


# --- Table 1's SB6/SB7 on lanes of either direction ---------------------------------------------------------

@pytest.mark.parametrize("table1", [TABLE1, TABLE1_JSONLD], ids=["ttl", "jsonld"])
def test_westbound_lane_puts_the_area_east_of_the_pillar(tmp_path, table1):
    (ba,) = _bm([_one_lane(tmp_path, (-1, 0)), table1]).bas_of("SB_6")
    x0, y0, x1, y1 = ba.polygon.bounds
    assert (x0, x1) == pytest.approx((10.3, 11.8))       # 1.5 m on the side westbound traffic comes from
    assert (y0, y1) == pytest.approx((-0.2, 0.8))        # 1.0 m wide, centred on the pillar
    (fa,) = _bm([_one_lane(tmp_path, (-1, 0)), table1]).bas_of("SB_7")
    assert fa.polygon.bounds[0] == pytest.approx(15.0)   # SB7: east of the functional area too


@pytest.mark.parametrize("table1", [TABLE1, TABLE1_JSONLD], ids=["ttl", "jsonld"])
def test_eastbound_lane_puts_the_area_west_of_the_pillar(tmp_path, table1):
    (ba,) = _bm([_one_lane(tmp_path, (1, 0)), table1]).bas_of("SB_6")
    assert ba.polygon.bounds[0] == pytest.approx(8.2) and ba.polygon.bounds[2] == pytest.approx(9.7)
    (fa,) = _bm([_one_lane(tmp_path, (1, 0)), table1]).bas_of("SB_7")
    assert fa.polygon.bounds[2] == pytest.approx(14.0)


def test_a_diagonal_lane_gives_a_diagonal_area(tmp_path):
    (ba,) = _bm([_one_lane(tmp_path, (1, 1)), TABLE1]).bas_of("SB_6")
    c, p = ba.polygon.centroid, PILLAR.centroid
    assert c.x < p.x and c.y < p.y                       # south-west of the pillar: against (1, 1)
    assert ba.polygon.area == pytest.approx(1.5)


def test_on_the_paper_lab_each_pillar_gets_the_side_of_its_own_lane():
    bm = _bm([LAB, TABLE1])
    sides = {}
    for ba in bm.bas_of("SB_6") + bm.bas_of("SB_7"):
        sa = next(s for s in bm.store if s.id == ba.source_sas[0])
        sides[sa.id] = "west" if ba.polygon.centroid.x < sa.geometry.centroid.x else "east"
    # L1 eastbound (P_B, P2, FA_bench), L7 westbound (P4, FA_couches: §5.2.4 drives west on L7), L5 westbound
    assert sides == {"P_B": "west", "P2": "west", "FA_bench": "west", "P4": "east", "FA_couches": "east",
                     "FA_table": "east"}


def test_along_lane_direction_is_the_other_side(tmp_path):
    (ba,) = _bm([_one_lane(tmp_path, (-1, 0)), _sb_file(tmp_path, '"along_lane_direction"')]).bas_of("SB_front")
    assert ba.polygon.bounds[2] == pytest.approx(9.7)    # behind the pillar for westbound traffic


def test_the_lane_overlapped_most_decides(tmp_path):
    m = MapBuilder().lane("L_east", rect(0, 0, 20, 2.5), direction=(1, 0))
    m.lane("L_west", rect(0, 2.5, 20, 5.0), direction=(-1, 0))
    m.pillar("P_mostly_west", rect(9.7, 2.2, 10.3, 3.2))   # 0.3 m into L_east, 0.7 m into L_west
    m.pillar("P_mostly_east", rect(4.7, 1.5, 5.3, 2.8))    # 1.0 m into L_east, 0.3 m into L_west
    bm = _bm([m.write(tmp_path / "two.geojson"), TABLE1])
    by_sa = {ba.source_sas[0]: ba.polygon.bounds for ba in bm.bas_of("SB_6")}
    assert by_sa["P_mostly_west"][0] == pytest.approx(10.3)   # east side: L_west's traffic comes from there
    assert by_sa["P_mostly_east"][2] == pytest.approx(4.7)    # west side: L_east's


def test_lane_of_ranks_by_overlap_then_id():
    from shapely.geometry import LineString, Point
    a = spatial.SA("A", frozenset({KG + "Lane"}), rect(0, 0, 10, 2))
    b = spatial.SA("B", frozenset({KG + "Lane"}), rect(0, 2, 10, 4))
    assert spatial.lane_of(rect(1, 1.5, 2, 2.5), [b, a]).id == "A"        # equal overlap: smallest id
    assert spatial.lane_of(rect(1, 1.5, 2, 3.5), [a, b]).id == "B"        # more of it in B
    assert spatial.lane_of(LineString([(1, 1), (1, 3.5)]), [a, b]).id == "B"   # lines: by length
    assert spatial.lane_of(Point(5, 1), [a, b]).id == "A"
    assert spatial.lane_of(rect(20, 20, 21, 21), [a, b]) is None


# --- no lane, or a lane without a direction: no BA, a warning at run time and at validate time ---------------

def test_lane_without_direction_and_destination_gives_no_area_and_a_warning(tmp_path):
    bm = _bm([_one_lane(tmp_path, None), TABLE1])
    with pytest.warns(BehaviorMapWarning) as caught:
        assert bm.bas_of("SB_6") == []
    assert {str(w.message) for w in caught} == {
        f"SB SB_{n}: 'against_lane_direction' on {sa} cannot be resolved: lane L, the lane it overlaps most, "
        f"has no direction and there is no destination to drive it toward; no BA for {sa}"
        for n, sa in ((6, "P"), (7, "FA"))}
    assert bm.bas_of("SB_10")                           # the pillar's no-enter area is there all the same


@pytest.mark.parametrize("goal_x, front", [(18.0, "west"), (1.0, "east")])
def test_two_way_lane_puts_the_front_where_the_robot_comes_from_on_its_way(tmp_path, goal_x, front):
    """A lane without a direction: "in front of" the pillar is the side a robot driving the lane toward its
    destination comes from (toward_destination's vector for that lane)."""
    m = MapBuilder().lane("L", rect(0, 0, 20, 2.5)).pillar("P", PILLAR).goal("G", rect(goal_x, 0.5, goal_x + 1, 2.0))
    bm = _bm([m.write(tmp_path / "two_way.geojson"), _sb_file(tmp_path, '"against_lane_direction"')])
    bm.set_destination("G")
    (area,) = [ba.polygon.bounds for ba in bm.bas_of("SB_front")]
    if front == "west":
        assert area[2] == pytest.approx(9.7)
    else:
        assert area[0] == pytest.approx(10.3)


def test_sa_on_no_lane_gives_no_area_and_a_warning(tmp_path):
    m = MapBuilder().lane("L", rect(0, 0, 20, 2.5), direction=(1, 0)).pillar("P_off", rect(5, 5, 5.6, 5.6))
    bm = _bm([m.write(tmp_path / "off.geojson"), _sb_file(tmp_path, '"against_lane_direction"', ":SA_pillar")])
    with pytest.warns(BehaviorMapWarning, match="P_off cannot be resolved: it lies on no lane"):
        assert bm.bas_of("SB_front") == []


def test_validate_warns_where_the_direction_cannot_be_resolved(tmp_path):
    m = MapBuilder().lane("L", rect(0, 0, 20, 2.5), direction=(1, 0)).pillar("P_off", rect(5, 5, 5.6, 5.6))
    report = validate([m.write(tmp_path / "off.geojson"), _sb_file(tmp_path, '"against_lane_direction"', ":SA_pillar")])
    assert report.conforms                                # runnable: only those areas are missing
    texts = [p.message for p in report.warnings]
    assert any("SB_front" in p.node and "P_off cannot be resolved: it lies on no lane" in p.message
               and "no behavior area" in p.message for p in report.warnings), texts
    # a two-way lane is not a problem: the front follows the way to the destination at run time
    assert not [p for p in validate([_one_lane(tmp_path, None), TABLE1]).warnings if "overlaps most" in p.message]


def test_validate_accepts_the_tokens_on_a_map_with_lane_directions(tmp_path):
    for token in ('"against_lane_direction"', '"along_lane_direction"'):
        report = validate([_one_lane(tmp_path, (-1, 0)), _sb_file(tmp_path, token)])
        assert report.conforms and not report.warnings, report.to_text()
    report = validate([LAB, TABLE1])
    assert report.conforms and not [p for p in report.warnings if "lane" in p.message], report.to_text()


# --- spelling -----------------------------------------------------------------------------------------------

def test_validate_rejects_a_misspelt_token_with_a_did_you_mean(tmp_path):
    report = validate([_one_lane(tmp_path, (1, 0)), _sb_file(tmp_path, '"against_lane_directon"')])
    assert not report.conforms
    (err,) = report.errors
    assert err.node == "AE_front"
    assert '"against_lane_directon" is not a direction' in err.message
    assert "did you mean 'against_lane_direction'?" in err.message
    assert "against_lane_direction" in err.fix and "along_lane_direction" in err.fix


def test_validate_names_the_parameter_a_token_belongs_to(tmp_path):
    report = validate([_one_lane(tmp_path, (1, 0)), _sb_file(tmp_path, '"toward_destination"')])
    (err,) = report.errors
    assert "accepted for kg:DirectionArray, not for kg:Direction" in err.message


def test_a_lane_direction_must_be_numbers(tmp_path):
    p = tmp_path / "lane.ttl"
    p.write_text("""
@prefix :    <https://w3id.org/kgcop/app/> .
@prefix kg:  <https://w3id.org/kgcop#> .
@prefix geo: <http://www.opengis.net/ont/geosparql#> .
:L a kg:Lane ; kg:direction "against_lane_direction" ;
    geo:hasGeometry [ geo:asWKT "POLYGON ((0 0, 20 0, 20 2.5, 0 2.5, 0 0))"^^geo:wktLiteral ] .
""")
    report = validate([p])   # the tokens are for an AreaInDirection, not for the lane's own direction
    (err,) = report.errors
    assert err.node == "L" and '"against_lane_direction" is not a direction' in err.message, report.to_text()
    assert "one of" not in err.fix


def test_compiling_a_misspelt_token_names_the_nearest_one(tmp_path):
    with pytest.raises(InvalidInput, match="did you mean 'along_lane_direction'"):
        compile_knowledge(load_application([_one_lane(tmp_path, (1, 0)),
                                            _sb_file(tmp_path, '"alongside_lane_direction"')]))


# --- the synthetic warehouse (benchmarks): lanes alternate direction row by row --------------------------------

def test_warehouse_pillar_areas_follow_each_lanes_direction(tmp_path):
    import json

    from kgcop.tools.synthetic import WAREHOUSE_BEHAVIORS_TTL, make_warehouse
    m = tmp_path / "w.geojson"
    m.write_text(json.dumps(make_warehouse(100, seed=1)))
    sb = tmp_path / "w.ttl"
    sb.write_text(WAREHOUSE_BEHAVIORS_TTL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", BehaviorMapWarning)
        bm = _bm([m, sb])
        bas = bm.bas_of("WB04")
    lanes = {s.id: s for s in bm.store if KG + "Lane" in s.classes}
    assert {tuple(s.annotations["direction"]) for s in lanes.values()} == {(1.0, 0.0), (-1.0, 0.0)}
    seen = set()
    for ba in bas:
        pillar = bm.store.get(ba.source_sas[0])
        lane = spatial.lane_of(pillar.geometry, lanes.values())
        east = ba.polygon.centroid.x > pillar.geometry.centroid.x
        assert east == (lane.annotations["direction"][0] < 0), pillar.id
        seen.add(east)
    assert seen == {True, False}
