"""Closed-loop simulation of a scenario: the adapter between :mod:`kgcop.sim` and :mod:`kgcop.runtime.loop`.

This module is the only place where the simulator and the control loop meet, and it plays the role a
ROS 2 node would play on a robot: it reads the simulated odometry, laser and human detections, passes
them to :class:`kgcop.runtime.loop.ControlLoop` as plain values, and applies the returned command. It also plays
the mission layer: a goal sequence (the next goal becomes the destination once the robot has stopped in
the current one) and the scenario's scheduled events.
"""
from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import shapely

from kgcop.assembly import RobotDescription, assemble, compile_sources
from kgcop.errors import InvalidInput, KgcopError
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.behavior_map import BehaviorMap
from kgcop.runtime.compiled import KG
from kgcop.runtime.loop import ControlLoop, TickDiagnostics
from kgcop.runtime.priority import parse_priority
from kgcop.runtime.state import Command, DetectedHuman, Perception, RobotState
from kgcop.sim.metrics import RunMetrics
from kgcop.sim.scenario import (
    AddBehaviorArea,
    LaserDropout,
    RemoveBehaviorArea,
    Scenario,
    SetGoal,
    SetPriority,
    StoreSpec,
)
from kgcop.sim.world import KIND_HUMAN, KIND_UNKNOWN, Obstacle, World

#: map SA classes that are physical bodies in the simulated world (the laser sees them, they collide);
#: their subclasses are bodies too
PHYSICAL_CLASSES = {KG + "Wall": "wall", KG + "Pillar": "pillar"}
#: half-thickness (m) given to a physical body drawn without area (a line or point), so that it is solid
SOLID_HALF_THICKNESS = 0.01
#: the robot counts as stopped in its goal below these speeds (m/s, rad/s)
STOPPED_V, STOPPED_OMEGA = 0.02, 0.05


@dataclass
class TickRecord:
    """One row of ``trajectory.csv``."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    omega: float
    vy: float
    destination: str | None
    relevant_bas: list[str]
    function_ids: list[str]
    solver_status: str
    fallback: str | None
    tick_ms: float
    unclassified_points: int = 0


@dataclass
class RunResult:
    """Everything a run produced; :meth:`write` puts it on disk."""

    scenario: Scenario
    priority: tuple[str, ...]
    summary: dict[str, Any]
    records: list[TickRecord]
    behavior_map: BehaviorMap
    world: World
    frames: list[dict[str, Any]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    #: why the run ended before its duration (None: it ran its whole duration)
    ended: str | None = None

    @property
    def ok(self) -> bool:
        """True when the scenario's ``expect`` block (if any) holds."""
        return not self.failures


@dataclass
class Step:
    """What one tick of :func:`run_scenario` did, for an ``observer`` (the campaign's invariant checks)."""

    index: int
    loop: ControlLoop
    world: World
    #: the robot's state before the step (the world's state is the one after it)
    before: Any
    command: Command
    diag: TickDiagnostics
    #: the metrics of the step (:meth:`RunMetrics.record_tick`)
    measured: Any
    #: every goal of the sequence has been reached
    done: bool
    #: what the sensors gave this tick: the simulated laser scan (:class:`kgcop.sim.laser.Scan`, None in a
    #: dropout) and the perception passed to the loop (for recorders such as :mod:`kgcop.sim.foxglove`)
    scan: Any = None
    perception: Perception | None = None


def map_obstacles(bm: BehaviorMap) -> list[Obstacle]:
    """The physical bodies of the semantic map (walls, pillars and their subclasses) for the simulator.

    Every one is solid, whatever its geometry: a body drawn as a line or a point (which the loaders refuse,
    since the controller cannot keep the robot out of it) becomes a strip or disc of
    :data:`SOLID_HALF_THICKNESS`, so that the simulator's collision metrics see what the controller ignored.
    """
    out = []
    for sa in bm.store.static:
        kind = next((k for c, k in PHYSICAL_CLASSES.items() if c in sa.classes), None)
        if kind is None:
            continue
        body = sa.geometry
        if body.area <= 0 or body.geom_type not in ("Polygon", "MultiPolygon"):
            body = shapely.make_valid(body).buffer(SOLID_HALF_THICKNESS, quad_segs=4)
        out.append(Obstacle(id=sa.id, kind=kind, polygon=body))
    return out


