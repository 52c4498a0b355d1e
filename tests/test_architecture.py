"""The seam between knowledge and runtime, and the one way to assemble a controller.

* ``kgcop.runtime`` never imports an RDF library (checked in a fresh interpreter, every runtime module);
* only :mod:`kgcop.assembly` constructs a :class:`~kgcop.runtime.safety.Controller` inside the package;
* control knowledge and intentions written in an application file reach every command: a new elementary
  behavior with its EB control changes what ``kgcop cop`` prints and how ``kgcop simulate`` drives; a new
  intention is accepted in a priority on the command line.
"""
from __future__ import annotations

import ast
import json
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import kgcop
import kgcop.runtime
from kgcop.cli import main
from kgcop.testing import MapBuilder, rect

PACKAGE = Path(kgcop.__file__).parent
RDF_LIBRARIES = ("rdflib", "pyshacl", "owlrl", "pyoxigraph", "oxrdflib")


def test_the_runtime_never_imports_an_rdf_library():
    modules = sorted(m.name for m in pkgutil.iter_modules(kgcop.runtime.__path__, "kgcop.runtime."))
    assert {"kgcop.runtime.loop", "kgcop.runtime.behavior_map", "kgcop.runtime.mpc"} <= set(modules)
    code = textwrap.dedent(f"""
        import importlib, sys
        for m in {modules!r}:
            importlib.import_module(m)
        import kgcop.runtime
        for name in kgcop.runtime.__all__:
            getattr(kgcop.runtime, name)
        bad = sorted(m for m in sys.modules if m.split(".")[0] in {RDF_LIBRARIES!r} or m.startswith("kgcop.knowledge"))
        print(",".join(bad))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"the runtime imported {out.stdout.strip()}"


def test_the_public_api_is_declared_and_importable():
    assert {"assemble", "validate", "ControlLoop", "BehaviorMap", "RobotState", "Perception", "Command",
            "BehaviorArea", "COP", "Knowledge", "RobotDescription"} <= set(kgcop.__all__)
    for name in kgcop.__all__:
        assert getattr(kgcop, name) is not None, name


def test_only_assemble_constructs_a_controller():
    makers = []
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "Controller":
                makers.append(str(path.relative_to(PACKAGE)))
    assert makers == ["assembly.py"], makers


# ------------------------------------------------------------------------- control knowledge from a file
CREEP = """\
@prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .

# a new elementary behavior, written by the application: drive along the lane, but creep
:EB_creep a kg:ElementaryBehavior ; rdfs:label "creep" ; kg:EB_type "creep" ;
    kg:EB_parameter_type ( kg:TranslationalSpeedLimit kg:RotationalSpeedLimit kg:DirectionArray ) .
:EBControl_creep a kg:EBControl ; kg:controls :EB_creep ;
    kg:objectives ( kg:AlignDirection kg:MaximizeTranslationalSpeed ) ;
    kg:constraints ( kg:SpeedLimitTrans kg:SpeedLimitRot ) .
:BA_creep a kg:BehaviorAreaType ; kg:of_EB :EB_creep .
:Monitor_creep a kg:Monitor ; kg:FSQ kg:Intersects ; kg:first_argument :BA_creep ; kg:second_argument kg:SA_robot .

:SB_stop kg:execute_EB kg:EB_stop ; kg:intention_type kg:CompleteTask ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
        kg:execute_transformation_on [ kg:SA_type kg:Destination ; kg:displaceable false ] ] .
:SB_creep kg:execute_EB :EB_creep ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "0.25 m/s" "40 deg/s" "toward_destination" ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:transformation_parameter_value () ;
        kg:execute_transformation_on [ kg:SA_type kg:Lane ; kg:displaceable false ] ] .
