"""netrobot's poses and speech as ROS 2 messages, and a ROS 2 robot's pose back: pure.

Frames: netrobot's world frame is the site's floor (metres, x along the room's width, y into
it, headings counter-clockwise from +x); on a Nav2 robot it is the ``map`` frame, so goals
go out stamped ``map`` (or the frame the adapter is given) and ``/amcl_pose`` is read as
site coordinates as it is. ``/odom`` is in the robot's ``odom`` frame, the site's only when
the robot's odometry starts at the site's origin (a robot with no localisation, a
simulator); the adapter prefers ``/amcl_pose`` whenever it has one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from netrobot.geometry import Pose, quaternion_yaw, yaw_quaternion
from netrobot.ros2 import wire

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
STRING = "std_msgs/msg/String"
MOVING_SPEED = 0.02
"""m/s (or rad/s) above which odometry says the robot moves."""


def _types() -> Any:
    return wire.typestore().types


def ros_time(stamp_ns: int) -> Any:
    """``builtin_interfaces/msg/Time`` of a stamp (ns since the Unix epoch)."""
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return _types()["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def stamp_ns_of(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _ros_pose(pose: Pose) -> Any:
    t = _types()
    qx, qy, qz, qw = yaw_quaternion(pose.heading)
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(pose.x), y=float(pose.y), z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))


def goal_pose(pose: Pose, stamp_ns: int, frame_id: str = "map") -> Any:
    """The ``PoseStamped`` Nav2 takes on ``/goal_pose``."""
    t = _types()
    header = t["std_msgs/msg/Header"](stamp=ros_time(stamp_ns), frame_id=frame_id)
    return t[POSE_STAMPED](header=header, pose=_ros_pose(pose))


def speech(text: str) -> Any:
    return _types()[STRING](data=text)


def pose_of(msg: Any) -> Pose:
    """The floor pose of a ``geometry_msgs/Pose``."""
    q = msg.orientation
    return Pose(float(msg.position.x), float(msg.position.y),
                quaternion_yaw(q.x, q.y, q.z, q.w))


@dataclass(frozen=True, slots=True)
class RobotPose:
    """Where the ROS 2 robot says it is."""

    pose: Pose
    stamp_ns: int
    frame_id: str
    moving: bool | None
    """From odometry's twist; None when the message has none (``/amcl_pose``)."""


def robot_pose(msg: Any, msgtype: str) -> RobotPose:
    """The pose in an ``Odometry`` or ``PoseWithCovarianceStamped``."""
    moving = None
    if msgtype == ODOMETRY:
        twist = msg.twist.twist
        moving = (abs(twist.linear.x) > MOVING_SPEED or abs(twist.linear.y) > MOVING_SPEED
                  or abs(twist.angular.z) > MOVING_SPEED)
    return RobotPose(pose_of(msg.pose.pose), stamp_ns_of(msg.header), msg.header.frame_id,
                     moving)
