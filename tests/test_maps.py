"""GeoJSON maps read as map layers (issue 16 part 1, issue 14 "Maps a user can write").

* The fast reading (kgcop.knowledge.maps -> compile_knowledge(graph, maps=layers)) gives the same Knowledge
  as the RDF reading (load_application -> JSON-LD -> SPARQL) on every bundled map.
* Regeneration in array operations gives the same BAs (ids, order, coordinates) as one SA at a time.
* Bounds counted in features and positions: a 100,000-SA map is accepted, maps beyond the bounds are refused.
* Coordinates: a geographic crs needs an origin and is projected with pyproj; metric crs as they are.
* Own classes from GeoJSON, ambiguity, the JSON Schema, and the validate-time answers of issue 14.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
import shapely

from kgcop import resources
from kgcop.assembly import build_behavior_map, compile_sources
from kgcop.cli import main
from kgcop.errors import InvalidInput, UnreadableInput, UnsafeInput
from kgcop.knowledge import maps
from kgcop.knowledge.compiler import compile_knowledge
from kgcop.knowledge.graph import load_application, load_sources
from kgcop.knowledge.validate import validate
from kgcop.runtime import behavior_map as bm_module
from kgcop.runtime.compiled import KG, ClassLeaf, FilterNode, SALeaf
from kgcop.tools.synthetic import WAREHOUSE_BEHAVIORS_TTL, first_goal_and_start, make_warehouse

DATA = resources.data_dir()
BUNDLED = [
    [DATA / "maps" / "paper_lab.geojson", DATA / "behaviors" / "paper_table1.ttl"],
    [DATA / "maps" / "paper_lab.geojson", DATA / "behaviors" / "paper_table1.jsonld"],
    [DATA / "maps" / "figure2_A.geojson", DATA / "behaviors" / "figure2.ttl"],
    [DATA / "maps" / "figure2_B.geojson", DATA / "behaviors" / "figure2.ttl"],
]
OWN_CLASSES = """@prefix kg: <https://w3id.org/kgcop#> .
@prefix : <https://w3id.org/kgcop/app/> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
:Obstacle rdfs:subClassOf kg:Pillar .
:SA_obstacle a kg:SemanticAnnotation ; kg:SA_type :Obstacle ; kg:displaceable false .
:SB_keep_off kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ;
        kg:execute_transformation_on :SA_obstacle ; kg:transformation_parameter_value ( 0.2 ) ] .
