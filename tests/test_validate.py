"""kgcop validate: each wrong input of issue 2 items 5-6 gives exit 1 and a message naming file and node;
every bundled data file validates with exit 0."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kgcop import resources
from kgcop.cli import main
from kgcop.errors import KgcopError, Problem, UnreadableInput
from kgcop.knowledge.validate import Report, check_wkt, validate

BAD = Path(__file__).parent / "bad"
DATA_SUFFIXES = {".ttl", ".jsonld", ".json", ".geojson"}
DATA_FILES = sorted(p for p in resources.data_dir().rglob("*") if p.suffix in DATA_SUFFIXES
                    and p.parent.name != "behavior_areas")  # injected BAs are checked by `kgcop map inject`

# file in tests/bad -> (node the message must name, words the message must contain)
CASES: dict[str, tuple[str, list[str]]] = {
    # item 5: semantic behaviors need exactly one EB, one AE and one intention
    "sb_no_eb.jsonld": ("SB_no_eb", ["no elementary behavior"]),
    "sb_two_eb.ttl": ("SB_two_eb", ["more than one execute_EB"]),
    "sb_no_ae.ttl": ("SB_no_ae", ["no area of execution"]),
    "sb_no_intention.ttl": ("SB_no_intention", ["no intention"]),
    "sb_two_intentions.ttl": ("SB_two_intentions", ["more than one intention_type"]),
    # EB_parameter_value vs EB_parameter_type: length and kinds
    "eb_params_length.jsonld": ("SB_short_drive", ["2 value(s)", "expects 3", "direction array"]),
    "eb_params_kind.ttl": ("SB_wrong_kind", ["translational speed limit", "'m'", "length unit"]),
    "eb_params_direction.ttl": ("SB_bad_direction", ["direction array", "not a direction"]),
    "eb_params_negative.ttl": ("SB_negative_speed", ["below the minimum"]),
    # unknown EB, SQ, FSQ, intention
    "unknown_eb.jsonld": ("SB_fly", ["unknown elementary behavior", "EB_dirve", "did you mean EB_drive"]),
    "unknown_sq.ttl": ("AE_circle", ["unknown transformative spatial query", "SQ_CircleArea"]),
    "unknown_fsq.jsonld": ("filtered_overlap", ["unknown filtering spatial query", "Overlaps"]),
    "unknown_intention.jsonld": ("SB_hurry", ["unknown intention", "Hurry"]),
    # areas of execution
    "ae_no_query.ttl": ("AE_no_query", ["no transformation query"]),
    "ae_no_target.ttl": ("AE_no_target", ["no target"]),
    # TSQ parameters: missing, wrong type, wrong sign
    "tsq_params_missing.ttl": ("AE_buffer_missing", ["missing", "buffer value"]),
    "tsq_params_wrong_type.ttl": ("AE_around_wide", ["width", "'wide' is not a length"]),
    "tsq_negative_buffer.ttl": ("AE_negative_buffer", ["buffer value", "below the minimum 0 m"]),
    # filtered-SA chains
    "filtered_cycle.ttl": ("fsa_a", ["cyclic", "fsa_a -> fsa_b -> fsa_a"]),
    "filtered_dangling.ttl": ("fsa_dangling", ["never reaches an SA", "SA_lnae", "did you mean SA_lane"]),
    # geometry
    "sa_no_geometry.ttl": ("W1", ["no geometry"]),
    "wkt_unparseable.ttl": ("W2", ["not valid WKT"]),
    "wkt_self_intersecting.ttl": ("P_bowtie", ["self-intersecting at (1, 1)"]),
    "wkt_two_vertices.ttl": ("P_flat", ["fewer than 3 distinct vertices"]),
    "wkt_nan.ttl": ("P_nan", ["NaN or infinite"]),
    "geojson_nan.geojson": ("W_inf", ["NaN or infinite"]),
    "geojson_bad_geometry.geojson": ("L_bad", ["not valid GeoJSON"]),
    "geojson_self_intersecting.geojson": ("FA_bowtie", ["self-intersecting"]),
    # priority between intentions
    "priority_omits.ttl": ("my_priority", ["omits kg:CompleteTask", "SB_done"]),
    "priority_twice.ttl": ("my_priority", ["names kg:Safety twice"]),
    # item 6: units
    "unit_unknown.ttl": ("SB_mph", ["unknown unit 'mph'", "m/s, km/h, cm/s, mm/s"]),
}


def test_every_bad_file_has_a_case():
    item5_6 = {p.name for p in BAD.iterdir()} - set(CASES)
    # the remaining files are the unreadable / unsafe inputs of tests/test_safe_loading.py
    assert all(n.startswith(("ctx_", "owl_", "xml_", "shacl_", "unknown_format", "syntax_", "no_context",
                             "geojson_no_id", "duplicate_key")) for n in item5_6), item5_6


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_exit_1_names_node(name, capsys):
    node, words = CASES[name]
    path = BAD / name
    assert main(["validate", str(path)]) == 1
    out = capsys.readouterr().out
    entries = [e for e in out.split(f"{path}, ")[1:] if f"node {node}:" in e.split("\n")[0]]
    assert entries, f"no problem names node {node}:\n{out}"
    text = " ".join(entries)
    for w in words:
        assert w in text, f"{w!r} missing from:\n{out}"
    assert "fix:" in text
    assert "Traceback" not in out
    assert out.strip().splitlines()[-1].startswith("NOT OK")


@pytest.mark.parametrize("name", ["unknown_eb.jsonld", "filtered_cycle.ttl", "wkt_self_intersecting.ttl"])
def test_json_format_is_the_same_report(name, capsys):
    path = BAD / name
    assert main(["validate", str(path), "--format", "json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["conforms"] is False and data["files"] == [str(path)]
    node, words = CASES[name]
    hits = [p for p in data["problems"] if p["node"] == node]
    assert hits and all(p["file"] == str(path) and p["fix"] and p["severity"] == "error" for p in hits)
    assert all(w in " ".join(p["message"] for p in hits) for w in words)
    assert validate([path]).to_dict() == data


@pytest.mark.parametrize("path", DATA_FILES, ids=lambda p: str(p.relative_to(resources.data_dir())))
def test_every_data_file_validates(path, capsys):
    assert main(["validate", str(path)]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out.strip()
    assert out.startswith("OK: 1 file, ") and out.endswith("conform") and "\n" not in out


def test_data_folder_is_covered():
    names = {p.name for p in DATA_FILES}
    assert {"paper_table1.jsonld", "paper_table1.ttl", "figure2.ttl", "figure2_A.geojson",
            "figure2_B.geojson"} <= names


@pytest.mark.parametrize("files", [
    ["behaviors/paper_table1.jsonld", "maps/paper_lab.geojson"],
    ["behaviors/figure2.ttl", "maps/figure2_A.geojson"],
    ["behaviors/figure2.ttl", "maps/figure2_B.geojson"],
])
def test_behaviors_with_their_map(files, capsys):
    paths = [str(resources.data_dir() / f) for f in files if (resources.data_dir() / f).exists()]
    if len(paths) != len(files):
        pytest.fail(f"missing bundled data: {files}")
    assert main(["validate", *paths]) == 0, capsys.readouterr().out


def test_ok_line_counts(capsys):
    paths = [str(resources.data_dir() / "behaviors" / "figure2.ttl"),
             str(resources.data_dir() / "maps" / "figure2_A.geojson")]
    assert main(["validate", *paths]) == 0
    assert capsys.readouterr().out.strip() == "OK: 2 files, 5 semantic behaviors, 13 semantic annotations conform"


def test_two_files_defining_the_same_map_sa(capsys):
    maps = resources.data_dir() / "maps"
    assert main(["validate", str(maps / "figure2_A.geojson"), str(maps / "figure2_B.geojson")]) == 1
    assert "node SM1: semantic annotation has more than one geometry (or two map files define" in capsys.readouterr().out


def _write(tmp_path: Path, name: str, body: str) -> Path:
    p = tmp_path / name
    p.write_text("@prefix : <https://w3id.org/kgcop/app/> .\n@prefix kg: <https://w3id.org/kgcop#> .\n"
                 "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n" + body)
    return p


AE_WALL = ":AE kg:transformation_query kg:SQ_EqualArea ; kg:execute_transformation_on :SA_wall .\n" \
          ":SA_wall kg:SA_type kg:Wall .\n"


def test_user_priority_and_user_intention(tmp_path, capsys):
    ok = _write(tmp_path, "ok.ttl", AE_WALL + """
