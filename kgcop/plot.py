"""Pictures of semantic maps and behavior maps (matplotlib, object-oriented API, Agg canvas).

Colours follow the paper (Figure 6): green stop areas, blue drive areas with a white arrow in the drive
direction, orange avoid areas, red no-enter areas; BAs are semi-transparent so that stacked BAs stay
visible. The semantic map underneath: walls and pillars dark grey, lanes light grey (with a grey arrow in
their ``direction``), goals outlined (the destination thicker), functional areas lilac, stop markings
hatched, humans and other robots outlined, the robot a dark green circle with its heading; an SA of a
user's own class (an imported Lanelet2 keep-out area) outlined grey under its class name.

The legend lists every element with the colour it is drawn in: an SA that semi-transparent BAs cover is
listed with the composite colour ("pillar / wall in no-enter area": dark grey under red), never as the
plain colour nobody sees. BAs carry labels naming their SBs (BAs on one polygon share a label), and a
drive arrow can be told to keep off a driven path (``avoid``). Labels sit below a path drawn at zorder 8.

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
import shapely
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

__all__ = ["BA_COLORS", "BA_ORDER", "ba_label", "draw_bas", "draw_behavior_map", "draw_geometry",
           "draw_semantic_map", "save_behavior_map_png"]

KG = "https://w3id.org/kgcop#"

#: EB_type -> face colour of its BAs (paper Figure 6)
BA_COLORS: dict[str, str] = {"stop": "#2ca02c", "drive": "#1f77b4", "avoid": "#ff7f0e", "no_enter": "#d62728"}
#: drawing order of BA types, bottom first
BA_ORDER: tuple[str, ...] = ("drive", "avoid", "stop", "no_enter")
BA_LABELS = {"stop": "stop area", "drive": "drive area", "avoid": "avoid area", "no_enter": "no-enter area"}
BA_ALPHA = 0.38
#: face colour of BAs of an EB type the application added (not one of the paper's four)
OTHER_BA_COLOR = "#7f7f7f"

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
#: z order of map and BA labels: above the areas, below a driven path (zorder 8) that a figure draws on top
LABEL_Z = 7.0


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
           max_length: float = 2.5, avoid: BaseGeometry | None = None) -> None:
    """An arrow along unit ``direction`` through a point inside ``geom``, sized to fit it; with ``avoid``
    (e.g. a driven path) at the place inside ``geom`` farthest from it, so that it covers nothing."""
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
    if avoid is not None and not avoid.is_empty:
        p = _far_point(geom, avoid, d, length) or p
    ax.arrow(p.x - d[0] * length / 2, p.y - d[1] * length / 2, d[0] * length, d[1] * length,
             width=width, head_width=3 * width, head_length=min(3 * width, 0.4 * length),
             length_includes_head=True, color=color, zorder=zorder, linewidth=0)


def _far_point(geom: BaseGeometry, avoid: BaseGeometry, d: np.ndarray, length: float) -> Point | None:
    """The centre of an arrow of ``length`` along ``d`` inside ``geom`` that keeps farthest from ``avoid``."""
    x0, y0, x1, y1 = geom.bounds
    best, best_dist = None, -1.0
    for fx in np.linspace(0.15, 0.85, 8):
        for fy in np.linspace(0.15, 0.85, 8):
            c = Point(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0))
            seg = LineString([(c.x - d[0] * length / 2, c.y - d[1] * length / 2),
                              (c.x + d[0] * length / 2, c.y + d[1] * length / 2)])
            if not geom.contains(seg):
                continue
            dist = seg.distance(avoid)
            if dist > best_dist + 1e-9:
                best, best_dist = c, dist
    return best


def _local(iri: str) -> str:
    return iri[len(KG):] if iri.startswith(KG) else iri.rsplit("/", 1)[-1].rsplit("#", 1)[-1]


def _style_of(sa: SA) -> tuple[str, str, dict[str, Any]]:
    names = {_local(c) for c in sa.classes}
    for cls, label, style in SA_STYLES:
        if cls in names:
            return cls, label, style
    own = sorted(_local(c) for c in sa.classes if not c.startswith(KG))   # a user's class: its name in the legend
    return "", (own[0] if own else "annotation"), _DEFAULT_SA_STYLE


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
                        zorder=LABEL_Z, annotation_clip=True)
        elif labels and cls in ("Goal", "Destination", "Pillar", "FunctionalArea", "StopMarking", "Human",
                                "OtherRobot"):
            p = sa.geometry.representative_point()
            ax.annotate(sa.id, (p.x, p.y), fontsize=6, ha="center", va="center", color="#252525",
                        zorder=LABEL_Z, annotation_clip=True)
    return used


def draw_bas(ax: Axes, bas: Iterable[BehaviorArea], *, labels: bool = False,
             avoid: BaseGeometry | None = None, label_injected: bool = True) -> set[str]:
    """Draw BAs in the paper's colours, stacked by type (drive at the bottom); returns the EB types drawn.
    ``labels``: name each BA's SB (BAs on the same polygon share one label); ``avoid``: a path the drive
    arrows keep clear of (``label_injected=False``: injected BAs are labelled by the caller). A BA of an EB
    type kgcop does not know is drawn grey."""
    bas = list(bas)
    used: set[str] = set()
    order = [*BA_ORDER, *sorted({b.EB_type for b in bas} - set(BA_ORDER))]
    for rank, eb in enumerate(order):
        for ba in bas:
            if ba.EB_type != eb:
                continue
            used.add(eb)
            z = 5 + 0.2 * rank
            colour = BA_COLORS.get(eb, OTHER_BA_COLOR)
            draw_geometry(ax, ba.polygon, facecolor=colour, edgecolor=colour, alpha=BA_ALPHA, linewidth=0.6, zorder=z)
            d = ba.parameter("direction array") or ba.parameter("direction")
            if d is not None and not isinstance(d, str):
                _arrow(ax, ba.polygon, d, "white", 5 + 0.2 * len(order), avoid=avoid)  # above every BA layer
    if labels:
        _label_bas(ax, [b for b in bas if label_injected or b.semantic_behavior is not None])
    return used


def ba_label(ba: BehaviorArea) -> str:
    """The short name of a BA's origin: its SB (``SB_4`` -> ``SB4``), or ``injected <id>``."""
    if ba.semantic_behavior is None:
        return f"injected {ba.id}"
    return _local(ba.semantic_behavior).replace("SB_", "SB")


