"""Issue 7 item 3: the bad-input corpus (tests/corpus, listed in tests/corpus/MANIFEST.yaml).

Every case ends with exit code 1 or 2 and a message that names the place (file, line, node or YAML path):
never a traceback, a hang or a network access. Validate cases run ``kgcop validate`` through
:func:`kgcop.cli.main`; scenario cases run :func:`kgcop.sim.scenario.load_scenario` and then the checks
``kgcop simulate`` makes against the scenario's knowledge before the first tick
(:func:`kgcop.sim.runner.build_loop`), and check the raised :class:`~kgcop.errors.KgcopError`. Each case runs under a watchdog
(a hang fails the test) and an audit hook that blocks and reports any socket use, process start or open of
a file other than the ones named (the Python installation and kgcop's package excepted).

Cases too big to commit (oversize files, a million-item list, deep nesting) and special files (a named
pipe, a folder) are made at test time in ``tmp_path`` by the generators below (``generate:`` in the
manifest).
"""
from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from _guards import guarded

import kgcop.knowledge.validate  # noqa: F401  (RDF libraries load their plugins before any file guard)
from kgcop.assembly import compile_sources
from kgcop.cli import main
from kgcop.errors import EXIT_INVALID, EXIT_UNREADABLE, KgcopError
from kgcop.knowledge import io
from kgcop.sim.runner import build_loop
from kgcop.sim.scenario import MAX_SCENARIO_BYTES, load_scenario

CORPUS = Path(__file__).parent / "corpus"
MANIFEST = yaml.safe_load((CORPUS / "MANIFEST.yaml").read_text(encoding="utf-8"))
CASES: list[dict] = MANIFEST["cases"]
SUPPORT = CORPUS / "scenarios" / "support"

#: the issue's list (issue 7, item 3) and the careless-user additions; every entry needs a case
REQUIRED = {
    "malformed-turtle", "malformed-jsonld", "context-remote", "context-relative", "context-cyclic", "owl-imports",
    "sparql-service", "rdfxml-entities", "huge-file", "cyclic-filtered-sa", "parameter-count", "parameter-unit",
    "unknown-eb", "unknown-intention", "geometry-nan", "geometry-infinite", "geometry-self-intersecting",
    "geometry-empty", "geometry-degenerate", "scenario-unknown-key", "scenario-wrong-type",
    "scenario-missing-file",
    "bom", "crlf", "empty-file", "binary-garbage", "deep-nesting", "long-list", "geojson-feature-incomplete",
}

#: issue 13 (hardening v2): each class of hostile input it lists needs several cases
ISSUE13 = {
    "jsonld-dropped-statements", "geometry-no-area", "filter-not-tree", "inference-blowup", "scenario-size", "scenario-root",
    "lone-surrogate", "unprintable", "cr-line-ends", "unicode-digits", "underflow", "real-problem",
}
REQUIRED |= ISSUE13
#: cases each issue-13 class needs at least
ISSUE13_MIN_CASES = 3

CTX = "https://w3id.org/kgcop/context.jsonld"
TTL_HEAD = "@prefix : <https://w3id.org/kgcop/app/> .\n@prefix kg: <https://w3id.org/kgcop#> .\n" \
           "@prefix geo: <http://www.opengis.net/ont/geosparql#> .\n"


# ------------------------------------------------------------------------------------------------------
# Generated cases
# ------------------------------------------------------------------------------------------------------

def _sparse(path: Path, size: int) -> None:
    with open(path, "wb") as fh:  # a hole: costs no disk space
        fh.truncate(size)


def _jsonld_list(n: int) -> str:
    return json.dumps({"@context": CTX, "@graph": [
        {"@id": "SB_big", "properties": {"EB_parameter_value": [0.5] * n, "intention_type": "Safety"},
         "relations": {"execute_EB": "EB_avoid", "description_geometry_BA": "AE"}},
        {"@id": "AE", "relations": {"transformation_query": "SQ_EqualArea", "execute_transformation_on": "S"}},
        {"@id": "S", "properties": {"SA_type": "Wall"}}]})


def _deep_nodes(depth: int) -> str:
    node: dict = {"@id": "leaf"}
    for i in range(depth):
        node = {"@id": f"n{i}", "relations": {"first_argument": node}}
    return json.dumps({"@context": CTX, "@graph": [node]})


def _filter_chain(levels: int) -> str:
    """An SB whose filtered SA is a chain of ``levels`` Intersects filters down to the walls."""
    return (TTL_HEAD + ":SB_x kg:execute_EB kg:EB_avoid ; kg:EB_parameter_value ( 0.4 \"30 deg/s\" ) ;\n"
            "    kg:intention_type kg:Safety ; kg:description_geometry_BA :AE_x .\n"
            ":AE_x kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;\n"
            "    kg:execute_transformation_on :f0 .\n"
            + "".join(f":f{i} kg:filter_SQ kg:Intersects ; kg:first_argument :f{i + 1} ; kg:second_argument :SA_lane .\n"
                      for i in range(levels))
            + f":f{levels} kg:SA_type kg:Wall ; kg:displaceable false .\n:SA_lane kg:SA_type kg:Lane .\n")