:Comfort a kg:Intention .
:SB kg:execute_EB kg:EB_no_enter ; kg:intention_type :Comfort ; kg:description_geometry_BA :AE .
:prio a kg:PriorityBetweenIntentions ;
    kg:priority_order ( kg:NoDamage :Comfort kg:CompleteTask kg:Safety kg:Progress ) .
""")
    assert main(["validate", str(ok)]) == 0, capsys.readouterr().out
    capsys.readouterr()
    no_prio = _write(tmp_path, "no_prio.ttl", AE_WALL + """
:Comfort a kg:Intention .
:SB kg:execute_EB kg:EB_no_enter ; kg:intention_type :Comfort ; kg:description_geometry_BA :AE .
""")
    assert main(["validate", str(no_prio)]) == 1
    out = capsys.readouterr().out
    assert "node SB: intention Comfort (used by SB) is not in the default priority kg:default_priority" in out
    two = _write(tmp_path, "two.ttl", """
:p1 kg:priority_order ( kg:NoDamage kg:CompleteTask kg:Safety kg:Progress ) .
:p2 kg:priority_order ( kg:NoDamage kg:CompleteTask kg:Safety kg:Progress ) .
""")
    assert main(["validate", str(two)]) == 1
    assert "node p2: a second priority between intentions (besides p1)" in capsys.readouterr().out
    not_intention = _write(tmp_path, "ni.ttl", ":p kg:priority_order ( kg:NoDamage kg:EB_stop ) .\n")
    assert main(["validate", str(not_intention)]) == 1
    assert "node p: priority_order names something that is not an intention (found: kg:EB_stop)" in \
        capsys.readouterr().out


def test_tsq_parameters_on_sb_or_ae_not_both(tmp_path, capsys):
    on_sb = _write(tmp_path, "on_sb.ttl", """
