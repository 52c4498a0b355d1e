"""Closed-loop simulation of a scenario: the adapter between :mod:`kgcop.sim` and :mod:`kgcop.runtime.loop`.

This module is the only place where the simulator and the control loop meet, and it plays the role a
ROS 2 node would play on a robot: it reads the simulated odometry, laser and human detections, passes
them to :class:`kgcop.runtime.loop.ControlLoop` as plain values, and applies the returned command. It also plays
the mission layer: a goal sequence (the next goal becomes the destination once the robot has stopped in
the current one) and the scenario's scheduled events.
"""
from __future__ import annotations

import csv
import dataclasses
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
from kgcop.runtime.guidance import is_arrived
from kgcop.runtime.loop import ControlLoop, TickDiagnostics
from kgcop.runtime.navigation import NavigationSettings
from kgcop.runtime.priority import parse_priority
from kgcop.runtime.state import Command, DetectedHuman, DetectedRobot, Perception, RobotState
from kgcop.sim.metrics import RunMetrics
from kgcop.sim.scenario import (
    AddBehaviorArea,
    FleetMember,
    LaserDropout,
    RemoveBehaviorArea,
    Scenario,
    SetGoal,
    SetPriority,
    StoreSpec,
)
from kgcop.sim.standstill import StandstillLog
from kgcop.sim.world import KIND_HUMAN, KIND_ROBOT, KIND_UNKNOWN, Obstacle, OtherRobot, World

#: map SA classes that are physical bodies in the simulated world (the laser sees them, they collide);
#: their subclasses are bodies too
PHYSICAL_CLASSES = {KG + "Wall": "wall", KG + "Pillar": "pillar"}
#: half-thickness (m) given to a physical body drawn without area (a line or point), so that it is solid
SOLID_HALF_THICKNESS = 0.01
#: the robot counts as stopped in its goal below these speeds (m/s, rad/s)
STOPPED_V, STOPPED_OMEGA = 0.02, 0.05
#: navigation settings of :func:`build_loop` (False: the paper's method without routing and guidance)
DEFAULT_NAVIGATION: NavigationSettings | bool = NavigationSettings()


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


def check_start(scn: Scenario, world: World, bm: BehaviorMap, *, robot: Any = None,
                node: str = "robot.start") -> None:
    """Refuse a run whose robot starts inside a wall, pillar or unknown obstacle (its footprint overlaps
    the body by more than :data:`START_TOLERANCE`), or with its centre inside a no-enter area of the
    behavior map: the run would begin with a collision or a violated constraint. Raises
    :class:`~kgcop.errors.InvalidInput` (exit 1) naming the body or area and the scenario's robot.start."""
    from shapely.geometry import Point

    from kgcop.errors import InvalidInput

    spec = scn.robot if robot is None else robot
    x, y, theta = spec.start
    r = spec.radius
    where = f"the robot starts at ({x:g}, {y:g}) with radius {r:g} m"
    fix = "start the robot in free space (robot.start: [x, y, theta], metres in the map frame)"
    for c in world.footprint_collisions(START_TOLERANCE):
        if c.kind not in (KIND_HUMAN, KIND_ROBOT):
            kind = "obstacle" if c.kind == KIND_UNKNOWN else c.kind
            raise InvalidInput(f"{where} inside the {kind} {c.id} (overlapping it by {c.depth:.3f} m)",
                               file=str(scn.path), node=node, fix=fix)
    bm.set_robot_pose(x, y, theta, r)
    centre = Point(x, y)
    keep_out = bm.knowledge.control.keep_out_types
    for ba in bm.bas:
        if ba.EB_type in keep_out and bm.robot_id not in ba.source_sas and ba.polygon.covers(centre):
            made = f" (of {ba.semantic_behavior} on {', '.join(ba.source_sas)})" if ba.semantic_behavior else ""
            raise InvalidInput(f"{where} inside the no-enter area {ba.id}{made}", file=str(scn.path),
                               node=node, fix=fix)


def robot_description(scn: Scenario, robot: Any = None) -> RobotDescription:
    """The :class:`~kgcop.assembly.RobotDescription` of a scenario's robot (or of ``robot``, a fleet
    member's :class:`~kgcop.sim.scenario.RobotSpec`)."""
    r = scn.robot if robot is None else robot
    return RobotDescription(radius=r.radius, v_max=r.v_max, omega_max=r.omega_max, kinematics=r.kinematics,
                            dt=scn.dt)


