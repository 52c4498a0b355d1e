"""``kgcop export nav2|vda5050`` (issue 17): the files read back as Nav2 and a VDA 5050 consumer read them.

The Nav2 masks are decoded here with Nav2's own rules (``nav2_map_server`` ``map_io.cpp`` for the pixel ->
occupancy value, ``occ_grid_utils.hpp`` ``worldToMap`` for the world -> cell, ``speed_filter.cpp`` for
the published limit), in both the Humble (double, strict thresholds, ``rint``) and the Jazzy+ (float,
``>=``/``<=``) variants; the zone set is validated against the JSON Schema shipped in the package.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml
from PIL import Image

from kgcop.cli import main
from kgcop.export.nav2 import Grid, compute_masks, speed_to_pixel
from kgcop.export.snapshot import take_snapshot
from kgcop.export.vda5050 import build_zone_set, validate_zone_set, zone_set_schema
from kgcop.testing import MapBuilder, rect

SBS = """
@prefix : <https://w3id.org/kgcop/app/> .
@prefix kg: <https://w3id.org/kgcop#> .
:SB_walls kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on [ kg:SA_type kg:Pillar ; kg:displaceable false ] ] .
:SB_lane kg:execute_EB kg:EB_drive ; kg:EB_parameter_value ( 1.0 "40 deg/s" ( 1 0 ) ) ; kg:intention_type kg:Progress ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on [ kg:SA_type kg:Lane ; kg:displaceable false ] ] .
:SB_fa kg:execute_EB kg:EB_avoid ; kg:EB_parameter_value ( 0.3 "30 deg/s" ) ; kg:intention_type kg:Safety ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on [ kg:SA_type kg:FunctionalArea ; kg:displaceable false ] ] .
:SB_goal kg:execute_EB kg:EB_stop ; kg:EB_parameter_value () ; kg:intention_type kg:CompleteTask ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on [ kg:SA_type kg:Goal ; kg:displaceable false ] ] .
"""

PRIORITY_SAFETY_FIRST = "NoDamage,CompleteTask,Safety,Progress"
PRIORITY_PROGRESS_FIRST = "Progress,NoDamage,CompleteTask,Safety"


@pytest.fixture
def world(tmp_path: Path) -> tuple[str, str]:
    m = (MapBuilder().lane("L1", rect(0, 0, 20, 2), direction=(1, 0))
         .pillar("P1", rect(6.0, 0.8, 6.4, 1.2))
         .functional_area("FA1", rect(12, 0, 13, 2))
         .goal("G1", rect(18, 0, 19.5, 2)))
    map_path = m.write(tmp_path / "site.geojson")
    sb = tmp_path / "sbs.ttl"
    sb.write_text(SBS, encoding="utf-8")
    return str(map_path), str(sb)


# ------------------------------------------------------------------------------------------------ Nav2 decoding
def nav2_read_mask(yaml_path: Path) -> tuple[dict, np.ndarray]:
    """The map YAML and the image (rows top first), as nav2_map_server loads them."""
    meta = yaml.safe_load(yaml_path.read_text())
    img = Image.open(yaml_path.parent / meta["image"])
    assert img.format == "PPM" and img.mode == "L"          # binary 8-bit PGM (P5)
    assert (yaml_path.parent / meta["image"]).read_bytes()[:2] == b"P5"
    return meta, np.asarray(img)


def nav2_value(meta: dict, p: int, variant: str) -> int:
    """Occupancy value (-1, 0..100) of gray pixel p under the map YAML (map_io.cpp, Humble or Jazzy+)."""
    shade = p / 255.0
    occ = shade if meta["negate"] else 1.0 - shade
    hi, lo = meta["occupied_thresh"], meta["free_thresh"]
    mode = meta.get("mode", "trinary")
    if variant == "humble":
        if occ > hi:
            return 100
        if occ < lo:
            return 0
        return -1 if mode == "trinary" else int(np.rint((occ - lo) / (hi - lo) * 100.0))
    occ32 = np.float32(occ)
    if occ32 >= np.float32(hi):
        return 100
    if occ32 <= np.float32(lo):
        return 0
    return -1 if mode == "trinary" else int(np.round((occ32 - np.float32(lo)) / np.float32(hi - lo) * np.float32(100)))


def nav2_cell_pixel(meta: dict, img: np.ndarray, x: float, y: float) -> int:
    """The pixel of world point (x, y): worldToMap, then row height-1-my (image row 0 is the top)."""
    ox, oy, yaw = meta["origin"]
    assert yaw == 0.0
    res = meta["resolution"]
    mx, my = math.floor((x - ox) / res), math.floor((y - oy) / res)
    h, w = img.shape
    assert 0 <= mx < w and 0 <= my < h, (x, y)
    return int(img[h - 1 - my, mx])


def nav2_speed(params: dict, meta: dict, img: np.ndarray, x: float, y: float, variant: str) -> float:
    """What the speed filter publishes at (x, y) (m/s; 0.0 = no limit), speed_filter.cpp."""
    info = params["speed_costmap_filter_info_server"]["ros__parameters"]
    assert info["type"] == 2                                   # SPEED_FILTER_ABSOLUTE
    d = nav2_value(meta, nav2_cell_pixel(meta, img, x, y), variant)
    assert d != -1, "unknown cell: Nav2's speed filter rejects it"
    return 0.0 if d == 0 else d * info["multiplier"] + info["base"]


# ------------------------------------------------------------------------------------------------ Nav2 tests
def test_speed_pixels_round_trip_exactly_in_both_nav2_variants():
    meta = {"negate": 0, "occupied_thresh": 1.0, "free_thresh": 0.0, "mode": "scale"}
    for d in range(101):
        p = int(speed_to_pixel(d))
        assert nav2_value(meta, p, "humble") == d and nav2_value(meta, p, "jazzy") == d


def test_nav2_export_masks_decode_as_nav2_reads_them(world, tmp_path, capsys):
    map_path, sb = world
    out = tmp_path / "nav2"
    rc = main(["export", "nav2", "--map", map_path, "--behaviors", sb, "--goal", "G1", "--resolution", "0.05",
               "--speed-zones", "drawn", "--out", str(out)])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "drive direction of SB_lane/L1/0: Nav2 costmaps have no direction of travel" in stdout
    assert "priority between intentions: no Nav2 equivalent" in stdout
    params = yaml.safe_load((out / "nav2_params.yaml").read_text())
    assert "No Nav2 equivalent" in (out / "nav2_params.yaml").read_text()
    for variant in ("humble", "jazzy"):
        meta, img = nav2_read_mask(out / "keepout_mask.yaml")
        assert meta["mode"] == "trinary" and meta["image"] == "keepout_mask.pgm"
        assert set(np.unique(img)) <= {0, 255}                 # no gray: trinary would read it as unknown
        def keep(x: float, y: float, meta: dict = meta, img: np.ndarray = img, variant: str = variant) -> int:
            return nav2_value(meta, nav2_cell_pixel(meta, img, x, y), variant)

        assert keep(6.2, 1.0) == 100                            # inside the pillar: lethal
        assert keep(6.02, 0.82) == 100 and keep(6.38, 1.18) == 100   # its corners
        assert keep(5.9, 1.0) == 0 and keep(6.5, 1.0) == 0      # one cell and more outside
        assert keep(3.0, 1.0) == 0 and keep(12.5, 1.0) == 0     # lane, avoid area: free
        smeta, simg = nav2_read_mask(out / "speed_mask.yaml")
        assert smeta["mode"] == "scale" and smeta["free_thresh"] == 0.0 and smeta["occupied_thresh"] == 1.0
        assert smeta["origin"] == meta["origin"] and smeta["resolution"] == 0.05
        def speed(x: float, y: float, smeta: dict = smeta, simg: np.ndarray = simg, variant: str = variant) -> float:
            return nav2_speed(params, smeta, simg, x, y, variant)

        assert speed(3.0, 1.0) == pytest.approx(1.0)             # drive area: 1 m/s
        assert speed(12.5, 1.0) == pytest.approx(0.3)            # avoid area inside the lane: the smaller limit
        assert speed(3.0, 2.04) == 0.0                           # outside every area: no limit
    # the parameters a Nav2 user drops in
    info = params["speed_costmap_filter_info_server"]["ros__parameters"]
    assert info == {"type": 2, "filter_info_topic": "speed_costmap_filter_info", "mask_topic": "speed_filter_mask",
                    "base": 0.0, "multiplier": 0.01}
    keep_info = params["keepout_costmap_filter_info_server"]["ros__parameters"]
    assert keep_info["type"] == 0 and keep_info["mask_topic"] == "keepout_filter_mask"
    gc = params["global_costmap"]["global_costmap"]["ros__parameters"]
    assert gc["filters"] == ["keepout_filter", "speed_filter"]
    assert gc["keepout_filter"]["plugin"] == "nav2_costmap_2d::KeepoutFilter"
    assert gc["speed_filter"]["plugin"] == "nav2_costmap_2d::SpeedFilter"
    assert gc["speed_filter"]["filter_info_topic"] == info["filter_info_topic"]
    server = params["speed_filter_mask_server"]["ros__parameters"]
    assert Path(server["yaml_filename"]) == (out / "speed_mask.yaml").resolve() and server["frame_id"] == "map"
    report = json.loads((out / "kgcop_export.json").read_text())
    by_ba = {e["ba"]: e for e in report["behavior_areas"]}
    assert by_ba["SB_walls/P1/0"]["exported"] == ["keepout mask (lethal)"]
    assert any(n["what"].startswith("stop area") for n in by_ba["SB_goal/G1/0"]["not_exported"])
    assert report["crs"] is None and "no CRS" in report["frame"]


def test_nav2_speed_mask_follows_the_monitors_and_algorithm_3(world):
    map_path, sb = world
    snap = take_snapshot([map_path], [sb], goal="G1", priority=PRIORITY_SAFETY_FIRST)
    exp = compute_masks(snap, resolution=0.05)
    g = exp.grid

    def at(x: float, y: float) -> float:
        mx, my = g.world_to_map(x, y)
        d = int(exp.speed[my, mx])
        return 0.0 if d == 0 else d * exp.speed_step

    # a drive area's monitor is Intersects(BA, SA_robot): its limit holds while the footprint (0.3 m) touches it
    assert at(3.0, 2.2) == pytest.approx(1.0)
    assert at(3.0, 2.5) == 0.0
    # an avoid area's monitor is Intersects(BA, ProximityRegion): the footprint (0.3 m) grown by 1 m
    assert at(12.0 - 1.2, 1.0) == pytest.approx(0.3)
    assert at(12.0 - 1.5, 1.0) == pytest.approx(1.0)
    # Algorithm 3 with Progress first: the drive area's 1 m/s wins over the avoid area's 0.3 m/s
    snap2 = take_snapshot([map_path], [sb], goal="G1", priority=PRIORITY_PROGRESS_FIRST)
    exp2 = compute_masks(snap2, resolution=0.05)
    mx, my = exp2.grid.world_to_map(12.5, 1.0)
    assert exp2.speed[my, mx] * exp2.speed_step == pytest.approx(1.0)
    mx, my = exp2.grid.world_to_map(12.5, 2.5)     # outside the lane's reach, inside the avoid area's
    assert exp2.speed[my, mx] * exp2.speed_step == pytest.approx(0.3)


def test_nav2_avoid_cost_writes_weighted_keepout_cells(world):
    map_path, sb = world
    snap = take_snapshot([map_path], [sb], goal="G1")
    exp = compute_masks(snap, resolution=0.1, avoid_cost=40)
    assert exp.keepout_mode == "scale"
    meta = {"negate": 0, "occupied_thresh": 1.0, "free_thresh": 0.0, "mode": "scale"}
    g = exp.grid
    for (x, y), want in {(12.5, 1.0): 40, (6.2, 1.0): 100, (3.0, 1.0): 0}.items():
        mx, my = g.world_to_map(x, y)
        p = int(speed_to_pixel(exp.keepout[my, mx]))
        assert nav2_value(meta, p, "humble") == want and nav2_value(meta, p, "jazzy") == want


def test_grid_cover_is_conservative_and_exact_on_cell_borders():
    g = Grid((0.0, 0.0), 0.5, 8, 8)
    cells = g.cover(rect(1.0, 1.0, 2.0, 2.0))          # edges on cell borders: exactly 2 x 2 cells
    assert cells.sum() == 4 and cells[2:4, 2:4].all()
    thin = g.cover(rect(1.1, 1.1, 1.2, 3.9))            # thinner than a cell: not lost
    assert thin[:, 2].sum() == 6 and thin.sum() == 6


def test_nav2_export_refuses_what_it_cannot_do(world, tmp_path, capsys):
    map_path, sb = world
    assert main(["export", "nav2", "--map", map_path, "--behaviors", sb, "--resolution", "0.00001",
                 "--out", str(tmp_path / "n")]) == 1
    err = capsys.readouterr().err
    assert "too large" in err and "fix: use a coarser --resolution" in err and "Traceback" not in err
    assert main(["export", "nav2", "--map", str(tmp_path / "missing.geojson"), "--behaviors", sb,
                 "--out", str(tmp_path / "n")]) == 2
    assert main(["export", "nav2", "--map", map_path, "--behaviors", sb, "--crs", "EPSG:4326",
                 "--out", str(tmp_path / "n")]) == 1
    err = capsys.readouterr().err
    assert "geographic" in err and "Traceback" not in err


def test_projected_crs_is_checked_and_written(world, tmp_path, capsys):
    map_path, sb = world
    out = tmp_path / "n"
    assert main(["export", "nav2", "--map", map_path, "--behaviors", sb, "--crs", "EPSG:25832", "--out", str(out)]) == 0
    assert "urn:ogc:def:crs:EPSG::25832" in (out / "keepout_mask.yaml").read_text()
    assert json.loads((out / "kgcop_export.json").read_text())["crs"] == "urn:ogc:def:crs:EPSG::25832"
    bm = tmp_path / "bm.geojson"
    assert main(["behavior-map", "--map", map_path, "--behaviors", sb, "--goal", "G1", "--crs", "EPSG:25832",
                 "--out", str(bm)]) == 0
    assert json.loads(bm.read_text())["crs"] == {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::25832"}}
    # a map that declares its CRS as QGIS writes it: used by default, contradicted by --crs is an error
    doc = json.loads(Path(map_path).read_text())
    doc["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32632"}}
    declared = tmp_path / "declared.geojson"
    declared.write_text(json.dumps(doc))
    assert main(["behavior-map", "--map", str(declared), "--behaviors", sb, "--out", str(bm)]) == 0
    assert json.loads(bm.read_text())["crs"]["properties"]["name"] == "urn:ogc:def:crs:EPSG::32632"
    capsys.readouterr()
    assert main(["behavior-map", "--map", str(declared), "--behaviors", sb, "--crs", "EPSG:25832",
                 "--out", str(bm)]) == 1
    assert "differs from the CRS" in capsys.readouterr().err
    # Web Mercator's "metres" are 1/cos(latitude) long: the map loader refuses the file where the map is
    # (49 deg N) unless an origin is given to project it into true metres (docs/map-format.md)
    doc["crs"] = {"type": "name", "properties": {"name": "EPSG:3857"}}
    for f in doc["features"]:
        f["geometry"]["coordinates"] = [[[x + 936000.0, y + 6274000.0] for x, y in ring]
                                        for ring in f["geometry"]["coordinates"]]
    declared.write_text(json.dumps(doc))
    assert main(["behavior-map", "--map", str(declared), "--behaviors", sb, "--out", str(bm)]) == 2
    assert "its scale at the map is 1.52, not 1" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ VDA 5050
def test_shipped_schema_is_a_valid_draft_2020_12_schema_and_strict():
    schema = zone_set_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    good = {"headerId": 1, "timestamp": "2026-01-02T03:04:05.678Z", "version": "3.0.0", "manufacturer": "m",
            "serialNumber": "s", "zoneSet": {"mapId": "m", "zoneSetId": "z", "zones": [
                {"zoneId": "a", "zoneType": "SPEED_LIMIT", "maximumSpeed": 0.5,
                 "vertices": [{"x": 0, "y": 0}, {"x": 1, "y": 0}, {"x": 0, "y": 1}]}]}}
    assert validate_zone_set(good) == []
    zone = good["zoneSet"]["zones"][0]
    for change in ({"maximumSpeed": None}, {"vertices": zone["vertices"][:2]}, {"zoneType": "FAST"},
                   {"priorityFactor": 0.5}, {"speed": 1}):
        bad = json.loads(json.dumps(good))
        z = bad["zoneSet"]["zones"][0]
        for k, v in change.items():
            if v is None:
                del z[k]
            else:
                z[k] = v
        assert validate_zone_set(bad), change
    bad = json.loads(json.dumps(good))
    bad["timestamp"] = "2026-01-02 03:04:05"
    assert validate_zone_set(bad)


def test_vda5050_zone_set_maps_every_ba_or_says_why(world, tmp_path, capsys):
    map_path, sb = world
    out, rep = tmp_path / "zones.json", tmp_path / "report.json"
    rc = main(["export", "vda5050", "--map", map_path, "--behaviors", sb, "--goal", "G1", "--map-id", "site-1",
               "--manufacturer", "ACME", "--serial-number", "R2", "--avoid-penalty", "0.6", "--out", str(out),
               "--report", str(rep)])
    assert rc == 0
    stdout = capsys.readouterr().out
    msg = json.loads(out.read_text())
    jsonschema.Draft202012Validator(zone_set_schema()).validate(msg)
    assert msg["version"] == "3.0.0" and msg["manufacturer"] == "ACME" and msg["serialNumber"] == "R2"
    zs = msg["zoneSet"]
    assert zs["mapId"] == "site-1" and zs["zoneSetId"].startswith("site-1-")
    zones = {z["zoneId"]: z for z in zs["zones"]}
    assert zones["SB_walls/P1/0:BLOCKED"]["zoneType"] == "BLOCKED"
    assert zones["SB_lane/L1/0:SPEED_LIMIT"]["maximumSpeed"] == pytest.approx(1.0)
    d = zones["SB_lane/L1/0:DIRECTED"]
    assert d["direction"] == pytest.approx(0.0) and d["directedLimitation"] == "RESTRICTED"
    assert zones["SB_fa/FA1/0:SPEED_LIMIT"]["maximumSpeed"] == pytest.approx(0.3)
    assert zones["SB_fa/FA1/0:PENALTY"]["penaltyFactor"] == pytest.approx(0.6)
    assert not any(k.startswith("SB_goal") for k in zones)   # stop areas: no VDA zone type
    for z in zs["zones"]:                                     # counter-clockwise, not closed
        v = [(p["x"], p["y"]) for p in z["vertices"]]
        assert v[0] != v[-1]
        assert sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(v, v[1:] + v[:1])) > 0
    assert "stop area of SB_goal/G1/0: no VDA 5050 zone type stops a robot inside an area" in stdout
    report = json.loads(rep.read_text())
    by_ba = {e["ba"]: e for e in report["behavior_areas"]}
    assert any("rotational" in n["what"] for n in by_ba["SB_lane/L1/0"]["not_exported"])
    assert report["format"] == "vda5050"


def test_vda5050_content_id_and_overlap_reports(world):
    map_path, sb = world
    snap = take_snapshot([map_path], [sb], goal="G1", priority=PRIORITY_PROGRESS_FIRST)
    m1, rep = build_zone_set(snap)
    m2, _ = build_zone_set(snap, header_id=7)
    assert m1["zoneSet"]["zoneSetId"] == m2["zoneSet"]["zoneSetId"]      # same content, same id
    m3, _ = build_zone_set(snap, directed_limitation="STRICT")
    assert m3["zoneSet"]["zoneSetId"] != m1["zoneSet"]["zoneSetId"]      # the content of an id never changes
    # Progress first: kgcop applies the lane's 1 m/s over the avoid area, VDA 5050 the lowest (0.3 m/s)
    assert any("VDA 5050 applies 0.3 m/s, kgcop 1 m/s" in n for n in rep.notes)