:SB kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:description_geometry_BA :AE ;
    kg:transformation_parameter_value ( "10 cm" ) .
:AE kg:transformation_query kg:SQ_BufferArea ; kg:execute_transformation_on :SA_wall .
:SA_wall kg:SA_type kg:Wall .
""")
    assert main(["validate", str(on_sb)]) == 0, capsys.readouterr().out
    both = _write(tmp_path, "both.ttl", """
:SB kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:description_geometry_BA :AE ;
    kg:transformation_parameter_value ( "10 cm" ) .
:AE kg:transformation_query kg:SQ_BufferArea ; kg:execute_transformation_on :SA_wall ;
    kg:transformation_parameter_value ( 0.1 ) .
:SA_wall kg:SA_type kg:Wall .
""")
    capsys.readouterr()
    assert main(["validate", str(both)]) == 1
    assert "node SB: transformation_parameter_value is given both on the semantic behavior and on its area" in \
        capsys.readouterr().out


def test_misspelled_keys_and_classes(tmp_path, capsys):
    p = tmp_path / "typo.jsonld"
    p.write_text(json.dumps({"@context": resources.CONTEXT_IRI, "@graph": [
        {"@id": "SB", "properties": {"intention_typ": "Safety", "EB_parameter_value": []},
         "relations": {"execute_EB": "EB_stop", "description_geometry_BA": "AE"}},
        {"@id": "AE", "relations": {"transformation_query": "SQ_EqualArea", "execute_transformation_on": "S"}},
        {"@id": "S", "properties": {"SA_type": "Goal"}},
        {"@id": "L9", "@type": "Lanes"},
    ]}))
    assert main(["validate", str(p)]) == 1
    out = capsys.readouterr().out
    assert "node SB: unknown key 'intention_typ' (not in the kgcop vocabulary; did you mean intention_type?)" in out
    assert "node SB: semantic behavior has no intention" in out
    assert "node L9: unknown class 'Lanes'; did you mean Lane?" in out


def test_lane_direction_and_displaceable_conflicts(tmp_path, capsys):
    p = _write(tmp_path, "map.ttl", """
@prefix geo: <http://www.opengis.net/ont/geosparql#> .
:L1 a kg:Lane ; kg:direction ( 0 0 ) ;
    geo:hasGeometry [ geo:asWKT "POLYGON ((0 0, 4 0, 4 2, 0 2, 0 0))"^^geo:wktLiteral ] .
:W1 a kg:Wall ; kg:displaceable true ;
    geo:hasGeometry [ geo:asWKT "POLYGON ((5 0, 6 0, 6 1, 5 0))"^^geo:wktLiteral ] .
:X1 geo:hasGeometry [ geo:asWKT "POINT (1 1)"^^geo:wktLiteral ] .
""")
    assert main(["validate", str(p)]) == 1
    out = capsys.readouterr().out
    assert "node L1: direction: the zero vector has no direction" in out
    assert "node W1: semantic annotation has contradicting displaceable values" in out
    assert "node X1: has a geometry but no semantic annotation class" in out


def test_warnings_do_not_fail(tmp_path, capsys):
    p = _write(tmp_path, "warn.ttl", AE_WALL + """
:SB kg:execute_EB kg:EB_avoid ; kg:EB_parameter_value ( 2 40 ) ; kg:intention_type kg:Safety ;
    kg:description_geometry_BA :AE .
