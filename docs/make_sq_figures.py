"""Generate docs/spatial_queries/*.png: before/after pictures of every spatial query, like Figure 4.

    PYTHONPATH=. python docs/make_sq_figures.py [OUT_DIR]

Every picture is computed with kgcop.runtime.spatial itself (the same functions the behavior map engine runs), so
the pictures document the implemented semantics. Coordinates are metres; parameters are written in each
panel's title.
"""
from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from shapely.geometry import Point, Polygon, box

from kgcop.plot import default_style, draw_geometry
from kgcop.runtime import spatial
from kgcop.runtime.spatial import SA

KG = "https://w3id.org/kgcop#"
SA_STYLE = {"facecolor": "#9ecae1", "edgecolor": "#08519c", "linewidth": 1.2, "zorder": 2}
OTHER_STYLE = {"facecolor": "#d9d9d9", "edgecolor": "#525252", "linewidth": 1.0, "zorder": 1}
RESULT_STYLE = {"facecolor": "#fd8d3c", "edgecolor": "#a63603", "alpha": 0.6, "linewidth": 1.2, "zorder": 3}
KEPT_STYLE = {"facecolor": "#fd8d3c", "edgecolor": "#a63603", "linewidth": 1.6, "zorder": 3}
DROPPED_STYLE = {"facecolor": "none", "edgecolor": "#9ecae1", "linewidth": 1.0, "linestyle": "--", "zorder": 2}
PIECE_EDGES = ("#a63603", "#54278f", "#006d2c", "#08519c")


def sa(i: str, cls: str, geom, displaceable: bool = False) -> SA:
    return SA(i, frozenset({KG + cls}), geom, displaceable)


def label(ax: Axes, geom, text: str, **kw) -> None:
    p = geom.representative_point()
    ax.annotate(text, (p.x, p.y), ha="center", va="center", fontsize=8, zorder=50, **kw)


