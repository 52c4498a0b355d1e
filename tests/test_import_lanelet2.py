"""``kgcop import lanelet2`` (issue 17): a small Lanelet2 OSM map built here, imported with the lanelet2
package, and used by kgcop like any map."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from shapely.geometry import shape

from kgcop.cli import main

LAT0, LON0 = 49.0, 8.4
#: degrees per metre near (49 N, 8.4 E), for placing nodes (the test checks positions with pyproj)
DLAT = 1 / 111_229.0
DLON = 1 / 73_171.7


class Osm:
    """A Lanelet2 OSM map written the way lanelet2_maps/README.md describes (positive ids, lower-case tags)."""

    def __init__(self) -> None:
        self.nodes: list[str] = []
        self.ways: list[str] = []
        self.relations: dict[int, tuple[list[tuple[str, int, str]], dict[str, str]]] = {}
        self._id = 0

    def node(self, x: float, y: float) -> int:
        self._id += 1
        self.nodes.append(f'<node id="{self._id}" lat="{LAT0 + y * DLAT:.9f}" lon="{LON0 + x * DLON:.9f}"/>')
        return self._id

    def way(self, pts: list[tuple[float, float]], **tags: str) -> int:
        refs = [self.node(x, y) for x, y in pts]
        if pts[0] == pts[-1]:      # a closed way repeats its first node
            refs[-1] = refs[0]
        self._id += 1
        body = "".join(f'<nd ref="{r}"/>' for r in refs) + "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
        self.ways.append(f'<way id="{self._id}">{body}</way>')
        return self._id

    def relation(self, members: list[tuple[str, int, str]], **tags: str) -> int:
        self._id += 1
        self.relations[self._id] = (list(members), tags)
        return self._id

    def refer(self, lanelet: int, regelem: int) -> None:
        """Make ``lanelet`` refer to the regulatory element ``regelem``."""
        self.relations[lanelet][0].append(("relation", regelem, "regulatory_element"))

    def lanelet(self, left: list[tuple[float, float]], right: list[tuple[float, float]], **tags: str) -> int:
        lw = self.way(left, type="line_thin", subtype="solid")
        rw = self.way(right, type="line_thin", subtype="dashed")
        return self.relation([("way", lw, "left"), ("way", rw, "right")], type="lanelet", **tags)

    def write(self, path: Path) -> Path:
        rels = []
        for rid, (members, tags) in self.relations.items():
            body = "".join(f'<member type="{t}" ref="{r}" role="{role}"/>' for t, r, role in members)
            body += "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
            rels.append(f'<relation id="{rid}">{body}</relation>')
        path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="kgcop-test">\n'
                        + "\n".join(self.nodes + self.ways + rels) + "\n</osm>\n", encoding="utf-8")
        return path


@pytest.fixture
def site(tmp_path: Path) -> tuple[Path, dict[str, int]]:
    osm = Osm()
    ids: dict[str, int] = {}
    # eastbound one-way road, 40 m x 3 m (both bounds point east; the left one is north)
    ids["east"] = osm.lanelet([(0, 3), (40, 3)], [(0, 0), (40, 0)], subtype="road", location="urban",
                              one_way="yes", speed_limit="10 km/h")
    # westbound one-way road above it (both bounds point west; the left one is south), 10 km/h from its tag
    ids["west"] = osm.lanelet([(40, 3), (0, 3)], [(40, 6), (0, 6)], subtype="road", one_way="yes",
                              speed_limit="10 km/h")
    # a walkway, both ways
    ids["walk"] = osm.lanelet([(0, 9), (40, 9)], [(0, 6.5), (40, 6.5)], subtype="walkway", one_way="no")
    # a speed-limit regulatory element without a sign: Lanelet2 parses its sign_type as the limit
    ids["slow"] = osm.relation([], type="regulatory_element", subtype="speed_limit", sign_type="5 km/h")
    osm.refer(ids["east"], ids["slow"])
    # a right of way: the walkway yields to the eastbound road; a stop line across the walkway
    stop = osm.way([(20, 6.5), (20, 9)], type="stop_line")
    ids["row"] = osm.relation([("relation", ids["east"], "right_of_way"), ("relation", ids["walk"], "yield"),
                               ("way", stop, "ref_line")], type="regulatory_element", subtype="right_of_way")
    osm.refer(ids["east"], ids["row"])       # lanelets of a right of way must refer to it
    osm.refer(ids["walk"], ids["row"])
    # a keep-out area and a building (closed outer ways, clockwise)
    k = osm.way([(10, 12), (10, 15), (14, 15), (14, 12), (10, 12)], type="virtual")
    ids["keepout"] = osm.relation([("way", k, "outer")], type="multipolygon", subtype="keepout")
    b = osm.way([(30, 12), (30, 20), (38, 20), (38, 12), (30, 12)], type="virtual")
    ids["building"] = osm.relation([("way", b, "outer")], type="multipolygon", subtype="building")
    return osm.write(tmp_path / "site.osm"), ids


SB = """
@prefix : <https://w3id.org/kgcop/app/> .
@prefix kg: <https://w3id.org/kgcop#> .
@prefix ll2: <https://w3id.org/kgcop/lanelet2#> .
:SB_keepout kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on [ kg:SA_type ll2:Keepout ; kg:displaceable false ] ] .
:SB_walls kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on [ kg:SA_type kg:Wall ; kg:displaceable false ] ] .
:SB_slow kg:execute_EB kg:EB_avoid ; kg:EB_parameter_value ( 0.3 "30 deg/s" ) ; kg:intention_type kg:Safety ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on :yield_{row} ] .
:SB_lanes kg:execute_EB kg:EB_drive ; kg:EB_parameter_value ( 1.0 "40 deg/s" "toward_destination" ) ;
    kg:intention_type kg:Progress ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
                                 kg:execute_transformation_on [ kg:SA_type kg:Lane ; kg:displaceable false ] ] .