def build_loop(scn: Scenario, priority: str | Sequence[str] | None = None, *, solver: str = "ipopt",
               graph: Any = None, wall_clock: bool = True, store: StoreSpec | None = None,
               member: FleetMember | None = None,
               navigation: NavigationSettings | bool | None = None) -> ControlLoop:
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
        loop = assemble(knowledge, robot_description(scn, None if member is None else member.robot),
                        priority=order, behaviors=scn.behavior_subset,
                        solver=solver, wall_clock=wall_clock,
                        navigation=DEFAULT_NAVIGATION if navigation is None else navigation)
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
    if scn.fleet:
        for k, m in enumerate(scn.fleet):
            for i, g in enumerate(m.goals):
                _check_goal(scn, bm, g, ("robots", k, "goals", i))
    else:
        for i, g in enumerate(scn.goals):
            _check_goal(scn, bm, g, ("goals", i))
    for ev in scn.events:
        if isinstance(ev, SetGoal):
            _check_goal(scn, bm, ev.goal, ("events", ev.index, "set_goal"))
    targets = [*(g for m in scn.members for g in m.goals), *(ev.goal for ev in scn.events if isinstance(ev, SetGoal))]
    if loop.navigator is not None:   # a goal that no lane reaches is an error before the first tick
        lost = set(loop.navigator.unreachable_goals(bm, sorted(set(targets))))
        for path, g in _goal_paths(scn):
            if g in lost:
                raise scn.located(InvalidInput(
                    f"goal {g!r} lies on no lane: no route can reach it (the drive SBs execute on "
                    f"{', '.join(c.rsplit('#', 1)[-1] for c in bm.drive_classes()) or 'no class'})",
                    fix="move the goal onto a lane of the map (it must overlap one), or add a lane that reaches it"),
                    path)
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


def _goal_paths(scn: Scenario) -> list[tuple[tuple[Any, ...], str]]:
    """(YAML path, goal id) of every goal a scenario names."""
    out: list[tuple[tuple[Any, ...], str]] = []
    if scn.fleet:
        out += [(("robots", k, "goals", i), g) for k, m in enumerate(scn.fleet) for i, g in enumerate(m.goals)]
    else:
        out += [(("goals", i), g) for i, g in enumerate(scn.goals)]
    out += [(("events", ev.index, "set_goal"), ev.goal) for ev in scn.events if isinstance(ev, SetGoal)]
    return out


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