#: penetration (m) beyond which the robot's start footprint counts as inside a body (as for collisions)
START_TOLERANCE = 1e-3


def check_start(scn: Scenario, world: World, bm: BehaviorMap) -> None:
    """Refuse a run whose robot starts inside a wall, pillar or unknown obstacle (its footprint overlaps
    the body by more than :data:`START_TOLERANCE`), or with its centre inside a no-enter area of the
    behavior map: the run would begin with a collision or a violated constraint. Raises
    :class:`~kgcop.errors.InvalidInput` (exit 1) naming the body or area and the scenario's robot.start."""
    from shapely.geometry import Point

    from kgcop.errors import InvalidInput

    x, y, theta = scn.robot.start
    r = scn.robot.radius
    where = f"the robot starts at ({x:g}, {y:g}) with radius {r:g} m"
    fix = "start the robot in free space (robot.start: [x, y, theta], metres in the map frame)"
    for c in world.footprint_collisions(START_TOLERANCE):
        if c.kind != KIND_HUMAN:
            kind = "obstacle" if c.kind == KIND_UNKNOWN else c.kind
            raise InvalidInput(f"{where} inside the {kind} {c.id} (overlapping it by {c.depth:.3f} m)",
                               file=str(scn.path), node="robot.start", fix=fix)
    bm.set_robot_pose(x, y, theta, r)
    centre = Point(x, y)
    keep_out = bm.knowledge.control.keep_out_types
    for ba in bm.bas:
        if ba.EB_type in keep_out and bm.robot_id not in ba.source_sas and ba.polygon.covers(centre):
            made = f" (of {ba.semantic_behavior} on {', '.join(ba.source_sas)})" if ba.semantic_behavior else ""
            raise InvalidInput(f"{where} inside the no-enter area {ba.id}{made}", file=str(scn.path),
                               node="robot.start", fix=fix)


def robot_description(scn: Scenario) -> RobotDescription:
    """The :class:`~kgcop.assembly.RobotDescription` of a scenario's robot."""
    r = scn.robot
    return RobotDescription(radius=r.radius, v_max=r.v_max, omega_max=r.omega_max, kinematics=r.kinematics,
                            dt=scn.dt)


def build_loop(scn: Scenario, priority: str | Sequence[str] | None = None, *, solver: str = "ipopt",
               graph: Any = None, wall_clock: bool = True, store: StoreSpec | None = None) -> ControlLoop:
    """The control loop for a scenario, through :func:`kgcop.assembly.assemble`: the knowledge of its map and
    SB files (``graph``: an application graph or compiled knowledge to use instead), its robot, its SB
    subset, its priority (``priority`` overrides it). Everything the scenario names that depends on the
    knowledge — the priorities, the injected BAs of its events, the goals — is checked here, before the
    first tick, and an error names the scenario file and the YAML path. ``store`` (default the scenario's
    ``store:``) reads the map from a PostGIS database instead of the map file (:mod:`kgcop.store`)."""
    files = [*([str(scn.map)] if scn.map is not None else []), *(str(b) for b in scn.behaviors)]
    store = store if store is not None else scn.store
    if graph is None and store is not None:   # --- PostGIS store hook (issue 16) ---
        from kgcop.store.knowledge import scenario_knowledge
        graph = scenario_knowledge(scn, store)
    knowledge = compile_sources(files if graph is None else graph)
    intentions = knowledge.intentions
    try:
        order = parse_priority(scn.priority, intentions, where="priority", example=knowledge.priority)
    except KgcopError as exc:
        raise scn.located(exc, ("priority", *getattr(exc, "field", ()))) from None
    if priority is not None:
        order = parse_priority(priority, intentions, where="--priority", example=knowledge.priority)
    for ev in scn.events:
        if isinstance(ev, SetPriority):
            try:
                parse_priority(ev.priority, intentions, where=f"events[{ev.index}].set_priority",
                               example=knowledge.priority)
            except KgcopError as exc:
                raise scn.located(exc, ("events", ev.index, "set_priority", *getattr(exc, "field", ()))) from None
    try:
        loop = assemble(knowledge, robot_description(scn), priority=order, behaviors=scn.behavior_subset,
                        solver=solver, wall_clock=wall_clock)
    except KgcopError as exc:
        raise scn.located(exc, ("behavior_subset",)) if exc.problem.node == "behaviors" else exc from None
    bm = loop.behavior_map
    for ev in scn.events:
        if isinstance(ev, AddBehaviorArea):
            path = ("events", ev.index, "add_behavior_area")
            try:
                bm.check_injection(ev.area, lifetime=ev.duration, now=0.0,
                                   frame=(0.0, 0.0, 0.0) if ev.frame == "robot" else None, where="",
                                   resolve=False)
            except KgcopError as exc:
                raise scn.located(exc, (*path, *getattr(exc, "field", ()))) from None
    for i, g in enumerate(scn.goals):
        _check_goal(scn, bm, g, ("goals", i))
    for ev in scn.events:
        if isinstance(ev, SetGoal):
            _check_goal(scn, bm, ev.goal, ("events", ev.index, "set_goal"))
    targets = [*scn.goals, *(ev.goal for ev in scn.events if isinstance(ev, SetGoal))]
    if scn.expect is not None:
        import difflib
        for key in ("goals_reached", "goals_not_reached"):
            for j, g in enumerate(getattr(scn.expect, key)):
                if g not in targets:
                    near = difflib.get_close_matches(g, sorted(set(targets)), n=1, cutoff=0.5)
                    raise scn.located(InvalidInput(
                        f"'{g}' is not among the goals or set_goal events" + (f"; did you mean '{near[0]}'?"
                                                                               if near else ""),
                        fix=f"use one of: {', '.join(sorted(set(targets)))}"), ("expect", key, j))
    return loop


