"""A simulated run where people look at robots: Foxglove's well-known schemas, to an MCAP file or live.

:class:`FoxgloveRecorder` is an ``observer`` of :func:`kgcop.sim.runner.run_scenario`: after every tick
it logs what the tick saw and did on these channels (foxglove-sdk, protobuf encoding of the published
``foxglove.*`` schemas; JSON with a named JSON Schema for kgcop's own values):

==========================  ==========================  ============================================================
topic                       schema                      content
==========================  ==========================  ============================================================
``/kgcop/semantic_map``     ``foxglove.SceneUpdate``    the map's static SAs (walls, pillars, lanes with their
                                                        direction, goals ...) and the scenario's obstacles
``/kgcop/behavior_map``     ``foxglove.SceneUpdate``    one entity per BA: filled in the paper's colours, outlined,
                                                        labelled with its SB, EB and intention (injected BAs say so
                                                        and when they expire), an arrow in its drive direction;
                                                        logged when the BAs change and every ``scene_period`` s
``/tf``                     ``foxglove.FrameTransform`` ``map`` -> ``base_link``, per tick
``/kgcop/robot/pose``       ``foxglove.PoseInFrame``    the robot's pose in ``map``, per tick
``/kgcop/robot/footprint``  ``foxglove.SceneUpdate``    the footprint and heading, in ``base_link``
``/kgcop/scan``             ``foxglove.LaserScan``      the simulated scan (frame ``map``, pose = the sensor), per tick
``/kgcop/humans``           ``foxglove.SceneUpdate``    the people (cylinders; detected ones opaque), per tick
``/kgcop/command``          ``kgcop.Command`` (JSON)    v, omega, vy per tick (plottable)
``/kgcop/cop``              ``kgcop.COP`` (JSON)        the COP's active terms per tick (function id, source BA,
                                                        intention), the binding limits, solver status, fallback,
                                                        tick time, destination (plottable numbers)
``/kgcop/log``              ``foxglove.Log``            fallbacks (safe stops), standstills and why, goals reached,
                                                        destination and priority changes, BAs injected / gone
==========================  ==========================  ============================================================

Times: a message at simulation time t is logged at ``time_base + t`` (ns); ``time_base`` defaults to the
wall clock when the run starts. With ``live=True`` the same stream goes to a Foxglove WebSocket server
(subprotocol ``foxglove.sdk.v1``) bound to 127.0.0.1 unless ``host`` says otherwise; ``rate`` paces the
run (1.0: real time; 0: as fast as it computes) and :meth:`FoxgloveRecorder.hold` keeps serving the last
scene after the run. foxglove-sdk is imported only when a recorder is made.
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np
import shapely

from kgcop.errors import InvalidInput, KgcopError
from kgcop.jsonout import finite
from kgcop.sim.episodes import StandstillTracker

#: RGBA (0..1) of the BA fills (the paper's Figure 6 colours, kgcop.plot.BA_COLORS) and outlines
_BA_RGB = {"stop": "#2ca02c", "drive": "#1f77b4", "avoid": "#ff7f0e", "no_enter": "#d62728"}
_BA_Z = {"drive": 0.00, "avoid": 0.01, "stop": 0.02, "no_enter": 0.03}
_SA_RGB = {"Wall": "#4d4d4d", "Pillar": "#4d4d4d", "Lane": "#d9d9d9", "Goal": "#238b45", "Destination": "#00441b",
           "FunctionalArea": "#9e9ac8", "StopMarking": "#252525", "Door": "#c7a27c", "OtherRobot": "#08306b"}
_OBSTACLE_RGB = "#6b4f2a"
_HUMAN_RGB = "#7a0177"
_KG = "https://w3id.org/kgcop#"

COMMAND_SCHEMA = {
    "title": "kgcop.Command", "type": "object",
    "description": "The velocity command of one tick: v (m/s, robot x), omega (rad/s), vy (m/s, robot y).",
    "properties": {"t": {"type": "number"}, "v": {"type": "number"}, "omega": {"type": "number"},
                   "vy": {"type": "number"}},
    "required": ["t", "v", "omega", "vy"],
}
_TERM = {"type": "object", "properties": {"function_id": {"type": "string"}, "source_ba": {"type": ["string", "null"]},
                                          "intention": {"type": "string"}}}
COP_SCHEMA = {
    "title": "kgcop.COP", "type": "object",
    "description": "The COP of one tick (Algorithm 3): active objectives and constraints with their source BA and "
                   "intention; the translational / rotational limits that bind (m/s, rad/s; null: the robot's own); "
                   "solver status, safe-stop fallback, tick time (ms), destination.",
    "properties": {
        "t": {"type": "number"}, "function_ids": {"type": "array", "items": {"type": "string"}},
        "objectives": {"type": "array", "items": _TERM}, "constraints": {"type": "array", "items": _TERM},
        "relevant_bas": {"type": "array", "items": {"type": "string"}},
        "n_objectives": {"type": "integer"}, "n_constraints": {"type": "integer"},
        "v_limit": {"type": ["number", "null"]}, "omega_limit": {"type": ["number", "null"]},
        "standstill": {"type": "boolean"}, "solver_status": {"type": "string"},
        "fallback": {"type": ["string", "null"]}, "tick_ms": {"type": "number"},
        "destination": {"type": ["string", "null"]}, "priority": {"type": "array", "items": {"type": "string"}},
    },
    "required": ["t", "function_ids", "objectives", "constraints"],
}


def _foxglove() -> Any:
    try:
        import foxglove
        import foxglove.channels
        import foxglove.messages
    except ImportError:  # pragma: no cover - foxglove-sdk is a dependency
        raise InvalidInput("Foxglove output needs the foxglove-sdk package", node="--mcap",
                           fix="pip install foxglove-sdk") from None
    return foxglove


def _rgb(hex_colour: str, a: float = 1.0) -> tuple[float, float, float, float]:
    return (int(hex_colour[1:3], 16) / 255, int(hex_colour[3:5], 16) / 255, int(hex_colour[5:7], 16) / 255, a)


def _local(iri: str) -> str:
    return iri.rsplit("#", 1)[-1].rsplit("/", 1)[-1]


class FoxgloveRecorder:
    """Logs a run to an MCAP file (``mcap``) and/or a live Foxglove server (``live``); see the module
    docstring. Use as ``run_scenario(scn, observer=rec.observer)`` and call :meth:`close` (or use it as a
    context manager). ``port=0`` picks a free port (:attr:`port`)."""

    def __init__(self, scenario: Any = None, *, mcap: str | Path | None = None, live: bool = False,
                 host: str = "127.0.0.1", port: int = 8765, rate: float = 1.0, time_base: int | None = None,
                 scene_period: float = 1.0, overwrite: bool = True, name: str = "kgcop") -> None:
        if mcap is None and not live:
            raise ValueError("give an MCAP path, live=True, or both")
        if not (math.isfinite(rate) and rate >= 0):
            raise InvalidInput(f"live rate {rate!r} is not a number >= 0", node="--live-rate")
        fg = _foxglove()
        self._fg, self._m = fg, fg.messages
        self.scenario = scenario
        self.context = fg.Context()
        self.rate = rate if live else 0.0
        self.scene_period = scene_period
        self.time_base = time.time_ns() if time_base is None else int(time_base)
        self._writer = None
        self.server = None
        self.mcap_path = None if mcap is None else Path(mcap)
        try:
            if self.mcap_path is not None:
                self.mcap_path.parent.mkdir(parents=True, exist_ok=True)
                self._writer = fg.open_mcap(str(self.mcap_path), allow_overwrite=overwrite, context=self.context)
            if live:
                self.server = fg.start_server(name=name, host=host, port=port, context=self.context)
        except (OSError, RuntimeError, ValueError) as exc:
            self._close_sinks()
            what = f"the MCAP file {self.mcap_path}" if self._writer is None and self.mcap_path else \
                f"a Foxglove server on {host}:{port}"
            raise KgcopError(f"cannot open {what}: {exc}", node="--mcap" if self._writer is None and self.mcap_path
                             else "--port", fix="choose a writable --mcap path / a free --port") from None
        ch = fg.channels
        ctx = self.context
        self.semantic = ch.SceneUpdateChannel("/kgcop/semantic_map", context=ctx)
        self.behavior = ch.SceneUpdateChannel("/kgcop/behavior_map", context=ctx)
        self.tf = ch.FrameTransformChannel("/tf", context=ctx)
        self.pose = ch.PoseInFrameChannel("/kgcop/robot/pose", context=ctx)
        self.footprint = ch.SceneUpdateChannel("/kgcop/robot/footprint", context=ctx)
        self.scan = ch.LaserScanChannel("/kgcop/scan", context=ctx)
        self.humans = ch.SceneUpdateChannel("/kgcop/humans", context=ctx)
        self.log = ch.LogChannel("/kgcop/log", context=ctx)
        self.command = fg.Channel("/kgcop/command", context=ctx, message_encoding="json",
                                  schema=self._schema("kgcop.Command", COMMAND_SCHEMA))
        self.cop = fg.Channel("/kgcop/cop", context=ctx, message_encoding="json", schema=self._schema("kgcop.COP", COP_SCHEMA))
        self._scene_key: Any = None
        self._scene_at = -math.inf
        self._last: dict[str, Any] = {}
        self._last_ns = self.time_base
        self._started = time.perf_counter()
        self._standstill = StandstillTracker()
        self._fallback: str | None = None
        self._destination: str | None = None
        self._priority: tuple[str, ...] | None = None
        self._injected: dict[str, str] = {}
        self.messages = 0

    # --- plumbing ---------------------------------------------------------------------------------------
    def _schema(self, name: str, schema: dict[str, Any]) -> Any:
        return self._fg.Schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode("utf-8"))

    @property
    def port(self) -> int | None:
        """The live server's port (None without a server)."""
        return None if self.server is None else self.server.port

    def _ns(self, t: float) -> int:
        return self.time_base + round(t * 1e9)

    def _stamp(self, ns: int) -> Any:
        return self._m.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    def _emit(self, channel: Any, msg: Any, ns: int) -> None:
        channel.log(msg, log_time=ns)
        self._last_ns = max(self._last_ns, ns)
        self.messages += 1

    def _quat(self, yaw: float) -> Any:
        return self._m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def _pose(self, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        return self._m.Pose(position=self._m.Vector3(x=float(x), y=float(y), z=float(z)), orientation=self._quat(yaw))

    def _color(self, rgba: tuple[float, float, float, float]) -> Any:
        return self._m.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])

    def _points(self, coords: Iterable[Sequence[float]], z: float) -> list[Any]:
        return [self._m.Point3(x=float(c[0]), y=float(c[1]), z=z) for c in coords]

    def _fill(self, polygon: Any, rgba: tuple[float, float, float, float], z: float) -> list[Any]:
        """Triangles of a polygon (holes kept), for a filled area."""
        tris = shapely.constrained_delaunay_triangles(polygon)
        pts: list[Any] = []
        for tri in getattr(tris, "geoms", []):
            pts += self._points(tri.exterior.coords[:3], z)
        if not pts:
            return []
        return [self._m.TriangleListPrimitive(pose=self._pose(0, 0, 0), points=pts, color=self._color(rgba))]

    def _outline(self, geom: Any, rgba: tuple[float, float, float, float], z: float, thickness: float = 0.03) -> list[Any]:
        m = self._m
        lines = []
        polys = getattr(geom, "geoms", [geom])
        for g in polys:
            if g.geom_type == "Polygon":
                rings = [g.exterior, *g.interiors]
                kind = m.LinePrimitiveLineType.LineLoop
                coords_of = [list(r.coords)[:-1] for r in rings]
            elif g.geom_type in ("LineString", "LinearRing"):
                kind, coords_of = m.LinePrimitiveLineType.LineStrip, [list(g.coords)]
            else:
                continue
            for coords in coords_of:
                lines.append(m.LinePrimitive(type=kind, pose=self._pose(0, 0, 0), thickness=thickness,
                                             scale_invariant=False, points=self._points(coords, z),
                                             color=self._color(rgba)))
        return lines

    def _text(self, x: float, y: float, text: str, rgba: tuple[float, float, float, float], z: float = 0.1,
              size: float = 12.0) -> Any:
        return self._m.TextPrimitive(pose=self._pose(x, y, 0.0, z), billboard=True, font_size=size,
                                     scale_invariant=True, color=self._color(rgba), text=text)

    def _arrow(self, geom: Any, direction: Sequence[float], rgba: tuple[float, float, float, float], z: float) -> Any:
        p = geom.representative_point()
        d = np.asarray(direction, dtype=float)
        yaw = math.atan2(d[1], d[0])
        x0, y0, x1, y1 = geom.bounds
        length = max(0.3, min(1.5, 0.4 * max(x1 - x0, y1 - y0)))
        back = (p.x - math.cos(yaw) * length / 2, p.y - math.sin(yaw) * length / 2)
        return self._m.ArrowPrimitive(pose=self._pose(back[0], back[1], yaw, z), shaft_length=0.7 * length,
                                      shaft_diameter=0.06, head_length=0.3 * length, head_diameter=0.2,
                                      color=self._color(rgba))

    def _update(self, entities: list[Any], ns: int) -> Any:
        m = self._m
        return m.SceneUpdate(deletions=[m.SceneEntityDeletion(timestamp=self._stamp(ns),
                                                              type=m.SceneEntityDeletionType.All)],
                             entities=entities)

    def _entity(self, eid: str, ns: int, frame: str = "map", frame_locked: bool = False, **prims: Any) -> Any:
        return self._m.SceneEntity(timestamp=self._stamp(ns), frame_id=frame, id=eid, frame_locked=frame_locked,
                                   **prims)

    # --- scenes -----------------------------------------------------------------------------------------
    def semantic_scene(self, bm: Any, ns: int) -> Any:
        """The static SAs of the behavior map's store and the scenario's obstacles."""
        ents = []
        for sa in bm.store:
            if sa.displaceable or sa.geometry.is_empty:
                continue
            names = {_local(c) for c in sa.classes}
            cls = next((c for c in ("Wall", "Pillar", "Door", "StopMarking", "Destination", "Goal", "FunctionalArea",
                                    "OtherRobot", "Lane") if c in names), None)
            rgb = _SA_RGB.get(cls or "", "#969696")
            z = -0.02 if cls == "Lane" else -0.01
            prims: dict[str, list[Any]] = {"lines": self._outline(sa.geometry, _rgb(rgb), z)}
            if cls in ("Wall", "Pillar", "Door") and sa.geometry.area > 0:
                prims["triangles"] = self._fill(sa.geometry, _rgb(rgb, 0.9), z)
            elif cls == "Lane" and sa.geometry.area > 0:
                prims["triangles"] = self._fill(sa.geometry, _rgb("#f0f0f0", 0.6), z - 0.005)
                if "direction" in sa.annotations:
                    prims["arrows"] = [self._arrow(sa.geometry, sa.annotations["direction"], _rgb("#969696"), z + 0.001)]
            p = sa.geometry.representative_point()
            label = f"{sa.id} ({cls or ', '.join(sorted(names))})"
            prims["texts"] = [self._text(p.x, p.y, label, _rgb("#252525"), z=0.05, size=10.0)]
            ents.append(self._entity(f"sa/{sa.id}", ns, **prims))
        for ob in getattr(self.scenario, "obstacles", ()) or ():
            p = ob.polygon.representative_point()
            ents.append(self._entity(f"obstacle/{ob.id}", ns, lines=self._outline(ob.polygon, _rgb("#000000"), 0.0),
                                     triangles=self._fill(ob.polygon, _rgb(_OBSTACLE_RGB, 0.9), 0.0),
                                     texts=[self._text(p.x, p.y, f"{ob.id} (obstacle, not in the map)",
                                                       _rgb("#000000"), size=10.0)]))
        return self._update(ents, ns)

    def behavior_scene(self, bas: Sequence[Any], ns: int, now: float) -> Any:
        """One entity per BA (module docstring)."""
        ents = []
        for ba in bas:
            rgb = _BA_RGB.get(ba.EB_type, "#7f7f7f")
            z = _BA_Z.get(ba.EB_type, 0.04)
            poly = ba.polygon
            who = ba.semantic_behavior or "injected"
            label = f"{who}: {ba.EB_type} ({ba.intention_type})"
            limit = ba.parameter("translational speed limit")
            if isinstance(limit, (int, float)):
                label += f", {limit:g} m/s"
            if ba.expires_at is not None:
                label += f", until t={ba.expires_at:.1f} s"
            p = poly.representative_point()
            prims: dict[str, list[Any]] = {
                "triangles": self._fill(poly, _rgb(rgb, 0.35), z),
                "lines": self._outline(poly, _rgb(rgb, 0.9), z + 0.001, thickness=0.04),
                "texts": [self._text(p.x, p.y, label, _rgb(rgb), z=0.2 + z)],
            }
            d = ba.parameter("direction array")
            if isinstance(d, (tuple, list)) and len(d) == 2 and math.hypot(*d) > 0:
                prims["arrows"] = [self._arrow(poly, d, _rgb("#ffffff"), z + 0.002)]
            ents.append(self._entity(f"ba/{ba.id}", ns, **prims,
                                     metadata=[self._m.KeyValuePair(key="source_sas", value=",".join(ba.source_sas)),
                                               self._m.KeyValuePair(key="EB_type", value=ba.EB_type)]))
        return self._update(ents, ns)

    def footprint_scene(self, radius: float, ns: int) -> Any:
        circle = [(radius * math.cos(a), radius * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 33)[:-1]]
        m = self._m
        lines = [m.LinePrimitive(type=m.LinePrimitiveLineType.LineLoop, pose=self._pose(0, 0, 0), thickness=0.04,
                                 points=self._points(circle, 0.05), color=self._color(_rgb("#006400"))),
                 m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=self._pose(0, 0, 0), thickness=0.04,
                                 points=self._points([(0, 0), (radius, 0)], 0.05), color=self._color(_rgb("#006400")))]
        return self._update([self._entity("robot", ns, frame="base_link", frame_locked=True, lines=lines)], ns)

    def publish_scene(self, bm: Any, now: float, radius: float) -> None:
        """Log the semantic map, the behavior map and the footprint at simulation time ``now`` (s)."""
        ns = self._ns(now)
        for ch, msg in ((self.semantic, self.semantic_scene(bm, ns)), (self.behavior, self.behavior_scene(bm.bas, ns, now)),
                        (self.footprint, self.footprint_scene(radius, ns))):
            self._emit(ch, msg, ns)
            self._last[ch.topic()] = (ch, msg)
        self._scene_at = now

    # --- per tick ---------------------------------------------------------------------------------------
    def observer(self, step: Any) -> None:
        """The ``observer`` of :func:`kgcop.sim.runner.run_scenario`: log the tick ``step`` (never ends the run)."""
        loop, diag = step.loop, step.diag
        bm = loop.behavior_map
        t = float(diag.t)
        ns = self._ns(t)
        s = step.before
        key = tuple((b.id, b.coordinates_x, b.coordinates_y, b.expires_at) for b in bm.bas)
        if key != self._scene_key or t - self._scene_at >= self.scene_period:
            self._scene_key = key
            self.publish_scene(bm, t, loop.radius)
        m = self._m
        self._emit(self.tf, m.FrameTransform(timestamp=self._stamp(ns), parent_frame_id="map", child_frame_id="base_link",
                                             translation=m.Vector3(x=s.x, y=s.y, z=0.0),
                                             rotation=self._quat(s.theta)), ns)
        self._emit(self.pose, m.PoseInFrame(timestamp=self._stamp(ns), frame_id="map", pose=self._pose(s.x, s.y, s.theta)),
                   ns)
        scan = step.scan
        if scan is not None and len(scan.angles):
            o = scan.origin
            ranges = [float(r) for r in scan.ranges]
            self._emit(self.scan, m.LaserScan(timestamp=self._stamp(ns), frame_id="map", pose=self._pose(o.x, o.y, o.theta),
                                              start_angle=float(scan.angles[0]), end_angle=float(scan.angles[-1]),
                                              ranges=ranges, intensities=[]), ns)
        if getattr(self.scenario, "humans", ()):
            detected = {h.id for h in (step.perception.humans if step.perception is not None else ())}
            ents = []
            for h in step.world.human_states(t):
                a = 0.9 if h.id in detected else 0.3
                ents.append(self._entity(f"human/{h.id}", ns, cylinders=[m.CylinderPrimitive(
                    pose=self._pose(h.x, h.y, 0.0, 0.85), size=m.Vector3(x=2 * h.radius, y=2 * h.radius, z=1.7),
                    bottom_scale=1.0, top_scale=1.0, color=self._color(_rgb(_HUMAN_RGB, a)))],
                    texts=[self._text(h.x, h.y, h.id + ("" if h.id in detected else " (not detected)"),
                                      _rgb(_HUMAN_RGB), z=1.9)]))
            self._emit(self.humans, self._update(ents, ns), ns)
        c = step.command
        self._emit(self.command, {"t": t, "v": c.v, "omega": c.omega, "vy": c.vy}, ns)
        self._emit(self.cop, finite(self._cop_message(loop, diag, t)), ns)
        self._log_events(step, t, ns)
        if self.rate > 0:  # live pacing: simulation time runs at `rate` x the wall clock
            ahead = t / self.rate - (time.perf_counter() - self._started)
            if ahead > 0:
                time.sleep(ahead)

    def _cop_message(self, loop: Any, diag: Any, t: float) -> dict[str, Any]:
        cop = loop.controller.last_cop if diag.function_ids else None
        def terms(ts: Iterable[Any]) -> list[dict[str, Any]]:
            return [{"function_id": x.function_id, "source_ba": x.source_ba, "intention": x.intention_type} for x in ts]
        objectives = terms(cop.objectives) if cop is not None else []
        constraints = terms(cop.constraints) if cop is not None else []
        def limit(fid: str) -> float | None:
            vals = [float(x.parameter_value[0]) for x in (cop.constraints if cop is not None else ())
                    if x.function_id == fid and x.parameter_value]
            return min(vals) if vals else None
        return {"t": t, "function_ids": list(diag.function_ids), "objectives": objectives, "constraints": constraints,
                "relevant_bas": list(diag.relevant_bas), "n_objectives": len(objectives),
                "n_constraints": len(constraints), "v_limit": limit("SpeedLimitTrans"),
                "omega_limit": limit("SpeedLimitRot"), "standstill": "Standstill" in diag.function_ids,
                "solver_status": diag.solver_status, "fallback": diag.fallback,
                "tick_ms": float(diag.timings.get("tick", 0.0)), "destination": loop.behavior_map.destination,
                "priority": list(loop.priority)}

    def _say(self, level: str, text: str, ns: int) -> None:
        m = self._m
        self._emit(self.log, m.Log(timestamp=self._stamp(ns), level=getattr(m.LogLevel, level), message=text,
                                   name="kgcop"), ns)

    def _log_events(self, step: Any, t: float, ns: int) -> None:
        loop, diag, bm = step.loop, step.diag, step.loop.behavior_map
        if diag.fallback != self._fallback:
            if diag.fallback:
                self._say("Warning", f"t={t:.1f} s: safe stop ({diag.fallback})", ns)
            elif self._fallback:
                self._say("Info", f"t={t:.1f} s: resumed after {self._fallback}", ns)
            self._fallback = diag.fallback
        if bm.destination != self._destination:
            if self._destination is not None:
                self._say("Info", f"t={t:.1f} s: destination {self._destination} -> {bm.destination}", ns)
            self._destination = bm.destination
        if tuple(loop.priority) != self._priority:
            if self._priority is not None:
                self._say("Info", f"t={t:.1f} s: priority {' > '.join(loop.priority)}", ns)
            self._priority = tuple(loop.priority)
        now = {b.id: b.EB_type for b in bm.bas if b.semantic_behavior is None}
        for bid in now.keys() - self._injected.keys():
            self._say("Info", f"t={t:.1f} s: injected {now[bid]} area {bid}", ns)
        for bid in self._injected.keys() - now.keys():
            self._say("Info", f"t={t:.1f} s: injected {self._injected[bid]} area {bid} gone", ns)
        self._injected = now
        for text in diag.rejected:
            self._say("Warning", f"t={t:.1f} s: {text}", ns)
        c = step.command
        cop = loop.controller.last_cop if "Standstill" in diag.function_ids else None
        stop = next((x.source_ba for x in (cop.constraints if cop is not None else ()) if x.function_id == "Standstill"),
                    None)
        ev = self._standstill.update(t, step.before.x, step.before.y, c.v, c.omega, c.vy, diag.fallback,
                                     diag.function_ids, stop)
        if ev is not None:
            self._say("Warning" if ev.reason.startswith("safe stop") else "Info",
                      f"t={t:.1f} s: standing still at ({ev.x:.2f}, {ev.y:.2f}): {ev.reason}", ns)

    # --- after the run ----------------------------------------------------------------------------------
    def finish(self, result: Any = None) -> None:
        """Log the outcome of the run (goals reached, why it ended) and close the MCAP file; the live server
        stays up until :meth:`close`."""
        if result is not None:
            s = result.summary
            reached = ", ".join(f"{g['id']} at {g['t']:.1f} s" for g in s.get("goals_reached", [])) or "none"
            self._say("Info", f"run ended ({result.ended or 'duration reached'}); goals reached: {reached}",
                      self._last_ns + 1)
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def hold(self, seconds: float, *, until: Any = None, period: float = 0.5) -> None:
        """Keep serving the last scene live for ``seconds`` (wall clock; ``math.inf``: until interrupted), or
        until ``until()`` is true, re-logging it every ``period`` s for clients that connect late."""
        if self.server is None:
            return
        deadline = time.monotonic() + seconds
        try:
            while time.monotonic() < deadline and not (until is not None and until()):
                ns = max(self._last_ns + 1, time.time_ns())
                for ch, msg in self._last.values():
                    self._emit(ch, msg, ns)
                time.sleep(min(period, max(0.0, deadline - time.monotonic())))
        except KeyboardInterrupt:   # Ctrl-C ends the hold, not the command
            return

    def _close_sinks(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self.server is not None:
            self.server.stop()
            self.server = None

    def close(self) -> None:
        """Close the MCAP file and stop the live server."""
        self._close_sinks()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["COMMAND_SCHEMA", "COP_SCHEMA", "FoxgloveRecorder"]