:SA_human kg:SA_type kg:Human ; kg:displaceable false .
""")
    assert main(["validate", str(p)]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == "OK: 1 file, 1 semantic behavior, 2 semantic annotations conform (2 warnings)"
    assert 'node SB: EB_parameter_value position 2 (rotational speed limit): 40 is read as 40 rad/s' in captured.err
    assert 'write "40 deg/s"' in captured.err
    assert "node SA_human: displaceable is false, but map SAs of class kg:Human are displaceable" in captured.err


def test_report_api(tmp_path):
    report = validate([BAD / "filtered_cycle.ttl"])
    assert isinstance(report, Report) and not report.conforms
    assert report.semantic_behaviors == 1 and report.semantic_annotations == 1
    (problem,) = report.problems
    assert isinstance(problem, Problem)
    assert (problem.file, problem.node, problem.line) == (str(BAD / "filtered_cycle.ttl"), "fsa_a", 6)
    assert problem.fix
    assert report.to_text().splitlines()[0].startswith(f"{BAD / 'filtered_cycle.ttl'}, line 6, node fsa_a: ")
    assert json.loads(report.to_json())["problems"][0]["node"] == "fsa_a"
    with pytest.raises(UnreadableInput):
        validate([])


@pytest.mark.parametrize(("wkt", "problem"), [
    ("POLYGON ((0 0, 4 0, 4 2, 0 2, 0 0))", None),
    ("MULTIPOLYGON (((0 0, 1 0, 1 1, 0 0)), ((2 2, 3 2, 3 3, 2 2)))", None),
    ("POINT (1 2)", None),
    ("LINESTRING (0 0, 1 1)", None),
    ("POLYGON ((0 0, 1 0, 1 1))", "not valid WKT"),
    ("POLYGON ((0 0, 1 1, 2 2, 0 0))", "area is zero (its vertices are collinear)"),
    ("POLYGON ((0 0, 2 2, 2 0, 0 2, 0 0))", "self-intersecting at (1, 1)"),
    ("POLYGON ((0 0, 0 0, 1 1, 0 0))", "fewer than 3 distinct vertices"),
    ("POLYGON ((0 0, 4 0, 4 inf, 0 0))", "NaN or infinite"),
    ("POLYGON EMPTY", "empty"),
    ("LINESTRING (1 1, 1 1)", "fewer than 2 distinct"),
    ("<http://www.opengis.net/def/crs/OGC/1.3/CRS84> POINT (1 2)", "coordinate reference system"),
    ("GEOMETRYCOLLECTION (POINT (1 2))", "not supported"),
])
def test_check_wkt(wkt, problem):
    result = check_wkt(wkt)
    if problem is None:
        assert result is None
    else:
        assert result is not None and problem in result[0] and result[1]


# ------------------------------------------------------------------------------------------------------
# No traceback for any input: random paper-style documents give a report or a KgcopError, nothing else
# ------------------------------------------------------------------------------------------------------

_KEYS = ["execute_EB", "description_geometry_BA", "intention_type", "EB_parameter_value", "transformation_query",
         "execute_transformation_on", "transformation_parameter_value", "filter_SQ", "first_argument",
         "second_argument", "SA_type", "displaceable", "priority_order", "direction", "hasGeometry", "asWKT",
         "label", "typo_key"]
_NAMES = ["EB_stop", "EB_drive", "EB_fly", "SQ_EqualArea", "SQ_BufferArea", "Contains", "Overlaps", "Progress",
          "Safety", "Lane", "Wall", "e1", "e2", "e3", "toward_destination", "40 deg/s", "-1 m",
          "POLYGON ((0 0, 1 0, 1 1, 0 0))", "POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))"]
_scalar = st.one_of(st.sampled_from(_NAMES), st.integers(-3, 3), st.floats(allow_nan=True, allow_infinity=True),
                    st.booleans(), st.none())
_value = st.recursive(_scalar, lambda inner: st.lists(inner, max_size=3), max_leaves=6)
_entity = st.fixed_dictionaries(
    {"@id": st.sampled_from(["e1", "e2", "e3", "SB_1"])},
    optional={"properties": st.dictionaries(st.sampled_from(_KEYS), _value, max_size=4),
              "relations": st.dictionaries(st.sampled_from(_KEYS), _value, max_size=3),
              "@type": st.sampled_from(["Lane", "Wall", "SemanticBehavior", "Nope"])})


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(_entity, min_size=1, max_size=4))
def test_random_documents_never_crash(tmp_path, entities):
    p = tmp_path / "random.jsonld"
    p.write_text(json.dumps({"@context": resources.CONTEXT_IRI, "@graph": entities}))
    try:
        report = validate([p])
    except KgcopError:
        return
    assert isinstance(report.to_text(), str) and json.loads(report.to_json())["files"] == [str(p)]


def test_a_behavior_area_file_is_not_taken_for_json_ld(capsys):
    path = resources.data_dir() / "behavior_areas" / "wet_floor.json"
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "behavior area" in err and "kgcop map inject" in err and "Traceback" not in err