@default_style()   # independent of ./matplotlibrc
def figure(path: Path, title: str, before: Callable[[Axes], None], after: Callable[[Axes], None],
           bounds: tuple[float, float, float, float], captions: tuple[str, str]) -> None:
    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    for ax, draw, caption in zip(axes, (before, after), captions):
        draw(ax)
        ax.set_xlim(bounds[0], bounds[2])
        ax.set_ylim(bounds[1], bounds[3])
        ax.set_aspect("equal")
        ax.set_title(caption, fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, linewidth=0.3, color="#e0e0e0")
        ax.set_axisbelow(True)
    axes[0].set_ylabel("y [m]", fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.savefig(path, dpi=110)


def draw_pieces(ax: Axes, pieces: list[Polygon]) -> None:
    for k, p in enumerate(pieces):
        draw_geometry(ax, p, **{**RESULT_STYLE, "edgecolor": PIECE_EDGES[k % len(PIECE_EDGES)], "linewidth": 1.8})


def tsq_figures(out: Path) -> list[Path]:
    paths = []
    pre, post = "pre-transformation", "post-transformation"

    g = box(1, 1, 5, 3)
    def b_eq(ax):
        draw_geometry(ax, g, **SA_STYLE)
        label(ax, g, "SA")
    def a_eq(ax):
        draw_pieces(ax, spatial.apply_tsq("EqualArea", g, ()))
    p = out / "equal_area.png"
    figure(p, "EqualArea(SA, []): the BA is the SA's own area", b_eq, a_eq, (0, 0, 6, 4), (pre, post))
    paths.append(p)

    def a_buf(ax):
        draw_geometry(ax, g, **SA_STYLE)
        draw_pieces(ax, spatial.apply_tsq("BufferArea", g, (0.5,)))
        pt = Point(5.55, 3.6)
        draw_geometry(ax, pt, color="#08519c", markersize=4, zorder=4)
        draw_pieces(ax, spatial.apply_tsq("BufferArea", pt, (0.3,)))
    def b_buf(ax):
        draw_geometry(ax, g, **SA_STYLE)
        label(ax, g, "SA")
        draw_geometry(ax, Point(5.55, 3.6), color="#08519c", markersize=4, zorder=4)
    p = out / "buffer_area.png"
    figure(p, "BufferArea(SA, [buffer value]): grown on every side (points become discs)", b_buf, a_buf,
           (0, 0, 6, 4), (pre, "post: buffer 0.5 m (box), 0.3 m (point)"))
    paths.append(p)

    lane = box(0.5, 1.0, 5.5, 2.5)
    def b_ar(ax):
        draw_geometry(ax, lane, **SA_STYLE)
        label(ax, lane, "lane")
    def a_ar(ax):
        draw_geometry(ax, lane, **{**SA_STYLE, "alpha": 0.4})
        draw_pieces(ax, spatial.apply_tsq("AroundArea", lane, (0.5,)))
    p = out / "around_area.png"
    figure(p, "AroundArea(SA, [width]): a ring outside the SA, cut into simple BAs", b_ar, a_ar,
           (0, 0, 6, 3.5), (pre, "post: width 0.5 m, 2 pieces (one ring each)"))
    paths.append(p)

    # AreaInDirection with the lane-relative direction of Table 1's SB6/SB7: each pillar's area lies on the
    # side its lane's traffic comes from, resolved as the behavior map does (spatial.lane_of + the lane's
    # direction, reversed for "against_lane_direction").
    east = SA("lane E", frozenset({KG + "Lane"}), box(0, 0.5, 6, 2.2), False, {"direction": (1.0, 0.0)})
    west = SA("lane W", frozenset({KG + "Lane"}), box(0, 2.8, 6, 4.5), False, {"direction": (-1.0, 0.0)})
    pillars = [box(3.5, 0.2, 4.1, 0.9), box(3.0, 4.1, 3.6, 4.8)]

    def against_lane(geom):
        d = spatial.lane_of(geom, [east, west]).annotations["direction"]
        return (-d[0], -d[1])

    def b_aid(ax):
        for ln, text, y, dx in ((east, "lane E, direction [1, 0]", 1.35, 1.2), (west, "lane W, direction [-1, 0]",
                                                                                 3.65, -1.2)):
            draw_geometry(ax, ln.geometry, **OTHER_STYLE)
            ax.annotate(text, (0.1, ln.geometry.bounds[3] - 0.12), ha="left", va="top", fontsize=8, zorder=50)
            x0 = 4.6 if dx > 0 else 5.8
            ax.arrow(x0, y, dx, 0, width=0.05, color="#525252", length_includes_head=True, zorder=5)
        for k, pl in enumerate(pillars, 1):
            draw_geometry(ax, pl, **SA_STYLE)
            label(ax, pl, f"P{k}")

    def a_aid(ax):
        b_aid(ax)
        for pl in pillars:
            draw_pieces(ax, spatial.apply_tsq("AreaInDirection", pl, (against_lane(pl), 1.5, 1.0)))
    p = out / "area_in_direction.png"
    figure(p, "AreaInDirection(SA, [direction, length, width]): in front of the SA, seen from its lane", b_aid,
           a_aid, (0, 0, 6, 5), (pre, 'post: ("against_lane_direction", 1.5 m, 1.0 m)'))
    paths.append(p)

    human = Point(3.0, 2.0).buffer(0.25)
    robot = Point(6.5, 3.2).buffer(0.3)
    def b_h(ax):
        draw_geometry(ax, human, **SA_STYLE)
        label(ax, human, "H", color="white")
        draw_geometry(ax, robot, facecolor="none", edgecolor="#006400", linewidth=2, zorder=4)
        label(ax, robot, "robot", color="#006400")
    def a_h(ax):
        b_h(ax)
        c = robot.centroid
        draw_pieces(ax, spatial.apply_tsq("HumanInDirection", human, (0.8, 1.5), toward=(c.x, c.y)))
    p = out / "human_in_direction.png"
    figure(p, "HumanInDirection(SA, [radius, length]): comfort zone, longer toward the robot", b_h, a_h,
           (0, 0, 7.2, 4), (pre, "post: radius 0.8 m, length 1.5 m"))
    paths.append(p)
    return paths


def fsq_figures(out: Path) -> list[Path]:
    paths = []
    lanes = [sa("lane A", "Lane", box(0.5, 0.5, 6.5, 2.0)), sa("lane B", "Lane", box(0.5, 2.5, 6.5, 4.0))]
    goals = [sa("goal", "Goal", box(4.5, 0.9, 5.3, 1.6))]
    parts = [sa("P1", "Pillar", box(2.0, 1.7, 2.5, 2.2)), sa("P2", "Pillar", box(3.5, 2.9, 4.0, 3.4)),
             sa("P3", "Pillar", box(5.8, 4.3, 6.3, 4.8))]
    robot = [sa("robot", "Robot", Point(1.5, 1.25).buffer(0.35), True)]
    bounds = (0, 0, 7, 5)

    def show(ax, first, second, kept=None):
        keep = {k.id for k in kept} if kept is not None else None
        items = [(s, OTHER_STYLE, "#252525") for s in second]
        for s in first:
            style = SA_STYLE if keep is None else (KEPT_STYLE if s.id in keep else DROPPED_STYLE)
            items.append((s, style, "#08306b"))
        # large areas first, so that small ones (goal, robot, pillars) stay visible on top
        for z, (s, style, color) in enumerate(sorted(items, key=lambda t: -t[0].geometry.area)):
            draw_geometry(ax, s.geometry, **{**style, "zorder": 2 + z})
            if s.geometry.area > 4.0:  # name big areas in their corner, small ones in their middle
                x0, _, _, y1 = s.geometry.bounds
                ax.annotate(s.id, (x0 + 0.1, y1 - 0.1), ha="left", va="top", fontsize=8, color=color, zorder=50)
            else:
                label(ax, s.geometry, s.id, color=color)

    cases = [
        ("contains", "Contains(SA_1 = lanes, SA_2 = goal): lanes that contain the goal", lanes, goals,
         spatial.contains(lanes, goals)),
        ("contained_in", "ContainedIn(SA_1 = pillars, SA_2 = lanes): pillars inside a lane", parts, lanes,
         spatial.contained_in(parts, lanes)),
        ("intersects", "Intersects(SA_1 = pillars, SA_2 = lanes): pillars touching a lane", parts, lanes,
         spatial.intersects(parts, lanes)),
    ]
    for name, title, first, second, kept in cases:
        p = out / f"{name}.png"
        figure(p, title, lambda ax, f=first, s=second: show(ax, f, s),
               lambda ax, f=first, s=second, k=kept: show(ax, f, s, k), bounds,
               ("pre-filtering (blue: first argument)", "post-filtering (orange: kept)"))
        paths.append(p)
    nested = spatial.contains(spatial.contains(lanes, goals), robot)
    p = out / "nested_contains.png"
    figure(p, "Contains(Contains(lane, destination), robot): the robot's lane to the destination",
           lambda ax: show(ax, lanes, goals + robot), lambda ax: show(ax, lanes, goals + robot, nested), bounds,
           ("pre-filtering", "post-filtering (orange: kept)"))
    paths.append(p)
    return paths


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "spatial_queries"
    out.mkdir(parents=True, exist_ok=True)
    for p in tsq_figures(out) + fsq_figures(out):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
