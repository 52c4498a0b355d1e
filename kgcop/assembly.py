"""The one way to build a robot's controller: files (or a graph, or compiled knowledge) + a robot -> ControlLoop.

:func:`assemble` is what ``kgcop simulate``, ``kgcop cop``, ``kgcop behavior-map``, the benchmarks, the
campaign, the demo and any robot adapter (a ROS 2 node, a fleet worker) call. It

1. loads and compiles the application knowledge when given files or a graph
   (:func:`kgcop.knowledge.load_application` + :func:`kgcop.knowledge.compile_knowledge`): semantic map,
   SBs, and the control specifications and priority found in those files, on top of the bundled ones;
2. builds the :class:`~kgcop.runtime.behavior_map.BehaviorMap` (optionally keeping only some SBs and
   setting the destination);
3. builds the :class:`~kgcop.runtime.safety.Controller` for the :class:`RobotDescription` with the
   knowledge's control specification, and the :class:`~kgcop.runtime.loop.ControlLoop` around both, with
   the MPC problem built before the first tick.

Nothing else in kgcop constructs a controller, so control knowledge written in an application file is
honoured by every command alike.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from kgcop.errors import InvalidInput
from kgcop.runtime.behavior_map import BehaviorMap
from kgcop.runtime.compiled import Knowledge
from kgcop.runtime.loop import ControlLoop, LoopSettings
from kgcop.runtime.mpc import MODELS, MPCSettings, RobotLimits
from kgcop.runtime.navigation import NavigationSettings, Navigator
from kgcop.runtime.priority import parse_priority
from kgcop.runtime.safety import Controller, ControllerSettings, SafetySettings
from kgcop.runtime.spec import ControlSpec

#: per-tick deadline and solver time limit when ``wall_clock=False`` (s): long enough never to bind
_NO_WALL_CLOCK = 10.0


@dataclass(frozen=True)
class RobotDescription:
    """The robot a control loop is assembled for. Units: m, s, rad.

    ``radius`` is the circular footprint's radius; ``v_max`` / ``omega_max`` the platform's speed limits
    (the COP's speed limits only tighten them); ``a_max`` / ``alpha_max`` the decelerations the safe stop
    uses; ``kinematics`` ``"unicycle"`` (inputs v, ω) or ``"holonomic"`` (v_x, v_y, ω in the robot frame);
    ``dt`` the control period (also the MPC step).
    """

    radius: float = 0.3
    v_max: float = 1.0
    omega_max: float = 1.5
    a_max: float = 1.5
    alpha_max: float = 3.0
    kinematics: str = "unicycle"
    dt: float = 0.1

    def __post_init__(self) -> None:
        import math
        for name in ("radius", "v_max", "omega_max", "a_max", "alpha_max", "dt"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InvalidInput(f"robot {name} must be a positive finite number, got {v!r}", node=name)
        if self.kinematics not in MODELS:
            raise InvalidInput(f"robot kinematics {self.kinematics!r} is unknown", node="kinematics",
                               fix=f"use one of {', '.join(MODELS)}")

    @property
    def limits(self) -> RobotLimits:
        """The platform limits as the controller takes them."""
        return RobotLimits(v_max=self.v_max, omega_max=self.omega_max, a_max=self.a_max, alpha_max=self.alpha_max)


def compile_sources(sources: Any, *, origin: tuple[float, float] | None = None) -> Knowledge:
    """Compiled knowledge from files (a path or a sequence of paths), an rdflib graph, the
    :class:`~kgcop.knowledge.graph.Sources` of :func:`kgcop.knowledge.graph.load_sources`, or Knowledge as is.

    Files are read with :func:`kgcop.knowledge.graph.load_sources` (GeoJSON maps as map layers, straight into
    geometry); ``origin`` = (lat, lon) is the local origin for GeoJSON maps in geographic coordinates."""
    if isinstance(sources, Knowledge):
        return sources
    from kgcop.knowledge.compiler import compile_knowledge
    from kgcop.knowledge.graph import Sources, load_sources
    if isinstance(sources, Sources):
        return compile_knowledge(sources.graph, maps=sources.layers)
    if isinstance(sources, (str, os.PathLike)):
        sources = [sources]
    if isinstance(sources, Sequence):
        files = [str(s) for s in sources]

        def load() -> Knowledge:
            graph, layers = load_sources(files, origin=origin)
            return compile_knowledge(graph, maps=layers, files=files)
        return _located(load, files)
    return compile_knowledge(sources)


def _located(fn: Any, files: Sequence[str]) -> Any:
    """Run ``fn``; an error raised on the merged graph names the file that holds the node."""
    from kgcop.errors import KgcopError
    try:
        return fn()
    except KgcopError as exc:
        raise exc.locate(list(files)) from None


def build_behavior_map(sources: Any, *, robot_radius: float = 0.3, goal: str | None = None,
                       behaviors: Sequence[str] | None = None, origin: tuple[float, float] | None = None
                       ) -> BehaviorMap:
    """The behavior map of the application ``sources`` (as for :func:`assemble`): footprint radius
    ``robot_radius`` (m), ``goal`` made the destination, only the SBs ``behaviors`` if given, ``origin`` for
    geographic maps (:func:`compile_sources`). What :func:`assemble` builds its control loop around;
    ``kgcop behavior-map`` uses it alone."""
    knowledge = compile_sources(sources, origin=origin)
    bm = BehaviorMap(knowledge, robot_radius=robot_radius)
    if behaviors is not None:
        keep = set(behaviors)
        unknown = keep - set(bm.semantic_behaviors)
        if unknown:
            raise InvalidInput(f"behavior subset names SBs that the behaviors files do not define: "
                               f"{', '.join(sorted(unknown))}", node="behaviors",
                               fix=f"use ids among {', '.join(bm.semantic_behaviors)}")
        for sb in list(bm.semantic_behaviors):
            if sb not in keep:
                bm.remove_behavior(sb)
    if goal is not None:
        _located(lambda: bm.set_destination(goal), knowledge.files)
    return bm


def assemble(sources: Any, robot: RobotDescription | None = None, *, priority: str | Sequence[str] | None = None,
             goal: str | None = None, behaviors: Sequence[str] | None = None, solver: str = "ipopt",
             mpc: MPCSettings | None = None, safety: SafetySettings | None = None,
             loop: LoopSettings | None = None, wall_clock: bool = True,
             navigation: NavigationSettings | bool | None = None,
             origin: tuple[float, float] | None = None) -> ControlLoop:
    """A ready :class:`~kgcop.runtime.loop.ControlLoop` for ``robot`` on the application ``sources``.

    ``sources``: application file paths (map, SB and control files), an rdflib graph of
    :func:`kgcop.knowledge.load_application`, or :class:`~kgcop.runtime.compiled.Knowledge`.
    ``priority``: intentions highest first (``"A,B,C,D"`` or a list; default the knowledge's priority),
    checked against the knowledge's intentions. ``goal``: a Goal SA to make the destination.
    ``behaviors``: keep only these SB ids. ``solver``: ``"ipopt"`` or ``"sqpmethod"``. ``mpc`` /
    ``safety`` / ``loop``: settings to start from (the robot's radius, dt, kinematics and the solver are
    set on ``mpc``). ``wall_clock=False`` lifts the per-tick deadline and the solver's time limit, for
    reproducible offline runs (benchmarks compare, tests assert outcomes); never on a robot.
    ``navigation``: settings of the loop's :class:`~kgcop.runtime.navigation.Navigator` (lane routing and
    the guidance field, kgcop's liveness layer beyond the paper; ``docs/liveness.md``); default
    :class:`~kgcop.runtime.navigation.NavigationSettings`; ``False``: the paper's method alone. ``origin`` =
    (lat, lon): the local origin for GeoJSON maps in geographic coordinates (:func:`compile_sources`).

    Raises :class:`~kgcop.errors.InvalidInput` / :class:`~kgcop.errors.UnreadableInput` naming the file,
    node and fix.
    """
    robot = robot or RobotDescription()
    knowledge = compile_sources(sources, origin=origin)
    bm = build_behavior_map(knowledge, robot_radius=robot.radius, goal=goal, behaviors=behaviors)
    order = default_priority(knowledge) if priority is None else \
        parse_priority(priority, knowledge.intentions, example=knowledge.priority)
    controller = build_controller(knowledge.control, robot, solver=solver, mpc=mpc, safety=safety,
                                  wall_clock=wall_clock)
    navigator = None
    if navigation is not False:
        nav = NavigationSettings() if navigation is None or navigation is True else navigation
        if not wall_clock and not nav.wait_for_field:   # fields installed when due, however slow the machine
            nav = replace(nav, wait_for_field=True)
        navigator = Navigator(robot.radius, robot.v_max, nav)
        navigator.match_mpc(controller.settings.mpc)
    control_loop = ControlLoop(bm, controller, order, loop, navigator=navigator)
    if goal is not None and navigator is not None:
        control_loop.set_destination(goal)      # the goal through a route
    return control_loop


def default_priority(knowledge: Knowledge) -> tuple[str, ...]:
    """The priority the knowledge's files give (else control.ttl's default), checked like any priority:
    each intention of the knowledge exactly once. An application that declares its own intention must rank
    it, in a file or with an explicit priority."""
    extra = [i for i in knowledge.intentions if i not in knowledge.priority]
    if extra:
        raise InvalidInput(f"the intention(s) {', '.join(extra)} declared by the application are not ranked by "
                           f"the priority between intentions ({', '.join(knowledge.priority)})", node=extra[0],
                           fix="add a kg:PriorityBetweenIntentions whose kg:priority_order lists every intention, "
                               "highest first, or pass the priority explicitly (--priority, priority:)")
    return parse_priority(list(knowledge.priority), knowledge.intentions, where="kg:priority_order")


def build_controller(spec: ControlSpec, robot: RobotDescription | None = None, *, solver: str = "ipopt",
                     mpc: MPCSettings | None = None, safety: SafetySettings | None = None,
                     wall_clock: bool = True) -> Controller:
    """The controller stage alone (monitors, Algorithm 3, MPC, safety) for ``robot`` with the control
    specification ``spec`` (the knowledge's ``control``); settings as for :func:`assemble`. What
    :func:`assemble` builds its loop around; benchmarks of the controller on recorded behavior areas use
    it directly."""
    robot = robot or RobotDescription()
    base = mpc or MPCSettings()
    ms = replace(base, dt=robot.dt, model=robot.kinematics, radius=robot.radius, solver=solver,
                 **({"max_wall_time": _NO_WALL_CLOCK} if not wall_clock else {}))
    # the per-tick deadline is half the control period (50 ms at the paper's 0.1 s), unless given
    ss = safety or SafetySettings(time_budget=min(SafetySettings().time_budget, 0.5 * robot.dt))
    if not wall_clock:
        ss = replace(ss, time_budget=_NO_WALL_CLOCK)
    return Controller(spec, ControllerSettings(mpc=ms, safety=ss, robot=robot.limits))


__all__ = ["NavigationSettings", "RobotDescription", "assemble", "build_behavior_map", "build_controller", "compile_sources", "default_priority"]
