"""Issue 7 item 3: fuzzing ``kgcop validate`` and the scenario loader with mutated bundled files.

The seeds are the bundled data files (behaviors in Turtle and JSON-LD, GeoJSON maps, scenarios) and a rich
scenario below. Mutations: byte flips, truncation, token deletion and duplication, numbers swapped for
NaN / 1e308 / -1 / strings / huge integers, inserted snippets (BOM, CR LF, NUL, XML, remote @context, ...),
and, on the parsed JSON / YAML, values replaced, keys deleted, renamed or added. For every example:

* ``kgcop validate`` (through :func:`kgcop.cli.main`) exits 0, 1 or 2, never with a traceback or an
  exception other than :class:`~kgcop.errors.KgcopError` (those become exit codes); exit 1 and 2 name the
  file, and every problem of the JSON report names one;
* :func:`~kgcop.sim.scenario.load_scenario` returns a scenario whose world, laser and injected behavior
  areas can be built, or raises a KgcopError (exit 1 or 2) that names the scenario file;
* nothing hangs (watchdog), and no socket is opened and no other file read (audit hook, tests/_guards.py).

Bounded and reproducible: fixed seed, small ``max_examples``, no example database. For a long local run
set ``KGCOP_FUZZ_EXAMPLES`` (examples per test, e.g. 2000) and optionally ``KGCOP_FUZZ_SEED``.
"""
from __future__ import annotations

import contextlib
import copy
import hashlib
import io as _io
import json
import math
import os
import re
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from _guards import guarded
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import kgcop.knowledge.validate  # noqa: F401  (RDF libraries load their plugins before any file guard)
from kgcop import resources
from kgcop.assembly import compile_sources
from kgcop.cli import main
from kgcop.errors import KgcopError
from kgcop.sim.runner import build_loop
from kgcop.sim.scenario import load_scenario

pytestmark = pytest.mark.slow

DATA = resources.data_dir()
RDF_SEEDS = sorted(p for p in DATA.rglob("*") if p.suffix in (".ttl", ".jsonld", ".geojson"))
SCENARIO_SEEDS = sorted(DATA.glob("scenarios/*.yaml"))
#: the map each behaviors file goes with (validated together in some examples)
COMPANION = {"paper_table1.ttl": "maps/paper_lab.geojson", "paper_table1.jsonld": "maps/paper_lab.geojson",
             "figure2.ttl": "maps/figure2_A.geojson"}

#: a valid scenario using every section, next to the bundled map and behaviors
RICH_SCENARIO = """\
name: fuzz seed
description: every section of the scenario schema
map: ../maps/paper_lab.geojson
behaviors: [../behaviors/paper_table1.ttl]
behavior_subset: [SB_1, SB_2, SB_3]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [2.5, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: holonomic}
goals: [G1, G2]
events:
  - {at: 1.0, laser_dropout: {duration: 0.5}}
  - at: 2.0
    add_behavior_area:
      id: T1
      EB_type: drive
      EB_parameter_type: [translational speed limit, rotational speed limit, direction array]
      EB_parameter_value: [0.5 m/s, 40 deg/s, [1, 0]]
      intention_type: Progress
      coordinates_x: [-0.5, 0.5, 0.5, -0.5]
      coordinates_y: [-0.5, -0.5, 0.5, 0.5]
    frame: robot
    duration: 3.0
  - {at: 4.0, remove_behavior_area: T1}
  - {at: 5.0, set_priority: [NoDamage, CompleteTask, Progress, Safety]}
  - {at: 6.0, set_goal: G2}
humans: [{id: h1, path: [[6, 11], [3, 11]], speed: 0.8, start: 1.0, radius: 0.25, present_before_start: false}]
obstacles: [{id: bin, kind: unknown, polygon: [[12, 10.2], [12.4, 10.2], [12.4, 10.6], [12, 10.6]]}]
laser: {beams: 91, fov_deg: 270, range_max: 10.0, range_min: 0.05, noise_std: 0.01, seed: 3}
expect: {goals_reached: [G1], max_time: 50, min_time: 1, no_collision: true, min_clearance: {pillar: 0.1}}
duration: 60.0
dt: 0.1
"""

