"""The PNG figures explain themselves (issue 17): everything drawn is in the legend in the colour it is drawn
in, BAs are labelled with their SBs, injected areas, standstills (where and why), time marks, people's
paths and obstacles are shown, and drive arrows keep off the path."""
from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace as NS

import matplotlib.pyplot as plt
import numpy as np
import pytest
from shapely.geometry import LineString

from kgcop import plot, resources
from kgcop.sim import figures
from kgcop.sim.episodes import standstills
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario
from kgcop.testing import drive_area, no_enter_area, rect

SCENARIO = """
name: figure test
map: paper_lab.geojson
behaviors: [paper_table1.ttl]
behavior_subset: [SB_1, SB_2, SB_3, SB_4, SB_5, SB_8, SB_9, SB_10]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [2.5, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G1]
humans:
  - {id: walker, path: [[14.0, 5.2], [9.0, 5.2]], speed: 0.5, start: 0.0}
obstacles:
  - {id: crate, polygon: [[12.0, 4.4], [12.6, 4.4], [12.6, 5.0], [12.0, 5.0]]}
events:
  - at: 1.0
    frame: robot
    duration: 1.5
    add_behavior_area:
      id: hold
      EB_type: stop
      EB_parameter_type: []
      EB_parameter_value: []
      intention_type: NoDamage
      coordinates_x: [-0.6, 0.6, 0.6, -0.6]
      coordinates_y: [-0.6, -0.6, 0.6, 0.6]
      remove_at_every_loop: false
duration: 12.0
dt: 0.1
laser: {range_max: 8.0, beams: 181}
"""


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    d = tmp_path_factory.mktemp("fig")
    data = resources.data_dir()
    shutil.copy(data / "maps" / "paper_lab.geojson", d)
    shutil.copy(data / "behaviors" / "paper_table1.ttl", d)
    (d / "scn.yaml").write_text(SCENARIO, encoding="utf-8")
    return run_scenario(load_scenario(d / "scn.yaml"), progress=False, wall_clock=False)


def _legend(fig) -> dict[str, object]:
    ax = fig.axes[0]
    leg = ax.get_legend()
    return {t.get_text(): h for t, h in zip(leg.get_texts(), leg.legend_handles)}


def _pixel(fig, x: float, y: float) -> np.ndarray:
    """The rendered RGB colour at map point (x, y)."""
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255.0
    px, py = fig.axes[0].transData.transform((x, y))
    return img[img.shape[0] - round(py), round(px)]


def test_legend_lists_everything_drawn_in_its_real_colour(result):
    fig = figures.trajectory_figure(result)
    try:
        legend = _legend(fig)
        names = list(legend)
        for want in ("drive area", "avoid area", "stop area", "no-enter area", "start S", "driven path (colour: speed)",
                     "obstacle not in the map", "person's scripted path (x: end)", "injected area (dashed, its EB colour)"):
            assert want in names, (want, names)
        assert any(n.startswith("time along the path") for n in names)
        # pillars and walls are drawn under their semi-transparent no-enter areas: listed in that colour
        entry = next(n for n in names if n.startswith("pillar / wall in no-enter area"))
        listed = np.asarray(legend[entry].get_facecolor()[:3])
        drawn = _pixel(fig, 8.0, 6.9)                       # the middle of pillar P3 (only SB10 covers it)
        assert np.abs(listed - drawn).max() < 0.03, (listed, drawn)
        assert not any(n in ("pillar", "wall") for n in names)   # no grey entry for what is not drawn grey
        # the standstill in the injected stop area: numbered, with when and why
        still = [n for n in names if "stood still" in n]
        assert still and "stop area injected hold" in still[0] and still[0].startswith("1: stood still t=1.")
        # BAs are labelled with their SBs; the injected area with its id, type and time window
        texts = [t.get_text() for t in fig.axes[0].texts]
        assert "SB10" in texts and any(t.startswith(("SB10, SB4", "SB4, SB10")) for t in texts)
        assert "hold: injected stop, t=1-2.5 s" in texts
        assert "walker" in texts
    finally:
        plt.close(fig)


def test_path_is_not_covered_by_labels_or_arrows(result):
    fig = figures.trajectory_figure(result)
    try:
        ax = fig.axes[0]
        path = LineString([(result.scenario.robot.start[0], result.scenario.robot.start[1])]
                          + [(r.x, r.y) for r in result.records])
        path_z = max(c.get_zorder() for c in ax.collections if c.get_array() is not None)
        for t in ax.texts:
            if t.get_zorder() > path_z:          # drawn above the path: must not sit on it
                fig.canvas.draw()
                bb = t.get_window_extent().transformed(ax.transData.inverted())
                box = LineString([(bb.x0, bb.y0), (bb.x1, bb.y0), (bb.x1, bb.y1), (bb.x0, bb.y1), (bb.x0, bb.y0)])
                from shapely.geometry import Polygon
                assert not Polygon(box.coords).intersects(path.buffer(0.02)), t.get_text()
    finally:
        plt.close(fig)


