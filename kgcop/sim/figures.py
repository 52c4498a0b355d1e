"""Figures of simulated runs: the behavior map in the paper's colours with the driven path, and animations.

Only called after a run (never inside the control loop). Matplotlib with the Agg backend, under
matplotlib's own defaults whatever the working directory's ``matplotlibrc`` says (:func:`kgcop.plot.default_style`).
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.patches import Circle

from kgcop import plot

if TYPE_CHECKING:
    from kgcop.sim.runner import RunResult

#: paths of compared runs (e.g. the two priority orders of §5.2.1), as in the paper's Figure 11
COMPARE_COLOURS = ("#1a9641", "#d7191c", "#7b3294", "#2c7bb6")


def _draw_world_extras(ax: Any, result: RunResult) -> None:
    """Obstacles unknown to the map (hatched) and the humans' scripted paths (dashed)."""
    for ob in result.scenario.obstacles:
        plot.draw_geometry(ax, ob.polygon, facecolor="#6b4f2a", edgecolor="black", hatch="//",
                           linewidth=0.8, zorder=6, alpha=0.9)
    for h in result.scenario.humans:
        xy = np.asarray(h.path, dtype=float)
        ax.plot(xy[:, 0], xy[:, 1], linestyle="--", color="#8c510a", linewidth=1.0, zorder=6)
        ax.plot(xy[-1, 0], xy[-1, 1], marker="x", color="#8c510a", zorder=6)


def _path(result: RunResult) -> np.ndarray:
    start = result.scenario.robot.start
    rows = [(start[0], start[1], 0.0)] + [(r.x, r.y, abs(r.v)) for r in result.records]
    return np.asarray(rows, dtype=float)


def _outcome_text(result: RunResult) -> str:
    s = result.summary
    reached = ", ".join(f"{g['id']} at {g['t']:.1f} s" for g in s.get("goals_reached", [])) or "no goal reached"
    coll = s.get("collisions", {}).get("ticks", 0)
    ne = s.get("no_enter", {}).get("entries", 0)
    return f"{reached}; collisions {coll}; no-enter entries {ne}"


@plot.default_style()   # independent of ./matplotlibrc
def save_trajectory_png(path: str | Path, result: RunResult, *, dpi: int = 130) -> Path:
    """The final behavior map with the driven path coloured by speed, the start, obstacles and humans."""
    fig, ax = plt.subplots(figsize=(11, 7.5))
    plot.draw_behavior_map(ax, result.behavior_map, legend=True)
    _draw_world_extras(ax, result)
    xyv = _path(result)
    segs = np.stack([xyv[:-1, :2], xyv[1:, :2]], axis=1)
    vmax = max(result.scenario.robot.v_max, 1e-6)
    lc = LineCollection(segs, cmap="viridis", norm=plt.Normalize(0.0, vmax), linewidths=2.5, zorder=8)
    lc.set_array(xyv[1:, 2])
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, orientation="horizontal", fraction=0.035, pad=0.09, aspect=50,
                 label="commanded speed along the driven path [m/s]")
    sx, sy, _ = result.scenario.robot.start
    ax.plot(sx, sy, marker="o", markersize=7, markerfacecolor="white", markeredgecolor="black", zorder=9)
    ax.annotate("S", (sx, sy), textcoords="offset points", xytext=(6, 6), zorder=9)
    ax.set_title(f"{result.scenario.name}\npriority {' > '.join(result.priority)} — {_outcome_text(result)}",
                 fontsize=9)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")  # equal aspect: trim what a long map leaves empty
    plt.close(fig)
    return out


@plot.default_style()   # independent of ./matplotlibrc
def save_comparison_png(path: str | Path, results: Sequence[RunResult], labels: Sequence[str],
                        *, title: str = "", dpi: int = 130) -> Path:
    """Several runs on one behavior map (that of the first run), each path in its own colour (Figure 11)."""
    fig, ax = plt.subplots(figsize=(11, 7))
    plot.draw_behavior_map(ax, results[0].behavior_map, legend=False)
    for res, label, colour in zip(results, labels, COMPARE_COLOURS):
        xyv = _path(res)
        t_end = res.summary.get("goals_reached", [{}])[-1].get("t") if res.summary.get("goals_reached") else None
        text = f"{label}: " + (f"{t_end:.1f} s" if t_end is not None else "goal not reached")
        ax.plot(xyv[:, 0], xyv[:, 1], color=colour, linewidth=2.5, zorder=8, label=text)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")  # equal aspect: trim what a long map leaves empty
    plt.close(fig)
    return out


@plot.default_style()   # independent of ./matplotlibrc
def save_animation_gif(path: str | Path, result: RunResult, *, fps: int = 10, dpi: int = 70) -> Path:
    """An animation of the run from the frames kept by ``run_scenario(frame_every=...)``: the behavior map
    of each frame (BAs relevant to the robot drawn opaque), the robot and the humans."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    frames = result.frames
    if not frames:
        raise ValueError("the run kept no frames: call run_scenario(..., frame_every=k) to animate")
    fig, ax = plt.subplots(figsize=(9, 5.5))
    xyv = _path(result)
    store = [sa for sa in result.behavior_map.store if not sa.displaceable]

    def draw(k: int) -> list[Any]:
        ax.clear()
        fr = frames[k]
        plot.draw_behavior_map(ax, store, fr["bas"], legend=False, labels=False)
        _draw_world_extras(ax, result)
        n = int(np.searchsorted([r.t for r in result.records], fr["t"])) + 1
        ax.plot(xyv[:n, 0], xyv[:n, 1], color="black", linewidth=1.2, zorder=8)
        x, y, th = fr["pose"]
        r = result.scenario.robot.radius
        ax.add_patch(Circle((x, y), r, facecolor="#e7298a", edgecolor="black", zorder=9))
        ax.plot([x, x + r * np.cos(th)], [y, y + r * np.sin(th)], color="white", linewidth=1.5, zorder=10)
        for hx, hy, hr in fr["humans"]:
            ax.add_patch(Circle((hx, hy), hr, facecolor="#8c510a", edgecolor="black", zorder=9))
        ax.set_title(f"{result.scenario.name}   t = {fr['t']:.1f} s", fontsize=9)
        return []

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out = Path(path)
    anim.save(out, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return out
