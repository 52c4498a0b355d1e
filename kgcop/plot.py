"""Pictures of semantic maps and behavior maps (matplotlib, object-oriented API, Agg canvas).

Colours follow the paper (Figure 6): green stop areas, blue drive areas with a white arrow in the drive
direction, orange avoid areas, red no-enter areas; BAs are semi-transparent so that stacked BAs stay
visible. The semantic map underneath: walls and pillars dark grey, lanes light grey (with a grey arrow in
their ``direction``), goals outlined (the destination thicker), functional areas lilac, stop markings
hatched, humans and other robots outlined, the robot a dark green circle with its heading.

Nothing here touches pyplot's global state: :func:`draw_behavior_map` draws on an ``Axes`` you give it,
:func:`save_behavior_map_png` makes its own ``Figure`` with an Agg canvas. Axes are in metres (map frame)
with equal aspect.

Figures do not depend on where kgcop runs: matplotlib reads ``./matplotlibrc`` from the working directory
(then ``$MATPLOTLIBRC`` and the user's configuration) when it is imported, so a file dropped beside a
scenario could change every figure (or set ``text.usetex`` and start LaTeX). Every figure kgcop writes is
drawn under :func:`default_style`, matplotlib's own defaults.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, PathPatch
from matplotlib.path import Path as MplPath
from shapely.geometry import (
    GeometryCollection,
    LineString,
    MultiLineString,
    MultiPoint,
    MultiPolygon,
    Point,
    Polygon,
)
from shapely.geometry.base import BaseGeometry

from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.spatial import SA, SpatialStore

if TYPE_CHECKING:
    from kgcop.runtime.behavior_map import BehaviorMap

__all__ = ["BA_COLORS", "BA_ORDER", "draw_bas", "draw_behavior_map", "draw_geometry", "draw_semantic_map",
           "save_behavior_map_png"]

KG = "https://w3id.org/kgcop#"

#: EB_type -> face colour of its BAs (paper Figure 6)
BA_COLORS: dict[str, str] = {"stop": "#2ca02c", "drive": "#1f77b4", "avoid": "#ff7f0e", "no_enter": "#d62728"}
#: drawing order of BA types, bottom first
BA_ORDER: tuple[str, ...] = ("drive", "avoid", "stop", "no_enter")
BA_LABELS = {"stop": "stop area", "drive": "drive area", "avoid": "avoid area", "no_enter": "no-enter area"}
BA_ALPHA = 0.38

#: SA class (local name) -> (label, style); the first class of this list an SA has decides its style
SA_STYLES: list[tuple[str, str, dict[str, Any]]] = [
    ("Robot", "robot", {"facecolor": "none", "edgecolor": "#006400", "linewidth": 2.0, "zorder": 9}),
    ("OtherRobot", "other robot", {"facecolor": "#9ecae1", "edgecolor": "#08306b", "linewidth": 1.5, "zorder": 8}),
    ("Human", "human", {"facecolor": "#fbb4c4", "edgecolor": "#7a0177", "linewidth": 1.5, "zorder": 8}),
    ("UnclassifiedLaserpoint", "laser points", {"color": "black", "markersize": 2.5, "zorder": 9}),
    ("Wall", "wall", {"facecolor": "#4d4d4d", "edgecolor": "#262626", "linewidth": 0.5, "zorder": 3}),
    ("Pillar", "pillar", {"facecolor": "#4d4d4d", "edgecolor": "#262626", "linewidth": 0.5, "zorder": 3}),
    ("Door", "door", {"facecolor": "#c7a27c", "edgecolor": "#7f5539", "linewidth": 0.8, "zorder": 3}),
    ("StopMarking", "stop marking", {"facecolor": "white", "edgecolor": "black", "hatch": "////",
                                     "linewidth": 0.8, "zorder": 2}),
    ("Destination", "destination", {"facecolor": "none", "edgecolor": "#00441b", "linewidth": 2.2,
                                    "linestyle": "-", "zorder": 4}),
    ("Goal", "goal", {"facecolor": "none", "edgecolor": "#238b45", "linewidth": 1.0, "linestyle": "--",
                      "zorder": 4}),
    ("FunctionalArea", "functional area", {"facecolor": "#dadaeb", "edgecolor": "#6a51a3", "linewidth": 0.8,
                                           "zorder": 2}),
    ("Lane", "lane", {"facecolor": "#f0f0f0", "edgecolor": "#bdbdbd", "linewidth": 0.8, "zorder": 1}),
]
_DEFAULT_SA_STYLE = {"facecolor": "none", "edgecolor": "#969696", "linewidth": 0.8, "zorder": 2}


# ---------------------------------------------------------------------------------------------------
# geometry -> artists
# ---------------------------------------------------------------------------------------------------

def _ring_path(coords: Any) -> tuple[list[tuple[float, float]], list[int]]:
    pts = [(float(x), float(y)) for x, y, *_ in coords]
    codes = [MplPath.MOVETO] + [MplPath.LINETO] * (len(pts) - 2) + [MplPath.CLOSEPOLY]
    return pts, codes


def _polygon_path(poly: Polygon) -> MplPath:
    verts: list[tuple[float, float]] = []
    codes: list[int] = []
    for ring in (poly.exterior, *poly.interiors):
        v, c = _ring_path(ring.coords)
        verts += v
        codes += c
    return MplPath(verts, codes)


def draw_geometry(ax: Axes, geom: BaseGeometry, **style: Any) -> None:
    """Draw any shapely geometry (metres): polygons as patches (holes kept), lines, points as markers.

    Patch keywords (``facecolor``, ``edgecolor``, ``alpha``, ``hatch``, ...) apply to polygons; ``color``,
    ``markersize``, ``linewidth`` and ``zorder`` to points and lines too.
    """
    if geom.is_empty:
        return
    if isinstance(geom, Polygon):
        ax.add_patch(PathPatch(_polygon_path(geom), **style))
    elif isinstance(geom, (MultiPolygon, GeometryCollection, MultiLineString)):
        for part in geom.geoms:
            draw_geometry(ax, part, **style)
    elif isinstance(geom, (Point, MultiPoint)):
        xy = np.asarray([(p.x, p.y) for p in getattr(geom, "geoms", [geom])])
        ax.plot(xy[:, 0], xy[:, 1], linestyle="none", marker="o",
                color=style.get("color", style.get("edgecolor", "black")),
                markersize=style.get("markersize", 3), zorder=style.get("zorder", 5))
    elif isinstance(geom, LineString):
        xs, ys = geom.xy
        ax.plot(xs, ys, color=style.get("color", style.get("edgecolor", "black")),
                linewidth=style.get("linewidth", 1.0), zorder=style.get("zorder", 5))


def _arrow(ax: Axes, geom: BaseGeometry, direction: Sequence[float], color: str, zorder: float,
           max_length: float = 2.5) -> None:
    """An arrow along unit ``direction`` through a point inside ``geom``, sized to fit it."""
    if geom.is_empty or not geom.area:
        return
    d = np.asarray(direction, dtype=float)
    n = float(np.hypot(*d))
    if not math.isfinite(n) or n < 1e-9:
        return
    d = d / n
    p = geom.representative_point()
    coords = np.asarray(geom.exterior.coords if isinstance(geom, Polygon) else geom.envelope.exterior.coords)
    extent = float((coords @ d).max() - (coords @ d).min())
    across = float((coords @ np.array([-d[1], d[0]])).max() - (coords @ np.array([-d[1], d[0]])).min())
    length = min(max_length, 0.45 * extent)
    if length <= 0:
        return
    width = max(0.02, min(0.12 * across, 0.08 * length))
    ax.arrow(p.x - d[0] * length / 2, p.y - d[1] * length / 2, d[0] * length, d[1] * length,
             width=width, head_width=3 * width, head_length=min(3 * width, 0.4 * length),
             length_includes_head=True, color=color, zorder=zorder, linewidth=0)


def _local(iri: str) -> str:
    return iri[len(KG):] if iri.startswith(KG) else iri.rsplit("/", 1)[-1].rsplit("#", 1)[-1]


def _style_of(sa: SA) -> tuple[str, str, dict[str, Any]]:
    names = {_local(c) for c in sa.classes}
    for cls, label, style in SA_STYLES:
        if cls in names:
            return cls, label, style
    return "", "annotation", _DEFAULT_SA_STYLE


# ---------------------------------------------------------------------------------------------------
# maps
# ---------------------------------------------------------------------------------------------------

def draw_semantic_map(ax: Axes, sas: Iterable[SA], *, labels: bool = True) -> set[str]:
    """Draw the SAs of a semantic map; returns the set of legend labels used."""
    used: set[str] = set()
    for sa in sorted(sas, key=lambda s: _style_of(s)[2].get("zorder", 2)):
        cls, label, style = _style_of(sa)
        used.add(label)
        if cls == "UnclassifiedLaserpoint" or sa.geometry.geom_type in ("Point", "MultiPoint"):
            draw_geometry(ax, sa.geometry, color=style.get("color", style.get("edgecolor", "black")),
                          markersize=style.get("markersize", 3), zorder=style.get("zorder", 9))
            continue
        draw_geometry(ax, sa.geometry, **style)
        if cls == "Lane" and "direction" in sa.annotations:
            _arrow(ax, sa.geometry, sa.annotations["direction"], "#bdbdbd", 1.5, max_length=1.5)
        if cls == "Robot" and "theta" in sa.annotations:
            c = sa.geometry.centroid
            r = math.sqrt(sa.geometry.area / math.pi)
            th = float(sa.annotations["theta"])
            ax.plot([c.x, c.x + r * math.cos(th)], [c.y, c.y + r * math.sin(th)], color=style["edgecolor"],
                    linewidth=1.5, zorder=style["zorder"])
        if labels and cls == "Lane":  # in the lane's corner, clear of its direction arrow
            x0, _, _, y1 = sa.geometry.bounds
            ax.annotate(sa.id, (x0 + 0.15, y1 - 0.15), fontsize=6, ha="left", va="top", color="#737373",
                        zorder=12, annotation_clip=True)
        elif labels and cls in ("Goal", "Destination", "Pillar", "FunctionalArea", "StopMarking", "Human",
                                "OtherRobot"):
            p = sa.geometry.representative_point()
            ax.annotate(sa.id, (p.x, p.y), fontsize=6, ha="center", va="center", color="#252525",
                        zorder=12, annotation_clip=True)
    return used


def draw_bas(ax: Axes, bas: Iterable[BehaviorArea]) -> set[str]:
    """Draw BAs in the paper's colours, stacked by type (drive at the bottom); returns the EB types drawn."""
    bas = list(bas)
    used: set[str] = set()
    for rank, eb in enumerate(BA_ORDER):
        for ba in bas:
            if ba.EB_type != eb:
                continue
            used.add(eb)
            z = 5 + 0.2 * rank
            draw_geometry(ax, ba.polygon, facecolor=BA_COLORS[eb], edgecolor=BA_COLORS[eb], alpha=BA_ALPHA,
                          linewidth=0.6, zorder=z)
            d = ba.parameter("direction array") or ba.parameter("direction")
            if d is not None and not isinstance(d, str):
                _arrow(ax, ba.polygon, d, "white", 5 + 0.2 * len(BA_ORDER))  # above every BA layer
    return used