class RobotRun:
    """One simulated robot of a run: its control loop, its world (the map's bodies, the scenario's people
    and obstacles, and — in a fleet — the other robots as moving discs), its laser, its metrics, its goal
    sequence and the records. :func:`run_scenario` drives one; :func:`run_fleet` drives several in lockstep.

    Per tick: :meth:`events` (the scenario's scheduled events), :meth:`sense` (odometry, scan, people and
    other robots as the loop gets them), :meth:`control` (the loop's tick, with the shared map's poll and
    publish around it), :meth:`apply` (the simulator's step, metrics, records, frames, the goal sequence).
    """

    def __init__(self, scn: Scenario, loop: Any, *, robot_id: str = "robot", robot: Any = None,
                 goals: Sequence[str] | None = None, frame_every: int = 0, shared: Any = None,
                 start_node: str = "robot.start") -> None:
        self.scn, self.loop, self.id = scn, loop, robot_id
        self.robot = robot if robot is not None else scn.robot
        self.bm = bm = loop.behavior_map
        self.shared = shared
        self.frame_every = frame_every
        self.world = scn.build_world(map_obstacles(bm), robot=self.robot)
        self.laser = scn.build_laser()
        self.spec = loop.controller.spec
        self.metrics = RunMetrics(keep_out_types=self.spec.keep_out_types, limited_types=self.spec.speed_limited_types)
        self.goals = list(scn.goals if goals is None else goals)
        self.goal_index = 0
        if self.goals:
            loop.set_destination(self.goals[0])
        check_start(scn, self.world, bm, robot=self.robot, node=start_node)
        self.records: list[TickRecord] = []
        self.frames: list[dict[str, Any]] = []
        self.injected: dict[str, str] = {}   # scenario BA id -> behavior map id
        self.done_at: float | None = None
        self._stopped_ticks = 0
        #: the standstills of the run and why (``summary.json``'s ``standstills``)
        self.standstills = StandstillLog(radius=self.robot.radius)

    @property
    def done(self) -> bool:
        """Every goal of the sequence has been reached."""
        return self.done_at is not None

    def events(self, t: float) -> None:
        """The scenario's scheduled events, fired on the tick nearest to their time."""
        dt = self.scn.dt
        loop, bm, world = self.loop, self.bm, self.world
        for ev in self.scn.events_between(t - dt / 2, t + dt / 2):
            if isinstance(ev, AddBehaviorArea):
                s0 = world.state
                frame = (s0.x, s0.y, s0.theta) if ev.frame == "robot" else None
                self.injected[ev.area["id"]] = loop.inject(ev.area, lifetime=ev.duration, now=t, frame=frame)
            elif isinstance(ev, RemoveBehaviorArea):
                if ev.area_id in self.injected:
                    bm.remove_injected(self.injected.pop(ev.area_id))
            elif isinstance(ev, SetPriority):
                loop.set_priority(ev.priority)
            elif isinstance(ev, SetGoal):
                loop.set_destination(ev.goal)
                if ev.goal in self.goals:
                    self.goal_index = self.goals.index(ev.goal)
            elif isinstance(ev, LaserDropout):
                pass  # scheduled on the scanner by build_laser()

    def sense(self, t: float) -> tuple[RobotState, Perception, Any]:
        """What the robot's sensors report now: odometry, the laser scan, the people and other robots."""
        world, scn = self.world, self.scn
        s = world.state
        scan = self.laser.scan(world)
        humans = [DetectedHuman(id=h.id, x=h.x, y=h.y, radius=h.radius)
                  for h in world.visible_humans(max_range=scn.laser.range_max)]
        robots = [DetectedRobot(id=o.id, x=o.x, y=o.y, radius=o.radius)
                  for o in world.visible_robots(max_range=scn.laser.range_max)]
        state = RobotState(x=s.x, y=s.y, theta=s.theta, v=s.v, omega=s.omega, vy=getattr(s, "vy", 0.0), stamp=t)
        perception = Perception(stamp=t, scan=None if scan is None else scan.points, humans=humans, robots=robots)
        return state, perception, scan

    def control(self, state: RobotState, perception: Perception, t: float) -> tuple[Command, TickDiagnostics]:
        """The control loop's tick (the shared map's changes applied before it, this robot's published
        after it; neither waits on the database)."""
        if self.shared is not None:
            self.shared.poll(t)          # others' changes, fetched by a background thread: never waits
        command, diag = self.loop.tick(state, perception, t)
        if self.shared is not None:
            self.shared.publish()        # this robot's footprint and humans, to a background writer
        return command, diag

    def apply(self, i: int, command: Command, diag: TickDiagnostics, bas: list[BehaviorArea] | None = None,
              cop: Any = None) -> tuple[Any, Any]:
        """Step the simulated robot with ``command`` and measure the step; returns (state before, metrics
        of the step). ``bas`` and ``cop``: the tick's BAs and COP when the loop ran in another process."""
        world, bm, loop, scn = self.world, self.bm, self.loop, self.scn
        if bas is None:
            bas, cop = bm.bas, loop.controller.last_cop
        before = world.state
        world.step(command, scn.dt)
        binding = _binding_bas(bas, cop if diag.function_ids else None, self.spec)
        measured = self.metrics.record_tick(
            world, behavior_areas=binding, command=_command_tuple(command, self.robot.kinematics),
            tick_time=diag.timings.get("tick", 0.0) / 1e3,
            stage_times={k: v / 1e3 for k, v in diag.timings.items() if k != "tick"},
            solver_ok=(diag.solver_status in ("", "ok", "Solve_Succeeded")) if diag.solver_status else None,
            solver_status=diag.solver_status or None, fallback=diag.fallback)
        self.records.append(TickRecord(t=world.t, x=world.state.x, y=world.state.y, theta=world.state.theta,
                                       v=command.v, omega=command.omega, vy=command.vy,
                                       destination=bm.destination, relevant_bas=diag.relevant_bas,
                                       function_ids=diag.function_ids, solver_status=diag.solver_status,
                                       fallback=diag.fallback, tick_ms=diag.timings.get("tick", 0.0),
                                       unclassified_points=diag.unclassified_points))
        if self.frame_every and i % self.frame_every == 0:
            self.frames.append({"t": world.t, "pose": (world.state.x, world.state.y, world.state.theta),
                                "bas": list(bas), "humans": [(h.x, h.y, h.radius) for h in world.human_states()],
                                "relevant": set(diag.relevant_bas)})
        # goal sequence: the robot has stopped inside the current destination
        goals = self.goals
        if self.goal_index < len(goals) and self.done_at is None:
            goal_sa = bm.store.get(goals[self.goal_index])
            stopped = math.hypot(command.v, command.vy) < STOPPED_V and abs(command.omega) < STOPPED_OMEGA
            arrived = is_arrived(goal_sa.geometry, world.state.x, world.state.y, self.robot.radius)
            self._stopped_ticks = self._stopped_ticks + 1 if stopped and arrived else 0
            if self._stopped_ticks >= 3:
                self.metrics.record_goal(goals[self.goal_index], world.t)
                self.goal_index += 1
                self._stopped_ticks = 0
                if self.goal_index < len(goals):
                    loop.set_destination(goals[self.goal_index])
                else:
                    self.done_at = world.t
        if self.done_at is None:
            self.standstills.update(world.t, command, diag, bm, world.state.x, world.state.y)
        return before, measured

    def result(self, ended: str | None) -> RunResult:
        """The run's :class:`RunResult` (the expectations checked on its summary)."""
        scn, loop = self.scn, self.loop
        summary = {"scenario": scn.name, "file": str(scn.path), "priority": list(loop.priority),
                   "goals": list(self.goals), "all_goals_reached": self.goal_index >= len(self.goals) and bool(self.goals),
                   **self.metrics.summary()}
        summary["standstills"] = [dict(e) for e in self.standstills.entries]
        summary["ended"] = ended
        if self.shared is not None:
            summary["store"] = self.shared.close()
        failures = scn.expect.check(summary) if scn.expect is not None else []
        summary["expectations_failed"] = failures
        return RunResult(scenario=scn, priority=tuple(loop.priority), summary=summary, records=self.records,
                         behavior_map=self.bm, world=self.world, frames=self.frames, failures=failures, ended=ended)


