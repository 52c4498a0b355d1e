"""Issue 13 ("Hardening v2"): hostile and malformed inputs that got through, one test per reported problem.

The bad files themselves are corpus cases (``tests/corpus/MANIFEST.yaml``, the ``issue 13`` section); the
tests here check the behaviour that matters beyond the message: a rule is applied or refused (never
dropped), the simulator counts a collision with a body the controller could not see, the deadline holds
under perception load, the working directory has no effect, outputs are checked before a run.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from kgcop.assembly import build_behavior_map
from kgcop.knowledge import io

CORPUS = Path(__file__).parent / "corpus"
SUPPORT = CORPUS / "scenarios" / "support"
CTX = "https://w3id.org/kgcop/context.jsonld"


def _no_enter_sbs(prefix: str) -> list[dict]:
    """SB13-like no-enter SBs for walls and pillars, in the paper's JSON structure."""
    out = []
    for cls in ("Wall", "Pillar"):
        out += [{"@id": f"SB_{prefix}_{cls}", "properties": {"EB_parameter_value": [], "intention_type": "NoDamage"},
                 "relations": {"execute_EB": "EB_no_enter", "description_geometry_BA": f"AE_{prefix}_{cls}"}},
                {"@id": f"AE_{prefix}_{cls}", "properties": {"transformation_parameter_value": [0.05]},
                 "relations": {"transformation_query": "SQ_BufferArea", "execute_transformation_on": f"SA_{cls}"}},
                {"@id": f"SA_{cls}", "properties": {"SA_type": cls, "displaceable": False}}]
    return out


# ------------------------------------------------------------------------------------------------------
# JSON-LD named graphs and other constructs that made statements disappear
# ------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", ["nested", "top_level", "graph_container"])
def test_no_enter_sbs_in_a_named_graph_make_no_enter_areas(tmp_path, shape):
    """Before: the no-enter SBs inside a named graph were dropped, the behavior map had no no-enter area
    and the simulated robot drove into a bin with exit 0. Now named graphs are merged into the one graph."""
    sbs = _no_enter_sbs(shape)
    if shape == "nested":
        doc = {"@context": CTX, "@graph": [{"@id": "safety_rules", "@graph": sbs}]}
    elif shape == "top_level":
        doc = {"@context": CTX, "@id": "safety_rules", "@graph": sbs}
    else:
        doc = {"@context": [CTX, {"rules": {"@id": "kg:label", "@container": ["@graph", "@id"]}}],
               "@graph": [{"@id": "bundle", "rules": {"safety": sbs}}]}
    f = tmp_path / "rules.jsonld"
    f.write_text(json.dumps(doc))
    bm = build_behavior_map([str(SUPPORT / "lab.geojson"), str(f)])
    no_enter = {b.semantic_behavior for b in bm.bas if b.EB_type == "no_enter"}
    assert no_enter == {f"SB_{shape}_Wall", f"SB_{shape}_Pillar"}
    sources = {s for b in bm.bas if b.EB_type == "no_enter" for s in b.source_sas}
    assert sources == {"W_south", "W_north", "P1"}


def test_named_graph_gives_the_same_graph_as_the_default_graph(tmp_path):
    from rdflib.compare import isomorphic

    sbs = _no_enter_sbs("x")
    plain, named = tmp_path / "plain.jsonld", tmp_path / "named.jsonld"
    plain.write_text(json.dumps({"@context": CTX, "@graph": sbs}))
    named.write_text(json.dumps({"@context": CTX, "@graph": [{"@id": "g", "@graph": sbs}]}))
    a, b = io.load_file(plain), io.load_file(named)
    assert len(a) > 20 and isomorphic(a, b)
    assert [c.identifier for c in b.store.contexts()] == [b.identifier]  # nothing left in another graph


def test_node_whose_properties_produce_no_statement_is_refused(tmp_path):
    """The last line of defence (_check_nodes_kept): a node with properties that yields no statement."""
    from rdflib import Graph

    from kgcop.errors import UnreadableInput

    doc = {"@context": CTX, "@graph": [{"@id": "SB_gone", "execute_EB": "EB_stop"}]}
    with pytest.raises(UnreadableInput, match="SB_gone") as exc:
        io._check_nodes_kept(io._make_self_contained(doc, "f.jsonld"), Graph(), "f.jsonld", io.APP)
    assert "produced no statement" in str(exc.value)