def _symlink_out(p: Path) -> None:
    """A scenario whose map is a symbolic link, in its own folder, to a file of the folder above."""
    secret = p.parent.parent / "secret.geojson"
    secret.write_text((SUPPORT / "lab.geojson").read_text())
    (p.parent / "support_link.geojson").symlink_to(secret)
    (p.parent / "behaviors.ttl").write_text((SUPPORT / "behaviors.ttl").read_text())
    p.write_text(_scenario_base().replace("map: lab.geojson", "map: support_link.geojson"))


def _scenario_base() -> str:
    return (SUPPORT / "scenario.yaml").read_text(encoding="utf-8")


GENERATORS: dict[str, Callable[[Path], None]] = {
    "turtle_deep_nesting": lambda p: p.write_text(
        TTL_HEAD + ":SB_x kg:label " + "[ kg:label " * 20_000 + '"leaf"' + " ]" * 20_000 + " .\n"),
    "jsonld_deep_arrays": lambda p: p.write_text(
        f'{{"@context": "{CTX}", "@id": "SB_x", "label": {"[" * 100_000 + "]" * 100_000}}}'),
    "jsonld_deep_nodes": lambda p: p.write_text(_deep_nodes(400)),
    "jsonld_list_1e6": lambda p: p.write_text(_jsonld_list(1_000_000)),
    "oversize": lambda p: _sparse(p, io.MAX_FILE_BYTES + 1),
    "too_many_statements": lambda p: p.write_text(
        TTL_HEAD + "".join(f":n{i} kg:label {i} .\n" for i in range(io.MAX_STATEMENTS + 1))),
    "fifo": lambda p: os.mkfifo(p),
    "directory": lambda p: p.mkdir(),
    "missing": lambda p: None,
    "wkt_deep_collection": lambda p: p.write_text(
        TTL_HEAD + ':W1 a kg:Wall ; geo:hasGeometry [ geo:asWKT "' + "GEOMETRYCOLLECTION (" * 100_000
        + "POINT (1 1)" + ")" * 100_000 + '"^^geo:wktLiteral ] .\n'),
    "geojson_deep_coordinates": lambda p: p.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "W1", "SA_type": "Wall"}, "geometry": {"type": "Polygon",
                                                                                        "coordinates": []}}]})
        .replace('"coordinates": []', '"coordinates": ' + "[" * 100_000 + "]" * 100_000)),
    "eb_values_20000": lambda p: p.write_text(
        TTL_HEAD + ":SB_x kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:description_geometry_BA :AE ;\n"
        "    kg:EB_parameter_value ( " + " ".join(["0.5"] * 20_000) + " ) .\n"
        ":AE kg:transformation_query kg:SQ_EqualArea ; kg:execute_transformation_on :S .\n:S kg:SA_type kg:Wall .\n"),
    "yaml_deep_nesting": lambda p: p.write_text(
        _scenario_base() + "description: " + "[" * 100_000 + "]" * 100_000 + "\n"),
    "oversize_scenario": lambda p: _sparse(p, MAX_SCENARIO_BYTES + 1),
    "filter_chain_1200": lambda p: p.write_text(_filter_chain(1200)),
    "symlink_out": _symlink_out,
    "symlink_loop": lambda p: p.symlink_to(p.name),
    "geojson_sa_type_5mb": lambda p: p.write_text((SUPPORT / "lab.geojson").read_text().replace(
        '"SA_type": "Wall"', '"SA_type": "' + "W" * 5_000_000 + '"', 1)),
    "turtle_intention_10mb": lambda p: p.write_text(
        TTL_HEAD + ':SB_x kg:execute_EB kg:EB_stop ; kg:EB_parameter_value () ; kg:intention_type "'
        + "A" * 10_000_000 + '" ;\n    kg:description_geometry_BA :AE .\n'
        ":AE kg:transformation_query kg:SQ_EqualArea ; kg:execute_transformation_on :S .\n:S kg:SA_type kg:Goal .\n"),
    "priority_12000": lambda p: p.write_text(
        TTL_HEAD + ":P a kg:PriorityBetweenIntentions ; kg:priority_order ( "
        + " ".join(["kg:NoDamage", "kg:CompleteTask", "kg:Safety", "kg:Progress"] * 3_000) + " ) .\n"),
    "behaviors_3000_times": lambda p: p.write_text(_scenario_base().replace(
        "behaviors: [behaviors.ttl]", "behaviors: [" + ", ".join(["support/behaviors.ttl"] * 3000) + "]")),
    "humans_1000": lambda p: p.write_text(_scenario_base() + "humans:\n" + "".join(
        f"  - {{path: [[{2 + 0.005 * i:.3f}, 2.0], [9.0, 2.0]], radius: 0.2}}\n" for i in range(1000))),
    "obstacle_5000_vertices": lambda p: p.write_text(_scenario_base() + "obstacles:\n  - polygon: [" + ", ".join(
        f"[{5 + 0.3 * __import__('math').cos(k / 800):.6f}, {1.2 + 0.3 * __import__('math').sin(k / 800):.6f}]"
        for k in range(5000)) + "]\n"),
    "events_2000": lambda p: p.write_text(_scenario_base() + "events:\n" + "".join(
        f"  - {{at: {0.01 * i:.2f}, set_goal: G1}}\n" for i in range(2000))),
    "geojson_feature_20001_positions": lambda p: p.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "P1", "SA_type": "Pillar"}, "geometry": {"type": "Polygon",
         "coordinates": [[[round(__import__("math").cos(k / 3183.0), 6), round(__import__("math").sin(k / 3183.0), 6)]
                          for k in range(20_000)] + [[1.0, 0.0]]]}}]})),
    "inference_wide_hierarchy": lambda p: p.write_text(
        TTL_HEAD + "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n"
        + "".join(f":C{i} rdfs:subClassOf kg:Wall .\n" for i in range(6_000))),
    "inference_derived_blowup": lambda p: p.write_text(
        TTL_HEAD + "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n"
        + "".join(f":S{i} rdfs:subClassOf kg:Wall .\n" for i in range(60))
        + ":C " + " ; ".join(f"rdfs:subClassOf :S{i}" for i in range(60)) + " .\n"
        + "".join(f":w{i} a :C .\n" for i in range(6_000))),
}