_EXAMPLES = int(os.environ.get("KGCOP_FUZZ_EXAMPLES", "0"))
_SEED = int(os.environ.get("KGCOP_FUZZ_SEED", "20230707"))


def fuzz_settings(default_examples: int) -> settings:
    return settings(max_examples=_EXAMPLES or default_examples, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.data_too_large, HealthCheck.large_base_example])


# ------------------------------------------------------------------------------------------------------
# Mutations
# ------------------------------------------------------------------------------------------------------

_TOKEN = re.compile(rb'"(?:[^"\\\n]|\\.)*"|[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?|[\w:@#/.\-]+|\S')
_NUMBER = re.compile(rb"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w.])")
NASTY_NUMBERS = [b"NaN", b"nan", b"Infinity", b"-Infinity", b".nan", b".inf", b"1e308", b"-1e308", b"1e999",
                 b"1.0e+400", b"-1", b"0", b"-0.0", b"1e-320", b"1" + b"0" * 400, b"1" + b"0" * 5000, b"0x1F",
                 b'"x"', b'"40 deg/s"', b'"2 m"', b"null", b"true", b"[]", b"{}", b"[1, 2, 3]"]
SNIPPETS = [b"\xef\xbb\xbf", b"\r\n", b"\x00", b"\t", b"\xff\xfe", b"\x07", b"<!DOCTYPE x [<!ENTITY a 'b'>]>",
            b'"@context": "https://example.org/ctx.jsonld", ', b"owl:imports <https://example.org/x.ttl> ; ",
            b'"@id": 5, ', b"&a *a ", b"!!python/object/apply:os.system [ls] ", b"[" * 60, b"{" * 60, b"(" * 60,
            b'"\\ud800"', b"\\", b"'", b'"', b" .", b";", b",", b":", b"EMPTY", b"GEOMETRYCOLLECTION (",
            b"POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))", b"kg:EB_fly", b"SERVICE <http://192.0.2.1/> { }"]


@st.composite
def byte_mutations(draw: Any, data: bytes) -> bytes:
    """1-4 of: byte flip, truncation, token deletion/duplication, number swap, snippet insertion."""
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "truncate", "delete", "duplicate", "number", "number", "snippet"]))
        if not data:
            break
        if op == "flip":
            i = draw(st.integers(0, len(data) - 1))
            data = data[:i] + bytes([data[i] ^ draw(st.integers(1, 255))]) + data[i + 1:]
        elif op == "truncate":
            data = data[:draw(st.integers(0, len(data) - 1))]
        elif op == "snippet":
            i = draw(st.integers(0, len(data)))
            data = data[:i] + draw(st.sampled_from(SNIPPETS)) + data[i:]
        else:
            spans = [m.span() for m in (_NUMBER if op == "number" else _TOKEN).finditer(data)]
            if not spans:
                continue
            a, b = draw(st.sampled_from(spans))
            if op == "delete":
                data = data[:a] + data[b:]
            elif op == "duplicate":
                data = data[:b] + b" " + data[a:b] + data[b:]
            else:
                data = data[:a] + draw(st.sampled_from(NASTY_NUMBERS)) + data[b:]
    return data


NASTY_VALUES: list[Any] = [math.nan, math.inf, -math.inf, 1e308, -1, 0, 1e-320, 10 ** 400, "", "x", "40 deg/s",
                           "2 m", "-1 m/s", None, True, [], {}, [[[[]]]], [0.5] * 500, [1, 0, 0],
                           {"@context": "https://example.org/c"}, {"@id": 5}, {"@type": 7}, "EB_fly", "Hurry",
                           {"@import": "https://example.org/i"}, [resources.CONTEXT_IRI, "ctx.jsonld"],
                           {"t": {"@id": "https://example.org/t", "@context": "//example.org/s"}},
                           {"@included": [{"@context": "file:///etc/passwd", "@id": "i"}]}, "file:///etc/passwd",
                           "POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))", "../../etc/passwd", "G99", "toward_destination"]


