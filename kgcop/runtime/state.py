"""The values that cross the adapter boundary: robot state and perception in, a command out.

A simulator (:mod:`kgcop.sim`) and a robot adapter (a ROS 2 node) build :class:`RobotState` and
:class:`Perception` values, hand them to :meth:`kgcop.runtime.loop.ControlLoop.tick` and apply the returned
:class:`Command`. Map frame, metres, radians, seconds; velocities in the robot frame (x forward, y left).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A planar pose: ``x, y`` (m, map frame), ``theta`` (rad, heading from +x, counter-clockwise)."""

    x: float
    y: float
    theta: float

    def to_map(self, px: float, py: float) -> tuple[float, float]:
        """A point given in this pose's frame (x forward, y left; m), expressed in the map frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return (self.x + c * px - s * py, self.y + s * px + c * py)


@dataclass(frozen=True)
class RobotState:
    """Localisation and odometry at time ``stamp`` (s): pose in the map frame (m, rad) and the measured
    robot-frame velocity (``v`` forward m/s, ``vy`` left m/s — always 0 for a unicycle —, ``omega`` rad/s)."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    omega: float = 0.0
    stamp: float = 0.0
    vy: float = 0.0

    @property
    def pose(self) -> Pose:
        """The pose part of the state."""
        return Pose(self.x, self.y, self.theta)

    @property
    def speed(self) -> float:
        """Magnitude of the translational velocity (m/s); ``|v|`` for a unicycle."""
        return math.hypot(self.v, self.vy)


@dataclass(frozen=True)
class DetectedHuman:
    """A person reported by perception, position in the map frame (m), body radius (m)."""

    id: str
    x: float
    y: float
    radius: float = 0.25


@dataclass(frozen=True)
class DetectedRobot:
    """Another robot of the fleet, as perception (or the fleet's shared map) reports it: centre in the map
    frame (m), footprint radius (m)."""

    id: str
    x: float
    y: float
    radius: float = 0.3


@dataclass(frozen=True)
class Perception:
    """What the sensors report at ``stamp`` (s).

    ``scan`` is an (n, 2) array of laser hit points in the map frame, or None when the laser delivered
    nothing (dropout). ``humans`` is the list of people detected now; a person not listed has left.
    ``robots`` lists the other robots of a fleet seen now (they become ``kg:OtherRobot`` SAs).
    """

    stamp: float
    scan: np.ndarray | None
    humans: Sequence[DetectedHuman] = ()
    robots: Sequence[DetectedRobot] = ()


@dataclass(frozen=True)
class Command:
    """Velocity command: v (m/s, robot x axis), ω (rad/s); vy (m/s, robot y axis) for holonomic robots."""

    v: float
    omega: float
    vy: float = 0.0

    def is_finite(self) -> bool:
        """All components finite."""
        return all(math.isfinite(c) for c in (self.v, self.omega, self.vy))

    def to_list(self) -> list[float]:
        """[v, ω, vy]."""
        return [self.v, self.omega, self.vy]


#: the zero command
STOP = Command(0.0, 0.0, 0.0)

__all__ = ["STOP", "Command", "DetectedHuman", "DetectedRobot", "Perception", "Pose", "RobotState"]