"""


@pytest.fixture
def creep_world(tmp_path: Path) -> dict[str, Path]:
    m = (MapBuilder().lane("L1", rect(0, 0, 12, 2.5), direction=(1, 0)).goal("G1", rect(9, 0, 11, 2.5))
         .walls_around(rect(0, 0, 12, 2.5)))
    paths = {"map": m.write(tmp_path / "map.geojson"), "sbs": tmp_path / "creep.ttl"}
    paths["sbs"].write_text(CREEP)
    paths["scenario"] = tmp_path / "creep.yaml"
    paths["scenario"].write_text(textwrap.dedent("""\
        name: creep
        map: map.geojson
        behaviors: [creep.ttl]
        priority: [NoDamage, CompleteTask, Safety, Progress]
        robot: {start: [1.0, 1.25, 0.0], radius: 0.3, limits: [1.0, 1.5]}
        goals: [G1]
        duration: 60
        dt: 0.1
        """))
    return paths


@pytest.mark.slow
def test_a_control_spec_in_an_application_file_reaches_cop_and_simulate(creep_world, tmp_path, capsys):
    args = ["cop", "--map", str(creep_world["map"]), "--behaviors", str(creep_world["sbs"]),
            "--robot", "2,1.25,0", "--goal", "G1", "--format", "json"]
    assert main(args) == 0
    cop = json.loads(capsys.readouterr().out)
    limits = [c for c in cop["constraints"] if c["function_id"] == "SpeedLimitTrans"]
    assert [c["parameter_value"][0] for c in limits] == [pytest.approx(0.25)]
    assert limits[0]["source_ba"].startswith("SB_creep/")
    assert {o["function_id"] for o in cop["objectives"]} == {"AlignDirection", "MaximizeTranslationalSpeed"}

    assert main(["simulate", str(creep_world["scenario"]), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert [g["id"] for g in summary["goals_reached"]] == ["G1"]
    rows = (tmp_path / "run" / "trajectory.csv").read_text().splitlines()[1:]
    speeds = [abs(float(r.split(",")[4])) for r in rows]
    assert 0.2 < max(speeds) <= 0.25 + 1e-6          # the creep's limit, not the platform's 1 m/s


def test_an_intention_declared_in_a_file_is_used_in_a_priority_through_the_cli(creep_world, capsys):
    careful = creep_world["sbs"].parent / "careful.ttl"
    careful.write_text(textwrap.dedent("""\
        @prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
        :Careful a kg:Intention .
        :SB_slow kg:execute_EB kg:EB_avoid ; kg:intention_type :Careful ; kg:EB_parameter_value ( 0.1 0.3 ) ;
            kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ;
                kg:transformation_parameter_value ( 0.5 ) ;
                kg:execute_transformation_on [ kg:SA_type kg:Goal ; kg:displaceable false ] ] .
        """))
    base = ["cop", "--map", str(creep_world["map"]), "--behaviors", str(creep_world["sbs"]), str(careful),
            "--robot", "8.6,1.25,0", "--goal", "G1", "--format", "json"]
    assert main([*base, "--priority", "NoDamage,CompleteTask,Careful,Safety,Progress"]) == 0
    cop = json.loads(capsys.readouterr().out)
    assert cop["priority"] == ["NoDamage", "CompleteTask", "Careful", "Safety", "Progress"]
    limits = [c for c in cop["constraints"] if c["function_id"] == "SpeedLimitTrans"]
    assert [c["intention_type"] for c in limits] == ["Careful"]      # Careful outranks Progress: its limit wins
    assert limits[0]["parameter_value"][0] == pytest.approx(0.1)
    # without a priority that ranks it, the new intention is an error that says what to do
    assert main(base) == 1
    err = capsys.readouterr().err
    assert "Careful" in err and "PriorityBetweenIntentions" in err and "Traceback" not in err
    # and a priority that leaves it out is refused like any incomplete priority
    assert main([*base, "--priority", "NoDamage,CompleteTask,Safety,Progress"]) == 1
    assert "missing: Careful" in capsys.readouterr().err


def test_the_readme_python_example_runs(monkeypatch, capsys):
    """The README's Python example, run as written (from the repository root, where data/ is)."""
    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    block = readme.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(root)
    exec(compile(block, "README.md", "exec"), {})  # noqa: S102 - the README, our own file
    out = capsys.readouterr().out
    assert "Command(" in out and "MaximizeTranslationalSpeed" in out


def test_the_deadline_follows_the_control_period():
    from kgcop.assembly import RobotDescription, build_controller
    from kgcop.testing import bundled_control

    assert build_controller(bundled_control(), RobotDescription(dt=0.1)).settings.safety.time_budget == 0.05
    assert build_controller(bundled_control(), RobotDescription(dt=0.02)).settings.safety.time_budget == 0.01
    assert build_controller(bundled_control(), RobotDescription(dt=0.02), wall_clock=False
                            ).settings.safety.time_budget >= 1.0