"""


def _rect(x0: float, y0: float, x1: float, y1: float) -> dict:
    return {"type": "Polygon", "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]}


def _feature(fid: str, sa_type: str, geometry: dict, **props) -> dict:
    return {"type": "Feature", "properties": {"id": fid, "SA_type": sa_type, **props}, "geometry": geometry}


def _write_map(path: Path, features: list[dict], **members) -> Path:
    path.write_text(json.dumps({"type": "FeatureCollection", **members, "features": features}), encoding="utf-8")
    return path


def _tree(node) -> tuple:
    if isinstance(node, FilterNode):
        return ("F", node.fsq, node.node, _tree(node.first), _tree(node.second))
    if isinstance(node, ClassLeaf):
        return ("C", node.cls, node.node)
    assert isinstance(node, SALeaf)
    return ("S", node.sa_id, node.node)


def assert_same_knowledge(a, b) -> None:
    assert [s.id for s in a.sas] == [s.id for s in b.sas]
    for x, y in zip(a.sas, b.sas):
        assert x.classes == y.classes, x.id
        assert shapely.equals_exact(x.geometry, y.geometry, 0.0), x.id
        assert x.geometry.geom_type == y.geometry.geom_type
        assert x.displaceable == y.displaceable and x.annotations == y.annotations, x.id
    assert a.vocabulary == b.vocabulary
    assert set(a.plans) == set(b.plans)
    for k, p in a.plans.items():
        q = b.plans[k]
        for f in ("eb_type", "eb_parameter_type", "eb_parameter_value", "intention", "tsq", "tsq_parameters",
                  "continuous", "first_sa_entity", "has_tokens"):
            assert getattr(p, f) == getattr(q, f), (k, f)
        assert _tree(p.tree) == _tree(q.tree), k
    assert a.control == b.control and a.priority == b.priority


# ------------------------------------------------------------------------------------------------------
# The fast reading is the RDF reading
# ------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("files", BUNDLED, ids=lambda fs: "+".join(Path(f).name for f in fs))
def test_knowledge_from_layers_equals_knowledge_from_rdf(files):
    rdf = compile_knowledge(load_application(files), files=files)
    graph, layers = load_sources(files)
    assert len(layers) == 1 and not any(str(s).endswith(Path(files[0]).name) for s in graph.subjects())
    fast = compile_knowledge(graph, maps=layers, files=files)
    assert_same_knowledge(rdf, fast)
    assert fast.stats["sparql_queries"] < rdf.stats["sparql_queries"]


@pytest.mark.parametrize("files", BUNDLED[:1] + BUNDLED[2:], ids=["paper_lab", "figure2_A", "figure2_B"])
def test_behavior_areas_equal_between_the_readings(files):
    goal = "G1"
    rdf = bm_module.BehaviorMap(compile_knowledge(load_application(files)))
    fast = build_behavior_map(files)
    for bm in (rdf, fast):
        if goal in bm.store:
            bm.set_destination(goal)
        bm.set_robot_pose(2.5, 11.25, 0.0)
    a, b = rdf.bas, fast.bas
    assert [x.id for x in a] == [y.id for y in b]
    assert [x.to_dict() for x in a] == [y.to_dict() for y in b]


def test_a_geojson_map_with_json_ld_in_its_properties_is_read_through_json_ld(tmp_path):
    p = _write_map(tmp_path / "m.geojson", [_feature("W1", "Wall", _rect(0, 0, 1, 1),
                                                     label={"@value": "north wall", "@language": "en"})])
    graph, layers = load_sources([p])
    assert layers == () and any(str(s).endswith("/W1") for s in graph.subjects())
    with pytest.raises(maps.NotAMapLayer):
        maps.read_geojson(str(p))
    (sa,) = compile_knowledge(graph).sas
    assert sa.id == "W1" and sa.annotations == {"label": "north wall"}


# ------------------------------------------------------------------------------------------------------
# Regeneration in array operations
# ------------------------------------------------------------------------------------------------------

def _warehouse(tmp_path: Path, n: int) -> tuple[list[Path], dict]:
    wh = make_warehouse(n, 3)
    m, b = tmp_path / "wh.geojson", tmp_path / "wh.ttl"
    m.write_text(json.dumps(wh))
    b.write_text(WAREHOUSE_BEHAVIORS_TTL)
    return [m, b], wh


def test_regeneration_in_array_operations_gives_the_same_bas(tmp_path, monkeypatch):
    files, wh = _warehouse(tmp_path, 1500)
    goal, (x, y, th) = first_goal_and_start(wh)
    knowledge = compile_sources(files)

    def bas() -> list:
        bm = bm_module.BehaviorMap(knowledge)
        bm.set_destination(goal)
        bm.set_robot_pose(x, y, th)
        return bm.generate()

    batch = bas()
    monkeypatch.setattr(bm_module, "_BATCH", 10 ** 9)   # every SB one SA at a time
    single = bas()
    assert len(batch) == len(single) > 1500
    assert [a.id for a in batch] == [b.id for b in single]
    for a, b in zip(batch, single):
        assert a.to_dict() == b.to_dict(), a.id       # coordinates exactly equal
        assert shapely.equals_exact(a.polygon, b.polygon, 0.0)


def test_lane_relative_directions_in_array_operations(tmp_path, monkeypatch):
    """An SB with "against_lane_direction" on many pillars: resolved per pillar (pillars on two lanes go by the
    larger overlap, pillars on no lane get no BA and one warning each), grouped by direction and evaluated in
    array operations: the same BAs and the same warnings as one SA at a time."""
    import warnings
    feats = [_feature("L_east", "Lane", _rect(0, 0, 40, 3), direction=[1, 0]),
             _feature("L_west", "Lane", _rect(0, 3, 40, 6), direction=[-1, 0])]
    for i in range(10):
        feats.append(_feature(f"P_e{i}", "Pillar", _rect(2 + 3 * i, 1, 2.5 + 3 * i, 1.5)))
        feats.append(_feature(f"P_w{i}", "Pillar", _rect(2 + 3 * i, 4, 2.5 + 3 * i, 4.5)))
    for i in range(3):   # across both lanes, more on the west one; and off every lane
        feats.append(_feature(f"P_x{i}", "Pillar", _rect(5 + 9 * i, 2.8, 5.5 + 9 * i, 3.5)))
        feats.append(_feature(f"P_off{i}", "Pillar", _rect(5 + 9 * i, 8, 5.5 + 9 * i, 8.5)))
    m = _write_map(tmp_path / "m.geojson", feats)
    b = tmp_path / "b.ttl"
    b.write_text("""@prefix kg: <https://w3id.org/kgcop#> .
@prefix : <https://w3id.org/kgcop/app/> .
:SA_pillar a kg:SemanticAnnotation ; kg:SA_type kg:Pillar ; kg:displaceable false .
:SB_front kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_AreaInDirection ;
        kg:execute_transformation_on :SA_pillar ; kg:transformation_parameter_value ( "against_lane_direction" 1.0 0.6 ) ] .
