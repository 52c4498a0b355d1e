"""Lane routing: which lanes lead from the robot to a goal (a lane graph over the semantic map).

The paper's Table 1 drive behavior (SB2) gives a drive area only on "the lane the robot is on that contains
the destination": a goal on another lane is out of reach of the method as published. This module finds
the sequence of lanes that does lead there, so that a mission layer can hand the behavior map one
destination per lane (:mod:`kgcop.runtime.navigation` does), with the user's SBs unchanged.

**The graph.** Nodes are *portals* — the places where two drivable areas (lanes) overlap or touch with
room for the footprint — plus the start and the goal. Two nodes on the same lane are joined by an edge of
that lane when the lane's one-way ``direction`` (if any) allows driving from the first to the second:
some point of the second lies ahead of some point of the first along the direction. An edge weighs the
distance between the nodes' centres over the lane's speed (its ``speed_limit``, at most ``v_max``), plus
``change_penalty`` s per lane change. The shortest path (networkx Dijkstra) gives the route.

**A route** is a list of :class:`Leg`: the lane to drive on and the region where the leg ends — the
portal into the next lane (on this lane's side), or the goal for the last leg.

Plain values only: lanes are shapely polygons in the map frame (m), directions unit 2-tuples (map
frame), speeds m/s, costs s. Nothing here knows about RDF or behavior areas.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import networkx as nx
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

__all__ = ["Lane", "LaneGraph", "Leg", "NoRoute", "Portal", "Route"]


class NoRoute(Exception):
    """No sequence of lanes leads from the start to the goal (with the given lanes and portals excluded)."""


@dataclass(frozen=True)
class Lane:
    """A drivable area: ``polygon`` (m, map frame), an optional one-way ``direction`` (unit 2-tuple, map
    frame; None: both ways) and an optional ``speed_limit`` (m/s)."""

    id: str
    polygon: Polygon
    direction: tuple[float, float] | None = None
    speed_limit: float | None = None


@dataclass(frozen=True)
class Portal:
    """Where the footprint can pass between lanes ``a`` and ``b``: ``region`` is their overlap, or for
    lanes that only touch, a strip of ``depth`` m on both sides of the shared boundary; ``width`` (m) is
    the room across it (the longer side of the region's minimum rotated rectangle, or the length of the
    shared boundary)."""

    id: str
    a: str
    b: str
    region: Polygon
    width: float
    touching: bool = False

    def side(self, lane: Lane) -> BaseGeometry:
        """The part of the portal that lies in ``lane`` (the waypoint of a leg that ends here)."""
        part = self.region.intersection(lane.polygon)
        return part if not part.is_empty else self.region

    @property
    def centre(self) -> tuple[float, float]:
        c = self.region.centroid
        return (c.x, c.y)


@dataclass(frozen=True)
class Leg:
    """One lane of a route: drive on ``lane`` until ``portal`` (None for the last leg, which ends in the
    goal). ``target`` is where the leg ends: the portal's part on this lane, or the goal."""

    lane: str
    target: BaseGeometry
    portal: Portal | None = None
    next_lane: str | None = None


@dataclass(frozen=True)
class Route:
    """A route: its legs in order, its cost (s) and the lanes it uses."""

    legs: tuple[Leg, ...]
    cost: float
    nodes: tuple[str, ...] = field(default=())

    @property
    def lanes(self) -> tuple[str, ...]:
        return tuple(leg.lane for leg in self.legs)

    def describe(self) -> str:
        return " -> ".join(self.lanes) + f" ({self.cost:.1f} s)"


def _long_side(geom: BaseGeometry) -> float:
    rect = geom.minimum_rotated_rectangle
    if not isinstance(rect, Polygon):
        return float(geom.length)
    (x0, y0), (x1, y1), (x2, y2) = list(rect.exterior.coords)[:3]
    return max(math.hypot(x1 - x0, y1 - y0), math.hypot(x2 - x1, y2 - y1))


