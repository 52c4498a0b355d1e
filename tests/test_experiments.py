"""The paper's four experiments (§5.2) in closed loop, asserting the outcomes the paper reports.

Each run goes through exactly what ``kgcop simulate`` runs (scenario file → behavior map → control loop →
simulator); the claims are the ones ``kgcop demo`` prints (kgcop.tools.experiments).
"""
from __future__ import annotations

import csv
import json

import pytest

from kgcop.cli import main
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario
from kgcop.tools.experiments import EXPERIMENTS, compare_exp1

pytestmark = pytest.mark.slow

_RUNS: dict[str, object] = {}


def _run(key: str):
    if key not in _RUNS:
        exp = next(e for e in EXPERIMENTS if e.key == key)
        _RUNS[key] = (exp, run_scenario(load_scenario(exp.path), priority=exp.priority, progress=False,
                                                 wall_clock=False))
    return _RUNS[key]


@pytest.mark.parametrize("key", [e.key for e in EXPERIMENTS])
def test_experiment_claims_hold(key):
    exp, result = _run(key)
    claims = exp.claims(result)
    assert claims, "every experiment states what it shows"
    failed = [f"{c.text}: {c.detail}" for c in claims if not c.holds]
    assert not failed, failed
    s = result.summary
    assert s["collisions"]["ticks"] == 0 and s["no_enter"]["entries"] == 0
    assert s["solver"]["failures"] == 0


def test_priority_change_alone_changes_the_behavior_as_in_5_2_1():
    _, progress = _run("exp1_progress_first")
    _, safety = _run("exp1_safety_first")
    failed = [f"{c.text}: {c.detail}" for c in compare_exp1(progress, safety) if not c.holds]
    assert not failed, failed
    # Progress first ignores the avoid areas' 0.4 m/s limit; Safety first keeps to it near them
    assert max(abs(r.v) for r in progress.records) > 0.9
    assert any(0.3 < abs(r.v) <= 0.4 + 1e-6 for r in safety.records)
    assert any("MaxAngleDiff" in r.function_ids for r in safety.records)   # AlignDirection was dismissed
    assert not any("MaxAngleDiff" in r.function_ids for r in progress.records)


def test_simulate_cli_writes_the_run_files(tmp_path):
    exp = next(e for e in EXPERIMENTS if e.key == "exp3_goal_change")
    out = tmp_path / "run"
    assert main(["simulate", str(exp.path), "--out", str(out), "--no-progress"]) == 0
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    assert rows and {"t", "x", "y", "theta", "v", "omega", "active_bas", "function_ids"} <= set(rows[0])
    assert any("SB_2/L2" in r["active_bas"] for r in rows)          # the drive area moved to L2
    summary = json.loads((out / "summary.json").read_text())
    assert [g["id"] for g in summary["goals_reached"]] == ["G1", "G2"]
    for key in ("collisions", "no_enter", "speed_limit_excess", "min_clearance", "solver", "tick_time_ms"):
        assert key in summary
    png = (out / "trajectory.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_simulate_cli_priority_override_and_bad_priority(tmp_path, capsys):
    exp = next(e for e in EXPERIMENTS if e.key == "exp1_progress_first")
    assert main(["simulate", str(exp.path), "--out", str(tmp_path), "--priority", "Safety,Progress"]) == 1
    err = capsys.readouterr().err
    assert "--priority" in err and "exactly once" in err and "Traceback" not in err


def test_the_claim_windows_follow_the_scenario(tmp_path):
    """§5.2.2's claims take their times and limits from the scenario's events: moved two seconds later and
    with another limit, the claims still hold and name the new times."""
    import shutil

    import yaml

    from kgcop.resources import data_dir
    from kgcop.tools.experiments import _exp2

    src = data_dir() / "scenarios" / "exp2_injected_areas.yaml"
    doc = yaml.safe_load(src.read_text())
    for ev in doc["events"]:
        ev["at"] = ev["at"] + 2.0
        if ev["add_behavior_area"]["EB_type"] == "avoid":
            ev["add_behavior_area"]["EB_parameter_value"][0] = "0.25 m/s"
    doc["duration"] = 40.0
    for sub in ("maps", "behaviors"):
        shutil.copytree(data_dir() / sub, tmp_path / sub)
    doc["map"] = doc["map"].replace("../", "")
    doc["behaviors"] = [b.replace("../", "") for b in doc["behaviors"]]
    p = tmp_path / "moved.yaml"
    p.write_text(yaml.safe_dump(doc))
    claims = {c.text: c for c in _exp2(run_scenario(load_scenario(p), progress=False, wall_clock=False))}
    texts = " | ".join(claims)
    assert "added at 5 s" in texts and "0.25 m/s" in texts and "(11-15 s)" in texts, texts
    assert all(c.holds for t, c in claims.items() if not t.startswith("reaches")), claims