def run_scenario(scn: Scenario, *, priority: str | Sequence[str] | None = None, progress: bool | None = None,
                 frame_every: int = 0, solver: str = "ipopt", stop_when_done: bool = True,
                 on_tick: Callable[[TickDiagnostics], None] | None = None, graph: Any = None,
                 observer: Callable[[Step], str | None] | None = None, wall_clock: bool = True,
                 store: StoreSpec | None = None, navigation: NavigationSettings | bool | None = None,
                 end_when_stuck: bool = True) -> RunResult:
    """Simulate ``scn`` in closed loop and measure it (one robot; a fleet scenario: :func:`run_fleet`).
    ``navigation``: the navigator's settings (:func:`build_loop`; False: the paper's method alone).
    ``end_when_stuck``: end the run (:attr:`RunResult.ended` says why, with the standstill's reason) once
    the robot has stood ``STUCK_TIME`` s short of its goals in a world that will not change any more.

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
    if scn.fleet and len(scn.fleet) > 1:
        raise InvalidInput(f"{scn.path.name} describes a fleet of {len(scn.fleet)} robots", file=str(scn.path),
                           node="robots", fix="run it with kgcop.sim.runner.run_fleet (kgcop simulate does)")
    store = store if store is not None else scn.store
    loop = build_loop(scn, priority, solver=solver, graph=graph, wall_clock=wall_clock, store=store,
                      navigation=navigation)
    shared = None
    if store is not None:   # --- PostGIS store hook (issue 16) ---
        from kgcop.store.sync import SharedMap
        shared = SharedMap(store.url, loop.behavior_map, robot_id=store.robot_id, tsq=store.tsq).start(now=0.0)
    run = RobotRun(scn, loop, frame_every=frame_every, shared=shared)
    quiet_after = _quiet_after(scn)
    show = sys.stderr.isatty() if progress is None else progress
    from kgcop.progress import bar
    progress_bar = bar(scn.n_ticks, desc=scn.name, unit="tick", enabled=show)
    world = run.world
    ended: str | None = None
    for i in range(scn.n_ticks):
        t = world.t
        run.events(t)
        state, perception, scan = run.sense(t)
        command, diag = run.control(state, perception, t)
        if on_tick is not None:
            on_tick(diag)
        before, measured = run.apply(i, command, diag)
        progress_bar.update(1, t=f"{world.t:.1f} s")
        if observer is not None:
            ended = observer(Step(index=i, loop=loop, world=world, before=before, command=command, diag=diag,
                                  measured=measured, done=run.done, scan=scan, perception=perception))
        if ended is None and stop_when_done and run.done_at is not None and world.t >= run.done_at + 1.0:
            ended = "all goals reached"
        if ended is None and end_when_stuck and run.done_at is None and run.goals:
            ended = _stuck(run, quiet_after)
        if ended is not None:
            break
    progress_bar.close()
    return run.result(ended)


#: :func:`run_scenario` ends a run whose robot has stood this long (s) in a world that no longer changes
STUCK_TIME = 6.0


def _quiet_after(scn: Scenario) -> float:
    """When (s) the scenario's world stops changing by itself: every scripted human at the end of its
    path, every event (and the dropout or injected BA it starts) over."""
    return max([0.0, *(h.end_time for h in scn.humans),
                *(e.at + (getattr(e, "duration", None) or 0.0) for e in scn.events)])


def _stuck(run: RobotRun, quiet_after: float) -> str | None:
    """The reason to end the run now — the robot has stood ``STUCK_TIME`` s, nothing will change any
    more (no scripted motion or event to come, no injected BA to expire) and it does not stand for a
    safe stop that may pass (a solver, deadline or sensor trouble; the loop's no-progress stop counts) —
    or None."""
    t = run.world.t
    if run.standstills.standing_for < STUCK_TIME - 1e-9 or t <= quiet_after + run.scn.dt:
        return None
    if any(b.expires_at is not None and b.expires_at > t for b in run.bm.bas):
        return None
    fallback = run.records[-1].fallback if run.records else None
    if fallback and not fallback.startswith("no_progress"):   # a solver or sensor trouble may pass
        return None
    goal = run.goals[run.goal_index] if run.goal_index < len(run.goals) else run.goals[-1]
    return f"cannot reach {goal}: {run.standstills.current['reason']} (standing {STUCK_TIME:g} s, nothing left to change)"


@dataclass
class FleetResult:
    """A fleet run: one :class:`RunResult` per robot (in the scenario's order) and the fleet's summary
    (robot-robot contacts, goals of every robot)."""

    scenario: Scenario
    runs: dict[str, RunResult]
    summary: dict[str, Any]
    failures: list[str] = field(default_factory=list)
    ended: str | None = None

    @property
    def ok(self) -> bool:
        """True when every robot's expectations hold and no two robots touched."""
        return not self.failures


def run_fleet(scn: Scenario, *, priority: str | Sequence[str] | None = None, progress: bool | None = None,
              solver: str = "ipopt", stop_when_done: bool = True, graph: Any = None, wall_clock: bool = True,
              processes: bool = False, frame_every: int = 0, store: StoreSpec | None = None,
              observer: Callable[[dict[str, Step]], str | None] | None = None) -> FleetResult:
    """Simulate the fleet of ``scn`` (``robots:``; a one-robot scenario is a fleet of one) in lockstep:
    every robot has its own control loop and world; each world holds the other robots as moving discs
    (the laser sees them, contacts count), and each loop gets them as detections, so that they become
    ``kg:OtherRobot`` SAs that SBs can target. ``processes=True`` runs every robot's control loop in a
    process of its own (the simulator stays in this one). ``observer(steps)`` gets the tick's
    :class:`Step` per robot id and may end the run. Robot-robot contacts (footprints overlapping by more
    than 1 mm) are counted in the summary (``robot_contacts``). ``store`` (default the scenario's
    ``store:``): the robots share one PostGIS map (:class:`kgcop.store.sync.SharedMap`, one per robot, each
    robot named by its id): they see each other through it — each robot's footprint written by its writer,
    the others' read by its listener — instead of through perception.
    """
    members = scn.members
    store = store if store is not None else scn.store
    if graph is None and store is not None:   # --- PostGIS store hook ---
        from kgcop.store.knowledge import scenario_knowledge
        graph = scenario_knowledge(scn, store)
    knowledge = compile_sources([str(scn.map), *(str(b) for b in scn.behaviors)] if graph is None else graph)
    runs: dict[str, RobotRun] = {}
    for k, m in enumerate(members):
        loop = build_loop(scn, priority, solver=solver, graph=knowledge, wall_clock=wall_clock, member=m)
        node = f"robots[{k}].start" if scn.fleet else "robot.start"
        shared = None
        if store is not None:
            from kgcop.store.sync import SharedMap
            shared = SharedMap(store.url, loop.behavior_map, robot_id=m.id, tsq=store.tsq).start(now=0.0)
        runs[m.id] = RobotRun(scn, loop, robot_id=m.id, robot=m.robot, goals=m.goals, frame_every=frame_every,
                              start_node=node, shared=shared)
    _check_fleet_start(scn, runs)
    if processes and store is not None:
        raise InvalidInput("a fleet on a shared PostGIS map runs its loops in this process", node="--processes",
                           fix="leave --processes out when the map comes from a database")
    proxies = _LoopProcesses(runs) if processes else None
    show = sys.stderr.isatty() if progress is None else progress
    from kgcop.progress import bar
    progress_bar = bar(scn.n_ticks, desc=f"{scn.name} ({len(runs)} robots)", unit="tick", enabled=show)
    contacts: dict[tuple[str, str], int] = {}
    first_contact: float | None = None
    ended: str | None = None
    try:
        for i in range(scn.n_ticks):
            poses = {rid: r.world.state for rid, r in runs.items()}
            t = next(iter(runs.values())).world.t
            sensed = {}
            for rid, r in runs.items():
                r.world.set_other_robots(OtherRobot(oid, s.x, s.y, runs[oid].robot.radius)
                                         for oid, s in poses.items() if oid != rid)
                r.events(t)
                sensed[rid] = r.sense(t)
                if store is not None:   # the others come through the shared map, not through perception
                    st, pc, sc = sensed[rid]
                    sensed[rid] = (st, dataclasses.replace(pc, robots=()), sc)
            if proxies is not None:
                outs = proxies.tick({rid: (st, pc) for rid, (st, pc, _) in sensed.items()}, t)
            else:
                outs = {rid: runs[rid].control(st, pc, t) for rid, (st, pc, _) in sensed.items()}
            steps = {}
            for rid, r in runs.items():
                command, diag, *remote = outs[rid]
                before, measured = r.apply(i, command, diag, *remote)
                steps[rid] = Step(index=i, loop=r.loop, world=r.world, before=before, command=command, diag=diag,
                                  measured=measured, done=r.done, scan=sensed[rid][2], perception=sensed[rid][1])
            ids = list(runs)
            for a_i, a in enumerate(ids):
                sa = runs[a].world.state
                for b in ids[a_i + 1:]:
                    sb = runs[b].world.state
                    gap = math.hypot(sa.x - sb.x, sa.y - sb.y) - runs[a].robot.radius - runs[b].robot.radius
                    if gap < -ROBOT_CONTACT_TOLERANCE:
                        contacts[(a, b)] = contacts.get((a, b), 0) + 1
                        first_contact = runs[a].world.t if first_contact is None else first_contact
            progress_bar.update(1)
            if observer is not None:
                ended = observer(steps)
            if ended is None and stop_when_done and all(r.done for r in runs.values()) and \
                    runs[ids[0]].world.t >= max(r.done_at for r in runs.values()) + 1.0:
                ended = "all goals reached"
            if ended is not None:
                break
    finally:
        progress_bar.close()
        if proxies is not None:
            proxies.close()
    results = {rid: r.result(ended) for rid, r in runs.items()}
    summary = {"scenario": scn.name, "file": str(scn.path), "robots": list(results),
               "robot_contacts": {"ticks": sum(contacts.values()), "first_time": first_contact,
                                  "pairs": {f"{a}|{b}": n for (a, b), n in sorted(contacts.items())}},
               "goals_reached": [{**g, "robot": rid} for rid, res in results.items()
                                 for g in res.summary["goals_reached"]],
               "all_goals_reached": all(res.summary["all_goals_reached"] for res in results.values()),
               "collisions": {rid: res.summary["collisions"]["ticks"] for rid, res in results.items()},
               "no_enter_entries": {rid: res.summary["no_enter"]["entries"] for rid, res in results.items()},
               "processes": processes}
    failures = [f"{rid}: {f}" for rid, res in results.items() for f in res.failures]
    if contacts:
        failures.append(f"robots touched during {sum(contacts.values())} tick(s), first at {first_contact:.1f} s "
                        f"({', '.join(f'{a} and {b}' for a, b in contacts)})")
    summary["expectations_failed"] = failures
    return FleetResult(scenario=scn, runs=results, summary=summary, failures=failures, ended=ended)


#: overlap (m) of two footprints beyond which two robots of a fleet count as touching
ROBOT_CONTACT_TOLERANCE = 1e-3


def _check_fleet_start(scn: Scenario, runs: dict[str, RobotRun]) -> None:
    ids = list(runs)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            sa, sb = runs[a].world.state, runs[b].world.state
            if math.hypot(sa.x - sb.x, sa.y - sb.y) < runs[a].robot.radius + runs[b].robot.radius:
                raise InvalidInput(f"robots {a} and {b} start overlapping each other", file=str(scn.path),
                                   node=f"robots[{i + 1 + ids[i + 1:].index(b)}].start",
                                   fix="give every robot a start pose clear of the others")


class _LoopProcesses:
    """Every robot's control loop in a process of its own (forked with the loop already built): the
    simulator sends (state, perception, now) each tick and gets (command, diagnostics) back; mission
    calls (destination, priority, injected BAs) are forwarded. The loop's behavior map in this process is
    kept in step by replaying the same mission calls, so that metrics and figures read the same BAs."""

    def __init__(self, runs: dict[str, RobotRun]) -> None:
        import multiprocessing as mp
        ctx = mp.get_context("fork")
        self.pipes: dict[str, Any] = {}
        self.procs: list[Any] = []
        for rid, r in runs.items():
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_loop_worker, args=(r.loop, child), daemon=True, name=f"kgcop-loop-{rid}")
            p.start()
            child.close()
            self.pipes[rid] = parent
            self.procs.append(p)
            r.loop = _RemoteLoop(r.loop, parent)

    def tick(self, inputs: dict[str, tuple[RobotState, Perception]], t: float) -> dict[str, Any]:
        for rid, (st, pc) in inputs.items():
            self.pipes[rid].send(("tick", st, pc, t))
        out = {}
        for rid in inputs:
            kind, value = self.pipes[rid].recv()
            if kind == "error":
                raise RuntimeError(f"the control loop of robot {rid} failed: {value}")
            out[rid] = value
        return out

    def close(self) -> None:
        for pipe in self.pipes.values():
            try:
                pipe.send(("stop",))
                pipe.close()
            except (OSError, BrokenPipeError):
                pass
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()


def _loop_worker(loop: Any, pipe: Any) -> None:
    """A robot's control loop in its own process: tick requests and mission calls from the simulator."""
    while True:
        msg = pipe.recv()
        if msg[0] == "stop":
            return
        try:
            if msg[0] == "tick":
                _, st, pc, t = msg
                command, diag = loop.tick(st, pc, t)
                diag.controller = {k: v for k, v in diag.controller.items() if k in ("active_limits", "fallback")}
                pipe.send(("ok", (command, diag, loop.behavior_map.bas, loop.controller.last_cop)))
            else:
                pipe.send(("ok", getattr(loop, msg[0])(*msg[1], **msg[2])))
        except Exception as exc:  # noqa: BLE001 - reported to the simulator, which stops the run
            pipe.send(("error", f"{type(exc).__name__}: {exc}"))


class _RemoteLoop:
    """This process's stand-in for a loop running in another process (see :class:`_LoopProcesses`): the
    mission calls go to both, the tick's BAs and COP come back with the command."""

    def __init__(self, local: Any, pipe: Any) -> None:
        self._local, self._pipe = local, pipe
        self.behavior_map = local.behavior_map
        self.controller = local.controller
        self.priority = local.priority

    def _call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        self._pipe.send((name, args, kwargs))
        kind, value = self._pipe.recv()
        if kind == "error":
            raise RuntimeError(value)
        getattr(self._local, name)(*args, **kwargs)
        self.priority = self._local.priority
        return value

    def set_destination(self, goal: str) -> None:
        self._call("set_destination", goal)

    def set_priority(self, priority: Sequence[str]) -> None:
        self._call("set_priority", priority)

    def inject(self, ba: Any, lifetime: float | None = None, now: float | None = None, *, frame: Any = None) -> str:
        return self._call("inject", ba, lifetime, now, frame=frame)

    def remove_injected(self, ba_id: str) -> None:
        self._call("remove_injected", ba_id)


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
