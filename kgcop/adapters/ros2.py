"""A thin ROS 2 node around kgcop's control loop, and its ROS-free core.

The node does what :mod:`kgcop.sim.runner` does for the simulator: it turns the robot's messages into
:class:`~kgcop.runtime.state.RobotState` / :class:`~kgcop.runtime.state.Perception` values, calls
:meth:`kgcop.runtime.loop.ControlLoop.tick` once per control period and publishes the command. The loop
is built by :func:`kgcop.assembly.assemble`, like every other controller of kgcop.

=========================  =================================  ==============================================
ROS 2                      type                               kgcop
=========================  =================================  ==============================================
TF ``map`` -> ``base``     (tf2)                              the robot's pose in the map frame
``odom`` (sub)             ``nav_msgs/Odometry``              its velocity (twist, robot frame) and stamp
``scan`` (sub)             ``sensor_msgs/LaserScan``          laser points in the map frame (TF ``map`` ->
                                                              the scan's frame at its stamp)
``people`` (sub)           ``geometry_msgs/PoseArray``        detected people (poses in the array's frame,
                                                              transformed to ``map``; radius a parameter)
``kgcop/goal`` (sub)       ``std_msgs/String``                the destination (a Goal SA id)
``kgcop/priority`` (sub)   ``std_msgs/String``                the priority ("NoDamage,CompleteTask,...")
``cmd_vel`` (pub)          ``geometry_msgs/Twist``            the command (v, vy, omega)
``kgcop/behavior_map``     ``visualization_msgs/MarkerArray`` the BAs (filled, outlined, labelled), when they
(pub, latched)                                                change
``kgcop/diagnostics``      ``std_msgs/String`` (JSON)         per tick: active functions, fallback, timings
=========================  =================================  ==============================================

Parameters (``ros2 run`` / launch ``parameters``; ``goal`` and ``priority`` may also be set at run time
with ``ros2 param set``): see :class:`NodeParameters`.

Only :func:`main` / :func:`make_node` import ``rclpy`` and the message packages; everything else here is
plain Python and is tested without ROS. rclpy is not on PyPI: install ROS 2 (Humble or newer) and run the
node with that ROS environment sourced and kgcop installed into the same Python::

    source /opt/ros/jazzy/setup.bash
    pip install kgcop          # into the Python ROS uses (a venv created with --system-site-packages)
    python -m kgcop.adapters.ros2 --ros-args -p maps:="['site.geojson']" -p behaviors:="['sbs.ttl']" \\
        -p goal:=G1 -p robot_radius:=0.3 -p v_max:=0.8

What was run: the ROS-free core (this module without rclpy) in kgcop's tests. The node itself was not run
here (no ROS 2 on the machines that built it).
"""
from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from kgcop.errors import InvalidInput, KgcopError
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.state import Command, DetectedHuman, Perception, Pose, RobotState