def _case_path(case: dict, tmp_path: Path) -> Path:
    if "generate" not in case:
        return CORPUS / case["file"]
    path = tmp_path / case["file"]
    path.parent.mkdir(parents=True, exist_ok=True)
    GENERATORS[case["generate"]](path)
    return path


# ------------------------------------------------------------------------------------------------------
# The manifest itself
# ------------------------------------------------------------------------------------------------------

def test_manifest_matches_the_corpus_folder():
    assert SLOW_CASES <= {c["file"] for c in CASES}
    listed = [c["file"] for c in CASES]
    assert len(listed) == len(set(listed)), "a file is listed twice"
    committed = {str(p.relative_to(CORPUS)) for p in CORPUS.rglob("*") if p.is_file()} - {"MANIFEST.yaml"}
    committed = {f for f in committed if not f.startswith("scenarios/support/")}
    generated = {c["file"] for c in CASES if "generate" in c}
    assert committed == set(listed) - generated, "every corpus file is a case in the manifest, and vice versa"
    assert not generated & committed, "generated cases are made at test time, not committed"
    assert {c["generate"] for c in CASES if "generate" in c} == set(GENERATORS)


def test_manifest_entries_are_complete_and_cover_the_issue_list():
    for c in CASES:
        assert c["run"] in ("validate", "scenario") and c["exit"] in (EXIT_INVALID, EXIT_UNREADABLE), c
        assert c["words"] and all(isinstance(w, str) and w for w in c["words"]), c
        assert c["what"] and set(c["covers"]) <= REQUIRED | {"careless", "missing-file"}, c
        assert c["file"].split("/")[0] in ("rdf", "geometry", "behaviors", "scenarios"), c
        assert (c["run"] == "scenario") == c["file"].startswith("scenarios/"), c
    covered = {tag for c in CASES for tag in c["covers"]}
    assert REQUIRED <= covered, f"not covered: {sorted(REQUIRED - covered)}"
    for tag in sorted(ISSUE13):
        n = sum(tag in c["covers"] for c in CASES)
        assert n >= ISSUE13_MIN_CASES, f"issue 13 class {tag} has {n} case(s), needs {ISSUE13_MIN_CASES}"
    for tag in sorted(t for t in REQUIRED if t.startswith("geometry-")):  # each in WKT and in GeoJSON
        suffixes = {Path(c["file"]).suffix for c in CASES if tag in c["covers"] and c["file"].startswith("geometry/")}
        assert {".ttl", ".geojson"} <= suffixes, (tag, suffixes)


def test_support_files_are_valid(capsys):
    """The scenario cases and the `with:` files rely on valid support files: each case has one defect."""
    files = sorted(str(p) for p in SUPPORT.iterdir() if p.suffix != ".yaml")
    assert main(["validate", *files]) == 0, capsys.readouterr().out
    scenario = load_scenario(SUPPORT / "scenario.yaml")
    assert scenario.map == (SUPPORT / "lab.geojson").resolve() and scenario.goals == ("G1",)