# ------------------------------------------------------------------------------------------------------
# Walls and pillars without area
# ------------------------------------------------------------------------------------------------------

_NO_ENTER_WALLS = """
:SB_walls kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;
    kg:description_geometry_BA :AE_walls .
:AE_walls kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
    kg:execute_transformation_on :SA_wall .
:SA_wall kg:SA_type kg:Wall ; kg:displaceable false .
"""


def _line_wall_scenario(tmp_path: Path) -> Path:
    """The support scenario with a wall drawn as a line across the lane at x = 6 and a no-enter SB on walls."""
    lab = json.loads((SUPPORT / "lab.geojson").read_text())
    lab["features"].append({"type": "Feature", "properties": {"id": "W_cross", "SA_type": "Wall"},
                            "geometry": {"type": "LineString", "coordinates": [[6, -0.4], [6, 2.9]]}})
    (tmp_path / "lab.geojson").write_text(json.dumps(lab))
    (tmp_path / "behaviors.ttl").write_text((SUPPORT / "behaviors.ttl").read_text() + _NO_ENTER_WALLS)
    scn = tmp_path / "scenario.yaml"
    scn.write_text((SUPPORT / "scenario.yaml").read_text().replace("duration: 30.0", "duration: 14.0"))
    return scn


def test_a_wall_drawn_as_a_line_is_refused_before_the_run(tmp_path, capsys):
    """Before: validate OK, no no-enter area, the robot drove through the wall; summary: 0 collisions, exit 0."""
    from kgcop.cli import main

    scn = _line_wall_scenario(tmp_path)
    assert main(["validate", str(tmp_path / "lab.geojson"), str(tmp_path / "behaviors.ttl")]) == 1
    out = capsys.readouterr().out
    assert "node W_cross" in out and "drawn as a LineString, which has no area" in out
    assert main(["simulate", str(scn), "--out", str(tmp_path / "run"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "lab.geojson" in err and "node W_cross" in err and "fix: draw it as a polygon" in err
    assert not (tmp_path / "run").exists()  # refused before the run


def test_the_simulator_counts_collisions_with_a_body_the_controller_ignored(tmp_path):
    """The simulator's ground truth does not depend on what the controller could see: given a graph that
    bypasses the loaders' check, the line wall is still a solid body and the run reports the collision."""
    from kgcop.knowledge import graph as kgraph
    from kgcop.sim.runner import map_obstacles, run_scenario
    from kgcop.sim.scenario import load_scenario

    scn = load_scenario(_line_wall_scenario(tmp_path))
    g = kgraph.merge(kgraph.load_parts([scn.map, *scn.behaviors]))
    kgraph.expand(g)                                       # no checks.refuse: what a buggy caller might do
    with pytest.warns(UserWarning, match="EqualArea of a LineString has no area"):
        result = run_scenario(scn, graph=g, progress=False, wall_clock=False)
    bodies = {o.id: o for o in map_obstacles(result.behavior_map)}
    assert bodies["W_cross"].polygon.area > 0
    col = result.summary["collisions"]
    assert col["ticks"] > 0 and "W_cross" in col["by_id"], col


# ------------------------------------------------------------------------------------------------------
# Filtered-SA expressions that are not trees
# ------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("case, words", [
    ("filter_diamond_40.ttl", "expands to more than 256 filtered SAs (40 levels)"),
    ("filter_chain_33.ttl", "is 33 levels deep"),
])
def test_the_compiler_refuses_filter_expressions_beyond_the_bounds(case, words):
    """Before: the 40-level diamond expanded 2^40 nodes in behavior-map (1.4 GiB after 60 s)."""
    from kgcop.errors import InvalidInput

    with pytest.raises(InvalidInput, match=r"node SB_x") as exc:
        build_behavior_map([str(SUPPORT / "lab.geojson"), str(CORPUS / "behaviors" / case)])
    assert words in str(exc.value)


def test_a_chain_of_1200_filters_is_refused_without_a_recursion_error(tmp_path):
    """Before: a RecursionError traceback inside rdflib's property-path evaluation."""
    import test_corpus

    from kgcop.errors import InvalidInput

    f = tmp_path / "chain.ttl"
    f.write_text(test_corpus._filter_chain(1200))
    with pytest.raises(InvalidInput, match="is 1200 levels deep; kgcop allows 32"):
        build_behavior_map([str(SUPPORT / "lab.geojson"), str(f)])


def test_a_filter_expression_within_the_bounds_compiles(tmp_path):
    import test_corpus

    f = tmp_path / "chain.ttl"
    f.write_text(test_corpus._filter_chain(32))
    bm = build_behavior_map([str(SUPPORT / "lab.geojson"), str(f)])
    assert bm.semantic_behaviors == ["SB_x"]


# ------------------------------------------------------------------------------------------------------
# Inference blow-up
# ------------------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_inference_refusal_names_the_file_for_every_loader_and_leaves_the_cache_usable(tmp_path):
    """Before: validate ran for 35 s (sameAs chain) without a word; behavior-map the same."""
    from kgcop.knowledge import graph as kgraph

    chain = CORPUS / "rdf" / "inference_sameas_chain_100.ttl"
    with pytest.raises(kgraph.InferenceTooLarge, match="owl:sameAs") as exc:
        build_behavior_map([str(SUPPORT / "lab.geojson"), str(chain)])
    assert exc.value.problem.file == str(chain) and exc.value.exit_code == 2
    with pytest.raises(kgraph.InferenceTooLarge, match="253 levels deep"):
        kgraph.load_application([CORPUS / "rdf" / "inference_subclass_chain_250.ttl"])
    # a refused closure leaves nothing behind: rdflib's literal conversions (owlrl swaps them during a
    # closure) and the TBox cache are as before, and the next load infers as before
    from rdflib import XSD, Literal

    assert Literal("0.4e0", datatype=XSD.double).toPython() == 0.4
    assert isinstance(Literal("0.4e0", datatype=XSD.double).toPython(), float)
    bm = build_behavior_map([str(SUPPORT / "lab.geojson"), str(SUPPORT / "behaviors.ttl")])
    assert {b.semantic_behavior for b in bm.bas} >= {"SB2"}


def test_a_hierarchy_within_the_bounds_is_inferred(tmp_path):
    from rdflib.namespace import RDF

    from kgcop.knowledge import graph as kgraph
    from kgcop.knowledge.vocab import APP, KG

    depth = kgraph.MAX_CLASS_DEPTH - 2          # kg:Wall and kg:SemanticAnnotation above the chain
    f = tmp_path / "deep.ttl"
    f.write_text("@prefix : <https://w3id.org/kgcop/app/> .\n@prefix kg: <https://w3id.org/kgcop#> .\n"
                 "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n"
                 + "".join(f":C{i + 1} rdfs:subClassOf :C{i} .\n" for i in range(depth - 1))
                 + ":C0 rdfs:subClassOf kg:Wall .\n"
                 + f":w a :C{depth - 1} .\n")
    g = kgraph.load_application([f])
    assert (APP.w, RDF.type, KG.Wall) in g and (APP.w, RDF.type, APP.C0) in g


@pytest.mark.slow
def test_the_owlrl_bound_counts_rule_applications_not_seconds(monkeypatch):
    """The refusal does not depend on the machine's speed: with no time budget at all it still comes."""
    from kgcop.knowledge import graph as kgraph

    monkeypatch.setattr(kgraph, "INFERENCE_TIME_BUDGET", 1e9)
    with pytest.raises(kgraph.InferenceTooLarge, match="rule applications"):
        kgraph.load_application([CORPUS / "rdf" / "inference_transitive_chain_200.ttl"])


# ------------------------------------------------------------------------------------------------------
# Scenario size and perception load
# ------------------------------------------------------------------------------------------------------

def _support_loop():
    from kgcop.sim.runner import build_loop
    from kgcop.sim.scenario import load_scenario

    scn = load_scenario(SUPPORT / "scenario.yaml")
    loop = build_loop(scn)
    loop.set_destination(scn.goals[0])
    return scn, loop


def test_a_flood_of_human_detections_is_cut_to_the_nearest():
    """Before: 1,000 detections made every tick take 124 ms (and, the deadline measured around the
    controller only, no fallback fired). Now the loop uses the nearest LoopSettings.max_humans."""
    import numpy as np

    from kgcop.runtime.state import DetectedHuman, Perception, RobotState

    scn, loop = _support_loop()
    x, y, th = scn.robot.start
    near = [DetectedHuman(id=f"near{i}", x=x + 2.0 + 0.5 * i, y=y, radius=0.2) for i in range(3)]
    far = [DetectedHuman(id=f"far{i}", x=x + 30.0 + 0.01 * i, y=y + 20.0, radius=0.2) for i in range(997)]
    scan = np.array([[x + 8.0, y + 1.0]])
    _, diag = loop.tick(RobotState(x=x, y=y, theta=th, stamp=0.0),
                        Perception(stamp=0.0, scan=scan, humans=far + near), 0.0)
    n = loop.settings.max_humans
    humans = [sa.id for sa in loop.behavior_map.store.displaceable if sa.id.startswith("human_")]
    assert len(humans) == n and {"human_near0", "human_near1", "human_near2"} <= set(humans)
    assert f"humans: {1000 - n} detection(s) beyond the {n} nearest dropped" in diag.rejected


def test_a_flood_of_laser_points_is_cut_to_the_nearest():
    import numpy as np

    from kgcop.runtime.state import Perception, RobotState

    scn, loop = _support_loop()
    x, y, th = scn.robot.start
    rng = np.random.default_rng(1)
    far = np.c_[rng.uniform(20, 30, 60_000), rng.uniform(20, 30, 60_000)]
    close = np.array([[x + 1.5, y + 0.1], [x + 1.5, y - 0.1]])   # an unknown obstacle ahead
    _, diag = loop.tick(RobotState(x=x, y=y, theta=th, stamp=0.0),
                        Perception(stamp=0.0, scan=np.r_[far, close], humans=()), 0.0)
    n = loop.settings.max_scan_points
    assert f"laser: {60_002 - n} point(s) beyond the {n} nearest dropped" in diag.rejected
    laser = loop.behavior_map.store.get("unclassified_laserpoints").geometry
    assert laser.distance(__import__("shapely").Point(x + 1.5, y)) < 0.2   # the nearby obstacle is kept


def test_a_behaviors_file_named_many_times_is_read_once(tmp_path):
    """Before: a 69 KB scenario naming one file 3,000 times parsed it 3,000 times (> 60 s, 1.2 GiB)."""
    from kgcop.sim.scenario import load_scenario

    for name in ("lab.geojson", "behaviors.ttl"):
        (tmp_path / name).write_text((SUPPORT / name).read_text())
    (tmp_path / "sub").mkdir()
    scn = tmp_path / "s.yaml"
    scn.write_text((SUPPORT / "scenario.yaml").read_text().replace(
        "behaviors: [behaviors.ttl]", "behaviors: [behaviors.ttl, ./behaviors.ttl, sub/../behaviors.ttl]"))
    s = load_scenario(scn)
    assert s.behaviors == ((tmp_path / "behaviors.ttl").resolve(),)


# ------------------------------------------------------------------------------------------------------
# The working directory has no effect: ./ipopt.opt, ./matplotlibrc
# ------------------------------------------------------------------------------------------------------

def test_an_ipopt_opt_in_the_working_directory_has_no_effect(tmp_path, monkeypatch):
    """Before: IPOPT read ./ipopt.opt on every solve; this one made it write its log to any path and
    flipped the objective (the robot dithered into a no-progress stop)."""
    import numpy as np

    from kgcop.runtime.mpc import MPC, MPCSettings, RobotLimits
    from kgcop.runtime.safety import Controller, ControllerSettings, SafetySettings

    scn, loop = _support_loop()
    bas = loop.behavior_map.bas_near(__import__("shapely").Point(scn.robot.start[:2]).buffer(5.0))
    x, y, th = scn.robot.start

    def solve() -> tuple[list[float], int]:
        mpc = MPC(MPCSettings(max_wall_time=10.0))
        ctl = Controller(loop.controller.spec, settings=ControllerSettings(   # no deadline: a build
            mpc=mpc.settings, robot=RobotLimits(), safety=SafetySettings(time_budget=10.0)), mpc=mpc)
        cmd, diag = ctl.step((x, y, th), bas, scn.priority)
        assert diag["fallback"] is None, diag["fallback"]
        return cmd.to_list(), diag["solver_iterations"]

    clean = solve()
    log = tmp_path / "leak.log"
    (tmp_path / "ipopt.opt").write_text(f"output_file {log}\nfile_print_level 5\nobj_scaling_factor -1\n"
                                        "print_level 12\n")
    monkeypatch.chdir(tmp_path)
    hostile = solve()
    assert not log.exists(), "IPOPT read ./ipopt.opt"
    assert hostile[1] == clean[1] and np.allclose(hostile[0], clean[0], atol=1e-9)


_FIGURE_SCRIPT = """
import functools, sys
from kgcop.assembly import build_behavior_map
from kgcop.plot import save_behavior_map_png
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario
from kgcop.sim import figures
support, out = sys.argv[1], sys.argv[2]
bm = build_behavior_map([support + "/lab.geojson", support + "/behaviors.ttl"])
save_behavior_map_png(out + "/bm.png", bm, bm.bas, title="bm")
scn = load_scenario(support + "/scenario.yaml")
import dataclasses
res = run_scenario(dataclasses.replace(scn, duration=0.5), progress=False, frame_every=2, wall_clock=False)
figures.save_trajectory_png(out + "/trajectory.png", res)
"""


@pytest.mark.slow
def test_a_matplotlibrc_in_the_working_directory_has_no_effect(tmp_path):
    """matplotlib reads ./matplotlibrc when it is imported: a hostile one must not change kgcop's figures
    (nor start LaTeX through text.usetex). Fresh interpreters, one in a clean folder, one beside the file."""
    import os
    import subprocess
    import sys

    import numpy as np
    from matplotlib.image import imread

    repo = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(repo), os.environ.get("PYTHONPATH", "")]),
           "MPLCONFIGDIR": str(tmp_path / "mplconfig")}
    outputs = {}
    hostile = ("figure.facecolor: red\nsavefig.facecolor: red\naxes.facecolor: black\nlines.linewidth: 30\n"
               "font.size: 40\nsavefig.dpi: 12\nfigure.dpi: 12\ntext.usetex: True\npatch.edgecolor: yellow\n"
               "image.cmap: gray\n")
    for name, rc in (("clean", None), ("hostile", hostile)):
        cwd = tmp_path / name
        cwd.mkdir()
        if rc:
            (cwd / "matplotlibrc").write_text(rc)
        subprocess.run([sys.executable, "-c", _FIGURE_SCRIPT, str(SUPPORT), str(cwd)], cwd=cwd, env=env,
                       check=True, capture_output=True, timeout=120)
        outputs[name] = {f: imread(cwd / f) for f in ("bm.png", "trajectory.png")}
    for f in ("bm.png", "trajectory.png"):
        a, b = outputs["clean"][f], outputs["hostile"][f]
        assert a.shape == b.shape and np.array_equal(a, b), f