"""


def test_import_lanelet2_map(site, tmp_path, capsys):
    osm, ids = site
    out = tmp_path / "out" / "site.geojson"
    assert main(["import", "lanelet2", str(osm), "--origin", f"{LAT0},{LON0}", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "site.lanelet2.ttl" in stdout
    doc = json.loads(out.read_text())
    feats = {f["id"]: f for f in doc["features"]}
    ns = "https://w3id.org/kgcop/lanelet2#"
    t = lambda fid: feats[fid]["properties"]["SA_type"].removeprefix(ns)
    p = lambda fid, k: feats[fid]["properties"][ns + k]
    east, west, walk = (f"lanelet_{ids[k]}" for k in ("east", "west", "walk"))
    assert (t(east), t(west), t(walk)) == ("Road", "Road", "Walkway")
    # geometry: metres east/north of the origin; the polygon of the left and right bounds
    poly = shape(feats[east]["geometry"])
    assert poly.area == pytest.approx(40 * 3, rel=2e-3)
    assert poly.bounds == pytest.approx((0, 0, 40, 3), abs=0.02)
    # directions of one-way lanelets from their centreline; none for a two-way lanelet
    assert feats[east]["properties"]["direction"] == pytest.approx([1.0, 0.0], abs=1e-4)
    assert feats[west]["properties"]["direction"] == pytest.approx([-1.0, 0.0], abs=1e-4)
    assert "direction" not in feats[walk]["properties"] and p(walk, "one_way") is False
    # Lanelet2's traffic rules: the regulatory element first (5 km/h), else the lanelet's tag (10 km/h)
    assert p(east, "speed_limit") == pytest.approx(5 / 3.6, abs=1e-6)
    assert p(west, "speed_limit") == pytest.approx(10 / 3.6, abs=1e-6)
    assert p(east, "tag_speed_limit") == "10 km/h" and p(east, "id") == ids["east"]
    # areas and regulatory elements
    assert t(f"area_{ids['keepout']}") == "Keepout" and t(f"area_{ids['building']}") == "Building"
    assert shape(feats[f"area_{ids['keepout']}"]["geometry"]).area == pytest.approx(12, rel=2e-3)
    sl = f"speed_limit_{ids['slow']}"
    assert t(sl) == "SpeedLimit" and p(sl, "speed_limit") == pytest.approx(5 / 3.6, abs=1e-6)
    assert p(sl, "refers_from") == [east]
    assert t(f"right_of_way_{ids['row']}") == "RightOfWay" and t(f"yield_{ids['row']}") == "Yield"
    assert shape(feats[f"yield_{ids['row']}"]["geometry"]).equals_exact(shape(feats[walk]["geometry"]), 1e-6)
    stop = next(f for fid, f in feats.items() if fid.startswith(f"stop_line_{ids['row']}_"))
    assert stop["properties"]["SA_type"] == ns + "StopLine" and stop["geometry"]["type"] == "LineString"
    # the CRS it declares is the local frame: pyproj's ellipsoidal orthographic projection agrees
    import pyproj
    crs = pyproj.CRS.from_user_input(doc["crs"]["properties"]["name"])
    assert crs.is_projected
    to_geo = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon, lat = to_geo.transform(40.0, 3.0)
    assert lat == pytest.approx(LAT0 + 3 * DLAT, abs=2e-7) and lon == pytest.approx(LON0 + 40 * DLON, abs=2e-7)


def test_imported_map_drives_kgcop(site, tmp_path, capsys):
    osm, ids = site
    out = tmp_path / "site.geojson"
    assert main(["import", "lanelet2", str(osm), "--origin", f"{LAT0},{LON0}", "--out", str(out)]) == 0
    sb = tmp_path / "sb.ttl"
    sb.write_text(SB.replace("{row}", str(ids["row"])), encoding="utf-8")
    classes = tmp_path / "site.lanelet2.ttl"
    assert main(["validate", str(out), str(sb), str(classes)]) == 0
    bm = tmp_path / "bm.geojson"
    capsys.readouterr()
    assert main(["behavior-map", "--map", str(out), "--behaviors", str(sb), str(classes), "--out", str(bm)]) == 0
    doc = json.loads(bm.read_text())
    assert "kgcop local frame" in doc["frame"]                   # the map's CRS, carried through
    by_sa = {tuple(f["properties"]["source_sas"]): f["properties"] for f in doc["features"]}
    assert by_sa[(f"area_{ids['keepout']}",)]["EB_type"] == "no_enter"
    assert by_sa[(f"area_{ids['building']}",)]["EB_type"] == "no_enter"     # a building is a wall
    assert by_sa[(f"yield_{ids['row']}",)]["EB_type"] == "avoid"             # an SB names an imported SA
    # the Lanelet2 classes refine kgcop's: a lanelet is a lane
    from kgcop.assembly import compile_sources
    k = compile_sources([str(out), str(sb), str(classes)])
    lane = next(sa for sa in k.sas if sa.id == f"lanelet_{ids['east']}")
    assert "https://w3id.org/kgcop#Lane" in lane.classes and lane.annotations["direction"] == pytest.approx([1, 0], abs=1e-4)


def test_import_errors_are_clear(site, tmp_path, capsys):
    osm, _ = site
    broken = tmp_path / "broken.osm"
    broken.write_text(osm.read_text().replace('<nd ref="1"/>', '<nd ref="999999"/>', 1))
    out = tmp_path / "x.geojson"
    assert main(["import", "lanelet2", str(broken), "--origin", "49,8.4", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Lanelet2 reports" in err and "nonexisting points" in err and "--ignore-errors" in err
    assert "Traceback" not in err and not out.exists()
    assert main(["import", "lanelet2", str(broken), "--origin", "49,8.4", "--out", str(out), "--ignore-errors"]) == 0
    assert out.exists()
    assert main(["import", "lanelet2", str(tmp_path / "none.osm"), "--origin", "49,8.4", "--out", str(out)]) == 2
    not_osm = tmp_path / "map.geojson"
    not_osm.write_text("{}")
    assert main(["import", "lanelet2", str(not_osm), "--origin", "49,8.4", "--out", str(out)]) == 2
    with pytest.raises(SystemExit) as e:
        main(["import", "lanelet2", str(osm), "--origin", "91,8.4", "--out", str(out)])
    assert e.value.code == 2
    assert "LAT,LON" in capsys.readouterr().err