def _check_goal(scn: Scenario, bm: BehaviorMap, goal: str, path: tuple[Any, ...]) -> None:
    if goal in bm.store and bm.vocabulary.closure(KG + "Goal") & bm.store.get(goal).classes:
        return
    goals = sorted(s.id for s in bm.store.by_class(KG + "Goal"))
    import difflib
    near = difflib.get_close_matches(goal, goals, n=1, cutoff=0.5)
    what = "is not in the map" if goal not in bm.store else "is not a Goal SA"
    source = Path(str(scn.map)).name if scn.map is not None else "(the database's map)"
    raise scn.located(InvalidInput(f"goal {goal!r} {what} {source}", fix=(
        f"did you mean {near[0]!r}? " if near else "") + (f"the map's goals are {', '.join(goals)}" if goals
                                                         else "the map has no Goal SA")), path)


def run_scenario(scn: Scenario, *, priority: str | Sequence[str] | None = None, progress: bool | None = None,
                 frame_every: int = 0, solver: str = "ipopt", stop_when_done: bool = True,
                 on_tick: Callable[[TickDiagnostics], None] | None = None, graph: Any = None,
                 observer: Callable[[Step], str | None] | None = None, wall_clock: bool = True,
                 store: StoreSpec | None = None) -> RunResult:
    """Simulate ``scn`` in closed loop and measure it.

    ``priority`` overrides the scenario's priority; ``progress`` shows a progress bar (default: when
    stderr is a terminal); ``frame_every`` > 0 keeps a snapshot every that many ticks for an animation;
    ``stop_when_done`` ends the run one second after the last goal is reached. ``on_tick(diag)`` is
    called with each tick's diagnostics; ``graph`` is the application graph to use instead of loading
    the scenario's files; ``observer(step)`` is called after each step (:class:`Step`) and may end the run
    by returning the reason (recorded in :attr:`RunResult.ended`). ``wall_clock=False`` lifts the per-tick
    deadline and the solver's time limit (:func:`kgcop.assembly.assemble`), so that outcomes do not depend
    on the machine's load. ``store`` (default the scenario's ``store:``): the map comes from a PostGIS
    database shared with other robots (:class:`kgcop.store.sync.SharedMap`: changes of others are applied
    between ticks, this robot's footprint and humans are published after each tick, never waiting).
    """
    store = store if store is not None else scn.store
    loop = build_loop(scn, priority, solver=solver, graph=graph, wall_clock=wall_clock, store=store)
    bm = loop.behavior_map
    shared = None
    if store is not None:   # --- PostGIS store hook (issue 16) ---
        from kgcop.store.sync import SharedMap
        shared = SharedMap(store.url, bm, robot_id=store.robot_id, tsq=store.tsq).start(now=0.0)
    world = scn.build_world(map_obstacles(bm))
    laser = scn.build_laser()
    spec = loop.controller.spec
    metrics = RunMetrics(keep_out_types=spec.keep_out_types, limited_types=spec.speed_limited_types)
    goals = list(scn.goals)
    goal_index = 0
    if goals:
        loop.set_destination(goals[0])
    check_start(scn, world, bm)
    records: list[TickRecord] = []
    frames: list[dict[str, Any]] = []
    show = sys.stderr.isatty() if progress is None else progress
    from kgcop.progress import bar
    progress_bar = bar(scn.n_ticks, desc=scn.name, unit="tick", enabled=show)
    injected: dict[str, str] = {}  # scenario BA id -> behavior map id
    n = scn.n_ticks
    dt = scn.dt
    done_at: float | None = None
    stopped_ticks = 0
    ended: str | None = None
    for i in range(n):
        t = world.t
        # scheduled events, fired on the nearest tick
        for ev in scn.events_between(t - dt / 2, t + dt / 2):
            if isinstance(ev, AddBehaviorArea):
                s0 = world.state
                frame = (s0.x, s0.y, s0.theta) if ev.frame == "robot" else None
                injected[ev.area["id"]] = loop.inject(ev.area, lifetime=ev.duration, now=t, frame=frame)
            elif isinstance(ev, RemoveBehaviorArea):
                if ev.area_id in injected:
                    bm.remove_injected(injected.pop(ev.area_id))
            elif isinstance(ev, SetPriority):
                loop.set_priority(ev.priority)
            elif isinstance(ev, SetGoal):
                loop.set_destination(ev.goal)
                if ev.goal in goals:
                    goal_index = goals.index(ev.goal)
            elif isinstance(ev, LaserDropout):
                pass  # scheduled on the scanner by build_laser()
        s = world.state
        scan = laser.scan(world)
        humans = [DetectedHuman(id=h.id, x=h.x, y=h.y, radius=h.radius)
                  for h in world.visible_humans(max_range=scn.laser.range_max)]
        state = RobotState(x=s.x, y=s.y, theta=s.theta, v=s.v, omega=s.omega, vy=getattr(s, "vy", 0.0), stamp=t)
        perception = Perception(stamp=t, scan=None if scan is None else scan.points, humans=humans)
        if shared is not None:
            shared.poll(t)          # others' changes, fetched by a background thread: never waits
        command, diag = loop.tick(state, perception, t)
        if shared is not None:
            shared.publish()        # this robot's footprint and humans, to a background writer
        if on_tick is not None:
            on_tick(diag)
        bas = bm.bas
        before = world.state
        world.step(command, dt)
        binding = _binding_bas(bas, loop.controller.last_cop if diag.function_ids else None, spec)
        measured = metrics.record_tick(world, behavior_areas=binding, command=_command_tuple(command, scn.robot.kinematics),
                            tick_time=diag.timings.get("tick", 0.0) / 1e3,
                            stage_times={k: v / 1e3 for k, v in diag.timings.items() if k != "tick"},
                            solver_ok=(diag.solver_status in ("", "ok", "Solve_Succeeded")) if diag.solver_status
                            else None,
                            solver_status=diag.solver_status or None, fallback=diag.fallback)
        records.append(TickRecord(t=world.t, x=world.state.x, y=world.state.y, theta=world.state.theta,
                                  v=command.v, omega=command.omega, vy=command.vy,
                                  destination=bm.destination, relevant_bas=diag.relevant_bas,
                                  function_ids=diag.function_ids, solver_status=diag.solver_status,
                                  fallback=diag.fallback, tick_ms=diag.timings.get("tick", 0.0),
                                  unclassified_points=diag.unclassified_points))
        if frame_every and i % frame_every == 0:
            frames.append({"t": world.t, "pose": (world.state.x, world.state.y, world.state.theta),
                           "bas": list(bas), "humans": [(h.x, h.y, h.radius) for h in world.human_states()],
                           "relevant": set(diag.relevant_bas)})
        # goal sequence: the robot has stopped inside the current destination
        if goal_index < len(goals) and done_at is None:
            goal_sa = bm.store.get(goals[goal_index])
            stopped = math.hypot(command.v, command.vy) < STOPPED_V and abs(command.omega) < STOPPED_OMEGA
            stopped_ticks = stopped_ticks + 1 if stopped and world.inside(goal_sa.geometry) else 0
            if stopped_ticks >= 3:
                metrics.record_goal(goals[goal_index], world.t)
                goal_index += 1
                stopped_ticks = 0
                if goal_index < len(goals):
                    loop.set_destination(goals[goal_index])
                else:
                    done_at = world.t
        progress_bar.update(1, t=f"{world.t:.1f} s")
        if observer is not None:
            ended = observer(Step(index=i, loop=loop, world=world, before=before, command=command, diag=diag,
                                  measured=measured, done=done_at is not None, scan=scan, perception=perception))
        if ended is None and stop_when_done and done_at is not None and world.t >= done_at + 1.0:
            ended = "all goals reached"
        if ended is not None:
            break
    progress_bar.close()
    summary = metrics.summary()
    summary = {"scenario": scn.name, "file": str(scn.path), "priority": list(loop.priority),
               "goals": list(goals), "all_goals_reached": goal_index >= len(goals) and bool(goals),
               **summary}
    if shared is not None:
        summary["store"] = shared.close()
    failures = scn.expect.check(summary) if scn.expect is not None else []
    summary["expectations_failed"] = failures
    return RunResult(scenario=scn, priority=tuple(loop.priority), summary=summary, records=records,
                     behavior_map=bm, world=world, frames=frames, failures=failures, ended=ended)


