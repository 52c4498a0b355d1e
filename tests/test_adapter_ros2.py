"""The ROS 2 adapter's ROS-free core (issue 17): parameters, message conversion, timing, goal and priority
changes. Messages are stand-ins with the attribute paths of the ROS 2 message types (rclpy is not
installable here; the node itself is not run)."""
from __future__ import annotations

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from kgcop.adapters.ros2 import (
    ControlCore,
    NodeParameters,
    compose,
    main,
    make_node,
    markers,
    people,
    pose_of,
    robot_state,
    scan_points,
    stamp_seconds,
    twist,
    yaw_of,
)
from kgcop.errors import InvalidInput
from kgcop.runtime.state import Command, Pose
from kgcop.testing import avoid_area, paper_files, rect


def quat(yaw: float) -> NS:
    return NS(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def stamp(t: float) -> NS:
    return NS(sec=int(t), nanosec=round((t - int(t)) * 1e9))


def files() -> dict[str, list[str]]:
    m, b = paper_files()
    return {"maps": [str(m)], "behaviors": [str(b)]}


def test_parameters_are_checked_with_clear_errors():
    p = NodeParameters.from_mapping({**files(), "goal": "G1", "v_max": 0.8, "dt": 0.1})
    assert p.v_max == 0.8 and p.maps == tuple(files()["maps"]) and p.robot().v_max == 0.8
    decl = NodeParameters.declarations()
    assert decl["maps"] == [] and decl["map_frame"] == "map" and decl["cmd_topic"] == "cmd_vel"
    with pytest.raises(InvalidInput, match="unknown parameter 'vmax'") as e:
        NodeParameters.from_mapping({**files(), "vmax": 1.0})
    assert "did you mean 'v_max'" in e.value.problem.fix
    with pytest.raises(InvalidInput, match="positive number"):
        NodeParameters.from_mapping({**files(), "dt": -0.1})
    with pytest.raises(InvalidInput, match="list of file paths"):
        NodeParameters.from_mapping({**files(), "maps": "site.geojson"})
    with pytest.raises(InvalidInput, match="must name the application files"):
        NodeParameters.from_mapping({"maps": files()["maps"]})
    with pytest.raises(InvalidInput, match="kinematics"):
        NodeParameters.from_mapping({**files(), "kinematics": "tank"}).robot()


def test_message_conversions():
    assert stamp_seconds(stamp(12.25)) == pytest.approx(12.25)
    for yaw in (0.0, 0.7, -2.5, math.pi - 1e-6):
        assert yaw_of(quat(yaw)) == pytest.approx(yaw)
    p = pose_of(NS(translation=NS(x=1.0, y=2.0, z=0.0), rotation=quat(0.5)))
    assert (p.x, p.y, p.theta) == pytest.approx((1.0, 2.0, 0.5))
    assert pose_of(NS(position=NS(x=3.0, y=4.0, z=0.0), orientation=quat(-1.0))).theta == pytest.approx(-1.0)
    c = compose(Pose(1.0, 0.0, math.pi / 2), Pose(2.0, 0.0, math.pi / 2))      # a laser 2 m ahead, turned left
    assert (c.x, c.y, c.theta) == pytest.approx((1.0, 2.0, math.pi))
    odom = NS(header=NS(stamp=stamp(3.5)), twist=NS(twist=NS(linear=NS(x=0.4, y=0.1, z=0.0), angular=NS(x=0, y=0, z=0.2))))
    s = robot_state(Pose(5.0, 6.0, 0.3), odom)
    assert (s.x, s.y, s.theta, s.v, s.vy, s.omega, s.stamp) == pytest.approx((5, 6, 0.3, 0.4, 0.1, 0.2, 3.5))
    # REP 117: non-finite ranges and ranges outside [range_min, range_max] are no hits
    scan = NS(angle_min=-math.pi / 2, angle_increment=math.pi / 2, range_min=0.05, range_max=10.0,
              ranges=[1.0, float("inf"), float("nan"), 0.01, 20.0, 2.0])
    pts = scan_points(scan, Pose(1.0, 2.0, math.pi / 2))
    # beam 0 at -pi/2 in the sensor frame = 0 in the map: 1 m east; beam 5 at 2 pi: 2 m ahead = north
    assert pts == pytest.approx(np.array([[2.0, 2.0], [1.0, 4.0]]))
    arr = NS(poses=[NS(position=NS(x=1.0, y=0.0, z=0.0)), NS(position=NS(x=float("nan"), y=0.0, z=0.0))])
    hs = people(arr, Pose(10.0, 0.0, math.pi / 2), radius=0.3)
    assert [(h.id, h.x, h.y, h.radius) for h in hs] == [("person_0", pytest.approx(10.0), pytest.approx(1.0), 0.3)]
    assert twist(Command(0.5, -0.2, 0.1)) == {"linear": (0.5, 0.1, 0.0), "angular": (0.0, 0.0, -0.2)}


def test_markers_of_bas():
    bas = [avoid_area(rect(0, 0, 2, 1), ba_id="a1")]
    bas[0].semantic_behavior = "SB_5"
    mk = markers(bas)
    assert mk[0]["action"] == "DELETEALL"
    fill, outline, label = mk[1:]
    assert fill["type"] == "TRIANGLE_LIST" and len(fill["points"]) % 3 == 0 and fill["color"][3] == 0.35
    area = sum(abs((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])) / 2
               for a, b, c in zip(fill["points"][::3], fill["points"][1::3], fill["points"][2::3]))
    assert area == pytest.approx(2.0)
    assert outline["type"] == "LINE_STRIP" and outline["points"][0] == outline["points"][-1]
    assert label["text"] == "SB_5: avoid (Safety)" and label["ns"] == "label"


