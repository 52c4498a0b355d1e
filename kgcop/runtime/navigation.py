"""Navigation: lane routing and guidance between the mission and the behavior map (the liveness layer).

:class:`Navigator` sits in :class:`kgcop.runtime.loop.ControlLoop` next to the behavior map and does three
things per tick, all with plain values (it reads the behavior map, it never changes an SB):

1. **Route legs as destinations.** When the mission sends the robot to a goal, the navigator plans the
   lanes that lead there (:class:`kgcop.runtime.routing.LaneGraph` over the map's drivable SAs — the classes the
   drive SBs execute on, ``kg:Lane`` in Table 1). For every leg but the last, it adds a *waypoint* SA of
   class ``kg:Goal`` (id ``route/<lane>|<next lane>``, annotation ``route_waypoint``) on the portal into
   the next lane and makes it the ``kg:Destination``; the last leg's destination is the goal itself. So
   the user's SB2 ("drive on the lane that contains the destination") yields a drive area on each lane of
   the route, unchanged. The leg advances as soon as the footprint overlaps the next lane (by
   ``advance_overlap``), which is before the footprint can lie inside the waypoint: SB1's stop area on
   an intermediate waypoint is therefore never relevant (its monitor is Contains(BA_stop, SA_robot)), and
   stop-at-goal applies only at the goal.
2. **Guidance.** A cost-to-go field (:func:`kgcop.runtime.guidance.build_field`) over the lanes of the rest of
   the route (the centre may leave a lane by ``radius - lane_overlap``, at ``outside_lane_factor`` times
   the cost), minus the no-enter areas of the behavior map grown by the footprint (map SAs, injected
   areas, and unknown obstacles seen for ``obstacle_persistence`` s and remembered ``obstacle_memory`` s;
   not people, who move), with a clearance band round them, the binding avoid areas' penalty (as in
   Algorithm 3 under the current priority) and speed limits counted as time, toward the goal's
   :func:`arrival region <kgcop.runtime.guidance.arrival_region>`. The *static* field (without unknown
   obstacles; the progress monitor measures along it) is rebuilt when the behavior map regenerates, the
   route, leg or priority changes, or an injected area comes or goes; the MPC's field, with the unknown
   obstacles, at most every ``refresh_period`` s while there are any. Fields are built off the control
   thread (a worker process, :mod:`kgcop.runtime.field_worker`) and installed ``field_latency`` s after
   they were asked for; the first of a goal or of a new route at once. The MPC gets it through the drive
   EB's ``CostToGo`` objective (:class:`kgcop.runtime.mpc.CostToGoBuilder`): a cost-to-go on the horizon,
   and half-planes that keep the centre within reach of the current leg's lane (``keep_lane``), so that
   the drive area the objectives come from cannot be left entirely.
3. **Drive direction.** A drive BA whose direction was ``toward_destination`` gets, per tick, the
   field's carrot direction (:meth:`kgcop.runtime.guidance.GuidanceField.direction`) instead of the lane axis:
   AlignDirection (or, when an avoid area dismissed it, the MaxAngleDiff replacement) then points along
   the way round obstacles and back along the lane once past them.

**Re-routing.** When the field cannot reach the goal from the robot (a no-enter area or a standing
obstacle closes a lane of the route), the lanes whose free space no longer connects their entry to their
exit are excluded and the route is planned again; without any route the navigator reports
``blocked: ...`` and hands the MPC the static field, so that the robot waits in front of the blockage.
The check is repeated at every rebuild.

Frames and units: map frame, metres, seconds, m/s.
"""
from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import shapely
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from kgcop.runtime.field_worker import FieldJob, build_all, shared_builder
from kgcop.runtime.guidance import (
    Guidance,
    GuidanceField,
    arrival_region,
    field_extent,
    keep_halfplanes,
)
from kgcop.runtime.routing import Lane, LaneGraph, NoRoute, Route

_KG = "https://w3id.org/kgcop#"
#: prefix of the ids of the waypoint SAs a route adds to the semantic map
WAYPOINT_PREFIX = "route/"


