"""``kgcop behavior-map``: GeoJSON + PNG of Table 1 on paper_lab, and clear errors."""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from kgcop import resources
from kgcop.cli import main
from kgcop.plot import BA_COLORS

DATA = resources.data_dir()
LAB = str(DATA / "maps" / "paper_lab.geojson")
TABLE1 = str(DATA / "behaviors" / "paper_table1.ttl")
TABLE1_JSONLD = str(DATA / "behaviors" / "paper_table1.jsonld")


def _has_colour(img: np.ndarray, hex_colour: str, tol: float = 0.12) -> bool:
    """Whether some pixel has the hue of ``hex_colour`` (BAs are semi-transparent over a light map)."""
    rgb = np.array([int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    px = img[..., :3].reshape(-1, 3)
    # a blend of the colour with white: px = a*rgb + (1-a)*1 for some alpha a in (0.2, 1)
    a = 1 - px.mean(axis=1, keepdims=True)
    a = a / max(1e-6, 1 - rgb.mean())
    blend = a * rgb + (1 - a)
    ok = (np.abs(blend - px).max(axis=1) < tol) & (a[:, 0] > 0.2) & (a[:, 0] <= 1.0)
    return int(ok.sum()) > 50


def test_behavior_map_writes_geojson_and_png(tmp_path, capsys):
    out, png = tmp_path / "bm.geojson", tmp_path / "bm.png"
    rc = main(["behavior-map", "--map", LAB, "--behaviors", TABLE1, "--robot", "2.5,11.25,0", "--goal", "G1",
               "--out", str(out), "--png", str(png)])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "23 behavior areas" in stdout
    doc = json.loads(out.read_text())
    assert doc["type"] == "FeatureCollection" and doc["destination"] == "G1"
    feats = doc["features"]
    assert Counter(f["properties"]["EB_type"] for f in feats) == {"avoid": 12, "no_enter": 9, "stop": 1, "drive": 1}
    for f in feats:
        p = f["properties"]
        assert f["geometry"]["type"] == "Polygon"
        ring = f["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1]
        assert [xy[0] for xy in ring[:-1]] == p["coordinates_x"] and [xy[1] for xy in ring[:-1]] == p["coordinates_y"]
        assert p["semantic_behavior"].startswith("SB_") and p["source_sas"] and p["id"] == f["id"]
        assert len(p["EB_parameter_type"]) == len(p["EB_parameter_value"])
        assert p["remove_at_every_loop"] is False
    stop = next(f["properties"] for f in feats if f["properties"]["EB_type"] == "stop")
    assert stop["source_sas"] == ["G1"] and stop["intention_type"] == "CompleteTask"
    drive = next(f["properties"] for f in feats if f["properties"]["EB_type"] == "drive")
    assert drive["EB_parameter_value"][0] == 2.0 and drive["EB_parameter_value"][2] == [1.0, 0.0]
    img = imread(png)
    assert img.shape[0] > 400 and img.shape[1] > 600
    for eb, colour in BA_COLORS.items():  # every BA type shows in its colour
        assert _has_colour(img, colour), eb


def test_jsonld_behaviors_give_the_same_map(tmp_path):
    a, b = tmp_path / "a.geojson", tmp_path / "b.geojson"
    args = ["--robot", "2.5,11.25,0", "--goal", "G1"]
    assert main(["behavior-map", "--map", LAB, "--behaviors", TABLE1, "--out", str(a), *args]) == 0
    assert main(["behavior-map", "--map", LAB, "--behaviors", TABLE1_JSONLD, "--out", str(b), *args]) == 0
    assert json.loads(a.read_text())["features"] == json.loads(b.read_text())["features"]


def test_without_robot_and_goal_warns(tmp_path, capsys):
    out = tmp_path / "bm.geojson"
    assert main(["behavior-map", "--map", LAB, "--behaviors", TABLE1, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "--goal" in err and "--robot" in err
    types = Counter(f["properties"]["EB_type"] for f in json.loads(out.read_text())["features"])
    assert "stop" not in types and "drive" not in types and types["no_enter"] == 9


@pytest.mark.parametrize("argv, code, message", [
    (["--goal", "L1"], 1, "not a Goal"),
    (["--goal", "G9"], 1, "no SA with id 'G9'"),
])
def test_errors_are_one_clear_message(tmp_path, capsys, argv, code, message):
    rc = main(["behavior-map", "--map", LAB, "--behaviors", TABLE1, "--out", str(tmp_path / "x.geojson"), *argv])
    err = capsys.readouterr().err
    assert rc == code and message in err and "Traceback" not in err
    assert not (tmp_path / "x.geojson").exists()


def test_bad_robot_pose_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["behavior-map", "--map", LAB, "--behaviors", TABLE1, "--robot", "1,2", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2 and "X,Y,THETA" in capsys.readouterr().err


def _table1_variant(tmp_path, old: str, new: str):
    text = Path(TABLE1).read_text(encoding="utf-8")
    assert old in text
    p = tmp_path / "variant.ttl"
    p.write_text(text.replace(old, new), encoding="utf-8")
    return p


def test_a_turtle_decimal_in_a_direction_is_a_direction(tmp_path):
    # `( -1 0.5 )` is read by rdflib as an integer and a Decimal: both are numbers (validate agrees)
    p = _table1_variant(tmp_path, '( 2 "40 deg/s" "toward_destination" )', '( 2 "40 deg/s" ( -1 0.5 ) )')
    out = tmp_path / "bm.geojson"
    assert main(["validate", str(p), LAB]) == 0
    assert main(["behavior-map", "--map", LAB, "--behaviors", str(p), "--robot", "2.5,11.25,0", "--goal", "G1",
                 "--out", str(out)]) == 0
    drive = [f["properties"] for f in json.loads(out.read_text())["features"]
             if f["properties"]["EB_type"] == "drive"]
    assert drive
    d = drive[0]["EB_parameter_value"][2]
    assert d == pytest.approx([-2 / 5 ** 0.5, 1 / 5 ** 0.5], rel=1e-9)   # (-1, 0.5) as a unit vector


def test_an_absurd_buffer_is_refused_with_file_line_and_node(tmp_path, capsys):
    # a buffer of 1e308 m overflowed GEOS (a traceback) before; now the same bound as `kgcop validate`
    p = _table1_variant(tmp_path, "kg:transformation_parameter_value ( 0.1e0 ) .",
                        "kg:transformation_parameter_value ( 1e308 ) .")
    rc = main(["behavior-map", "--map", LAB, "--behaviors", str(p), "--out", str(tmp_path / "bm.geojson")])
    err = capsys.readouterr().err
    assert rc == 1
    line = next(i for i, t in enumerate(p.read_text().splitlines(), 1) if t.startswith(":AE_13"))
    assert f"variant.ttl, line {line}, node AE_13" in err and "beyond the map bound" in err
    assert "Traceback" not in err
    rc = main(["cop", "--map", LAB, "--behaviors", str(p), "--robot", "2.5,11.25,0"])
    err = capsys.readouterr().err
    assert rc == 1 and "variant.ttl" in err and "AE_13" in err