def _slots(doc: Any) -> list[tuple[Any, Any]]:
    """Every (container, key-or-index) in a parsed JSON / YAML document."""
    out: list[tuple[Any, Any]] = []
    stack = [doc]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, v in items:
            out.append((node, k))
            stack.append(v)
    return out


#: what a number (coordinate, parameter, time) is swapped for
NASTY_NUMBER_VALUES: list[Any] = [math.nan, math.inf, -math.inf, 1e308, -1e308, -1, 0, -0.0, 1e-320, 10 ** 400,
                                  "x", "1 m/s", "NaN", None, True, [1, 2]]


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


@st.composite
def tree_mutations(draw: Any, doc: Any) -> Any:
    """1-3 of: swap a number for NaN / 1e308 / -1 / a string, replace any value by a nasty one, delete it,
    duplicate a list item, misspell or add a key."""
    for _ in range(draw(st.integers(1, 3))):
        slots = _slots(doc)
        if not slots:
            break
        op = draw(st.sampled_from(["number", "number", "number", "replace", "replace", "delete", "duplicate",
                                   "rename", "add"]))
        numbers = [(c, k) for c, k in slots if _is_number(c[k])]
        if op == "number" and numbers:
            parent, key = draw(st.sampled_from(numbers))
            parent[key] = copy.deepcopy(draw(st.sampled_from(NASTY_NUMBER_VALUES)))
            continue
        parent, key = draw(st.sampled_from(slots))
        if op in ("number", "replace"):
            parent[key] = copy.deepcopy(draw(st.sampled_from(NASTY_VALUES)))
        elif op == "delete":
            del parent[key]
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(parent[key]))
        elif op == "rename" and isinstance(parent, dict) and isinstance(key, str) and key:
            i = draw(st.integers(0, len(key) - 1))
            parent[key[:i] + key[i + 1:] or "_"] = parent.pop(key)
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["extra", "@context", "@id", "robto", "SA_typ", "unit"]))] = \
                copy.deepcopy(draw(st.sampled_from(NASTY_VALUES)))
    return doc


# ------------------------------------------------------------------------------------------------------
# Oracles
# ------------------------------------------------------------------------------------------------------

def check_validate(paths: list[Path], as_json: bool) -> int:
    files = [str(p) for p in paths]
    out, err = _io.StringIO(), _io.StringIO()
    with guarded(files, what=f"kgcop validate {paths[0].name}") as violations, \
            contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["validate", *files, *(["--format", "json"] if as_json else [])])
    stdout, stderr = out.getvalue(), err.getvalue()
    assert violations == [], violations
    assert rc in (0, 1, 2), (rc, stdout, stderr)
    assert "Traceback" not in stdout + stderr
    if as_json:
        data = json.loads(stdout)
        assert data["conforms"] is (rc == 0)
        assert all(p.get("file") in files for p in data["problems"] if p["severity"] == "error"), data
        if rc:
            assert data["problems"]
    elif rc == 1:
        assert files[0] in stdout or any(f in stdout for f in files[1:])
        assert "<input>" not in stdout and stdout.strip().splitlines()[-1].startswith("NOT OK"), stdout
    elif rc == 2:
        assert stderr.startswith("kgcop validate: ") and any(f in stderr for f in files), stderr
    return rc


_KNOWLEDGE: dict[bytes, Any] = {}


def check_scenario(path: Path) -> int:
    with guarded([path], what=f"load_scenario {path.name}") as violations:
        try:
            sc = load_scenario(path)
        except KgcopError as exc:
            assert violations == [], violations
            assert exc.exit_code in (1, 2)
            text = str(exc)
            assert "Traceback" not in text and exc.problem.file == str(path.resolve()), text
            return exc.exit_code
        # a loaded scenario is usable: its world and laser can be built
        sc.build_world()
        sc.build_laser()
    assert violations == [], violations
    # ... and kgcop simulate's checks against its knowledge (priorities, injected BAs, goals) end in a loop or
    # a clean error; the knowledge of the files it names is compiled outside the guard, once per content
    files = [sc.map, *sc.behaviors]
    key = hashlib.sha256(b"\0".join(str(f).encode() + b"\1" + f.read_bytes() for f in files)).digest()
    if key not in _KNOWLEDGE:
        try:
            _KNOWLEDGE[key] = compile_sources([str(f) for f in files])
        except KgcopError:
            _KNOWLEDGE[key] = None
    if _KNOWLEDGE[key] is None:
        return 1
    with guarded([path], what=f"checks of {path.name}") as violations:
        try:
            build_loop(sc, graph=_KNOWLEDGE[key])
        except KgcopError as exc:
            text = str(exc)
            assert "Traceback" not in text and exc.problem.file == str(path.resolve()), text
            return exc.exit_code
    assert violations == [], violations
    return 0