def _label_bas(ax: Axes, bas: Sequence[BehaviorArea]) -> None:
    """Name the SBs of the BAs: BAs on the same polygon share a label, and touching areas with the same
    label (the walls of a room) get it once; inside at the lower left of a large area, above a small one,
    in the colour of the most restrictive BA type."""
    groups: dict[bytes, list[BehaviorArea]] = {}
    for ba in bas:
        groups.setdefault(ba.polygon.normalize().wkb, []).append(ba)
    by_text: dict[tuple[str, str], list[Polygon]] = {}
    for group in groups.values():
        names = list(dict.fromkeys(ba_label(b) for b in group))
        eb = max((b.EB_type for b in group), key=lambda e: BA_ORDER.index(e) if e in BA_ORDER else -1)
        by_text.setdefault((", ".join(names), eb), []).append(group[0].polygon)
    placed: list[tuple[float, float]] = []
    for (text, eb), polys in by_text.items():
        colour = _darker(BA_COLORS.get(eb, OTHER_BA_COLOR))
        union = shapely.union_all(polys) if len(polys) > 1 else polys[0]
        for poly in getattr(union, "geoms", [union]):
            x0, y0, x1, y1 = poly.bounds
            large = poly.area >= 4.0 and (x1 - x0) > 2.0
            x, y = (x0 + 0.15, y0 + 0.12) if large else ((x0 + x1) / 2, y1 + 0.05)
            while any(abs(x - px) < 0.9 and abs(y - py) < 0.25 for px, py in placed):
                x += 0.12 * (len(text) + 1)      # another label is there: move along (~0.12 m per character)
            placed.append((x, y))
            ax.annotate(text, (x, y), fontsize=5.5, ha="left" if large else "center", va="bottom", color=colour,
                        zorder=LABEL_Z, annotation_clip=True)


def _darker(colour: str, f: float = 0.6) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb
    r, g, b = to_rgb(colour)
    return (r * f, g * f, b * f)


def _blend(base: Any, layers: Sequence[str], alpha: float = BA_ALPHA) -> tuple[float, float, float]:
    """The colour ``base`` shows under semi-transparent BA ``layers`` (bottom first), as Agg composites it."""
    from matplotlib.colors import to_rgb
    c = np.asarray(to_rgb(base))
    for layer in layers:
        c = alpha * np.asarray(to_rgb(BA_COLORS.get(layer, OTHER_BA_COLOR))) + (1 - alpha) * c
    return (float(c[0]), float(c[1]), float(c[2]))