""")
    knowledge = compile_sources([m, b])

    def run():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            bas = bm_module.BehaviorMap(knowledge).generate()
        return bas, sorted(str(w.message) for w in caught)

    calls: list = []
    grouped = bm_module.BehaviorMap._evaluate_token_batch
    monkeypatch.setattr(bm_module.BehaviorMap, "_evaluate_token_batch",
                        lambda self, plan, sas: calls.append(grouped(self, plan, sas)) or calls[-1])
    batch, batch_warnings = run()
    assert len(calls) == 1 and calls[0][0] is not None      # the array path ran, no fallback
    monkeypatch.setattr(bm_module, "_BATCH", 10 ** 9)   # one SA at a time
    single, single_warnings = run()
    assert [a.id for a in batch] == [b.id for b in single] and len(batch) == 23
    for a, b in zip(batch, single):
        assert a.to_dict() == b.to_dict(), a.id
    assert batch_warnings == single_warnings and len(batch_warnings) == 3
    assert all("P_off" in w for w in batch_warnings)
    east = next(a for a in batch if a.id == "SB_front/P_e0/0").polygon.bounds
    west = next(a for a in batch if a.id == "SB_front/P_w0/0").polygon.bounds
    assert east[2] <= 2.0 + 1e-9 and west[0] >= 2.5 - 1e-9    # in front of the pillar, against each lane
    across = next(a for a in batch if a.id == "SB_front/P_x0/0").polygon.bounds
    assert across[0] >= 5.5 - 1e-9                             # on both lanes: the western one has more


def test_batch_bas_read_their_ring_when_asked():
    from kgcop.runtime.behavior_area import BehaviorArea
    poly = shapely.Polygon([(0, 0), (2, 0), (2, 1), (0, 1)])
    (ba,) = BehaviorArea.many_checked({"EB_type": "stop", "EB_parameter_type": (), "EB_parameter_value": (),
                                       "intention_type": "CompleteTask", "remove_at_every_loop": False,
                                       "semantic_behavior": "SB"}, ["SB/G/0"], [poly], [("G",)])
    assert "_cx" in ba.__dict__ and ba.__dict__["_cx"] is None
    assert ba.coordinates_x == (0.0, 2.0, 2.0, 0.0) and ba.coordinates_y == (0.0, 0.0, 1.0, 1.0)
    assert ba.polygon is poly and ba.source_sas == ("G",)
    with pytest.raises(ValueError):
        BehaviorArea.many_checked({"EB_type": "", "EB_parameter_type": (), "EB_parameter_value": (),
                                   "intention_type": "x", "remove_at_every_loop": False}, [], [], [])


# ------------------------------------------------------------------------------------------------------
# Bounds counted in what a map needs
# ------------------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_a_100000_sa_map_is_accepted(tmp_path):
    files, wh = _warehouse(tmp_path, 100_000)
    assert len(wh["features"]) == 100_000
    graph, (layer,) = load_sources(files)
    assert len(layer) == 100_000 and not layer.geometry_problems
    knowledge = compile_knowledge(graph, maps=[layer])
    assert len(knowledge.sas) == 100_000
    with pytest.raises(UnreadableInput, match="more than 100000 statements"):   # the RDF reading cannot
        load_application(files)


def test_a_feature_with_too_many_positions_is_refused(tmp_path):
    n = maps.MAX_FEATURE_VERTICES + 1
    ring = [[math.cos(2 * math.pi * k / (n - 1)), math.sin(2 * math.pi * k / (n - 1))] for k in range(n - 1)]
    ring.append(ring[0])
    p = _write_map(tmp_path / "m.geojson", [_feature("P1", "Pillar", {"type": "Polygon", "coordinates": [ring]})])
    with pytest.raises(UnreadableInput, match=f"feature #0 \\(P1\\) has {n} positions, more than the "
                                              f"{maps.MAX_FEATURE_VERTICES}") as info:
        load_sources([p])
    assert info.value.problem.file == str(p) and "simplify" in info.value.problem.fix


def test_a_map_beyond_the_feature_and_position_bounds_is_refused(tmp_path, monkeypatch):
    feats = [_feature(f"W{i}", "Wall", _rect(i, 0, i + 0.5, 1)) for i in range(30)]
    p = _write_map(tmp_path / "m.geojson", feats)
    monkeypatch.setattr(maps, "MAX_MAP_FEATURES", 29)
    with pytest.raises(UnreadableInput, match="the map holds 30 features, more than the 29 kgcop reads"):
        load_sources([p])
    monkeypatch.setattr(maps, "MAX_MAP_FEATURES", 1000)
    monkeypatch.setattr(maps, "MAX_MAP_VERTICES", 149)   # 30 rings of 5 positions
    with pytest.raises(UnreadableInput, match="more than 149 positions"):
        load_sources([p])


# ------------------------------------------------------------------------------------------------------
# Coordinates
# ------------------------------------------------------------------------------------------------------

ORIGIN = (49.0069, 8.4037)
CRS84 = {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}


def _degrees_map(tmp_path: Path, **members) -> tuple[Path, list[list[float]]]:
    ring = [[8.4037, 49.0069], [8.4040, 49.0069], [8.4040, 49.0071], [8.4037, 49.0071], [8.4037, 49.0069]]
    p = _write_map(tmp_path / "deg.geojson", [_feature("L1", "Lane", {"type": "Polygon", "coordinates": [ring]},
                                                       direction=[1, 0])], **members)
    return p, ring


def test_a_geographic_map_is_refused_without_an_origin(tmp_path):
    p, _ = _degrees_map(tmp_path, crs=CRS84)
    with pytest.raises(UnreadableInput, match="longitude and latitude in degrees") as info:
        load_sources([p])
    assert info.value.problem.node == "crs" and "--origin LAT,LON" in info.value.problem.fix
    assert main(["validate", str(p)]) == 2


@pytest.mark.parametrize("how", ["option", "member"])
def test_a_geographic_map_is_projected_around_its_origin(tmp_path, how):
    from pyproj import Transformer
    members = {"crs": CRS84} if how == "option" else {"crs": CRS84, "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1]}}
    p, ring = _degrees_map(tmp_path, **members)
    graph, (layer,) = load_sources([p], origin=ORIGIN if how == "option" else None)
    assert layer.frame.origin == ORIGIN and layer.frame.kind == "local"
    expect = Transformer.from_crs("EPSG:4326", f"+proj=aeqd +lat_0={ORIGIN[0]} +lon_0={ORIGIN[1]} +datum=WGS84 +units=m",
                                  always_xy=True)
    xy = shapely.get_coordinates(layer.geometries[0])
    for (lon, lat), (x, y) in zip(ring, xy):
        ex, ey = expect.transform(lon, lat)
        assert x == pytest.approx(ex, abs=1e-6) and y == pytest.approx(ey, abs=1e-6)
    assert xy[0] == pytest.approx((0.0, 0.0), abs=1e-6)      # the origin is the frame's (0, 0)
    assert xy[1][0] == pytest.approx(21.95, abs=0.01)         # 0.0003 deg of longitude at 49 N: 21.95 m
    (sa,) = compile_knowledge(graph, maps=[layer]).sas
    assert sa.geometry.area == pytest.approx(21.95 * 22.24, rel=2e-3)


def test_origin_option_overrides_the_members_origin(tmp_path):
    p, _ = _degrees_map(tmp_path, crs=CRS84, origin={"lat": 49.0, "lon": 8.4})
    (layer,) = load_sources([p], origin=ORIGIN).layers
    assert layer.frame.origin == ORIGIN


def test_web_mercator_is_not_taken_as_metres(tmp_path):
    from pyproj import Transformer
    to_3857 = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)
    _, ring = _degrees_map(tmp_path)
    merc = [list(to_3857.transform(lon, lat)) for lon, lat in ring]
    p = _write_map(tmp_path / "m.geojson", [_feature("L1", "Lane", {"type": "Polygon", "coordinates": [merc]})],
                   crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}})
    with pytest.raises(UnreadableInput, match="scale at the map is 1.52"):
        load_sources([p])
    (layer,) = load_sources([p], origin=ORIGIN).layers
    bounds = layer.geometries[0].bounds
    assert bounds[0] == pytest.approx(0.0, abs=1e-3) and bounds[2] == pytest.approx(21.95, abs=0.01)


def test_a_projected_metric_crs_is_taken_as_it_is(tmp_path):
    ring = [[456391.0, 5428394.0], [456415.0, 5428394.0], [456415.0, 5428400.0], [456391.0, 5428400.0],
            [456391.0, 5428394.0]]
    p = _write_map(tmp_path / "utm.geojson", [_feature("L1", "Lane", {"type": "Polygon", "coordinates": [ring]})],
                   crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::25832"}})
    (layer,) = load_sources([p]).layers
    assert layer.frame.kind == "crs" and "UTM zone 32N" in layer.frame.crs
    assert shapely.get_coordinates(layer.geometries[0]).tolist() == ring


def test_crs_errors(tmp_path):
    feats = [_feature("L1", "Lane", _rect(0, 0, 1, 1))]
    link = _write_map(tmp_path / "a.geojson", feats, crs={"type": "link", "properties": {"href": "http://x/crs"}})
    with pytest.raises(UnsafeInput, match="never fetches"):
        load_sources([link])
    unknown = _write_map(tmp_path / "b.geojson", feats, crs="EPSG:99999999")
    with pytest.raises(UnreadableInput, match="not a coordinate reference system kgcop knows"):
        load_sources([unknown])
    feet = _write_map(tmp_path / "c.geojson", feats, crs="EPSG:2263")
    with pytest.raises(UnreadableInput, match="US survey foot"):
        load_sources([feet])
    local = _write_map(tmp_path / "d.geojson", [_feature("L2", "Lane", _rect(0, 0, 1, 1))])
    utm = _write_map(tmp_path / "e.geojson", [_feature("L3", "Lane", _rect(456391, 5428394, 456392, 5428395))],
                     crs="EPSG:25832")
    with pytest.raises(UnreadableInput, match="kgcop reads all maps in one frame"):
        load_sources([local, utm])
    bad_origin = _write_map(tmp_path / "f.geojson", feats, crs=CRS84, origin={"lat": 95, "lon": 0})
    with pytest.raises(UnreadableInput, match="latitude 95 is not a number of degrees"):
        load_sources([bad_origin])
    extra = _write_map(tmp_path / "g.geojson", feats, crs=CRS84, origin={"lat": 49, "lon": 8, "alt": 3})
    with pytest.raises(UnreadableInput, match="exactly the members lat and lon \\(found 'alt'\\)"):
        load_sources([extra])


def test_origin_option_on_the_commands(tmp_path, capsys):
    p, _ = _degrees_map(tmp_path, crs=CRS84)
    assert main(["validate", str(p), "--origin", "49.0069,8.4037"]) == 0
    out = tmp_path / "bm.geojson"
    b = tmp_path / "b.ttl"
    b.write_text(OWN_CLASSES)
    assert main(["behavior-map", "--map", str(p), "--behaviors", str(b), "--origin", "49.0069,8.4037",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["validate", str(p), "--origin", "91,0"])
    assert "latitude must lie within" in capsys.readouterr().err


def test_outputs_name_the_local_frame_of_a_projected_geographic_map(tmp_path, capsys):
    """behavior-map and export write the frame a geographic map was projected into as their crs: a point
    of the output taken back through that CRS lands on the longitude/latitude it came from."""
    from pyproj import CRS, Transformer
    p, ring = _degrees_map(tmp_path, crs=CRS84)
    b = tmp_path / "b.ttl"
    b.write_text(DRIVE_ALL_LANES)
    out = tmp_path / "bm.geojson"
    assert main(["behavior-map", "--map", str(p), "--behaviors", str(b), "--origin", "49.0069,8.4037",
                 "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["frame"].startswith("kgcop local frame: metres east/north of 49.0069, 8.4037")
    crs = CRS.from_user_input(doc["crs"]["properties"]["name"])
    assert crs.is_projected and "Azimuthal Equidistant" in crs.coordinate_operation.method_name
    (ba,) = doc["features"]                                  # the drive area: the lane itself
    back = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon_lat = sorted(back.transform(x, y) for x, y in ba["geometry"]["coordinates"][0][:-1])
    for got, want in zip(lon_lat, sorted(map(tuple, ring[:-1])), strict=True):
        assert got == pytest.approx(want, abs=1e-9)
    # --crs that contradicts the frame is an error of the option; a plain map has no crs member
    assert main(["behavior-map", "--map", str(p), "--behaviors", str(b), "--origin", "49.0069,8.4037",
                 "--crs", "EPSG:25832", "--out", str(out)]) == 1
    assert "--crs EPSG:25832" in capsys.readouterr().err
    plain = _write_map(tmp_path / "plain.geojson", [_feature("L1", "Lane", _rect(0, 0, 10, 2.5), direction=[1, 0])])
    assert main(["behavior-map", "--map", str(plain), "--behaviors", str(b), "--out", str(out)]) == 0
    assert "crs" not in json.loads(out.read_text())
    # the exports read the same maps (--origin) and name the same frame
    zones = tmp_path / "zones.json"
    assert main(["export", "vda5050", "--map", str(p), "--behaviors", str(b), "--origin", "49.0069,8.4037",
                 "--out", str(zones), "--report", str(tmp_path / "report.json")]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert CRS.from_user_input(report["crs"]).equals(crs) and report["frame"] == doc["frame"]


def test_a_geographic_map_read_through_json_ld_is_refused(tmp_path):
    """Properties that use JSON-LD send a file through the RDF reading, which cannot project: degrees refused
    there even with an origin, instead of being taken as metres."""
    ring = [[8.4037, 49.0069], [8.4040, 49.0069], [8.4040, 49.0071], [8.4037, 49.0071], [8.4037, 49.0069]]
    feats = [_feature("L1", "Lane", {"type": "Polygon", "coordinates": [ring]},
                      **{"https://example.org/tag": "x"})]
    m = _write_map(tmp_path / "m.geojson", feats, crs=CRS84, origin={"lat": 49.0069, "lon": 8.4037})
    with pytest.raises(UnreadableInput, match="read through JSON-LD .* cannot project them") as info:
        load_sources([m])
    assert info.value.problem.node == "crs" and "docs/map-format.md" in info.value.problem.fix
    metric = _write_map(tmp_path / "n.geojson", [_feature("L1", "Lane", _rect(0, 0, 4, 2),
                                                          **{"https://example.org/tag": "x"})])
    graph, layers = load_sources([metric])            # the same file in metres: read through JSON-LD, as before
    assert layers == () and compile_knowledge(graph).sas[0].id == "L1"


def test_a_map_whose_crs_is_written_as_wkt(tmp_path):
    """kgcop import lanelet2 (and GDAL, for CRSs without a code) write the crs as WKT: a map layer reads it."""
    from pyproj import CRS
    wkt = CRS.from_user_input("+proj=ortho +lat_0=49.0069 +lon_0=8.4037 +datum=WGS84 +units=m +type=crs").to_wkt()
    m = _write_map(tmp_path / "m.geojson", [_feature("L1", "Lane", _rect(0, 0, 10, 2.5))],
                   crs={"type": "name", "properties": {"name": wkt}})
    _, (layer,) = load_sources([m])
    assert layer.frame.kind == "crs" and layer.frame.declared == wkt
    assert shapely.get_coordinates(layer.geometries[0]).max() == 10.0      # metres, taken as they are
    assert validate([m]).conforms
    bad = _write_map(tmp_path / "bad.geojson", [_feature("L1", "Lane", _rect(0, 0, 10, 2.5))],
                     crs={"type": "name", "properties": {"name": wkt.replace("[", "[\x01", 1)}})
    with pytest.raises(UnreadableInput, match="is not a CRS name"):
        load_sources([bad])


# ------------------------------------------------------------------------------------------------------
# Own classes, ambiguity
# ------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("written", ["Obstacle", "app:Obstacle", "https://w3id.org/kgcop/app/Obstacle"])
def test_own_class_from_geojson(tmp_path, written):
    m = _write_map(tmp_path / "m.geojson", [_feature("O1", written, _rect(0, 0, 1, 1))])
    b = tmp_path / "b.ttl"
    b.write_text(OWN_CLASSES)
    assert validate([m, b]).conforms
    bm = build_behavior_map([m, b])
    (sa,) = bm.store
    assert KG + "Pillar" in sa.classes and "https://w3id.org/kgcop/app/Obstacle" in sa.classes
    assert not sa.displaceable    # the default of kg:Pillar
    assert [ba.id for ba in bm.bas] == ["SB_keep_off/O1/0"]


def test_ambiguous_class_names_the_candidates(tmp_path, capsys):
    m = _write_map(tmp_path / "m.geojson", [_feature("O1", "Obstacle", _rect(0, 0, 1, 1))])
    b = tmp_path / "b.ttl"
    b.write_text(OWN_CLASSES)
    other = tmp_path / "other.ttl"
    other.write_text("@prefix kg: <https://w3id.org/kgcop#> .\n@prefix ex: <https://example.org/x#> .\n"
                     "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\nex:Obstacle rdfs:subClassOf kg:Wall .\n")
    report = validate([m, b, other])
    (p,) = report.errors
    assert p.file == str(m) and p.node == "O1" and "is ambiguous: https://example.org/x#Obstacle, " \
                                                   "https://w3id.org/kgcop/app/Obstacle" in p.message
    with pytest.raises(InvalidInput, match="ambiguous") as info:
        compile_sources([m, b, other])
    assert info.value.problem.file == str(m)


def test_unknown_class_is_an_error_with_a_suggestion(tmp_path):
    m = _write_map(tmp_path / "m.geojson", [_feature("W1", "Wal", _rect(0, 0, 1, 1))])
    (p,) = validate([m]).errors
    assert p.node == "W1" and p.message == "unknown class 'Wal'; did you mean Wall?"
    with pytest.raises(InvalidInput, match="unknown class 'Wal'"):
        compile_sources([m])


def test_displaceable_against_the_class(tmp_path):
    m = _write_map(tmp_path / "m.geojson", [_feature("H1", "Human", _rect(0, 0, 1, 1), displaceable=False)])
    (p,) = validate([m]).errors
    assert "is both displaceable and not" in p.message
    with pytest.raises(InvalidInput, match="both displaceable and not"):
        compile_sources([m])


def test_an_sb_may_name_a_layer_sa_directly(tmp_path):
    m = _write_map(tmp_path / "m.geojson", [_feature("P_B", "Pillar", _rect(0, 0, 1, 1)),
                                            _feature("H1", "Human", _rect(3, 0, 3.5, 0.5))])
    b = tmp_path / "b.ttl"
    b.write_text("""@prefix kg: <https://w3id.org/kgcop#> .