class LaneGraph:
    """The lane graph of a set of lanes, for a robot of footprint ``radius`` (m) and top speed ``v_max``
    (m/s).

    ``touch_tolerance`` (m): lanes closer than this count as touching; ``min_overlap`` (m²): smaller
    overlaps are slivers and ignored; ``change_penalty`` (s) is added per lane change so that, of two
    routes about as fast, the one with fewer lane changes wins; portals longer than ``split_above`` (m;
    lanes side by side) are split into pieces of about ``piece_length`` m.
    """

    def __init__(self, lanes: Iterable[Lane], radius: float, v_max: float = 1.0, *,
                 touch_tolerance: float = 0.05, min_overlap: float = 1e-4, change_penalty: float = 1.0,
                 split_above: float = 4.0, piece_length: float = 2.0):
        self.lanes: dict[str, Lane] = {ln.id: ln for ln in lanes}
        #: portals longer than this (m) become pieces of about ``piece_length`` m (see _pieces)
        self.split_above = float(split_above)
        self.piece_length = float(piece_length)
        self.radius = float(radius)
        self.v_max = max(float(v_max), 1e-3)
        self.change_penalty = float(change_penalty)
        self.portals: dict[str, Portal] = {}
        ids = sorted(self.lanes)
        polys = [self.lanes[i].polygon for i in ids]
        tree = shapely.STRtree(polys) if polys else None
        #: lane ids in index order and an STRtree over their polygons, for the queries (big maps)
        self._ids, self._tree = ids, tree
        for ia, a_id in enumerate(ids):
            a = self.lanes[a_id].polygon
            for ib in (tree.query(a.buffer(touch_tolerance)) if tree is not None else []):
                if ib <= ia:
                    continue
                b_id = ids[ib]
                p = self._portal(a_id, a, b_id, self.lanes[b_id].polygon, touch_tolerance, min_overlap)
                if p is not None and p.width >= 2 * self.radius:
                    for q in self._pieces(p):
                        self.portals[q.id] = q

    def _pieces(self, p: Portal) -> list[Portal]:
        """A portal longer than ``split_above`` (lanes side by side) as pieces of about ``piece_length``
        along its long axis, each a node of its own: the robot may change lanes anywhere along it, and
        on one-way lanes the piece ahead of it is the one it can reach (one node at the middle of a long
        overlap would lie behind a robot past that middle). Shorter portals (junctions) stay whole."""
        if p.width <= self.split_above:
            return [p]
        rect = p.region.minimum_rotated_rectangle
        if not isinstance(rect, Polygon):
            return [p]
        c = list(rect.exterior.coords)[:3]
        e1 = (c[1][0] - c[0][0], c[1][1] - c[0][1])
        e2 = (c[2][0] - c[1][0], c[2][1] - c[1][1])
        u = e1 if math.hypot(*e1) >= math.hypot(*e2) else e2
        n_u = math.hypot(*u)
        u = (u[0] / n_u, u[1] / n_u)
        v = (-u[1], u[0])
        pts = shapely.get_coordinates(p.region)
        su = pts @ [u[0], u[1]]
        sv = pts @ [v[0], v[1]]
        s0, s1, v0, v1 = float(su.min()), float(su.max()), float(sv.min()) - 1.0, float(sv.max()) + 1.0
        piece = max(self.piece_length, 2 * self.radius + 0.1)
        n = max(1, int((s1 - s0) // piece))
        if n == 1:
            return [p]
        out = []
        for k in range(n):
            a, b = s0 + (s1 - s0) * k / n, s0 + (s1 - s0) * (k + 1) / n
            cut = Polygon([(a * u[0] + w * v[0], a * u[1] + w * v[1]) for w in (v0, v1)]
                          + [(b * u[0] + w * v[0], b * u[1] + w * v[1]) for w in (v1, v0)])
            part = _largest_polygon(p.region.intersection(cut))
            if part is None or part.is_empty:
                continue
            out.append(Portal(f"{p.id}~{k}", p.a, p.b, part, b - a, touching=p.touching))
        return out or [p]

    def _portal(self, a_id: str, a: Polygon, b_id: str, b: Polygon, tol: float, min_overlap: float) -> Portal | None:
        inter = a.intersection(b)
        pid = f"{a_id}|{b_id}"
        if inter.area > min_overlap:
            poly = _largest_polygon(inter)
            return Portal(pid, a_id, b_id, poly, _long_side(poly))
        # touching (or nearly): the shared boundary
        shared = a.boundary.buffer(tol).intersection(b.boundary.buffer(tol))
        if shared.is_empty or shared.area <= 0:
            return None
        width = _long_side(shared)
        depth = max(self.radius, tol)
        strip = shapely.union(a.intersection(shared.buffer(depth)), b.intersection(shared.buffer(depth)))
        poly = _largest_polygon(strip)
        if poly is None or poly.is_empty:
            return None
        return Portal(pid, a_id, b_id, poly, width, touching=True)

    # -- queries
    def _near(self, geometry: BaseGeometry) -> list[Lane]:
        """The lanes whose bounding box meets ``geometry``'s (the STRtree; the callers test exactly)."""
        if self._tree is None:
            return []
        return [self.lanes[self._ids[i]] for i in sorted(self._tree.query(geometry).tolist())]

    def lanes_at(self, x: float, y: float, radius: float | None = None) -> list[str]:
        """Lanes the footprint of ``radius`` (m, default the graph's) at (x, y) overlaps, those that
        contain the centre first, then by overlap."""
        r = self.radius if radius is None else radius
        disc = Point(x, y).buffer(max(r, 1e-6), quad_segs=8)
        scored = []
        for ln in self._near(disc):
            if ln.polygon.intersects(disc):
                scored.append((0 if ln.polygon.covers(Point(x, y)) else 1, -ln.polygon.intersection(disc).area, ln.id))
        return [i for *_, i in sorted(scored)]

    def lanes_of(self, region: BaseGeometry, min_area: float = 1e-4) -> list[str]:
        """Lanes that ``region`` (e.g. a goal) overlaps with an area above ``min_area`` (m²), or (for a
        region without area) that cover a point of it; by overlap, largest first."""
        out = []
        for ln in self._near(region):
            if not ln.polygon.intersects(region):
                continue
            a = ln.polygon.intersection(region).area
            if a > min_area or (region.area <= min_area and ln.polygon.covers(region.representative_point())):
                out.append((-a, ln.id))
        return [i for _, i in sorted(out)]

    def _speed(self, lane: Lane) -> float:
        v = self.v_max if lane.speed_limit is None else min(self.v_max, max(lane.speed_limit, 1e-3))
        return v

    def _allowed(self, lane: Lane, src: BaseGeometry, dst: BaseGeometry) -> bool:
        """Whether driving from node region ``src`` to ``dst`` on ``lane`` follows its direction: the
        centre of ``dst`` is not behind that of ``src`` (by more than 5 cm), or ``src`` is the start
        and already in ``dst``."""
        d = lane.direction
        if d is None or (isinstance(src, Point) and dst.covers(src)):
            return True
        cs, cd = src.centroid, dst.centroid
        return (cd.x - cs.x) * d[0] + (cd.y - cs.y) * d[1] >= -0.05

    def route(self, start: tuple[float, float], goal: BaseGeometry, *, blocked_lanes: Iterable[str] = (),
              blocked_portals: Iterable[str] = (), start_lanes: Sequence[str] | None = None) -> Route:
        """The fastest route from the robot's centre ``start`` (m, map frame) to ``goal`` (a polygon, map
        frame) through the lanes and portals not excluded. ``start_lanes`` are the lanes the robot is on
        (default: :meth:`lanes_at`). Raises :class:`NoRoute`."""
        blocked_l = set(blocked_lanes)
        blocked_p = set(blocked_portals)
        s_lanes = list(start_lanes) if start_lanes is not None else self.lanes_at(*start)
        g_lanes = [i for i in self.lanes_of(goal) if i not in blocked_l or i in s_lanes]
        if not s_lanes:
            raise NoRoute(f"the robot at ({start[0]:.2f}, {start[1]:.2f}) is on no lane")
        if not g_lanes:
            raise NoRoute("no lane reaches the goal")
        G = nx.DiGraph()
        geom: dict[str, BaseGeometry] = {"start": Point(start), "goal": goal}
        centre: dict[str, tuple[float, float]] = {"start": tuple(start), "goal": (goal.centroid.x, goal.centroid.y)}
        members: dict[str, list[str]] = {ln: [] for ln in self.lanes}
        for ln in s_lanes:
            members[ln].append("start")
        for ln in g_lanes:
            members[ln].append("goal")
        for p in self.portals.values():
            if p.id in blocked_p or p.a in blocked_l or p.b in blocked_l:
                continue
            geom[p.id] = p.region
            centre[p.id] = p.centre
            members[p.a].append(p.id)
            members[p.b].append(p.id)
        for ln_id, nodes in members.items():
            if ln_id in blocked_l and ln_id not in s_lanes:
                continue
            lane = self.lanes[ln_id]
            v = self._speed(lane)
            for u in nodes:
                for w in nodes:
                    if u == w or w == "start" or u == "goal":
                        continue
                    if not self._allowed(lane, geom[u], geom[w]):
                        continue
                    cost = math.dist(centre[u], centre[w]) / v + (self.change_penalty if w != "goal" else 0.0)
                    if not G.has_edge(u, w) or G[u][w]["weight"] > cost:
                        G.add_edge(u, w, weight=cost, lane=ln_id)
        if "start" not in G or "goal" not in G:
            raise NoRoute("no lane leads from the robot to the goal")
        try:
            cost, path = nx.single_source_dijkstra(G, "start", "goal", weight="weight")
        except nx.NetworkXNoPath:
            raise NoRoute("no sequence of lanes leads from the robot to the goal (lane directions "
                          "and blocked lanes considered)") from None
        hops = [(path[k], path[k + 1], G[path[k]][path[k + 1]]["lane"]) for k in range(len(path) - 1)]
        legs: list[Leg] = []
        for k, (_, w, ln_id) in enumerate(hops):
            if legs and legs[-1].lane == ln_id:       # a portal passed on the same lane: same leg
                legs.pop()
            if w == "goal":
                legs.append(Leg(ln_id, goal))
            else:
                p = self.portals[w]
                nxt = hops[k + 1][2] if k + 1 < len(hops) else None
                legs.append(Leg(ln_id, p.side(self.lanes[ln_id]), p, nxt))
        # drop legs that end in a portal whose next lane is the same lane (cannot happen after merging)
        return Route(legs=tuple(legs), cost=float(cost), nodes=tuple(path))


def _largest_polygon(geom: BaseGeometry) -> Polygon | None:
    if isinstance(geom, Polygon):
        return geom
    polys = [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon)]
    return max(polys, key=lambda g: g.area) if polys else None