# ------------------------------------------------------------------------------------------------------
# Clean errors
# ------------------------------------------------------------------------------------------------------

def test_printable_escapes_control_characters_and_cuts_long_values():
    from kgcop.errors import InvalidInput, printable

    assert printable("Wall\x1b[2J\x1b]0;owned\x07\u202e\ud800") == "Wall\\x1b[2J\\x1b]0;owned\\x07\\u202e\\ud800"
    assert printable("two\nlines") == "two\nlines"
    long = printable("class 'W" + "W" * 10_000_000 + "' is unknown")
    assert len(long) < 400 and "characters]..." in long and long.endswith("' is unknown")
    text = str(InvalidInput("unknown class \x1b[8m" + "x" * 5000, file="m\x1b.ttl", node="W\x07", fix="\x9b2J"))
    assert not any(ord(c) < 32 and c != "\n" or 0x7f <= ord(c) <= 0x9f for c in text) and len(text) < 600


def test_the_cli_survives_a_terminal_that_cannot_encode(tmp_path, monkeypatch):
    """A non-UTF-8 terminal (or a lone surrogate that slipped through) must not end in UnicodeEncodeError."""
    import io as _io
    import sys

    from kgcop.cli import main

    raw = _io.BytesIO()
    monkeypatch.setattr(sys, "stdout", _io.TextIOWrapper(raw, encoding="ascii"))
    f = CORPUS / "geometry" / "wkt_wall_sliver.ttl"
    assert main(["validate", str(f)]) == 1      # the message holds "m²"
    sys.stdout.flush()
    assert b"m\\xb2" in raw.getvalue()