@prefix : <https://w3id.org/kgcop/app/> .
:SB_p kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ; kg:execute_transformation_on :P_B ;
        kg:transformation_parameter_value ( 0.5 ) ] .
:SB_h kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ; kg:execute_transformation_on :H1 ;
        kg:transformation_parameter_value ( 0.3 ) ] .
""")
    assert validate([m, b]).conforms
    k = compile_sources([m, b])
    assert isinstance(k.plans["SB_p"].tree, SALeaf) and not k.plans["SB_p"].continuous
    assert k.plans["SB_h"].continuous          # Algorithm 1: H1 is displaceable (its class's default)
    missing = tmp_path / "missing.ttl"
    missing.write_text(b.read_text().replace(":P_B", ":P_X"))
    assert not validate([m, missing]).conforms


# ------------------------------------------------------------------------------------------------------
# The map format's JSON Schema
# ------------------------------------------------------------------------------------------------------

def test_the_schema_is_valid_and_the_bundled_maps_conform():
    import jsonschema
    schema = maps.map_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    for name in ("paper_lab", "figure2_A", "figure2_B"):
        doc = json.loads((DATA / "maps" / f"{name}.geojson").read_text())
        assert not list(jsonschema.Draft7Validator(schema).iter_errors(doc)), name
        assert maps.schema_errors(doc) == []


def test_validate_uses_the_schema(tmp_path):
    m = _write_map(tmp_path / "m.geojson", [_feature("W1", "Wall", _rect(0, 0, 1, 1), label=5)], name=["a", "b"])
    report = validate([m])
    messages = sorted(p.message for p in report.errors)
    assert any("properties.label: 5 is not of type 'string' (the map format's JSON Schema)" in s for s in messages)
    assert any("name: ['a', 'b'] is not of type 'string' (the map format's JSON Schema)" in s for s in messages)
    label = next(p for p in report.errors if "label" in p.message)
    assert label.node == "W1" and label.file == str(m) and "docs/map-format.md" in label.fix


def test_unknown_keys_are_reported_once_per_key(tmp_path):
    feats = [_feature(f"W{i}", "Wall", _rect(i, 0, i + 0.5, 1), colour="grey") for i in range(50)]
    report = validate([_write_map(tmp_path / "m.geojson", feats)])
    (p,) = report.errors
    assert p.message == "unknown key 'colour' (not in the kgcop vocabulary) (and 49 more features)" and p.node == "W0"


MAP_FORMAT = Path(__file__).parents[1] / "docs" / "map-format.md"
#: a fenced block of docs/map-format.md with the marker before it: (marker, language, text)
_DOC_BLOCK = re.compile(r"(?:<!-- (?P<marker>[^>]*?) -->\s*)?```(?P<lang>\w+)\n(?P<text>.*?)```", re.DOTALL)


def _doc_blocks() -> list[tuple[str, str, str]]:
    text = MAP_FORMAT.read_text(encoding="utf-8")
    return [(m["marker"] or "", m["lang"], m["text"]) for m in _DOC_BLOCK.finditer(text)]


def _doc_examples(tmp_path: Path) -> dict[str, list[Path]]:
    """The examples of docs/map-format.md written into tmp_path/<example>/<file>, by example name."""
    out: dict[str, list[Path]] = {}
    for marker, _, text in _doc_blocks():
        if marker.startswith("example: "):
            name, file = marker.split()[1:]
            folder = tmp_path / name
            folder.mkdir(exist_ok=True)
            (folder / file).write_text(text, encoding="utf-8")
            out.setdefault(name, []).append(folder / file)
    return out


def test_the_map_format_document_covers_the_format():
    doc = MAP_FORMAT.read_text(encoding="utf-8")
    for word in ("SA_type", "displaceable", "direction", "label", "crs", "origin", "--origin", "map.schema.json",
                 "EPSG:3857", "MAX_MAP_FEATURES", "MAX_MAP_VERTICES", "MAX_FEATURE_VERTICES"):
        assert word in doc, word
    for key in maps.map_schema()["definitions"]["properties"]["properties"]:
        assert f"| `{key}` |" in doc, key                      # every property of the schema has its row
    for key in maps.map_schema()["properties"]:
        assert f"| `{key}` |" in doc, key                      # and every member of the FeatureCollection
    blocks = _doc_blocks()
    for marker, lang, text in blocks:                          # every file-like block is a tested example
        if lang in ("json", "turtle"):
            assert marker.startswith("example: ") or marker == "fragment", text[:80]
        if marker == "fragment" and lang == "json":
            json.loads("{" + text + "}")
    examples = {m.split()[1] for m, _, _ in blocks if m.startswith("example: ")}
    assert {"two-lanes", "own-class", "geographic", "utm", "rdf"} <= examples
    commands = [m.split()[1] for m, _, _ in blocks if m.startswith("command: ")]
    assert commands and set(commands) <= examples


def test_the_examples_of_the_map_format_load(tmp_path, monkeypatch):
    examples = _doc_examples(tmp_path)
    for name, files in examples.items():
        report = validate(files)
        assert report.conforms and not report.errors, (name, [p.message for p in report.errors])
        assert compile_sources(files).sas, name

    two_lanes = compile_sources(examples["two-lanes"])
    by_id = {s.id: s for s in two_lanes.sas}
    assert set(by_id) == {"W_south", "L1", "P1", "G1"}
    assert KG + "Wall" in by_id["W_south"].classes and not by_id["W_south"].displaceable
    assert by_id["L1"].annotations == {"direction": (1.0, 0.0), "label": "main aisle, eastbound"}

    crate = compile_sources(examples["own-class"]).sas[0]          # own class, by inference a pillar
    assert crate.id == "crate_1" and KG + "Pillar" in crate.classes and not crate.displaceable
    assert any(c.endswith("/Obstacle") for c in crate.classes)
    (lane, goal) = sorted(compile_sources(examples["geographic"]).sas, key=lambda s: s.id, reverse=True)
    assert lane.id == "L1" and lane.geometry.bounds == pytest.approx((0, 0, 19.75, 2.56), abs=0.01)
    assert lane.geometry.buffer(0.001).contains(goal.geometry)      # parallels are curves: to 0.04 mm
    (utm_lane,) = compile_sources(examples["utm"]).sas
    assert utm_lane.geometry.bounds == pytest.approx((456391.25, 5428394.11, 456411.0, 5428396.67))
    rdf = {s.id: s for s in compile_sources(examples["rdf"]).sas}   # the Turtle map: the same SAs
    assert set(rdf) == {"W_south", "L1", "G1"}
    for sid, sa in rdf.items():
        assert sa.classes == by_id[sid].classes and sa.annotations == by_id[sid].annotations, sid
        assert shapely.equals_exact(sa.geometry, by_id[sid].geometry, 0.0), sid

    # what the page says about the geographic example without its origin, and with --origin instead
    (lonlat,) = examples["geographic"]
    doc = json.loads(lonlat.read_text())
    del doc["origin"]
    bare = lonlat.with_name("bare.geojson")
    bare.write_text(json.dumps(doc))
    assert main(["validate", str(bare)]) == 2
    assert main(["validate", "--origin", "49.0069,8.4037", str(bare)]) == 0

    # the page's commands, run in the example's folder with the bundled data
    text = MAP_FORMAT.read_text(encoding="utf-8")
    monkeypatch.chdir(tmp_path / "two-lanes")
    (tmp_path / "two-lanes" / "data").symlink_to(DATA, target_is_directory=True)
    for marker, _, block in _doc_blocks():
        if marker.startswith("command: "):
            for line in block.replace("\\\n", " ").splitlines():
                argv = line.split()
                assert argv[0] == "kgcop"
                assert main(argv[1:]) == 0, line
    features = json.loads((tmp_path / "two-lanes" / "bm.geojson").read_text())["features"]
    assert f"a behavior map of {len(features)} behavior areas" in " ".join(text.split())
    assert {f["properties"]["EB_type"] for f in features} == {"stop", "drive", "avoid", "no_enter"}


# ------------------------------------------------------------------------------------------------------
# Validate-time answers (issue 14)
# ------------------------------------------------------------------------------------------------------

DRIVE_ALL_LANES = """@prefix kg: <https://w3id.org/kgcop#> .
@prefix : <https://w3id.org/kgcop/app/> .
:SA_lane a kg:SemanticAnnotation ; kg:SA_type kg:Lane ; kg:displaceable false .
:SB_drive kg:execute_EB kg:EB_drive ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "0.5 m/s" "30 deg/s" "toward_destination" ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:execute_transformation_on :SA_lane ] .
"""


def _lanes(tmp_path: Path) -> Path:
    return _write_map(tmp_path / "lanes.geojson", [
        _feature("L1", "Lane", _rect(0, 0, 10, 2.5), direction=[1, 0]),
        _feature("L2", "Lane", _rect(0, 3, 10, 5.5)),
        _feature("G1", "Goal", _rect(4, 0, 5.5, 2.5))])


def test_a_lane_without_direction_under_toward_destination_is_a_warning(tmp_path):
    b = tmp_path / "b.ttl"
    b.write_text(DRIVE_ALL_LANES)
    m = _lanes(tmp_path)
    report = validate([m, b])
    assert report.conforms
    (w,) = report.warnings
    assert w.node == "SB_drive" and w.file == str(b) and w.severity == "warning"
    assert "resolves 'toward_destination' on 1 SA(s) without a direction (L2)" in w.message
    assert "while no goal is the destination" in w.message and '"direction": [1, 0]' in w.fix
    bm = build_behavior_map([m, b])                            # what the warning says, at run time
    assert [ba.id for ba in bm.bas] == ["SB_drive/L1/0"]
    bm.set_destination("G1")
    assert [ba.id for ba in bm.bas] == ["SB_drive/L1/0", "SB_drive/L2/0"]


def test_no_warning_when_the_sb_filters_on_the_destination(tmp_path):
    b = tmp_path / "b.ttl"
    b.write_text(DRIVE_ALL_LANES.replace(
        "kg:execute_transformation_on :SA_lane ]", "kg:execute_transformation_on :lane_to_goal ]")
        + ":SA_dest kg:SA_type kg:Destination .\n"
          ":lane_to_goal kg:filter_SQ kg:Contains ; kg:first_argument :SA_lane ; kg:second_argument :SA_dest .\n")
    report = validate([_lanes(tmp_path), b])
    assert report.conforms and not report.warnings


def test_a_goal_drawn_as_a_point(tmp_path):
    m = _write_map(tmp_path / "m.geojson", [_feature("G1", "Goal", {"type": "Point", "coordinates": [1, 1]})])
    (w,) = validate([m]).warnings
    assert w.node == "G1" and "goal G1 is drawn as a Point, which has no area" in w.message
    stop = tmp_path / "stop.ttl"
    stop.write_text("""@prefix kg: <https://w3id.org/kgcop#> .