def draw_behavior_map(ax: Axes, store_or_map: SpatialStore | BehaviorMap | Iterable[SA],
                      bas: Iterable[BehaviorArea] | None = None, *, title: str | None = None,
                      labels: bool = True, legend: bool = True) -> None:
    """Draw a semantic map and its BAs on ``ax`` (metres, map frame, equal aspect, legend).

    ``store_or_map`` is a :class:`kgcop.runtime.behavior_map.BehaviorMap` (its ``bas`` are drawn unless ``bas`` is
    given), a :class:`kgcop.runtime.spatial.SpatialStore` or any iterable of SAs.
    """
    store: Iterable[SA]
    if hasattr(store_or_map, "store") and hasattr(store_or_map, "bas"):
        store = store_or_map.store  # type: ignore[union-attr]
        if bas is None:
            bas = store_or_map.bas  # type: ignore[union-attr]
    else:
        store = store_or_map  # type: ignore[assignment]
    sas = list(store)
    used_sa = draw_semantic_map(ax, sas, labels=labels)
    used_ba = draw_bas(ax, bas or [])
    geoms = [sa.geometry for sa in sas] + [b.polygon for b in (bas or [])]
    if geoms:
        b = np.array([g.bounds for g in geoms if not g.is_empty])
        pad = 0.5
        ax.set_xlim(b[:, 0].min() - pad, b[:, 2].max() + pad)
        ax.set_ylim(b[:, 1].min() - pad, b[:, 3].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.3, color="#d9d9d9", zorder=0)
    ax.set_axisbelow(True)
    if title:
        ax.set_title(title)
    if legend:
        handles = [Patch(facecolor=BA_COLORS[eb], alpha=BA_ALPHA + 0.2, label=BA_LABELS[eb])
                   for eb in BA_ORDER if eb in used_ba]
        for cls, label, style in reversed(SA_STYLES):
            if label in used_sa:
                if cls == "UnclassifiedLaserpoint":
                    handles.append(Line2D([], [], marker="o", linestyle="none", color="black", markersize=3,
                                          label=label))
                else:
                    handles.append(Patch(**{k: v for k, v in style.items() if k != "zorder"}, label=label))
        if handles:
            ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)


@contextmanager
def default_style() -> Iterator[None]:
    """Draw under matplotlib's own defaults, whatever ``./matplotlibrc``, ``$MATPLOTLIBRC`` or the user's
    configuration set; the previous settings come back afterwards."""
    with matplotlib.rc_context():
        matplotlib.rcdefaults()
        yield


def save_behavior_map_png(path: str | Path, store_or_map: SpatialStore | BehaviorMap | Iterable[SA],
                          bas: Iterable[BehaviorArea] | None = None, *, title: str | None = None,
                          dpi: int = 130, width_in: float = 10.0, labels: bool = True) -> Path:
    """Draw :func:`draw_behavior_map` into a PNG file at ``path`` and return the path."""
    path = Path(path)
    with default_style():
        fig = Figure(figsize=(width_in, width_in * 0.62), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        draw_behavior_map(ax, store_or_map, bas, title=title, labels=labels)
        fig.savefig(path, dpi=dpi)
    return path