def _command_tuple(cmd: Command, kinematics: str) -> tuple[float, ...]:
    return (cmd.v, cmd.vy, cmd.omega) if kinematics == "holonomic" else (cmd.v, cmd.omega)


def _binding_bas(bas: list[BehaviorArea], cop: Any, spec: Any) -> list[BehaviorArea]:
    """The BAs whose limits bind this tick: every no-enter BA (entries are measured against all of them)
    and the avoid/drive BAs whose speed-limit constraints survived Algorithm 3 in this tick's COP."""
    sources = set() if cop is None else {c.source_ba for c in cop.constraints
                                         if c.function_id in ("SpeedLimitTrans", "SpeedLimitRot")}
    keep_out, limited = spec.keep_out_types, spec.speed_limited_types
    return [b for b in bas if b.EB_type in keep_out or (b.EB_type in limited and b.id in sources)]


# ------------------------------------------------------------------------------------------------ output
CSV_FIELDS = ["t", "x", "y", "theta", "v", "omega", "vy", "destination", "active_bas", "function_ids",
              "solver_status", "fallback", "tick_ms", "unclassified_points"]


def write_outputs(result: RunResult, out_dir: Path, *, animate: bool = False, progress: bool = False) -> list[Path]:
    """Write ``trajectory.csv``, ``summary.json``, ``trajectory.png`` (and ``animation.gif``) to ``out_dir``."""
    from kgcop.sim import figures

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    p = out_dir / "trajectory.csv"
    with p.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_FIELDS)
        for r in result.records:
            w.writerow([f"{r.t:.3f}", f"{r.x:.4f}", f"{r.y:.4f}", f"{r.theta:.4f}", f"{r.v:.4f}",
                        f"{r.omega:.4f}", f"{r.vy:.4f}", r.destination or "", ";".join(r.relevant_bas),
                        ";".join(r.function_ids), r.solver_status, r.fallback or "", f"{r.tick_ms:.3f}",
                        r.unclassified_points])
    written.append(p)
    p = out_dir / "summary.json"
    p.write_text(json.dumps(result.summary, indent=2, default=_json_default) + "\n")
    written.append(p)
    p = out_dir / "trajectory.png"
    figures.save_trajectory_png(p, result)
    written.append(p)
    if animate:
        p = out_dir / "animation.gif"
        figures.save_animation_gif(p, result, progress=progress)
        written.append(p)
    return written


def _json_default(o: Any) -> Any:
    if isinstance(o, (set, tuple)):
        return list(o)
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)