@dataclass(frozen=True)
class NavigationSettings:
    """Settings of the :class:`Navigator`. Lengths in m, times in s."""

    #: plan routes over lanes and hand their legs to the behavior map as destinations
    routing: bool = True
    #: compute the cost-to-go field (needed by the two options below)
    guidance: bool = True
    #: give the field to the MPC's CostToGo objective (cost-to-go on the horizon, keep-in-lane half-planes)
    terminal_cost: bool = True
    #: replace ``toward_destination`` drive directions by the field's local descent direction
    direction_field: bool = True
    #: cell size of the field (m); raised automatically above ``max_cells`` cells
    cell: float = 0.1
    max_cells: int = 30000
    #: carrot distance of the drive direction along the descent path (m)
    lookahead: float = 1.2
    #: the field keeps the footprint overlapping a route lane by at least this much (m)
    lane_overlap: float = 0.05
    #: time factor for centre positions outside the lanes (but within the overlap margin)
    outside_lane_factor: float = 2.0
    #: the MPC keeps the robot's centre within ``radius - lane_overlap`` of the lane of the route's
    #: current leg (a hard constraint of the CostToGo objective, relaxed from the current position)
    keep_lane: bool = True
    #: within this distance (m) of the current leg's portal the keep area also holds the next lane's part
    #: within it (about what the MPC can drive in one horizon; see :meth:`Navigator._keep_area`)
    keep_reach: float = 1.5
    #: the field's way keeps this much room (m) from no-enter areas where it can, at this time factor
    #: (see :func:`kgcop.runtime.guidance.build_field`)
    clearance: float = 0.2
    clearance_factor: float = 3.0
    #: getting into the goal's arrival region is worth this many seconds more than getting next to it
    arrival_bonus: float = 3.0
    #: avoid areas whose AvoidArea objective Algorithm 3 keeps (their intention ranks at least as high as
    #: the drive area's) cost, per second spent at the hinge depth z (m) = offset - signed distance,
    #: 1 + avoid_kappa z² seconds: with avoid_offset = radius + the MPC's avoid_margin and avoid_kappa =
    #: w_avoid / (w_cost_to_go dt), the field's cost-to-go is the MPC's own AvoidArea penalty still to come,
    #: so that the terminal cost pays for passing through an avoid area that no detour avoids
    #: (:meth:`Navigator.match_mpc` sets both from the MPC settings, times ``avoid_overestimate``);
    #: None: avoid areas cost nothing extra
    avoid_kappa: float | None = 80.0
    #: the field counts this many times the MPC's own AvoidArea penalty still to come: with exactly the
    #: MPC's penalty, moving on through an avoid area is better than waiting in front of it only by the
    #: time it saves (w_cost_to_go x horizon), a margin that the MPC's linearised areas and the field's
    #: grid can eat up; counting more of it keeps moving on clearly better (and detours round avoid
    #: areas more attractive, which is what Safety above Progress asks for)
    avoid_overestimate: float = 2.0
    avoid_offset: float | None = None
    #: the speed limit of a binding avoid area holds wherever the area is relevant, i.e. within the
    #: monitors' look-ahead radius (m; v_max x horizon + radius, set by :meth:`Navigator.match_mpc`)
    #: of the robot: the field counts time at that limit within this distance of the area
    speed_zone_reach: float = 0.0
    #: moving against the direction of a one-way lane costs this many times more in the field (the way
    #: it shows follows the lanes' directions as the route does; backing up a little stays possible)
    wrong_way_factor: float = 5.0
    #: a leg ends once the footprint overlaps the next lane by this much (m)
    advance_overlap: float = 0.05
    #: at most one rebuild per this many seconds for moving inputs (unknown obstacles)
    refresh_period: float = 1.0
    #: a field asked for at one tick is installed this many seconds later (the first field of a goal or
    #: of a new route at once); it is built in the meantime off the control thread
    #: (:mod:`kgcop.runtime.field_worker`)
    field_latency: float = 0.3
    #: where fields are built: "process" (a worker process) or "inline" (in the control thread, at the
    #: tick they are due: the same fields at the same ticks)
    field_worker: str = "process"
    #: wait for a field that is due but not built yet (set without a wall clock, so that outcomes do not
    #: depend on the machine's speed); otherwise the robot keeps its field until the new one is there
    wait_for_field: bool = False
    #: unknown obstacles (laser points) enter the field after being seen this long (s), and stay in it
    #: for ``obstacle_memory`` s after they were last seen (the laser sees one side of a box at a time)
    obstacle_persistence: float = 1.0
    obstacle_memory: float = 5.0
    #: SA classes whose no-enter / avoid areas are left to the MPC (they move)
    moving_classes: tuple[str, ...] = (_KG + "Human", _KG + "OtherRobot", _KG + "Robot")
    #: SA classes of unknown obstacles (enter the field after ``obstacle_persistence``)
    obstacle_classes: tuple[str, ...] = (_KG + "UnclassifiedLaserpoint",)


@dataclass
class NavigationState:
    """What the navigator knows and did, as plain values (for diagnostics)."""

    goal: str | None = None
    route: Route | None = None
    leg: int = 0
    status: str = "idle"
    field_builds: int = 0
    last_build_ms: float = 0.0
    blocked_lanes: set[str] = field(default_factory=set)
    blocked_portals: set[str] = field(default_factory=set)

    def to_dict(self) -> dict[str, Any]:
        return {"goal": self.goal, "status": self.status, "leg": self.leg,
                "route": list(self.route.lanes) if self.route else None,
                "field_builds": self.field_builds, "last_build_ms": round(self.last_build_ms, 3),
                "blocked_lanes": sorted(self.blocked_lanes)}


