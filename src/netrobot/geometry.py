"""Plane geometry every side of netrobot shares: one pose type, one angle convention.

World frame: metres on the shop floor, x along the room's width, y into it, angles in
radians counter-clockwise from +x (the site file gives degrees).
"""

from __future__ import annotations

import math
from typing import NamedTuple

XY = tuple[float, float]


class Pose(NamedTuple):
    """Where someone (a person, the robot) is and which way they face.

    A named tuple so the robot's motion code can unpack it (``x, y, heading = pose``) and
    the learning code can read fields by name; both mean the same three numbers."""

    x: float
    """Metres along the room's width."""
    y: float
    """Metres into the room."""
    heading: float
    """Radians, counter-clockwise from +x."""


def wrap_angle(angle: float) -> float:
    """``angle`` in [-pi, pi): the one wrap-around rule, so differences of headings compare."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def bearing(frm: XY, to: XY) -> float:
    """Direction (radians) from ``frm`` to ``to``."""
    return math.atan2(to[1] - frm[1], to[0] - frm[0])


def yaw_quaternion(theta_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation by ``theta_rad`` about +z: headings as ROS and Foxglove
    write them."""
    return 0.0, 0.0, math.sin(theta_rad / 2), math.cos(theta_rad / 2)


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """The heading (rotation about +z, in [-pi, pi)) of a quaternion, tilts ignored."""
    return wrap_angle(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