# ------------------------------------------------------------------------------------------------------
# Every case
# ------------------------------------------------------------------------------------------------------

#: the cases that take more than ~1.5 s (huge or inference-heavy files): left out of the quick subset
SLOW_CASES = {"rdf/inference_transitive_chain_200.ttl", "rdf/too_many_statements.ttl",
              "rdf/inference_sameas_chain_100.ttl", "behaviors/eb_values_20000.ttl", "rdf/jsonld_list_1e6.jsonld",
              "rdf/priority_12000_items.ttl", "rdf/inference_derived_blowup.ttl"}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c["file"] in SLOW_CASES else c
                                  for c in CASES], ids=[c["file"] for c in CASES])
def test_case(case, tmp_path, capsys):
    path = _case_path(case, tmp_path)
    if case["run"] == "validate":
        _run_validate(case, path, capsys)
    else:
        _run_scenario(case, path)


def _run_validate(case: dict, path: Path, capsys) -> None:
    files = [str(path)] + [str(CORPUS / f) for f in case.get("with", [])]
    with guarded(files, what=f"kgcop validate {case['file']}") as violations:
        rc = main(["validate", *files])
    out, err = capsys.readouterr()
    text = out + err
    assert violations == [], f"network or foreign file access: {violations}"
    assert "Traceback" not in text
    assert rc == case["exit"], f"exit {rc}, expected {case['exit']}:\n{text}"
    _assert_printable(text)
    if rc == EXIT_UNREADABLE:
        assert err.startswith(f"kgcop validate: {path}"), err  # the message starts with the file
        assert "fix:" in err
    else:
        assert out.strip().splitlines()[-1].startswith("NOT OK"), out
        assert f"{path}" in out and "<input>" not in out  # every problem names its file
    for w in case["words"]:
        assert w in text, f"{w!r} not in:\n{text}"
    if "generate" in case:
        return  # the big generated cases take the same path; their second run would only cost time
    # the JSON report says the same, and every problem in it names a file
    with guarded(files, what=f"kgcop validate --format json {case['file']}") as violations:
        rc_json = main(["validate", *files, "--format", "json"])
    data = json.loads(capsys.readouterr().out)
    assert violations == [] and rc_json == rc and data["conforms"] is False
    assert data["problems"] and all(p.get("file") in files for p in data["problems"] if p["severity"] == "error")


#: what a message may not contain: terminal control characters (ESC/OSC sequences clear the screen or
#: hide the fix line), bidirectional overrides, lone surrogates (they cannot be written)
_UNPRINTABLE = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069\ud800-\udfff]")


def _assert_printable(text: str) -> None:
    """Every message is safe to print and of a readable size, whatever the input held."""
    m = _UNPRINTABLE.search(text)
    assert m is None, f"unprintable character {m.group()!r} in: {text[:500]!r}"
    assert len(text) < 20_000, f"a message of {len(text)} characters: {text[:500]!r}"


_KNOWLEDGE: dict[tuple[str, ...], Any] = {}


def _run_scenario(case: dict, path: Path) -> None:
    """What ``kgcop simulate`` does before the first tick: load the scenario, then check what depends on its
    knowledge (priorities, injected BAs, goals; :func:`kgcop.sim.runner.build_loop`). The knowledge of the
    scenario's own files (named by it, so allowed) is compiled once per file set between the two guards."""
    error: KgcopError | None = None
    scenario = None
    with guarded([path], what=f"load_scenario {case['file']}") as violations:
        try:
            scenario = load_scenario(path)
        except KgcopError as exc:
            error = exc
    if error is None:
        files = (str(scenario.map), *(str(b) for b in scenario.behaviors))
        if files not in _KNOWLEDGE:
            _KNOWLEDGE[files] = compile_sources(list(files))
        with guarded([path], what=f"kgcop simulate's checks of {case['file']}") as more:
            try:
                build_loop(scenario, graph=_KNOWLEDGE[files])
            except KgcopError as exc:
                error = exc
        violations = [*violations, *more]
    assert violations == [], f"network or foreign file access: {violations}"
    assert error is not None, f"{case['file']} loaded without error: {scenario}"
    text = str(error)
    assert "Traceback" not in text
    _assert_printable(text)
    assert error.exit_code == case["exit"], f"exit {error.exit_code}, expected {case['exit']}: {text}"
    assert error.problem.file is not None and Path(error.problem.file).name == path.name, text
    assert text.startswith(error.problem.file), text  # the message starts with the scenario file
    for w in case["words"]:
        assert w in text, f"{w!r} not in: {text}"
