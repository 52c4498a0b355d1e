"""``analysis.png``: the behavior map in the paper's colours with the non-progress regions hatched and labelled.

The semantic map and the union of the behavior maps the sampled poses produced are drawn with
:func:`kgcop.plot.draw_behavior_map` (green stop, blue drive, orange avoid, red no-enter areas). A drive
area's direction may depend on where the robot is (``toward_destination``), so instead of one arrow per
drive area, white arrows on a sparse grid show the drive direction the robot gets at that position. On top,
each region of a non-progress class is outlined and hatched in its class's style and labelled with its id
and area. What is not hatched makes progress.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from kgcop.plot import draw_behavior_map, draw_geometry
from kgcop.runtime.behavior_area import BehaviorArea

__all__ = ["CLASS_STYLES", "picture_bas", "save_analysis_png"]

_ROBOT = "https://w3id.org/kgcop#Robot"

#: non-progress class -> (label, edge colour, hatch)
CLASS_STYLES: dict[str, tuple[str, str, str]] = {
    "zero_input": ("zero input", "#000000", "xxx"),
    "infeasible": ("infeasible", "#7b00a8", "+++"),
    "no_progress": ("no progress", "#8c510a", "\\\\\\"),
    "no_drive": ("no drive area", "#636363", ".."),
    "at_goal": ("at the goal (intended)", "#00441b", "oo"),
}


def _without_direction(b: BehaviorArea) -> BehaviorArea:
    keep = [(t, v) for t, v in zip(b.EB_parameter_type, b.EB_parameter_value) if not isinstance(v, (tuple, list))]
    return BehaviorArea.from_polygon(b.id, b.polygon, EB_type=b.EB_type, EB_parameter_type=tuple(t for t, _ in keep),
                                     EB_parameter_value=tuple(v for _, v in keep), intention_type=b.intention_type,
                                     remove_at_every_loop=b.remove_at_every_loop,
                                     semantic_behavior=b.semantic_behavior, source_sas=b.source_sas)


def _direction_field(ax: Any, analysis: Any, arrows: int = 28) -> None:
    """White arrows: the drive direction at positions on a grid of about ``arrows`` along the longer side."""
    if not analysis.cells:
        return
    xy = np.array(list(analysis.cells.values()))
    span = float(max(np.ptp(xy[:, 0]), np.ptp(xy[:, 1]), 1e-9))
    step = max(analysis.settings.resolution, span / arrows)
    k = max(1, round(step / analysis.settings.resolution))
    nx = analysis.shape[1]
    pts, vec = [], []
    for i in analysis.cells:
        r, c = divmod(i, nx)
        if r % k or c % k:
            continue
        dirs = analysis.infos[i].directions
        if dirs:
            pts.append(analysis.cells[i])
            vec.append(dirs[0])
    if pts:
        P, V = np.array(pts), np.array(vec) * step * 0.7
        ax.quiver(P[:, 0] - V[:, 0] / 2, P[:, 1] - V[:, 1] / 2, V[:, 0], V[:, 1], angles="xy", scale_units="xy",
                  scale=1.0, color="white", edgecolor="#08306b", linewidth=0.3, width=0.0022, headwidth=4,
                  zorder=7)


def picture_bas(analysis: Any) -> list[BehaviorArea]:
    """The BAs the picture draws: the union of the sampled behavior maps, one copy per area, drive areas
    without their direction (it depends on the pose; the arrow field shows it), each still naming its SB."""
    drawn, seen = [], set()
    for b in analysis.bas:
        key = (b.EB_type, b.coordinates_x, b.coordinates_y)
        if key in seen:
            continue
        seen.add(key)
        drawn.append(_without_direction(b) if b.EB_type == "drive" else b)
    return drawn


def save_analysis_png(path: str | Path, analysis: Any, *, title: str | None = None, dpi: int = 130,
                      width_in: float = 11.0, max_labels: int = 14) -> Path:
    """Draw the analysis picture into ``path`` (PNG) and return the path."""
    geoms = [sa.geometry for sa in (analysis.sas or [])] + [b.polygon for b in analysis.bas]
    x0, y0, x1, y1 = shapely.total_bounds(geoms) if geoms else (0.0, 0.0, 1.0, 1.0)
    aspect = min(1.1, max(0.3, (y1 - y0) / max(x1 - x0, 1e-9)))
    fig = Figure(figsize=(width_in, width_in * 0.78 * aspect + 1.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    drawn = picture_bas(analysis)
    # the map's own robot SA is not drawn: the analysis places the robot at every position
    sas = [sa for sa in (analysis.sas or []) if _ROBOT not in sa.classes]
    draw_behavior_map(ax, sas, drawn, title=title, labels=len(sas) <= 150, legend=True)   # ids clutter big maps
    _direction_field(ax, analysis)
    leg = ax.get_legend()
    old = list(leg.legend_handles) if leg is not None else []
    old_labels = [t.get_text() for t in leg.get_texts()] if leg is not None else []
    used = []
    regions = sorted(analysis.regions, key=lambda r: -r.area)
    for r in regions:
        _, colour, hatch = CLASS_STYLES.get(r.cls, (r.cls, "#000000", "++"))
        draw_geometry(ax, r.polygon, facecolor="none", edgecolor=colour, hatch=hatch, linewidth=1.0, zorder=10)
        if r.cls not in used:
            used.append(r.cls)
    # labels: deadlocks first, then by area; none on top of another
    rank = {"zero_input": 0, "infeasible": 0, "no_progress": 1, "at_goal": 2, "no_drive": 3}
    placed: list[tuple[float, float]] = []
    gap = 0.06 * max(x1 - x0, y1 - y0)
    for r in sorted(regions, key=lambda r: (rank.get(r.cls, 1), -r.area)):
        if len(placed) >= max_labels:
            break
        colour = CLASS_STYLES.get(r.cls, (r.cls, "#000000", "++"))[1]
        p = r.polygon.representative_point()
        if any(abs(p.x - qx) < gap and abs(p.y - qy) < gap / 2 for qx, qy in placed):
            continue
        placed.append((p.x, p.y))
        text = f"{r.id}\n{r.area:.1f} m²"
        ax.annotate(text, (p.x, p.y), fontsize=6, ha="center", va="center", color=colour, zorder=13,
                    bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": colour, "alpha": 0.8,
                          "linewidth": 0.6}, annotation_clip=True)
    extra = [Patch(facecolor="white", edgecolor=CLASS_STYLES[c][1], hatch=CLASS_STYLES[c][2],
                   label=CLASS_STYLES[c][0]) for c in CLASS_STYLES if c in used]
    ax.legend(handles=old + extra, labels=old_labels + [h.get_label() for h in extra], loc="upper left",
              bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")     # the legend outside the axes stays in the picture
    return path