# ------------------------------------------------------------------------------------------------ parameters
@dataclass(frozen=True)
class NodeParameters:
    """The node's ROS parameters (units: m, s, rad)."""

    #: application files: semantic maps and SB / control files (paths on the robot)
    maps: tuple[str, ...] = ()
    behaviors: tuple[str, ...] = ()
    #: the destination (a Goal SA id; empty: none) and the priority (intentions, highest first; empty: the files')
    goal: str = ""
    priority: str = ""
    #: the robot (kgcop.assembly.RobotDescription)
    robot_radius: float = 0.3
    v_max: float = 1.0
    omega_max: float = 1.5
    a_max: float = 1.5
    alpha_max: float = 3.0
    kinematics: str = "unicycle"
    #: control period (s): the tick timer and the MPC step
    dt: float = 0.1
    #: MPC solver: ipopt or sqpmethod
    solver: str = "ipopt"
    #: frames and topics
    map_frame: str = "map"
    base_frame: str = "base_link"
    odom_topic: str = "odom"
    scan_topic: str = "scan"
    people_topic: str = "people"
    cmd_topic: str = "cmd_vel"
    #: radius of a detected person's body (m)
    person_radius: float = 0.25

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> NodeParameters:
        """Parameters from a ``{name: value}`` mapping (the node's declared parameters). Unknown names,
        wrong types and bad values raise :class:`~kgcop.errors.InvalidInput` naming the parameter."""
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            import difflib
            near = difflib.get_close_matches(unknown[0], list(known), n=1)
            raise InvalidInput(f"unknown parameter {unknown[0]!r}", node=unknown[0],
                               fix=(f"did you mean {near[0]!r}? " if near else "") + f"parameters: {', '.join(known)}")
        out: dict[str, Any] = {}
        for name, value in values.items():
            default = known[name].default
            if isinstance(default, tuple):
                if isinstance(value, str) or not isinstance(value, Sequence) or \
                        not all(isinstance(v, str) and v for v in value):
                    raise InvalidInput(f"parameter {name} must be a list of file paths, got {value!r}", node=name)
                out[name] = tuple(value)
            elif isinstance(default, float):
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                        or value <= 0:
                    raise InvalidInput(f"parameter {name} must be a positive number, got {value!r}", node=name)
                out[name] = float(value)
            elif not isinstance(value, str):
                raise InvalidInput(f"parameter {name} must be a string, got {value!r}", node=name)
            else:
                out[name] = value
        p = cls(**out)
        if not p.maps or not p.behaviors:
            raise InvalidInput("the parameters maps and behaviors must name the application files", node="maps",
                               fix="-p maps:=\"['site.geojson']\" -p behaviors:=\"['sbs.ttl']\"")
        if p.solver not in ("ipopt", "sqpmethod"):
            raise InvalidInput(f"solver {p.solver!r} is not ipopt or sqpmethod", node="solver")
        return p

    def robot(self) -> Any:
        """The :class:`~kgcop.assembly.RobotDescription`."""
        from kgcop.assembly import RobotDescription
        return RobotDescription(radius=self.robot_radius, v_max=self.v_max, omega_max=self.omega_max,
                                a_max=self.a_max, alpha_max=self.alpha_max, kinematics=self.kinematics, dt=self.dt)

    @classmethod
    def declarations(cls) -> dict[str, Any]:
        """Name -> default, for ``Node.declare_parameter``."""
        return {f.name: (list(f.default) if isinstance(f.default, tuple) else f.default) for f in fields(cls)}


