"""Figures of simulated runs: the behavior map in the paper's colours with the driven path, and animations.

Only called after a run (never inside the control loop). Matplotlib with the Agg backend, under
matplotlib's own defaults whatever the working directory's ``matplotlibrc`` says (:func:`kgcop.plot.default_style`).
"""
from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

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


#: the scenario's extras: obstacles unknown to the map, people's scripted paths, standstills, time marks
OBSTACLE_STYLE = {"facecolor": "#6b4f2a", "edgecolor": "black", "hatch": "//", "linewidth": 0.8, "alpha": 0.9}
PERSON_COLOUR = "#8c510a"
STANDSTILL_STYLE = {"marker": "s", "markersize": 7, "markerfacecolor": "white", "markeredgecolor": "#b2182b",
                    "markeredgewidth": 1.6, "linestyle": "none"}
INJECTED_STYLE = {"facecolor": "none", "linestyle": (0, (4, 2)), "linewidth": 1.4}


def _draw_world_extras(ax: Any, result: RunResult) -> list[Any]:
    """Obstacles unknown to the map (hatched) and the people's scripted paths (dashed, x at the end);
    returns their legend handles."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    handles: list[Any] = []
    for ob in result.scenario.obstacles:
        plot.draw_geometry(ax, ob.polygon, **OBSTACLE_STYLE, zorder=6)
    if result.scenario.obstacles:
        handles.append(Patch(**OBSTACLE_STYLE, label="obstacle not in the map"))
    for h in result.scenario.humans:
        xy = np.asarray(h.path, dtype=float)
        ax.plot(xy[:, 0], xy[:, 1], linestyle="--", color=PERSON_COLOUR, linewidth=1.0, zorder=6)
        ax.plot(xy[-1, 0], xy[-1, 1], marker="x", color=PERSON_COLOUR, zorder=6)
        ax.annotate(h.id, (xy[0, 0], xy[0, 1]), textcoords="offset points", xytext=(3, 3), fontsize=6,
                    color=PERSON_COLOUR, zorder=plot.LABEL_Z)
    if result.scenario.humans:
        handles.append(Line2D([], [], linestyle="--", color=PERSON_COLOUR, marker="x", markevery=[1],
                              label="person's scripted path (x: end)"))
    return handles


def _path(result: RunResult) -> np.ndarray:
    start = result.scenario.robot.start
    rows = [(start[0], start[1], 0.0)] + [(r.x, r.y, abs(r.v)) for r in result.records]
    return np.asarray(rows, dtype=float)


def _pose_at(result: RunResult, t: float) -> tuple[float, float, float]:
    """The robot's pose at the start of the tick at time ``t`` (s): the start, or the pose after the
    previous tick."""
    best = tuple(result.scenario.robot.start)
    for r in result.records:
        if r.t > t + 1e-9:
            break
        best = (r.x, r.y, r.theta)
    return best  # type: ignore[return-value]


def injected_areas(result: RunResult) -> list[tuple[Any, str, float, float | None, str]]:
    """The BAs the scenario's events injected: (polygon in the map frame, EB type, from, until or None,
    id). Robot-frame areas are placed with the pose at their event; ``remove_behavior_area`` events end them."""
    from shapely.geometry import Polygon

    from kgcop.sim.scenario import AddBehaviorArea, RemoveBehaviorArea
    out = []
    ends = {ev.area_id: ev.at for ev in result.scenario.events if isinstance(ev, RemoveBehaviorArea)}
    for ev in result.scenario.events:
        if not isinstance(ev, AddBehaviorArea) or ev.at > (result.records[-1].t if result.records else 0.0):
            continue
        xs, ys = ev.area["coordinates_x"], ev.area["coordinates_y"]
        pts = [(float(x), float(y)) for x, y in zip(xs, ys)]
        if ev.frame == "robot":
            px, py, th = _pose_at(result, ev.at)
            c, s = np.cos(th), np.sin(th)
            pts = [(px + c * x - s * y, py + s * x + c * y) for x, y in pts]
        until = ev.expires_at if ev.expires_at is not None else ends.get(ev.area["id"])
        out.append((Polygon(pts), str(ev.area["EB_type"]), ev.at, until, str(ev.area["id"])))
    return out


def _offset(ax: Any, xy: tuple[float, float], off: tuple[float, float]) -> tuple[float, float]:
    """The data point ``off`` points away from ``xy`` (with the axes' current limits and size)."""
    px = ax.transData.transform(xy)
    scale = ax.figure.dpi / 72.0
    return tuple(ax.transData.inverted().transform((px[0] + off[0] * scale, px[1] + off[1] * scale)))  # type: ignore[return-value]


def _farthest(ax: Any, anchors: list[tuple[tuple[float, float], tuple[int, int], str, str]], path: Any) -> Any:
    """Of label anchors ((x, y), offset in points, ha, va), the one whose label lands farthest from the
    path (None: the first)."""
    if path is None:
        return anchors[0]
    from shapely.geometry import Point
    return max(anchors, key=lambda a: Point(_offset(ax, a[0], a[1])).distance(path))


def _label_away(ax: Any, text: str, anchors: list[tuple[tuple[float, float], tuple[int, int], str, str]], path: Any,
                **kw: Any) -> None:
    xy, off, ha, va = _farthest(ax, anchors, path)
    ax.annotate(text, xy, textcoords="offset points", xytext=off, ha=ha, va=va, fontsize=6, annotation_clip=True,
                **kw)


def _draw_injected(ax: Any, result: RunResult, path: Any = None) -> list[Any]:
    """Injected areas: dashed outlines in their EB colour, labelled with their id, type and time window."""
    from matplotlib.patches import Patch
    handles = []
    for poly, eb, t0, t1, ba_id in injected_areas(result):
        colour = plot.BA_COLORS.get(eb, plot.OTHER_BA_COLOR)
        plot.draw_geometry(ax, poly, edgecolor=colour, **INJECTED_STYLE, zorder=6.5)
        window = f"t={t0:g}-{t1:g} s" if t1 is not None else f"from t={t0:g} s"
        x0, y0, x1, y1 = poly.bounds
        _label_away(ax, f"{ba_id}: injected {eb}, {window}",
                    [((x0, y1), (0, 2), "left", "bottom"), ((x0, y0), (0, -2), "left", "top"),
                     ((x1, y1), (0, 2), "right", "bottom"), ((x1, y0), (0, -2), "right", "top")], path,
                    color=plot._darker(colour), zorder=plot.LABEL_Z)
    if handles or injected_areas(result):
        handles.append(Patch(edgecolor="#525252", **INJECTED_STYLE, label="injected area (dashed, its EB colour)"))
    return handles


def _stop_area_at(result: RunResult, x: float, y: float, t: float) -> str | None:
    """The stop area the robot stood in at (x, y) at time t: an injected one active then, or a map BA."""
    from shapely.geometry import Point
    p = Point(x, y)
    for poly, eb, t0, t1, ba_id in injected_areas(result):
        if eb in ("stop",) and t0 <= t + 1e-9 and (t1 is None or t < t1) and poly.contains(p):
            return f"injected {ba_id}"
    for ba in result.behavior_map.bas:
        if ba.EB_type == "stop" and ba.polygon.contains(p):
            return f"{plot.ba_label(ba)} ({', '.join(ba.source_sas)})" if ba.source_sas else plot.ba_label(ba)
    return None


#: at most this many standstills are explained in a figure's legend (all are marked on the map)
MAX_LEGEND_STANDSTILLS = 8


def _draw_standstills(ax: Any, result: RunResult, path: Any = None) -> list[Any]:
    """Where the robot stood still (at least 0.5 s): numbered markers; when and why in the legend (the
    reason of the run's ``summary["standstills"]`` entry where there is one, :mod:`kgcop.sim.standstill`;
    at most :data:`MAX_LEGEND_STANDSTILLS` entries)."""
    from matplotlib.lines import Line2D

    from kgcop.sim.episodes import Standstill, standstills
    listed = (result.summary.get("standstills") if isinstance(result.summary, dict) else None) or []
    eps = standstills(result.records, min_ticks=max(1, round(0.5 / result.scenario.dt)))
    for i, ep in enumerate(eps):      # a standstill of the summary: its reason, from the loop's diagnostics
        end = ep.t_end if ep.t_end is not None else math.inf
        hit = next((e for e in listed if ep.t - result.scenario.dt - 1e-9 <= e["start"] <= end), None)
        if hit is not None:
            eps[i] = Standstill(t=ep.t, x=ep.x, y=ep.y, reason=hit["reason"], t_end=ep.t_end)
    handles = []
    for k, ep in enumerate(eps, start=1):
        ax.plot(ep.x, ep.y, **STANDSTILL_STYLE, zorder=9.5)
        _label_away(ax, str(k), [((ep.x, ep.y), (dx, dy), "center", "center")
                                 for dx, dy in ((0, 11), (0, -11), (11, 0), (-11, 0))], path,
                    color="#b2182b", zorder=9.5, fontweight="bold")
        if k > MAX_LEGEND_STANDSTILLS - 1 and len(eps) > MAX_LEGEND_STANDSTILLS:
            continue
        reason = ep.reason
        if ep.kind == "stop area" and ep.reason.startswith("stop area:"):
            where = _stop_area_at(result, ep.x, ep.y, ep.t)
            reason = f"stop area {where}" if where else reason
        elif ep.kind == "controller" and not any(ep.reason == e["reason"] for e in listed):
            rec = next((r for r in result.records if r.t >= ep.t - 1e-9), None)
            near = [_ba_name(b) for b in (rec.relevant_bas if rec is not None else [])]
            if near:
                reason += "; relevant: " + ", ".join(near[:4]) + (" ..." if len(near) > 4 else "")
        until = f"-{ep.t_end:.1f}" if ep.t_end is not None else ""
        label = textwrap.fill(f"{k}: stood still t={ep.t:.1f}{until} s, {reason}", 64, subsequent_indent="    ")
        handles.append(Line2D([], [], **STANDSTILL_STYLE, label=label))
    if len(eps) > MAX_LEGEND_STANDSTILLS:
        rest = len(eps) - (MAX_LEGEND_STANDSTILLS - 1)
        handles.append(Line2D([], [], **STANDSTILL_STYLE, label=f"{MAX_LEGEND_STANDSTILLS}-{len(eps)}: {rest} more "
                              "standstills (summary.json lists them)"))
    return handles


def _ba_name(ba_id: str) -> str:
    """``SB_12/walker/0`` (the behavior map's BA ids: SB / source SA / part) -> ``SB12 (walker)``."""
    parts = ba_id.split("/")
    if len(parts) >= 3 and parts[0].startswith("SB"):
        return f"{parts[0].replace('SB_', 'SB')} ({'/'.join(parts[1:-1])})"
    return ba_id


def _draw_time_marks(ax: Any, result: RunResult) -> list[Any]:
    """A dot with its time every 5/10/20/30/60 s along the path (about 12 marks at most); none while the
    robot stands still (its standstill marker gives the times)."""
    from kgcop.sim.episodes import standstills
    still = [(e.t, e.t_end if e.t_end is not None else math.inf)
             for e in standstills(result.records, min_ticks=max(1, round(0.5 / result.scenario.dt)))]
    from matplotlib.lines import Line2D
    if not result.records:
        return []
    t_end = result.records[-1].t
    step = next((s for s in (5, 10, 20, 30, 60, 120, 300) if t_end / s <= 12), 600)
    marks, due = [], step
    for r in result.records:
        if r.t + 1e-9 >= due:
            due += step
            if any(a - 1e-9 <= r.t <= b + 1e-9 for a, b in still):
                continue
            if not marks or np.hypot(r.x - marks[-1].x, r.y - marks[-1].y) > 0.6:
                marks.append(r)
    recs = result.records
    index = {id(r): i for i, r in enumerate(recs)}
    for r in marks:
        i = index[id(r)]
        a, b = recs[max(0, i - 3)], recs[min(len(recs) - 1, i + 3)]
        dx, dy = b.x - a.x, b.y - a.y
        n = float(np.hypot(dx, dy))
        nx, ny = (-dy / n, dx / n) if n > 1e-6 else (0.0, 1.0)      # left of the direction of travel
        ax.plot(r.x, r.y, marker="o", markersize=3.2, color="black", zorder=8.5, linestyle="none")
        ax.annotate(f"{r.t:.0f} s", (r.x, r.y), textcoords="offset points", xytext=(9 * nx, 9 * ny),
                    ha="center", va="center", fontsize=6, zorder=8.5)
    return [Line2D([], [], marker="o", markersize=3.2, color="black", linestyle="none",
                   label=f"time along the path (every {step} s)")] if marks else []


def _outcome_text(result: RunResult) -> str:
    s = result.summary
    reached = ", ".join(f"{g['id']} at {g['t']:.1f} s" for g in s.get("goals_reached", [])) or "no goal reached"
    coll = s.get("collisions", {}).get("ticks", 0)
    ne = s.get("no_enter", {}).get("entries", 0)
    return f"{reached}; collisions {coll}; no-enter entries {ne}"


@plot.default_style()   # independent of ./matplotlibrc
def save_trajectory_png(path: str | Path, result: RunResult, *, dpi: int = 130) -> Path:
    """:func:`trajectory_figure` as a PNG at ``path``."""
    fig = trajectory_figure(result)
    out = Path(path)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")  # equal aspect: trim what a long map leaves empty
    plt.close(fig)
    return out


def trajectory_figure(result: RunResult) -> Any:
    """The final behavior map (BAs labelled with their SBs) with the driven path coloured by speed, time
    marks along it, the start, the injected areas (also the expired ones), where and why the robot stood
    still, obstacles unknown to the map and the people's paths; everything drawn is in the legend, in the
    colour it is drawn in. Returns the matplotlib Figure (close it with ``plt.close``)."""
    from matplotlib.lines import Line2D
    from shapely.geometry import LineString

    fig, ax = plt.subplots(figsize=(11, 7.5))
    xyv = _path(result)
    path_geom = LineString(xyv[:, :2]) if len(xyv) > 1 else None
    handles = plot.draw_behavior_map(ax, result.behavior_map, legend=False, avoid=path_geom, label_injected=False)
    sx, sy, _ = result.scenario.robot.start
    handles.append(Line2D([], [], marker="o", markersize=7, markerfacecolor="white", markeredgecolor="black",
                          linestyle="none", label="start S"))
    handles.append(Line2D([], [], color=plt.get_cmap("viridis")(0.6), linewidth=2.5, label="driven path (colour: speed)"))
    handles += _draw_world_extras(ax, result)
    handles += _draw_injected(ax, result, path_geom)
    handles += _draw_time_marks(ax, result)
    handles += _draw_standstills(ax, result, path_geom)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    segs = np.stack([xyv[:-1, :2], xyv[1:, :2]], axis=1)
    vmax = max(result.scenario.robot.v_max, 1e-6)
    lc = LineCollection(segs, cmap="viridis", norm=plt.Normalize(0.0, vmax), linewidths=2.5, zorder=8)
    lc.set_array(xyv[1:, 2])
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, orientation="horizontal", fraction=0.035, pad=0.09, aspect=50,
                 label="commanded speed along the driven path [m/s]")
    ax.plot(sx, sy, marker="o", markersize=7, markerfacecolor="white", markeredgecolor="black", zorder=9)
    ax.annotate("S", (sx, sy), textcoords="offset points", xytext=(-10, 6), zorder=9)
    ax.set_title(f"{result.scenario.name}\npriority {' > '.join(result.priority)} — {_outcome_text(result)}",
                 fontsize=9)
    fig.tight_layout()
    return fig


