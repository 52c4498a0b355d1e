"""Guidance fields off the control thread (kgcop.runtime.field_worker): the worker process builds the same
fields as the control thread, the navigator installs them at the same ticks whichever builds them, and a
worker that fails or stalls costs nothing but time."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from shapely.geometry import box

from kgcop.resources import data_dir
from kgcop.runtime.field_worker import FieldBuilder, FieldJob, build_all
from kgcop.runtime.navigation import NavigationSettings
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario


def _parts() -> dict:
    lane = box(0, 0, 12, 3)
    kw = {"region": lane, "target": box(11, 1, 12, 2), "v_max": 1.0, "radius": 0.3,
          "blocked": [box(5, 0.8, 5.4, 3.2)], "hinges": [(box(8, 0, 9, 1), 0.5, 40.0)],
          "speed_zones": [(box(2, 0, 4, 3), 0.3)], "clearance": 0.2, "clearance_factor": 3.0, "arrival_bonus": 3.0}
    return {"static": kw, "field": {**kw, "blocked": [*kw["blocked"], box(7, 2, 7.5, 3)]}}


def test_the_worker_builds_exactly_the_fields_the_control_thread_builds():
    builder = FieldBuilder()
    try:
        job = builder.submit(FieldJob(due=0.0, parts=_parts()))
        assert job.id > 0, builder.problem          # it went to the worker process
        got = builder.collect(job, wait=True)
        assert builder.problem is None
        here = build_all(_parts())
        for name in ("static", "field"):
            assert np.array_equal(got[name].V, here[name].V)
            assert np.array_equal(got[name].free, here[name].free)
            assert got[name].grid == here[name].grid
        # the obstacle of "field" changes the field: the two are not the same build
        assert not np.array_equal(got["field"].V, got["static"].V)
    finally:
        builder.close()


def test_a_dead_worker_falls_back_to_building_inline():
    builder = FieldBuilder()
    try:
        job = builder.submit(FieldJob(due=0.0, parts=_parts()))
        builder.collect(job, wait=True)
        builder._proc.kill()
        builder._proc.wait()
        job2 = builder.submit(FieldJob(due=0.0, parts=_parts()))
        out = builder.collect(job2, wait=True)
        assert builder.problem is not None and "exited" in builder.problem
        assert np.array_equal(out["field"].V, build_all(_parts())["field"].V)
    finally:
        builder.close()


def test_a_stalled_worker_is_not_waited_for_in_real_time_and_given_up_after_the_timeout(monkeypatch):
    builder = FieldBuilder(timeout=0.5)
    stalled = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.buffer.read()"],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    real_popen = subprocess.Popen
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: stalled)
    try:
        job = builder.submit(FieldJob(due=0.0, parts=_parts()))
        monkeypatch.setattr(subprocess, "Popen", real_popen)
        assert job.id > 0
        assert builder.collect(job, wait=False) is None          # real time: keep the old field, go on
        out = builder.collect(job, wait=True)                    # no wall clock: wait, then build here
        assert "did not answer" in builder.problem
        assert np.array_equal(out["static"].V, build_all(_parts())["static"].V)
    finally:
        builder.close()
        stalled.kill()
        stalled.wait()


def _trajectory(worker: str) -> tuple[list[tuple[float, float, float]], int, list[float]]:
    scn = load_scenario(data_dir() / "scenarios" / "exp4_human_and_bin.yaml")
    nav = NavigationSettings(field_worker=worker)
    installs = []
    r = run_scenario(scn, progress=False, wall_clock=False, navigation=nav,
                     on_tick=lambda d: installs.append(d.t) if "guidance_build_ms" in d.navigation else None)
    assert r.summary["all_goals_reached"], r.ended
    return [(rec.t, rec.x, rec.y) for rec in r.records], len(installs), installs


@pytest.mark.slow
def test_fields_are_installed_at_the_same_ticks_whichever_builds_them():
    """Without a wall clock the navigator waits for a field that is due: the worker process and the
    control thread give the same run, tick for tick (the paper's human-and-bin experiment: the unknown
    bin makes the field be rebuilt while the robot drives)."""
    a, na, ta = _trajectory("process")
    b, nb, tb = _trajectory("inline")
    assert na == nb and na > 5 and ta == tb
    assert a == b