@prefix : <https://w3id.org/kgcop/app/> .
:SA_dest a kg:SemanticAnnotation ; kg:SA_type kg:Destination ; kg:displaceable false .
:SB_stop kg:execute_EB kg:EB_stop ; kg:intention_type kg:CompleteTask ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:execute_transformation_on :SA_dest ] .
""")
    report = validate([m, stop])
    (e,) = report.errors                      # a stop SB keeping its area: an error, not also a warning
    assert e.node == "SB_stop" and "executes kg:SQ_EqualArea on G1, drawn as a Point" in e.message
    assert not report.warnings
    with pytest.raises(InvalidInput, match="drawn as a Point"):
        compile_sources([m, stop])


def test_a_stop_sb_without_parameters_is_fine(tmp_path):
    stop = tmp_path / "stop.ttl"
    stop.write_text("""@prefix kg: <https://w3id.org/kgcop#> .
@prefix : <https://w3id.org/kgcop/app/> .
:SA_dest a kg:SemanticAnnotation ; kg:SA_type kg:Destination ; kg:displaceable false .
:SB_stop kg:execute_EB kg:EB_stop ; kg:intention_type kg:CompleteTask ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:execute_transformation_on :SA_dest ] .
""")
    m = _lanes(tmp_path)
    report = validate([m, stop])
    assert report.conforms and not report.warnings     # stop takes no parameters: none is the same as ()
    bm = build_behavior_map([m, stop], goal="G1")
    (ba,) = bm.bas
    assert ba.EB_type == "stop" and ba.EB_parameter_value == () and ba.id == "SB_stop/G1/0"
    with_values = tmp_path / "stop2.ttl"
    with_values.write_text(stop.read_text().replace("kg:intention_type kg:CompleteTask ;",
                                                    "kg:intention_type kg:CompleteTask ; kg:EB_parameter_value ( 0.5 ) ;"))
    (e,) = validate([m, with_values]).errors
    assert "EB_parameter_value has 1 value(s) but kg:EB_stop (stop) expects no values" in e.message