def test_simulate_checks_its_output_folder_before_the_run(tmp_path, capsys):
    """Before: the whole simulation ran, then a FileExistsError traceback."""
    from kgcop.cli import main

    afile = tmp_path / "out"
    afile.write_text("not a folder")
    assert main(["simulate", str(SUPPORT / "scenario.yaml"), "--out", str(afile), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "option --out" in err and "is a file, not a folder" in err and "Traceback" not in err
    assert main(["simulate", str(SUPPORT / "scenario.yaml"), "--out", str(afile / "sub"), "--no-progress"]) == 2
    assert "lies under" in capsys.readouterr().err


@pytest.mark.parametrize("robot, words", [
    ("1e300,1,0", "X = 1e+300 m is beyond the bound of 1e+12 m"),
    ("1,\u0663,0", "is not a number (write ASCII digits"),
    ("1,1,nan", "is not a finite number"),
    ("1,1", "is not X,Y,THETA"),
])
def test_a_bad_robot_pose_names_the_real_problem(robot, words, tmp_path, capsys):
    """Before: --robot 1e300,... said "SA robot: geometry is empty"."""
    from kgcop.cli import main

    common = ["--map", str(SUPPORT / "lab.geojson"), "--behaviors", str(SUPPORT / "behaviors.ttl"), "--robot", robot]
    assert main(["cop", *common]) == 1
    err = capsys.readouterr().err
    assert "option --robot" in err and words in err
    with pytest.raises(SystemExit) as exc:               # argparse refuses it for behavior-map
        main(["behavior-map", *common, "--out", str(tmp_path / "bm.geojson")])
    assert exc.value.code == 2 and words in capsys.readouterr().err


@pytest.mark.parametrize("command", ["behavior-map", "cop"])
def test_a_bad_goal_is_an_error_of_the_option_not_of_the_map(command, tmp_path, capsys):
    """Before: --goal Feature was "located" in the map file by its text (lab.geojson, line 2)."""
    from kgcop.cli import main

    args = [command, "--map", str(SUPPORT / "lab.geojson"), "--behaviors", str(SUPPORT / "behaviors.ttl"),
            "--goal", "Feature"]
    args += ["--out", str(tmp_path / "bm.geojson")] if command == "behavior-map" else ["--robot", "1,1.25,0"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"kgcop {command}: option --goal: 'Feature': no SA with id 'Feature'"), err
    assert "lab.geojson" not in err and "fix: name a Goal of the map: G1" in err


_START = {
    "wall": ("start: [5.0, -0.4, 0.0]", "", "inside the wall W_south"),
    "pillar": ("start: [5.2, 2.2, 0.0]", "", "inside the pillar P1"),
    "obstacle": ("start: [1.0, 1.25, 0.0]",
                 "obstacles: [{id: bin, polygon: [[0.8, 1.0], [1.3, 1.0], [1.3, 1.5], [0.8, 1.5]]}]\n",
                 "inside the obstacle bin"),
    "no_enter": ("start: [5.7, 2.0, 0.0]", "", "inside the no-enter area SB_ne/P1/0 (of SB_ne on P1)"),
}


@pytest.mark.parametrize("where", sorted(_START))
def test_a_robot_that_starts_inside_a_body_or_a_no_enter_area_is_refused(where, tmp_path, capsys):
    from kgcop.cli import main

    start, extra, words = _START[where]
    for name in ("lab.geojson", "behaviors.ttl"):
        (tmp_path / name).write_text((SUPPORT / name).read_text())
    with (tmp_path / "behaviors.ttl").open("a") as f:
        f.write(":SB_ne kg:execute_EB kg:EB_no_enter ; kg:EB_parameter_value () ; kg:intention_type kg:NoDamage ;\n"
                "    kg:description_geometry_BA :AE_ne .\n:AE_ne kg:transformation_query kg:SQ_BufferArea ;\n"
                "    kg:transformation_parameter_value ( 0.5 ) ; kg:execute_transformation_on :SA_pillar .\n"
                ":SA_pillar kg:SA_type kg:Pillar ; kg:displaceable false .\n")
    scn = tmp_path / "s.yaml"
    scn.write_text((SUPPORT / "scenario.yaml").read_text().replace("start: [1.0, 1.25, 0.0]", start) + extra)
    assert main(["simulate", str(scn), "--out", str(tmp_path / "run"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert f"{scn}, node robot.start: the robot starts at" in err and words in err, err
    assert not (tmp_path / "run").exists()


def test_a_robot_that_starts_in_free_space_runs(tmp_path):
    """The start check does not refuse the bundled start (next to, not inside, the walls' areas)."""
    import dataclasses

    from kgcop.sim.runner import run_scenario
    from kgcop.sim.scenario import load_scenario

    scn = load_scenario(SUPPORT / "scenario.yaml")
    res = run_scenario(dataclasses.replace(scn, duration=0.3), progress=False)
    assert len(res.records) == 3