@pytest.fixture
def scenario_tree(tmp_path: Path) -> Path:
    """scenarios/ holding maps/ and behaviors/ with copies of the bundled files the seeds name (a scenario
    reads its own folder only: the seeds' ../maps/ become maps/, see :func:`_scenario_seeds`)."""
    for rel in ("maps/paper_lab.geojson", "behaviors/paper_table1.ttl"):
        (tmp_path / "scenarios" / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(DATA / rel, tmp_path / "scenarios" / rel)
    return tmp_path


def _scenario_seeds() -> list[tuple[str, bytes]]:
    seeds = [(p.name, p.read_bytes()) for p in SCENARIO_SEEDS] + [("rich.yaml", RICH_SCENARIO.encode())]
    return [(name, data.replace(b"../maps/", b"maps/").replace(b"../behaviors/", b"behaviors/"))
            for name, data in seeds]


def test_seeds_are_valid(scenario_tree):
    """The oracles must see valid seeds pass, or mutations would prove nothing."""
    assert len(RDF_SEEDS) >= 6 and SCENARIO_SEEDS
    for p in RDF_SEEDS:
        assert check_validate([p], as_json=False) == 0, p
    for name, data in _scenario_seeds():
        (scenario_tree / "scenarios" / name).write_bytes(data)
        assert check_scenario(scenario_tree / "scenarios" / name) == 0, name


# ------------------------------------------------------------------------------------------------------
# Fuzz tests
# ------------------------------------------------------------------------------------------------------

_rdf_seed = st.sampled_from(RDF_SEEDS)


@seed(_SEED)
@fuzz_settings(60)
@given(data=st.data(), src=_rdf_seed, with_map=st.booleans(), as_json=st.booleans())
def test_validate_survives_byte_mutations(tmp_path, data, src, with_map, as_json):
    path = tmp_path / src.name
    path.write_bytes(data.draw(byte_mutations(src.read_bytes()), label="mutated"))
    extra = [DATA / COMPANION[src.name]] if with_map and src.name in COMPANION else []
    check_validate([path, *extra], as_json)


@seed(_SEED)
@fuzz_settings(60)
@given(data=st.data(), src=st.sampled_from([p for p in RDF_SEEDS if p.suffix != ".ttl"]), as_json=st.booleans())
def test_validate_survives_json_tree_mutations(tmp_path, data, src, as_json):
    doc = data.draw(tree_mutations(json.loads(src.read_text(encoding="utf-8"))), label="mutated")
    path = tmp_path / src.name
    path.write_text(json.dumps(doc, allow_nan=True), encoding="utf-8")
    check_validate([path], as_json)


@seed(_SEED)
@fuzz_settings(150)
@given(data=st.data(), src=st.sampled_from(_scenario_seeds()))
def test_scenario_loader_survives_byte_mutations(scenario_tree, data, src):
    name, raw = src
    path = scenario_tree / "scenarios" / name
    path.write_bytes(data.draw(byte_mutations(raw), label="mutated"))
    check_scenario(path)


@seed(_SEED)
@fuzz_settings(200)
@given(data=st.data(), src=st.sampled_from(_scenario_seeds()))
def test_scenario_loader_survives_yaml_tree_mutations(scenario_tree, data, src):
    name, raw = src
    doc = data.draw(tree_mutations(yaml.safe_load(raw)), label="mutated")
    path = scenario_tree / "scenarios" / name
    path.write_text(yaml.safe_dump(doc, allow_unicode=True), encoding="utf-8")
    check_scenario(path)