def test_drive_arrow_keeps_off_a_path():
    lane = rect(0, 0, 20, 3)
    path = LineString([(0, 1.5), (20, 1.5)])                 # the middle of the lane
    p = plot._far_point(lane, path, np.array([1.0, 0.0]), 2.0)
    assert p is not None and abs(p.y - 1.5) > 0.8
    fig, ax = plt.subplots()
    try:
        plot.draw_bas(ax, [drive_area(lane), no_enter_area(rect(5, 0, 6, 1))], labels=True, avoid=path)
        assert [t.get_text() for t in ax.texts] == ["injected lane", "injected no_enter"]
    finally:
        plt.close(fig)


def test_standstill_episodes_and_reasons():
    rec = lambda t, v, fb=None, f=(): NS(t=t, x=1.0, y=2.0, v=v, omega=0.0, vy=0.0, fallback=fb, function_ids=list(f))
    rows = ([rec(0.1 * k, 0.5) for k in range(3)] + [rec(0.3 + 0.1 * k, 0.0, f=("Standstill",)) for k in range(6)]
            + [rec(0.9, 0.4)] + [rec(1.0 + 0.1 * k, 0.0, fb="laser_dropout: no scan") for k in range(5)]
            + [rec(1.5 + 0.1 * k, 0.0) for k in range(2)])
    eps = standstills(rows, min_ticks=5)
    assert [(e.kind, round(e.t, 2), e.t_end is not None) for e in eps] == [("stop area", 0.3, True), ("safe stop", 1.0, True)]
    assert eps[1].reason == "safe stop: laser_dropout"
    assert round(eps[0].t_end, 2) == 0.9


def test_injected_areas_are_placed_where_they_were_injected(result):
    (poly, eb, t0, t1, ba_id), = figures.injected_areas(result)
    assert (eb, t0, t1, ba_id) == ("stop", 1.0, 2.5, "hold")
    x, y, _ = figures._pose_at(result, 1.0)
    assert poly.centroid.distance(LineString([(x, y), (x, y + 1e-9)])) < 1e-6
    assert poly.area == pytest.approx(1.44)


def test_behavior_map_png_of_an_imported_map_lists_its_classes(tmp_path):
    from shapely.geometry import Point

    from kgcop.runtime.spatial import SA
    sas = [SA("k1", frozenset({"https://w3id.org/kgcop/lanelet2#Keepout"}), rect(0, 0, 2, 2), False, {}),
           SA("W1", frozenset({"https://w3id.org/kgcop#Wall"}), rect(3, 0, 3.2, 2), False, {}),
           SA("h", frozenset({"https://w3id.org/kgcop#Human"}), Point(5, 1).buffer(0.3), True, {})]
    fig, ax = plt.subplots()
    try:
        handles = plot.draw_behavior_map(ax, sas, [no_enter_area(rect(3, 0, 3.2, 2))])
        labels = [h.get_label() for h in handles]
        assert "Keepout" in labels and "human" in labels and "wall in no-enter area" in labels
    finally:
        plt.close(fig)
    assert Path(plot.save_behavior_map_png(tmp_path / "x.png", sas)).stat().st_size > 0


def test_the_animation_is_streamed_frame_by_frame_with_the_legend(tmp_path, monkeypatch):
    """--animate writes one GIF frame per kept frame as it is rendered (Pillow's save_all, which keeps every
    frame in memory, is not used), loops, and shows the robot moving on the map with a legend beside it."""
    from PIL import Image

    d = tmp_path / "run"
    d.mkdir()
    data = resources.data_dir()
    shutil.copy(data / "maps" / "paper_lab.geojson", d)
    shutil.copy(data / "behaviors" / "paper_table1.ttl", d)
    (d / "scn.yaml").write_text(SCENARIO.replace("duration: 12.0", "duration: 4.0"), encoding="utf-8")
    res = run_scenario(load_scenario(d / "scn.yaml"), progress=False, wall_clock=False, frame_every=4)

    def refuse(*a, **k):
        raise AssertionError("the animation must not hold all frames for Image.save(save_all=True)")
    real_save = Image.Image.save
    monkeypatch.setattr(Image.Image, "save", lambda self, *a, **k: refuse() if k.get("save_all") else
                        real_save(self, *a, **k))
    out = figures.save_animation_gif(tmp_path / "a.gif", res, dpi=50)
    im = Image.open(out)
    assert im.n_frames == len(res.frames) > 5 and im.info["loop"] == 0 and im.info["duration"] == 100
    first = np.asarray(im.convert("RGB"))
    im.seek(im.n_frames - 1)
    last = np.asarray(im.convert("RGB"))
    assert first.shape == last.shape and (first != last).any()          # the robot moved
    legend = first[:, int(first.shape[1] * 0.8):]                      # the legend column on the right
    assert (legend.min(axis=2) < 128).mean() > 0.01                    # it holds text and swatches