def _coverage(sa: SA, unions: dict[str, BaseGeometry]) -> tuple[str, ...]:
    """The BA types (drawing order) whose areas cover at least 90 % of the SA."""
    g = sa.geometry
    if g.is_empty or g.area <= 0:
        return ()
    return tuple(eb for eb, u in unions.items() if g.intersection(u).area >= 0.9 * g.area)


def draw_behavior_map(ax: Axes, store_or_map: SpatialStore | BehaviorMap | Iterable[SA],
                      bas: Iterable[BehaviorArea] | None = None, *, title: str | None = None,
                      labels: bool = True, legend: bool = True, ba_labels: bool | None = None,
                      avoid: BaseGeometry | None = None, extra_legend: Sequence[Any] = (),
                      label_injected: bool = True) -> list[Any]:
    """Draw a semantic map and its BAs on ``ax`` (metres, map frame, equal aspect, legend).

    ``store_or_map`` is a :class:`kgcop.runtime.behavior_map.BehaviorMap` (its ``bas`` are drawn unless ``bas`` is
    given), a :class:`kgcop.runtime.spatial.SpatialStore` or any iterable of SAs. ``ba_labels`` (default:
    ``labels``) names each BA's SB; ``avoid`` is a path the drive arrows keep clear of; ``extra_legend``
    adds handles (a figure's path, people ...). The legend lists every element with the colour it is drawn
    in: an SA under semi-transparent BAs is listed with the composite colour ("pillar in no-enter area").
    Returns the legend handles.
    """
    store: Iterable[SA]
    if hasattr(store_or_map, "store") and hasattr(store_or_map, "bas"):
        store = store_or_map.store  # type: ignore[union-attr]
        if bas is None:
            bas = store_or_map.bas  # type: ignore[union-attr]
    else:
        store = store_or_map  # type: ignore[assignment]
    sas = list(store)
    bas = list(bas or [])
    used_sa = draw_semantic_map(ax, sas, labels=labels)
    used_ba = draw_bas(ax, bas, labels=labels if ba_labels is None else ba_labels, avoid=avoid,
                       label_injected=label_injected)
    geoms = [sa.geometry for sa in sas] + [b.polygon for b in bas]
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
    handles = _legend_handles(sas, bas, used_sa, used_ba) + list(extra_legend)
    if legend and handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    return handles


def _legend_handles(sas: Sequence[SA], bas: Sequence[BehaviorArea], used_sa: set[str], used_ba: set[str]) -> list[Any]:
    """Legend handles: BA types, then SA kinds (with the composite colour where BAs cover them)."""
    order = [*BA_ORDER, *sorted(used_ba - set(BA_ORDER))]
    handles: list[Any] = [Patch(facecolor=BA_COLORS.get(eb, OTHER_BA_COLOR), alpha=BA_ALPHA + 0.2,
                                label=BA_LABELS.get(eb, f"{eb} area")) for eb in order if eb in used_ba]
    unions = {eb: shapely.union_all([b.polygon for b in bas if b.EB_type == eb]) for eb in order if eb in used_ba}
    seen: dict[tuple[str, tuple[str, ...]], dict[str, Any]] = {}
    for sa in sas:
        cls, label, style = _style_of(sa)
        face = style.get("facecolor", "none")
        covered = () if cls in ("Lane", "UnclassifiedLaserpoint") or face == "none" else _coverage(sa, unions)
        seen.setdefault((label, covered), style)
    labels_in_order = [label for _, label, _ in reversed(SA_STYLES)] + sorted(used_sa - {lb for _, lb, _ in SA_STYLES})
    merged: dict[tuple[Any, ...], tuple[list[str], dict[str, Any], tuple[str, ...]]] = {}
    for label in labels_in_order:
        for (lb, covered), style in sorted(seen.items(), key=lambda kv: len(kv[0][1])):
            if lb != label:
                continue
            look = (tuple(sorted((k, str(v)) for k, v in style.items() if k != "zorder")), covered)
            merged.setdefault(look, ([], style, covered))[0].append(label)
    for names, style, covered in merged.values():
        label = " / ".join(names)
        if style.get("color") == "black" and "markersize" in style:      # laser points
            handles.append(Line2D([], [], marker="o", linestyle="none", color="black", markersize=3, label=label))
            continue
        kw = {k: v for k, v in style.items() if k != "zorder"}
        if covered:
            kw["facecolor"] = _blend(style["facecolor"], covered)
            label = f"{label} in {' + '.join(BA_LABELS.get(c, c).replace(' area', '') for c in covered)} area"
        handles.append(Patch(**kw, label=label))
    return handles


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