class Navigator:
    """Routing and guidance for one robot of footprint ``radius`` (m) and top speed ``v_max`` (m/s)."""

    def __init__(self, radius: float, v_max: float, settings: NavigationSettings | None = None):
        self.radius = float(radius)
        self.v_max = float(v_max)
        self.settings = settings or NavigationSettings()
        self.state = NavigationState()
        self.field: GuidanceField | None = None
        self._graph: LaneGraph | None = None
        self._graph_key: Any = None
        self._graph_version: Any = None
        self._waypoints: list[str] = []
        self._field_time = -math.inf
        self._obstacle_since: dict[str, float] = {}
        self._token_cache: dict[str, tuple[str, ...]] = {}
        self._pending_goal: str | None = None
        self._dyn_seen: int | None = None
        self._priority: tuple[str, ...] = ()
        #: half-planes (n, c) of the area the centre keeps to (see terminal_guidance), or None
        self._keep: tuple[Any, Any] | None = None
        self._keep_cache: dict[str, Any] = {}
        #: the field without unknown obstacles (progress is measured along it) and its inputs' key
        self.static_field: GuidanceField | None = None
        self._static_key: Any = None
        #: (time, area) of the unknown obstacles seen at each rebuild, for obstacle_memory s
        self._memory: deque[tuple[float, BaseGeometry]] = deque()
        #: fields asked for and not installed yet, oldest first (see _refresh_field)
        self._jobs: deque[FieldJob] = deque()
        self._builder = shared_builder() if self.settings.field_worker == "process" else None

    # -- mission -------------------------------------------------------------------------------------
    def set_goal(self, bm: Any, goal_id: str) -> None:
        """The mission sends the robot to ``goal_id``: the behavior map's destination becomes the goal now
        (so that nothing is left pointing at an old waypoint); the route is planned at the next tick,
        once the robot's pose is known."""
        self._clear_waypoints(bm)
        bm.set_destination(goal_id)
        self.state = NavigationState(goal=goal_id, status="planning")
        self.field = self.static_field = None
        self._static_key = None
        self._drop_jobs()
        self._pending_goal = goal_id

    # -- per tick --------------------------------------------------------------------------------------
    def match_mpc(self, mpc_settings: Any) -> None:
        """Take the AvoidArea penalty of the MPC (``w_avoid``, ``avoid_margin``, ``w_cost_to_go``, ``dt``,
        ``radius``) into the field's avoid costs (see :attr:`NavigationSettings.avoid_kappa`)."""
        m = mpc_settings
        kappa = self.settings.avoid_overestimate * m.w_avoid / max(m.w_cost_to_go * m.dt, 1e-9)
        reach = m.radius + m.monitor_proximity     # the avoid monitor's ProximityRegion (control.ttl)
        self.settings = replace(self.settings, avoid_kappa=kappa, avoid_offset=m.radius + m.avoid_margin,
                                speed_zone_reach=reach)

    def update(self, bm: Any, x: float, y: float, now: float, priority: Sequence[str] = ()) -> dict[str, Any]:
        """Plan, advance legs, re-route and rebuild the field as needed, for the robot at (x, y) (m) at
        time ``now`` (s) under the intention ``priority`` (highest first; it decides which avoid areas
        cost more, as in Algorithm 3). Returns diagnostics (plain values). Changes of the destination
        regenerate the behavior map at its next read."""
        st = self.settings
        self._priority = tuple(priority)
        info: dict[str, Any] = {}
        goal = self.state.goal
        if goal is None or goal not in bm.store:
            return info
        graph = self._lane_graph(bm)
        if st.routing and graph is not None and (self._pending_goal is not None or self.state.route is None
                                                  and self.state.status == "planning"):
            self._plan(bm, graph, x, y)
        self._pending_goal = None
        if self.state.route is not None:
            self._advance(bm, graph, x, y)
        self._keep = self._keep_area(graph, x, y) if st.keep_lane else None
        if st.guidance:
            t0 = time.perf_counter()
            installed = self._refresh_field(bm, graph, x, y, now)
            if installed:
                info["guidance_install_ms"] = (time.perf_counter() - t0) * 1e3
                info["guidance_build_ms"] = self.state.last_build_ms
                if self.field is not None and not self.field.reachable(x, y) and st.routing and graph is not None:
                    if self._reroute(bm, graph, x, y, now):
                        t1 = time.perf_counter()
                        self._refresh_field(bm, graph, x, y, now, force=True)
                        info["guidance_install_ms"] += (time.perf_counter() - t1) * 1e3
                        info["guidance_build_ms"] = self.state.last_build_ms
                    else:   # no way round: guide up to the blockage and wait there (static field)
                        self.field = self.static_field
        info.update(self.state.to_dict())
        return info

    def unreachable_goals(self, bm: Any, goals: Sequence[str]) -> list[str]:
        """The goals of ``goals`` that no drivable SA (lane) overlaps: no route can ever end there. For a
        check before a run starts (:func:`kgcop.sim.runner.run_scenario` refuses them)."""
        graph = self._lane_graph(bm)
        out = []
        for g in goals:
            if g in bm.store and (graph is None or not graph.lanes_of(bm.store.get(g).geometry)):
                out.append(g)
        return out

    def directions(self, bm: Any, bas: Sequence[Any], x: float, y: float) -> list[Any]:
        """``bas`` with the direction of drive BAs whose SB says ``toward_destination`` replaced by the
        field's descent direction at (x, y); other BAs unchanged (the same objects)."""
        f = self.field
        if f is None or not self.settings.direction_field:
            return list(bas)
        d = None
        out = []
        drive = bm.knowledge.control.drive_types
        for ba in bas:
            if ba.EB_type not in drive or ba.semantic_behavior is None:
                out.append(ba)
                continue
            labels = self._token_labels(bm, ba.semantic_behavior)
            if not labels:
                out.append(ba)
                continue
            if d is None:
                d = f.direction(x, y, self.settings.lookahead) or False
            if d is False:
                out.append(ba)
                continue
            values = tuple(d if t in labels else v for t, v in zip(ba.EB_parameter_type, ba.EB_parameter_value))
            new = replace(ba, EB_parameter_value=values)
            new._polygon = ba.polygon
            out.append(new)
        return out

    def distance_to_go(self, x: float, y: float) -> float | None:
        """The field's cost-to-go at (x, y) (m, map frame) as the distance (m) it takes at ``v_max``
        (for the loop's progress monitor), or None without a field or where the goal is out of reach."""
        f = self.static_field
        if f is None or not f.reachable(x, y):
            return None
        return f.value(x, y) * self.v_max

    @property
    def terminal_guidance(self) -> Guidance | None:
        """What the MPC's CostToGo objective gets (None when off or not available): the field and, with
        ``keep_lane``, the half-planes of the current leg's lane grown by ``radius - lane_overlap``."""
        if self.field is None or not self.settings.terminal_cost:
            return None
        keep = self._keep
        return Guidance(self.field, *(keep if keep is not None else (None, None)), lookahead=self.settings.lookahead)

    # -- lanes and routes ------------------------------------------------------------------------------
    def _lane_graph(self, bm: Any) -> LaneGraph | None:
        classes = bm.drive_classes()
        version = (id(bm.store), bm.store.static_version, tuple(classes))
        if version == self._graph_version:   # no static SA changed: the same lanes (O(1) per tick)
            return self._graph
        self._graph_version = version
        lanes = [sa for cls in classes for sa in bm.store.static_by_class(cls)
                 if not sa.annotations.get("route_waypoint")]
        key = tuple(sorted((sa.id, id(sa.geometry)) for sa in lanes))
        if key != self._graph_key:
            self._graph_key = key
            self._graph = None
            if lanes:
                self._graph = LaneGraph([_lane(sa) for sa in lanes if sa.geometry.area > 0], self.radius,
                                        self.v_max)
        return self._graph

    def _plan(self, bm: Any, graph: LaneGraph, x: float, y: float) -> None:
        goal_geom = bm.store.get(self.state.goal).geometry
        try:
            route = graph.route((x, y), goal_geom, blocked_lanes=self.state.blocked_lanes,
                                blocked_portals=self.state.blocked_portals)
        except NoRoute as exc:
            self.state.route = None
            self.state.status = f"no_route: {exc}"
            return
        self._set_route(bm, route)

    def _set_route(self, bm: Any, route: Route) -> None:
        self._clear_waypoints(bm)
        self.state.route = route
        self.state.leg = 0
        self.state.status = "route: " + route.describe()
        for k, leg in enumerate(route.legs[:-1]):
            wid = f"{WAYPOINT_PREFIX}{leg.lane}|{leg.next_lane}#{k}"
            target = leg.target if leg.target.geom_type == "Polygon" else leg.target.convex_hull
            target = self._approach(target, leg.lane, leg.next_lane)
            # 1 cm inside the portal's part on this lane: a lane must *contain* its waypoint (SB2's
            # Contains(lane, destination)) also where rounding puts a vertex on the wrong side of its border
            inner = target.buffer(-0.01, quad_segs=2, join_style="mitre")
            lane_geom = self._graph.lanes[leg.lane].polygon if self._graph is not None and \
                leg.lane in self._graph.lanes else None
            if lane_geom is not None:     # inside the lane by construction (rotated lanes round off)
                inner = inner.intersection(lane_geom.buffer(-0.01, quad_segs=2, join_style="mitre"))
            parts = [g for g in getattr(inner, "geoms", [inner]) if g.geom_type == "Polygon" and g.area > 1e-4]
            if parts:
                target = max(parts, key=lambda g: g.area)
            bm.add_sa(wid, "Goal", target, {"route_waypoint": True})
            self._waypoints.append(wid)
        self._static_key = None
        self._apply_leg(bm)

    def _approach(self, target: Any, lane_id: str, next_id: str | None) -> Any:
        """Where a leg's waypoint goes: the part of this lane *outside* the next one, within ``radius -
        advance_overlap`` of it (a centre there puts the footprint on the next lane, which ends the leg) — so that only this lane contains the leg's destination and the SBs
        that act on "the lane that contains the destination" (Table 1's SB2 drive area, SB8's border) act
        on this lane alone until the leg ends (in the overlap both lanes would, and SB8's border of one
        lane would lie across the other); near the portal (``target``). ``target`` itself when that part
        is empty."""
        graph = self._graph
        if graph is None or next_id is None or lane_id not in graph.lanes or next_id not in graph.lanes:
            return target
        here, there = graph.lanes[lane_id].polygon, graph.lanes[next_id].polygon
        depth = max(self.radius - self.settings.advance_overlap, 0.02)
        part = here.difference(there).intersection(there.buffer(depth, quad_segs=4)) \
            .intersection(target.buffer(depth + self.radius, quad_segs=4))
        polys = [g for g in getattr(part, "geoms", [part]) if g.geom_type == "Polygon" and g.area > 1e-4]
        if not polys:
            return target
        return max(polys, key=lambda g: g.area)

    def _apply_leg(self, bm: Any) -> None:
        route = self.state.route
        if route is None:
            return
        k = self.state.leg
        if k < len(route.legs) - 1:
            bm.set_destination(self._waypoints[k])
        else:
            bm.set_destination(self.state.goal)

    def _advance(self, bm: Any, graph: LaneGraph | None, x: float, y: float) -> None:
        route = self.state.route
        if route is None or graph is None:
            return
        disc = Point(x, y).buffer(max(self.radius - self.settings.advance_overlap, 1e-3), quad_segs=8)
        centre = Point(x, y)
        moved = False
        passed: list[str] = []
        while self.state.leg < len(route.legs) - 1:
            k = self.state.leg
            nxt = route.legs[k].next_lane
            wid = self._waypoints[k] if k < len(self._waypoints) else None
            # the leg ends once the footprint overlaps the next lane, or once the centre is in the leg's
            # waypoint (a waypoint smaller than the footprint, at lanes that only touch, is reached so)
            at_waypoint = wid is not None and wid in bm.store and bm.store.get(wid).geometry.covers(centre) \
                and (nxt is None or nxt not in graph.lanes or graph.lanes[nxt].polygon.intersects(centre.buffer(self.radius)))
            if not at_waypoint and (nxt is None or nxt not in graph.lanes
                                    or not graph.lanes[nxt].polygon.intersects(disc)):
                break
            self.state.leg += 1
            moved = True
            if wid is not None:
                passed.append(wid)
        if moved:
            self._apply_leg(bm)
            self._static_key = None
            for wid in passed:       # a passed waypoint leaves the map (after the destination moved on):
                if wid in bm.store:  # no SB (a user's "stop at every goal", say) acts on it any more
                    bm.remove_sa(wid)

    def _keep_area(self, graph: LaneGraph | None, x: float, y: float) -> tuple[Any, Any] | None:
        """Half-planes of the current leg's lane grown by radius - lane_overlap (without a route: of the
        lane the centre is on), cached per lane.

        Within ``keep_reach`` of the leg's portal the area also holds the next lane's part within that
        distance of the portal (the convex hull of both): the leg ends only once the footprint overlaps the
        next lane, which is where the current lane's area ends, so the MPC's plan could at best arrive
        there at the end of its horizon — and with an avoid area on the way (SB8's band round the lane's
        end) a plan that arrives that late was the best one at every tick, and the robot stood in front
        of the junction (4 of 51 campaign standstills)."""
        if graph is None:
            return None
        route = self.state.route
        leg = None
        if route is not None:
            leg = route.legs[min(self.state.leg, len(route.legs) - 1)]
            lane_id = leg.lane
        else:
            here = graph.lanes_at(x, y, radius=0.0)
            if not here:
                return None
            lane_id = here[0]
        reach = self.settings.keep_reach
        near = leg is not None and leg.portal is not None and leg.next_lane in graph.lanes and reach > 0 \
            and leg.portal.region.distance(Point(x, y)) <= reach
        key = (lane_id, id(graph), leg.portal.id if near else None)
        if self._keep_cache.get("key") != key:
            margin = max(0.0, self.radius - self.settings.lane_overlap)
            area = graph.lanes[lane_id].polygon.buffer(margin, quad_segs=4, join_style="mitre")
            if near:
                ahead = graph.lanes[leg.next_lane].polygon.buffer(margin, quad_segs=4, join_style="mitre")
                area = area.union(ahead.intersection(leg.portal.region.buffer(reach, quad_segs=4)))
            self._keep_cache = {"key": key, "value": keep_halfplanes(area)}
        return self._keep_cache["value"]

    def _clear_waypoints(self, bm: Any) -> None:
        for wid in self._waypoints:
            if wid in bm.store:
                if bm.destination == wid and self.state.goal is not None and self.state.goal in bm.store:
                    bm.set_destination(self.state.goal)
                bm.remove_sa(wid)
        self._waypoints = []

    def _region(self, graph: LaneGraph | None, bm: Any, x: float,
                y: float) -> tuple[BaseGeometry, BaseGeometry, list] | None:
        """(region the centre may be in, the lanes themselves, their (grown area, direction) pairs when
        any is one-way) for the rest of the route, for the robot at (x, y) (see :meth:`_closed_sides`)."""
        if graph is None:
            return None
        route = self.state.route
        if route is not None:
            first = max(0, self.state.leg - 1)
            ids = list(dict.fromkeys(leg.lane for leg in route.legs[first:]))
        else:   # no route: the lanes that hold the goal (the behavior map's own notion)
            ids = graph.lanes_of(bm.store.get(self.state.goal).geometry)
        if not ids:
            return None
        lanes = shapely.union_all([graph.lanes[i].polygon for i in ids])
        margin = max(0.0, self.radius - self.settings.lane_overlap)
        directions = [(graph.lanes[i].polygon.buffer(margin, quad_segs=4, join_style="mitre"), graph.lanes[i].direction)
                      for i in ids] if any(graph.lanes[i].direction is not None for i in ids) else []
        area = lanes.buffer(margin, quad_segs=4, join_style="mitre")
        if route is not None:
            closed = self._closed_sides(graph, route, first, ids, x, y)
            if closed is not None:
                area = area.difference(closed)
        return area, lanes, directions

    def _closed_sides(self, graph: LaneGraph, route: Route, first: int, ids: Sequence[str], x: float,
                      y: float) -> BaseGeometry | None:
        """Where lanes of the rest of the route lie side by side (a touching portal, split into pieces),
        the pieces the route does not pass through: the field's region leaves them out, so that the way
        it shows changes lanes where the route does. The union of the lanes alone would let it cross
        anywhere along the shared side — backwards along a one-way lane (whose wrong way only costs more
        in the field) to a crossing the route never takes, and the keep area, the legs and the behavior
        map (SB8's band round the leg's lane) know only the route's. The footprint round the robot
        (with two cells to spare) stays open, so that a robot standing at the side is never cut off."""
        on_route = set(ids)
        used = {leg.portal.id: leg.portal.region for leg in route.legs[first:] if leg.portal is not None}
        pieces = [p.region for p in graph.portals.values()
                  if p.touching and p.a in on_route and p.b in on_route and p.id not in used]
        if not pieces:
            return None
        keep_open = [*used.values(), Point(x, y).buffer(self.radius + 2 * self.settings.cell, quad_segs=8)]
        return shapely.union_all(pieces).difference(shapely.union_all(keep_open))

    # -- the field ---------------------------------------------------------------------------------------
    def _binding(self, intention: str, drive_intention: str) -> bool:
        """Whether an avoid area of ``intention`` keeps its AvoidArea objective and speed limit against a
        drive area of ``drive_intention`` under the current priority (Algorithm 3: the higher intention
        wins per input type and per function_id; ties keep both)."""
        prio = self._priority
        rank = {name: i for i, name in enumerate(prio)}
        return rank.get(intention, len(prio)) <= rank.get(drive_intention, len(prio))

    def _reach(self) -> float:
        """How far (m) from the field's grid a BA can still change it: the footprint and clearance round
        no-enter areas, the avoid hinge's offset, the speed zones' reach."""
        st = self.settings
        offset = st.avoid_offset if st.avoid_offset is not None else self.radius + 0.3
        return self.radius + st.clearance + max(offset, st.speed_zone_reach) + 0.01

    def _inputs(self, bm: Any, now: float, extent: BaseGeometry | None = None) -> tuple[list, list, list, list]:
        """(no-enter areas, avoid hinges (area, offset, kappa), speed zones (area, m/s), unknown obstacles
        seen for ``obstacle_persistence`` s) for the field, from the behavior map's BAs. The first list
        holds the areas of map SAs and injected BAs only; obstacles are the last list. ``extent``: only
        the BAs that intersect it (the field's grid grown by :meth:`_reach`: nothing else can change the
        field), found through the behavior map's index, so that a big map costs no more than a small one."""
        st = self.settings
        blocked, costly, zones, obstacles = [], [], [], []
        spec = bm.knowledge.control     # what BAs of an EB type do, from the functions of its EB control
        keep_out, drive = spec.keep_out_types, spec.drive_types
        avoid, limited = spec.eb_types_with("AvoidArea"), spec.speed_limited_types
        all_bas = bm.bas if extent is None else bm.bas_near(extent)
        # the intention of the drive areas, of the whole map (one drive SB with BAs, or injected drive areas)
        drive_intentions = {bm.plans[sid].intention for sid in bm.plans
                            if bm.plans[sid].eb_type in drive and bm.bas_of(sid)}
        drive_intentions |= {ba.intention_type for ba in bm.injected_bas if ba.EB_type in drive}
        drive_intention = drive_intentions.pop() if len(drive_intentions) == 1 else "Progress"
        offset = st.avoid_offset if st.avoid_offset is not None else self.radius + 0.3
        seen_obstacles = set()
        for ba in all_bas:
            srcs = [bm.store.get(s) for s in ba.source_sas if s in bm.store]
            if any(c in sa.classes for sa in srcs for c in st.moving_classes):
                continue
            if ba.expires_at is not None and ba.expires_at <= now:
                continue
            if any(c in sa.classes for sa in srcs for c in st.obstacle_classes):
                for sa in srcs:
                    seen_obstacles.add(sa.id)
                    self._obstacle_since.setdefault(sa.id, now)
                if ba.EB_type in keep_out and all(now - self._obstacle_since.get(sa.id, now) >= st.obstacle_persistence
                                                    for sa in srcs):
                    obstacles.append(ba.polygon)
                continue
            if ba.EB_type in keep_out:
                blocked.append(ba.polygon)
            elif ba.EB_type in avoid and self._binding(ba.intention_type, drive_intention):
                if st.avoid_kappa:
                    costly.append((ba.polygon, offset, float(st.avoid_kappa)))
                lim = ba.parameter("translational speed limit") if ba.EB_type in limited else None
                if lim is not None:
                    zone = ba.polygon.buffer(st.speed_zone_reach, quad_segs=4) if st.speed_zone_reach > 0 \
                        else ba.polygon
                    zones.append((zone, float(lim)))
            elif ba.EB_type in drive and ba.semantic_behavior is None:   # an injected drive area
                lim = ba.parameter("translational speed limit")
                if lim is not None:
                    zones.append((ba.polygon, float(lim)))
        for sid in list(self._obstacle_since):
            if sid not in seen_obstacles:
                del self._obstacle_since[sid]
        return blocked, costly, zones, obstacles

    def _refresh_field(self, bm: Any, graph: LaneGraph | None, x: float, y: float, now: float,
                       force: bool = False) -> bool:
        """Install the fields that are due, and ask for what is out of date: the *static* field (map SAs
        and injected areas; the progress monitor measures along it, so that a changing view of an
        obstacle cannot pass for progress) when the route, leg, map or injected areas change; the field
        the MPC gets (with the unknown obstacles remembered for ``obstacle_memory`` s) at most every
        ``refresh_period`` s while there are any. A field asked for is installed ``field_latency`` s later
        (built meanwhile off the control thread, :mod:`kgcop.runtime.field_worker`); the first one of a
        goal, and one asked for with ``force`` (a new route), at once. Returns whether a field was
        installed."""
        st = self.settings
        installed = self._install_due(now, x, y)
        static_key = (self.state.goal, self.state.route.nodes if self.state.route else None, self.state.leg,
                      bm.generation, bm.injected_ids, self._priority)
        stale = force or static_key != self._static_key
        dyn_due = now - self._field_time >= st.refresh_period and bm.store.dynamic_version != self._dyn_seen
        if not stale and not (dyn_due and (self._obstacle_since or self._memory)):
            return installed
        region = self._region(graph, bm, x, y)
        if region is None:
            self.field = self.static_field = None
            self._static_key = static_key
            self._drop_jobs()
            return installed
        area, lanes, directions = region
        goal_geom = bm.store.get(self.state.goal).geometry
        outside = area.difference(lanes)
        lane_cost = [(outside, st.outside_lane_factor)] if st.outside_lane_factor > 1.0 and not outside.is_empty \
            else []
        target = arrival_region(goal_geom, self.radius)
        extent = field_extent(area, st.cell, st.max_cells).buffer(self._reach(), join_style="mitre")
        blocked, hinges, zones, obstacles = self._inputs(bm, now, extent)

        def kwargs(extra: list) -> dict[str, Any]:
            return {"region": area, "target": target, "v_max": self.v_max, "radius": self.radius,
                    "blocked": [*blocked, *extra], "costly": lane_cost, "hinges": hinges, "speed_zones": zones,
                    "h": st.cell, "max_cells": st.max_cells, "clearance": st.clearance,
                    "clearance_factor": st.clearance_factor, "arrival_bonus": st.arrival_bonus,
                    "directions": directions, "wrong_way_factor": st.wrong_way_factor}

        # unknown obstacles: what was seen in the last obstacle_memory s (a partly seen box grows as the
        # robot sees more of it, instead of the field flipping with each view)
        if obstacles:
            self._memory.append((now, shapely.union_all(obstacles)))
        while self._memory and now - self._memory[0][0] > st.obstacle_memory:
            self._memory.popleft()
        remembered = [g for _, g in self._memory]
        parts: dict[str, dict[str, Any] | None] = {
            "static": kwargs([]) if stale or self.static_field is None else None,
            "field": kwargs(remembered) if remembered else None,
        }
        self._static_key = static_key
        self._field_time = now
        self._dyn_seen = bm.store.dynamic_version
        job = FieldJob(due=now + max(0.0, st.field_latency), parts=parts)
        if force or self.field is None or st.field_latency <= 0:
            # nothing to guide with meanwhile (a new goal), or a new route: at once, and what was asked
            # before is superseded
            self._drop_jobs()
            self._install(build_all(parts), x, y)
            return True
        self._jobs.append(self._builder.submit(job) if self._builder is not None else job)
        return installed

    def _install_due(self, now: float, x: float, y: float) -> bool:
        """Install the asked-for fields whose time has come, oldest first (see
        :attr:`NavigationSettings.wait_for_field` for one that is not built yet)."""
        done = False
        while self._jobs and self._jobs[0].due <= now + 1e-9:
            job = self._jobs[0]
            if self._builder is None:
                result = build_all(job.parts)
            else:
                result = self._builder.collect(job, wait=self.settings.wait_for_field)
                if result is None:    # not built yet: keep the field we have, try again next tick
                    break
            self._jobs.popleft()
            self._install(result, x, y)
            done = True
        return done

    def _install(self, result: dict[str, Any], x: float, y: float) -> None:
        ms = 0.0
        if result.get("static") is not None:
            self.static_field = result["static"]
            ms += self.static_field.build_ms
        if result.get("field") is not None:
            self.field = result["field"]
            ms += self.field.build_ms
        else:
            self.field = self.static_field
        if self.field is not None and self.field.reachable(x, y) and self.state.status.startswith("blocked") \
                and self.state.route is not None:
            self.state.status = "route: " + self.state.route.describe()     # the way is open again
        self.state.field_builds += sum(1 for v in result.values() if v is not None)
        self.state.last_build_ms = ms

    def _drop_jobs(self) -> None:
        for job in self._jobs:
            if self._builder is not None:
                self._builder.discard(job)
        self._jobs.clear()

    def _reroute(self, bm: Any, graph: LaneGraph, x: float, y: float, now: float) -> bool:
        """The field cannot reach the goal: exclude the route's lanes that are closed and plan again.
        Returns whether a new route was set."""
        route = self.state.route
        if route is None:
            if not self.state.status.startswith("no_route"):   # keep the planner's reason
                self.state.status = "blocked: the goal cannot be reached from here"
            return False
        blocked, _, _, obstacles = self._inputs(bm, now)
        blocked = [*blocked, *obstacles, *(g for _, g in self._memory)]
        grow = max(0.0, self.radius - 0.5 * self.settings.cell)
        obstacles = shapely.union_all([shapely.buffer(b, grow, quad_segs=4) for b in blocked]) if blocked else None
        margin = max(0.0, self.radius - self.settings.lane_overlap)
        closed = []
        entry: BaseGeometry = Point(x, y).buffer(0.05)
        for leg in route.legs[self.state.leg:]:
            lane = graph.lanes[leg.lane].polygon.buffer(margin, quad_segs=4, join_style="mitre")
            free = lane.difference(obstacles) if obstacles is not None else lane
            exit_ = arrival_region(leg.target, self.radius) if leg.portal is None else leg.target
            parts = [g for g in getattr(free, "geoms", [free]) if g.intersects(entry)]
            if not any(p.intersects(exit_) for p in parts):
                closed.append(leg)
            entry = leg.target
        if not closed:
            self.state.status = "blocked: the field finds no way although every lane of the route is open"
            return False
        for leg in closed:
            if leg.lane in graph.lanes_at(x, y):
                if leg.portal is not None:
                    self.state.blocked_portals.add(leg.portal.id)
                else:
                    self.state.blocked_lanes.add(leg.lane)
            else:
                self.state.blocked_lanes.add(leg.lane)
        try:
            new = graph.route((x, y), bm.store.get(self.state.goal).geometry,
                              blocked_lanes=self.state.blocked_lanes, blocked_portals=self.state.blocked_portals)
        except NoRoute as exc:
            self.state.status = f"blocked: {exc} (closed: {', '.join(leg.lane for leg in closed)})"
            return False
        if new.nodes == route.nodes:
            self.state.status = "blocked: no other route"
            return False
        self._set_route(bm, new)
        self.state.status = "rerouted: " + new.describe()
        return True

    def _token_labels(self, bm: Any, sb: str) -> tuple[str, ...]:
        if sb not in self._token_cache:
            try:
                self._token_cache[sb] = tuple(bm.token_parameters(sb))
            except Exception:  # noqa: BLE001 - an unknown SB has no tokens
                self._token_cache[sb] = ()
        return self._token_cache[sb]


def _lane(sa: Any) -> Lane:
    d = sa.annotations.get("direction")
    direction = None
    if d is not None:
        try:
            n = math.hypot(float(d[0]), float(d[1]))
            direction = (float(d[0]) / n, float(d[1]) / n) if n > 0 else None
        except (TypeError, ValueError, IndexError):
            direction = None
    lim = sa.annotations.get("speed_limit")
    try:
        lim = float(lim) if lim is not None else None
    except (TypeError, ValueError):
        lim = None
    return Lane(sa.id, sa.geometry, direction, lim)
