"""The robot client for a ROS 2 robot running Nav2 on ``rmw_zenoh``: no bridge, one bus.

:class:`Ros2Robot` is the :class:`~netrobot.robot.client.RobotClient` (the same inputs, the
same :class:`~netrobot.robot.client.RobotController` deciding where to stand and what to
say) with a body that drives itself. Each control step it

* places the controller at the pose the robot reports: ``/amcl_pose``
  (``geometry_msgs/msg/PoseWithCovarianceStamped``, the map frame, preferred whenever one
  arrived in the last ``localisation_timeout_s``) or else ``/odom`` (``nav_msgs/msg/Odometry``);
* lets the controller decide, and sends its target to Nav2 as a
  ``geometry_msgs/msg/PoseStamped`` on ``/goal_pose`` (stamped with ``frame_id``, ``map`` by
  default) when an action starts or the target moved by more than ``goal_move_m`` /
  ``goal_turn_rad`` (a customer walking away), and an action's text as a
  ``std_msgs/msg/String`` on the speech topic (``/speech``) when it starts;
* publishes ``robot/state/<robot_id>`` at the robot's pose, so the tracker labels the
  robot's track and the behaviour service sees it.

Nothing is sent before the robot reported a pose (``waiting_for_pose`` counts those steps);
a localisation in another frame than the goals' is used and counted (``ros2.other_frame``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

import zenoh

from netrobot.geometry import Pose, wrap_angle
from netrobot.messages import PersonTrack, RobotAction
from netrobot.robot.client import RobotClient, RobotController, RobotStatus
from netrobot.ros2 import convert, wire
from netrobot.ros2.node import Ros2Node, Ros2Publisher

log = logging.getLogger(__name__)


class Ros2Robot(RobotClient):
    """A Nav2 robot as netrobot's robot client (see the module docstring)."""

    name = "ros2-robot"
    step_on_action = True  # deciding and sending a goal takes a tenth of a millisecond

    def __init__(self, session: zenoh.Session, controller: RobotController, *,
                 domain_id: int = 0, namespace: str = "", goal_topic: str = "/goal_pose",
                 speech_topic: str = "/speech", amcl_topic: str = "/amcl_pose",
                 odom_topic: str = "/odom", frame_id: str = "map",
                 goal_move_m: float = 0.15, goal_turn_rad: float = 0.2,
                 arrived_m: float = 0.15, localisation_timeout_s: float = 2.0,
                 **kwargs: Any) -> None:
        super().__init__(session, controller, **kwargs)
        self.domain_id = domain_id
        self.namespace = wire.check_topic(namespace, "namespace") if namespace else ""
        self.topics = {name: wire.check_topic(topic) for name, topic in (
            ("goal", goal_topic), ("speech", speech_topic), ("amcl", amcl_topic),
            ("odom", odom_topic))}
        self.frame_id = frame_id
        self.goal_move_m = goal_move_m
        self.goal_turn_rad = goal_turn_rad
        self.arrived_m = arrived_m
        self.localisation_timeout_s = localisation_timeout_s
        self.node: Ros2Node | None = None
        self._goal_pub: Ros2Publisher | None = None
        self._speech_pub: Ros2Publisher | None = None
        self._pose_lock = threading.Lock()
        self._amcl: tuple[float, convert.RobotPose] | None = None
        self._odom: tuple[float, convert.RobotPose] | None = None
        self._sent_goal: Pose | None = None
        self._started_action: str | None = None

    # -- bus -------------------------------------------------------------------------------
    def setup(self) -> None:
        node_name = "netrobot_" + "".join(c if c.isalnum() else "_" for c in self.robot_id)
        self.node = Ros2Node(self.session, node_name, domain_id=self.domain_id,
                             namespace=self.namespace, counters=self.counters)
        self._goal_pub = self.node.publisher(self.topics["goal"], convert.POSE_STAMPED)
        self._speech_pub = self.node.publisher(self.topics["speech"], convert.STRING)
        self.node.subscribe(self.topics["amcl"], convert.POSE_COV_STAMPED, self._on_amcl)
        self.node.subscribe(self.topics["odom"], convert.ODOMETRY, self._on_odom)
        super().setup()

    def teardown(self) -> None:
        with self._step_lock:  # a step in an action's callback finishes first
            if self.node is not None:
                self.node.close()

    def _on_amcl(self, msg: Any, _attachment: wire.Attachment | None) -> None:
        pose = convert.robot_pose(msg, convert.POSE_COV_STAMPED)
        if pose.frame_id != self.frame_id:  # taken all the same: only the map frame is known
            if not self.counters["ros2.other_frame"]:
                log.warning("%s: %s is in frame %r, not %r: is the robot's map the site's?",
                            self.instance, self.topics["amcl"], pose.frame_id, self.frame_id)
            self.counters.incr("ros2.other_frame")
        with self._pose_lock:
            self._amcl = (time.monotonic(), pose)
        self.counters.incr("ros2.amcl_pose")

    def _on_odom(self, msg: Any, _attachment: wire.Attachment | None) -> None:
        pose = convert.robot_pose(msg, convert.ODOMETRY)
        with self._pose_lock:
            self._odom = (time.monotonic(), pose)
        self.counters.incr("ros2.odom")

    def robot_pose(self) -> convert.RobotPose | None:
        """The pose to believe now: localisation when fresh, else odometry."""
        with self._pose_lock:
            amcl, odom = self._amcl, self._odom
        if amcl is not None and (odom is None or
                                 time.monotonic() - amcl[0] < self.localisation_timeout_s):
            moving = odom[1].moving if odom is not None else None
            return convert.RobotPose(amcl[1].pose, amcl[1].stamp_ns, amcl[1].frame_id, moving)
        return odom[1] if odom is not None else None

    # -- one control step ------------------------------------------------------------------
    def advance(self, dt: float, action: RobotAction | None, tracks: list[PersonTrack],
                hint: int | None) -> RobotStatus | None:
        reported = self.robot_pose()
        if reported is None:
            self.counters.incr("waiting_for_pose")
            return None
        controller = self.controller
        controller.place(reported.pose)
        controller.decide(dt, action, tracks, hint)
        current = controller.action
        started = current is not None and current.action_id != self._started_action
        target = controller.target
        if target is not None and (started or self._goal_moved(target)):
            self._send_goal(target)  # first: the goal is what the robot waits for
        if started and current is not None:
            self._started_action = current.action_id
            if current.speech_text:
                self._send_speech(current.speech_text)
        arrived = target is not None and math.dist(reported.pose[:2], target[:2]) < self.arrived_m
        moving = bool(reported.moving) if reported.moving is not None else not arrived
        return controller.status(moving=moving and not arrived, arrived=arrived)

    def _goal_moved(self, target: Pose) -> bool:
        sent = self._sent_goal
        return sent is None or (math.dist(sent[:2], target[:2]) > self.goal_move_m
                                or abs(wrap_angle(sent[2] - target[2])) > self.goal_turn_rad)

    def _send_goal(self, target: Pose) -> None:
        assert self._goal_pub is not None
        self._goal_pub.put(convert.goal_pose(target, time.time_ns(), self.frame_id))
        self._sent_goal = target
        self.counters.incr("ros2.goals")

    def _send_speech(self, text: str) -> None:
        assert self._speech_pub is not None
        self._speech_pub.put(convert.speech(text))
        self.counters.incr("ros2.speech")