# ------------------------------------------------------------------------------------------------ conversions
def stamp_seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` (``sec``, ``nanosec``) in seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def yaw_of(q: Any) -> float:
    """The yaw (rad) of a quaternion (``x, y, z, w``): rotation about z, as tf2 ``getYaw``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_of(transform: Any) -> Pose:
    """A ``geometry_msgs/Transform`` (``translation``, ``rotation``) or ``Pose`` (``position``,
    ``orientation``) as a planar :class:`Pose`."""
    t = getattr(transform, "translation", None) or transform.position
    q = getattr(transform, "rotation", None) or transform.orientation
    return Pose(float(t.x), float(t.y), yaw_of(q))


def compose(a: Pose, b: Pose) -> Pose:
    """The pose ``b`` (given in frame ``a``) in ``a``'s parent frame."""
    x, y = a.to_map(b.x, b.y)
    return Pose(x, y, math.atan2(math.sin(a.theta + b.theta), math.cos(a.theta + b.theta)))


def robot_state(base_in_map: Pose, odometry: Any) -> RobotState:
    """The robot's state from its pose in the map (TF) and a ``nav_msgs/Odometry`` (twist in the robot
    frame, ``child_frame_id``; the odometry's stamp)."""
    tw = odometry.twist.twist
    return RobotState(x=base_in_map.x, y=base_in_map.y, theta=base_in_map.theta, v=float(tw.linear.x),
                      vy=float(tw.linear.y), omega=float(tw.angular.z), stamp=stamp_seconds(odometry.header.stamp))


def scan_points(scan: Any, sensor_in_map: Pose) -> np.ndarray:
    """The hit points (n, 2) in the map frame of a ``sensor_msgs/LaserScan`` taken at ``sensor_in_map``.
    Ranges that are not finite or outside [range_min, range_max] are no hits (REP 117)."""
    r = np.asarray(scan.ranges, dtype=float)
    a = float(scan.angle_min) + float(scan.angle_increment) * np.arange(len(r))
    ok = np.isfinite(r) & (r >= float(scan.range_min)) & (r <= float(scan.range_max))
    glob = sensor_in_map.theta + a[ok]
    return np.column_stack([sensor_in_map.x + r[ok] * np.cos(glob), sensor_in_map.y + r[ok] * np.sin(glob)])


def people(poses: Any, frame_in_map: Pose, radius: float) -> list[DetectedHuman]:
    """Detected people from a ``geometry_msgs/PoseArray`` whose frame is at ``frame_in_map``. Ids are the
    array index (a tracker that keeps ids should publish them in the same order)."""
    out = []
    for i, p in enumerate(poses.poses):
        x, y = frame_in_map.to_map(float(p.position.x), float(p.position.y))
        if math.isfinite(x) and math.isfinite(y):
            out.append(DetectedHuman(id=f"person_{i}", x=x, y=y, radius=radius))
    return out


def twist(command: Command) -> dict[str, tuple[float, float, float]]:
    """A command as the fields of a ``geometry_msgs/Twist`` (robot frame)."""
    return {"linear": (float(command.v), float(command.vy), 0.0), "angular": (0.0, 0.0, float(command.omega))}


#: marker colours (r, g, b) of BA types, the paper's Figure 6 (kgcop.plot.BA_COLORS)
MARKER_RGB = {"stop": (0.17, 0.63, 0.17), "drive": (0.12, 0.47, 0.71), "avoid": (1.0, 0.5, 0.05),
              "no_enter": (0.84, 0.15, 0.16)}


def markers(bas: Sequence[BehaviorArea], frame: str = "map") -> list[dict[str, Any]]:
    """The BAs as ``visualization_msgs/Marker`` fields: per BA a TRIANGLE_LIST (fill, alpha 0.35), a
    LINE_STRIP (outline) and a TEXT_VIEW_FACING (``SB: EB (intention)``), namespaces ``fill`` / ``outline``
    / ``label``, plus a DELETEALL first so that BAs that are gone disappear."""
    import shapely
    out: list[dict[str, Any]] = [{"action": "DELETEALL", "ns": "", "id": 0, "frame_id": frame}]
    for k, ba in enumerate(bas):
        rgb = MARKER_RGB.get(ba.EB_type, (0.5, 0.5, 0.5))
        poly = ba.polygon
        tris = shapely.constrained_delaunay_triangles(poly)
        pts = [(float(x), float(y), 0.0) for t in getattr(tris, "geoms", []) for x, y in t.exterior.coords[:3]]
        ring = [(float(x), float(y), 0.01) for x, y in poly.exterior.coords]
        c = poly.representative_point()
        label = f"{ba.semantic_behavior or 'injected'}: {ba.EB_type} ({ba.intention_type})"
        common = {"frame_id": frame, "id": k, "action": "ADD"}
        out += [{**common, "ns": "fill", "type": "TRIANGLE_LIST", "points": pts, "color": (*rgb, 0.35), "scale": 1.0},
                {**common, "ns": "outline", "type": "LINE_STRIP", "points": ring, "color": (*rgb, 0.9), "scale": 0.04},
                {**common, "ns": "label", "type": "TEXT_VIEW_FACING", "points": [], "position": (c.x, c.y, 0.3),
                 "text": label, "color": (0.1, 0.1, 0.1, 1.0), "scale": 0.25}]
    return out


# ------------------------------------------------------------------------------------------------ the core
@dataclass
class Inputs:
    """The latest messages, converted: state (None until odometry and TF arrived), scan points and stamp,
    detected people."""

    state: RobotState | None = None
    scan: np.ndarray | None = None
    scan_stamp: float = -math.inf
    humans: list[DetectedHuman] = field(default_factory=list)


class ControlCore:
    """What the node does, without ROS: holds the control loop and the latest inputs, ticks, handles goal
    and priority changes. ``build`` makes the loop (default :func:`kgcop.assembly.assemble` on the
    parameters' files)."""

    def __init__(self, params: NodeParameters, build: Callable[[NodeParameters], Any] | None = None) -> None:
        self.params = params
        self.loop = (build or _assemble)(params)
        self.inputs = Inputs()
        self._map_key: Any = None
        self.overruns = 0

    # inputs ----------------------------------------------------------------------------------------------
    def on_state(self, state: RobotState) -> None:
        self.inputs.state = state

    def on_scan(self, points: np.ndarray, stamp: float) -> None:
        self.inputs.scan, self.inputs.scan_stamp = points, stamp

    def on_people(self, humans: list[DetectedHuman]) -> None:
        self.inputs.humans = humans

    def on_goal(self, goal: str) -> str | None:
        """Make ``goal`` the destination; returns None, or the reason it was refused (the loop is unchanged)."""
        try:
            self.loop.set_destination(goal.strip())
        except KgcopError as exc:
            return exc.problem.message + (f" ({exc.problem.fix})" if exc.problem.fix else "")
        return None

    def on_priority(self, text: str) -> str | None:
        """Change the priority (``"A,B,C,D"``); returns None, or the reason it was refused."""
        from kgcop.runtime.priority import parse_priority
        bm = self.loop.behavior_map
        try:
            order = parse_priority(text, bm.vocabulary.intentions, where="priority")
        except KgcopError as exc:
            return exc.problem.message + (f" ({exc.problem.fix})" if exc.problem.fix else "")
        self.loop.set_priority(order)
        return None

    # the tick --------------------------------------------------------------------------------------------
    def tick(self, now: float) -> tuple[Command, Any]:
        """One control period at ROS time ``now`` (s). Without a state yet the command is zero and the
        diagnostics say so; stale or missing inputs are the loop's business (it stops safely)."""
        from kgcop.runtime.loop import TickDiagnostics
        from kgcop.runtime.state import STOP
        if self.inputs.state is None:
            return STOP, TickDiagnostics(t=now, fallback="no_state: no odometry / TF yet")
        inp = self.inputs
        perception = Perception(stamp=inp.scan_stamp, scan=inp.scan, humans=list(inp.humans))
        command, diag = self.loop.tick(inp.state, perception, now)
        if diag.timings.get("tick", 0.0) > self.params.dt * 1e3:
            self.overruns += 1
        return command, diag

    def markers_if_changed(self) -> list[dict[str, Any]] | None:
        """The behavior map's markers when its BAs changed since the last call, else None."""
        bas = self.loop.behavior_map.bas
        key = tuple((b.id, b.coordinates_x, b.coordinates_y) for b in bas)
        if key == self._map_key:
            return None
        self._map_key = key
        return markers(bas, self.params.map_frame)

    @staticmethod
    def diagnostics(diag: Any) -> str:
        """The JSON text of a tick's diagnostics."""
        from kgcop.jsonout import finite
        return json.dumps(finite({"t": diag.t, "function_ids": diag.function_ids, "relevant_bas": diag.relevant_bas,
                                  "solver_status": diag.solver_status, "fallback": diag.fallback,
                                  "timings_ms": diag.timings, "rejected": diag.rejected}))


def _assemble(params: NodeParameters) -> Any:
    from kgcop.assembly import assemble
    return assemble([*params.maps, *params.behaviors], params.robot(), priority=params.priority or None,
                    goal=params.goal or None, solver=params.solver)


# ------------------------------------------------------------------------------------------------ the node
def _ros() -> Any:
    try:
        import rclpy
        return rclpy
    except ImportError:
        raise InvalidInput("the ROS 2 node needs rclpy, which comes with ROS 2, not from PyPI", node="rclpy",
                           fix="install ROS 2 (Humble or newer), source /opt/ros/<distro>/setup.bash and run kgcop "
                               "from a Python that sees both (e.g. a venv made with --system-site-packages)") from None


def make_node(args: Sequence[str] | None = None) -> Any:  # pragma: no cover - needs ROS 2
    """Create the rclpy node (after ``rclpy.init``)."""
    _ros()
    import tf2_ros
    from geometry_msgs.msg import PoseArray, Twist
    from nav_msgs.msg import Odometry
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
    from rclpy.time import Time
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker, MarkerArray

    class KgcopNode(Node):
        def __init__(self) -> None:
            super().__init__("kgcop")
            from rclpy.parameter import Parameter
            values: dict[str, Any] = {}
            for name, default in NodeParameters.declarations().items():
                # an empty list has no type rclpy can infer: declare file lists as string arrays
                self.declare_parameter(name, Parameter.Type.STRING_ARRAY if isinstance(default, list) else default)
                try:
                    value = self.get_parameter(name).value
                except Exception:  # noqa: BLE001 - an uninitialised string array: not given
                    value = None
                if value is not None:
                    values[name] = list(value) if isinstance(default, list) else value
            self.core = ControlCore(NodeParameters.from_mapping(values))
            p = self.core.params
            self.tf_buffer = tf2_ros.Buffer()
            self.tf_listener = tf2_ros.TransformListener(self.tf_buffer, self)
            self.create_subscription(Odometry, p.odom_topic, self._odom, 10)
            self.create_subscription(LaserScan, p.scan_topic, self._scan, qos_profile_sensor_data)
            self.create_subscription(PoseArray, p.people_topic, self._people, 10)
            self.create_subscription(String, "kgcop/goal", lambda m: self._report(self.core.on_goal(m.data)), 10)
            self.create_subscription(String, "kgcop/priority", lambda m: self._report(self.core.on_priority(m.data)), 10)
            self.cmd = self.create_publisher(Twist, p.cmd_topic, 10)
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.bm_pub = self.create_publisher(MarkerArray, "kgcop/behavior_map", latched)
            self.diag_pub = self.create_publisher(String, "kgcop/diagnostics", 10)
            self.add_on_set_parameters_callback(self._on_params)
            self.create_timer(p.dt, self._tick)

        def _lookup(self, frame: str, stamp: Any) -> Pose | None:
            try:
                tf = self.tf_buffer.lookup_transform(self.core.params.map_frame, frame, Time.from_msg(stamp),
                                                     timeout=Duration(seconds=0.02))
            except (tf2_ros.LookupException, tf2_ros.ExtrapolationException, tf2_ros.ConnectivityException):
                return None
            return pose_of(tf.transform)

        def _odom(self, msg: Any) -> None:
            base = self._lookup(self.core.params.base_frame, msg.header.stamp)
            if base is not None:
                self.core.on_state(robot_state(base, msg))

        def _scan(self, msg: Any) -> None:
            sensor = self._lookup(msg.header.frame_id, msg.header.stamp)
            if sensor is not None:
                self.core.on_scan(scan_points(msg, sensor), stamp_seconds(msg.header.stamp))

        def _people(self, msg: Any) -> None:
            frame = self._lookup(msg.header.frame_id, msg.header.stamp)
            if frame is not None:
                self.core.on_people(people(msg, frame, self.core.params.person_radius))

        def _report(self, refused: str | None) -> None:
            if refused:
                self.get_logger().warning(refused)

        def _on_params(self, params: Any) -> Any:
            for prm in params:
                why = self.core.on_goal(prm.value) if prm.name == "goal" else \
                    self.core.on_priority(prm.value) if prm.name == "priority" else None
                if prm.name not in ("goal", "priority"):
                    why = f"parameter {prm.name} cannot change at run time; restart the node"
                if why:
                    return SetParametersResult(successful=False, reason=why)
            return SetParametersResult(successful=True)

        def _tick(self) -> None:
            now = self.get_clock().now().nanoseconds * 1e-9
            command, diag = self.core.tick(now)
            t = twist(command)
            msg = Twist()
            msg.linear.x, msg.linear.y, msg.linear.z = t["linear"]
            msg.angular.x, msg.angular.y, msg.angular.z = t["angular"]
            self.cmd.publish(msg)
            self.diag_pub.publish(String(data=ControlCore.diagnostics(diag)))
            mk = self.core.markers_if_changed()
            if mk is not None:
                self.bm_pub.publish(MarkerArray(markers=[self._marker(m) for m in mk]))

        def _marker(self, m: dict[str, Any]) -> Any:
            from geometry_msgs.msg import Point
            out = Marker()
            out.header.frame_id = m["frame_id"]
            out.ns, out.id = m["ns"], m["id"]
            out.action = getattr(Marker, m["action"])
            if m["action"] == "DELETEALL":
                return out
            out.type = getattr(Marker, m["type"])
            out.points = [Point(x=x, y=y, z=z) for x, y, z in m["points"]]
            out.scale.x = out.scale.y = out.scale.z = float(m["scale"])
            out.color.r, out.color.g, out.color.b, out.color.a = m["color"]
            out.pose.orientation.w = 1.0
            if "position" in m:
                out.pose.position.x, out.pose.position.y, out.pose.position.z = m["position"]
                out.text = m["text"]
            return out

    return KgcopNode()


def main(args: Sequence[str] | None = None) -> int:  # pragma: no cover - needs ROS 2
    """``python -m kgcop.adapters.ros2 --ros-args -p maps:=... -p behaviors:=...``"""
    import sys
    try:
        rclpy = _ros()
    except KgcopError as exc:
        print(f"kgcop ros2: {exc}", file=sys.stderr)
        return exc.exit_code
    rclpy.init(args=args)
    try:
        node = make_node(args)
    except KgcopError as exc:
        print(f"kgcop ros2: {exc}", file=sys.stderr)
        rclpy.shutdown()
        return exc.exit_code
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


__all__ = ["ControlCore", "NodeParameters", "compose", "main", "make_node", "markers", "people", "pose_of",
           "robot_state", "scan_points", "stamp_seconds", "twist", "yaw_of"]

if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