@plot.default_style()   # independent of ./matplotlibrc
def save_comparison_png(path: str | Path, results: Sequence[RunResult], labels: Sequence[str],
                        *, title: str = "", dpi: int = 130) -> Path:
    """Several runs on one behavior map (that of the first run), each path in its own colour (Figure 11);
    the runs' legend inside, the map's legend (every element in its drawn colour) beside the map."""
    from shapely.geometry import MultiLineString
    fig, ax = plt.subplots(figsize=(11, 7))
    paths = [_path(res) for res in results]
    avoid = MultiLineString([p[:, :2] for p in paths if len(p) > 1]) if any(len(p) > 1 for p in paths) else None
    map_handles = plot.draw_behavior_map(ax, results[0].behavior_map, legend=False, avoid=avoid)
    lines = []
    for res, label, colour, xyv in zip(results, labels, COMPARE_COLOURS, paths):
        t_end = res.summary.get("goals_reached", [{}])[-1].get("t") if res.summary.get("goals_reached") else None
        text = f"{label}: " + (f"{t_end:.1f} s" if t_end is not None else "goal not reached")
        lines += ax.plot(xyv[:, 0], xyv[:, 1], color=colour, linewidth=2.5, zorder=8, label=text)
    ax.add_artist(ax.legend(handles=lines, loc="upper left", fontsize=8, framealpha=0.9))
    ax.legend(handles=map_handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")  # equal aspect: trim what a long map leaves empty
    plt.close(fig)
    return out


@plot.default_style()   # independent of ./matplotlibrc
class _GifStream:
    """A GIF written frame by frame as frames arrive (every frame a P-mode image on one palette): the
    header with the first frame, then each frame's block, then the trailer. Pillow's ``save_all`` keeps
    every frame in memory until the end; this keeps none."""

    def __init__(self, path: Path, duration_ms: int) -> None:
        self.path, self.duration = path, duration_ms
        self._fp: Any = None

    def write(self, frame: Any) -> None:
        from PIL import GifImagePlugin
        if self._fp is None:
            self._fp = open(self.path, "wb")  # noqa: SIM115 - closed in close()
            header, _ = GifImagePlugin.getheader(frame, info={"loop": 0, "duration": self.duration})
            self._fp.write(b"".join(header))
        for chunk in GifImagePlugin.getdata(frame, duration=self.duration):
            self._fp.write(chunk)

    def close(self) -> None:
        if self._fp is not None:
            self._fp.write(b";")
            self._fp.close()
            self._fp = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _patch(geom: Any, **style: Any) -> Any:
    """A patch for a polygon (or its largest part) that is not added to an axes (for blitting)."""
    from matplotlib.patches import PathPatch
    poly = geom if geom.geom_type == "Polygon" else max(getattr(geom, "geoms", [geom]), key=lambda g: g.area)
    return PathPatch(plot._polygon_path(poly), **style)


def save_animation_gif(path: str | Path, result: RunResult, *, fps: int = 10, dpi: int = 70,
                       progress: bool = False) -> Path:
    """An animation of the run from the frames kept by ``run_scenario(frame_every=...)``: the behavior map
    of each frame (BAs relevant to the robot drawn opaque), the path so far, the robot and the people, with
    the same legend as ``trajectory.png``.

    Streamed: the semantic map and the BAs that stay the same object in every frame are drawn once; per
    frame only what moves is redrawn, rendered, reduced to a 256-colour palette and kept as compressed PNG
    bytes (tens of kB), and the GIF is written from them one frame at a time. Memory stays bounded by the
    compressed frames, not by the RGBA images. ``progress`` shows a bar on stderr.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from PIL import Image

    from kgcop.progress import bar

    frames = result.frames
    if not frames:
        raise ValueError("the run kept no frames: call run_scenario(..., frame_every=k) to animate")
    with plot.default_style():
        fig, ax = plt.subplots(figsize=(10.5, 5.5), dpi=dpi)
        store = [sa for sa in result.behavior_map.store if not sa.displaceable]
        common = set.intersection(*({id(b) for b in fr["bas"]} for fr in frames))
        static = [b for b in frames[0]["bas"] if id(b) in common]
        handles = plot.draw_behavior_map(ax, store, static, legend=False, labels=True, ba_labels=False)
        handles += _draw_world_extras(ax, result)
        moving_types = sorted({b.EB_type for fr in frames for b in fr["bas"] if id(b) not in common})
        have = {h.get_label() for h in handles}
        for eb in moving_types:   # areas that exist only in some frames (people, laser points, injected)
            label = plot.BA_LABELS.get(eb, f"{eb} area")
            if label not in have:
                colour = plot.BA_COLORS.get(eb, "#969696")
                handles.append(Patch(facecolor=colour, edgecolor=colour, alpha=plot.BA_ALPHA, label=label))
        handles += [Patch(facecolor="none", edgecolor="black", linewidth=1.4, label="relevant to the robot now"),
                    Line2D([], [], color="black", linewidth=1.2, label="path so far"),
                    Line2D([], [], marker="o", color="none", markerfacecolor="#e7298a", markeredgecolor="black",
                           markersize=8, label="robot (white: heading)"),
                    Line2D([], [], marker="o", color="none", markerfacecolor=PERSON_COLOUR, markeredgecolor="black",
                           markersize=7, label="person")]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
        title = ax.set_title(f"{result.scenario.name}   t = 0.0 s", fontsize=9, animated=True)
        fig.tight_layout()
        xyv = _path(result)
        times = [r.t for r in result.records]
        (trail,) = ax.plot([], [], color="black", linewidth=1.2, zorder=8, animated=True)
        r = result.scenario.robot.radius
        robot = Circle((0, 0), r, facecolor="#e7298a", edgecolor="black", zorder=9, animated=True)
        ax.add_patch(robot)
        (heading,) = ax.plot([], [], color="white", linewidth=1.5, zorder=10, animated=True)
        # blitting: the static layer is rendered once; each frame restores it and draws what moves
        fig.canvas.draw()
        background = fig.canvas.copy_from_bbox(fig.bbox)
        out = Path(path)
        gif = _GifStream(out, duration_ms=int(1000 / fps))
        palette: Image.Image | None = None
        with gif, bar(len(frames), desc="animation", unit="frame", enabled=progress) as b:
            for fr in frames:
                fig.canvas.restore_region(background)
                movers: list[Any] = []
                for ba in fr["bas"]:
                    if id(ba) not in common:
                        colour = plot.BA_COLORS.get(ba.EB_type, plot.OTHER_BA_COLOR)
                        movers.append(_patch(ba.polygon, facecolor=colour, edgecolor=colour, alpha=plot.BA_ALPHA,
                                             linewidth=0.6, zorder=6))
                    if ba.id in fr["relevant"]:
                        movers.append(_patch(ba.polygon, facecolor="none", edgecolor="black", linewidth=1.4,
                                             zorder=7))
                movers += [Circle((hx, hy), hr, facecolor=PERSON_COLOUR, edgecolor="black", zorder=9)
                           for hx, hy, hr in fr["humans"]]
                k = int(np.searchsorted(times, fr["t"])) + 1
                trail.set_data(xyv[:k, 0], xyv[:k, 1])
                x, y, th = fr["pose"]
                robot.center = (x, y)
                heading.set_data([x, x + r * np.cos(th)], [y, y + r * np.sin(th)])
                title.set_text(f"{result.scenario.name}   t = {fr['t']:.1f} s")
                for art in sorted(movers, key=lambda a: a.get_zorder()):
                    art.set_transform(ax.transData)
                    art.set_clip_path(ax.patch)
                    art.figure = fig
                    art.axes = ax
                    ax.draw_artist(art)
                for art in (trail, robot, heading):
                    ax.draw_artist(art)
                fig.draw_artist(title)
                rgb = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
                if palette is None:   # one palette for the whole animation (the first frame has every colour
                    palette = rgb.quantize(colors=255, method=Image.Quantize.MEDIANCUT)   # of the map)
                gif.write(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
                b.update(1)
        plt.close(fig)
    return out