def _untimed(params: NodeParameters):
    """The node's loop without wall-clock limits: the test checks behavior, not the machine's load (the
    deadline has its own tests)."""
    from kgcop.assembly import assemble
    return assemble([*params.maps, *params.behaviors], params.robot(), goal=params.goal or None, wall_clock=False)


@pytest.fixture(scope="module")
def core() -> ControlCore:
    return ControlCore(NodeParameters.from_mapping({**files(), "goal": "G1"}), build=_untimed)


def _ros_scan_from_simulator(core: ControlCore, x: float, y: float, theta: float, t: float):
    """A LaserScan message of what kgcop's simulated laser sees at (x, y, theta), and the simulator's points."""
    from kgcop.sim.laser import LaserConfig, LaserScanner
    from kgcop.sim.runner import map_obstacles
    from kgcop.sim.world import World
    world = World(map_obstacles(core.loop.behavior_map), start=(x, y, theta))
    cfg = LaserConfig(beams=181, fov_deg=180.0, range_max=8.0)
    sim = LaserScanner(cfg).scan(world)
    msg = NS(header=NS(stamp=stamp(t), frame_id="laser"), angle_min=float(sim.angles[0]),
             angle_increment=float(sim.angles[1] - sim.angles[0]), range_min=0.0, range_max=8.0,
             ranges=[float(r) for r in sim.ranges])
    return msg, sim


def test_control_core_ticks_changes_goal_and_priority(core):
    x, y, th, t = 2.5, 11.25, 0.0, 100.0
    msg, sim = _ros_scan_from_simulator(core, x, y, th, t)
    pts = scan_points(msg, Pose(sim.origin.x, sim.origin.y, sim.origin.theta))
    assert pts == pytest.approx(sim.points, abs=1e-9)          # the conversion agrees with the simulator
    # before any odometry: zero command, and the reason
    cmd, diag = core.tick(t)
    assert (cmd.v, cmd.omega) == (0.0, 0.0) and diag.fallback.startswith("no_state")
    odom = NS(header=NS(stamp=stamp(t)), twist=NS(twist=NS(linear=NS(x=0.0, y=0.0, z=0.0), angular=NS(x=0, y=0, z=0))))
    core.on_state(robot_state(Pose(x, y, th), odom))
    core.on_scan(pts, stamp_seconds(msg.header.stamp))
    core.on_people([])
    cmd, diag = core.tick(t + 0.05)
    assert diag.fallback is None and cmd.v > 0.0 and "AlignDirection" in diag.function_ids
    assert '"fallback": null' in ControlCore.diagnostics(diag)
    mk = core.markers_if_changed()
    assert mk is not None and len(mk) == 1 + 3 * len(core.loop.behavior_map.bas)
    assert core.markers_if_changed() is None                     # unchanged: nothing to publish
    # stale odometry: the loop stops safely and says why
    _, diag = core.tick(t + 5.0)
    assert diag.fallback and diag.fallback.startswith("stale_state")
    # goal and priority changes: refused with the reason, the loop unchanged; accepted otherwise
    why = core.on_goal("G9")
    assert why and "G9" in why and core.loop.behavior_map.destination == "G1"
    assert core.on_goal("G2") is None and core.loop.behavior_map.destination == "G2"
    assert core.markers_if_changed() is not None                 # the destination changed the BAs
    why = core.on_priority("Safety,Progress")
    assert why and core.loop.priority == ("NoDamage", "CompleteTask", "Safety", "Progress")
    assert core.on_priority("Progress,Safety,NoDamage,CompleteTask") is None
    assert core.loop.priority == ("Progress", "Safety", "NoDamage", "CompleteTask")


def test_node_without_ros_says_how_to_get_it(capsys):
    with pytest.raises(InvalidInput, match="rclpy") as e:
        make_node()
    assert "ROS 2" in e.value.problem.fix
    assert main([]) == 1
    assert "rclpy" in capsys.readouterr().err
