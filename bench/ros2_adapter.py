"""ROS 2 adapter latency: a RobotAction on the bus -> the Nav2 goal on ``/goal_pose``.

``netrobot ros2`` (the adapter being measured) runs as its own process on loopback with
explicit endpoints, beside the echo process of ``bench/latency.py`` (raw Zenoh: every
``ping`` re-published on ``pong``). This process plays both sides of the shop:

* the ROS 2 robot: ``/odom`` (``nav_msgs/msg/Odometry``, rmw_zenoh key and attachment,
  serialised by ``rosbags``) at 10 Hz at the site's robot home, and a subscriber on the
  ``/goal_pose`` key with the hash ROS 2 publishes for ``geometry_msgs/msg/PoseStamped``;
* the behaviour service: paced at ``--rate``, one ``RobotAction`` at a time (each a new
  action, alternating between presenting two products), on ``behaviour/action/<robot>``.

- ``goal_p50_ms`` / ``goal_p99_ms``: receive time of the goal - the time just before the
  action's ``put``, both ``time.perf_counter_ns()`` of this process; the k-th goal answers
  the k-th action (one in flight at a time; the goal's position is checked against it).
- ``raw_p50_ms`` / ``raw_p99_ms``: the same goal's CDR bytes put on ``ping`` -> received on
  ``pong`` through the echo process: the same two hops with no adapter, interleaved half a
  period after each action (same run, same links, same load).
- ``ratio_p99`` = ``goal_p99_ms / raw_p99_ms``. Bar (issue 19): ``ratio_p99`` <= 2.
- Counts: ``samples`` (actions), ``goals``, ``lost``, ``wrong_goal``, ``pings``/``pongs``,
  ``speech`` messages on ``/speech``, the adapter's health counters (``errors``,
  ``invalid``), ``adapter_cpu_cores`` over the measured phase.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
from latency import PING_KEY, PONG_KEY, Children, _netrobot, _sleep_until, cpu_s, log, ms_stats

SITE = "bench-ros2"
ROBOT = "robot-1"
PRODUCTS = (("SONY", 1.9, 3.4), ("PANASONIC", 3.9, 3.4))


class FakeRobot:
    """The ROS 2 robot's side, from raw Zenoh and rosbags: odometry out, goals and speech in."""

    def __init__(self, session: Any, home: tuple[float, float, float]) -> None:
        import zenoh
        import zenoh.ext
        from rosbags.typesys import Stores, get_typestore

        from netrobot.ros2 import wire

        self.zenoh, self.ext = zenoh, zenoh.ext
        self.ts = get_typestore(Stores.ROS2_JAZZY)
        self.home = home
        self.goals: list[tuple[int, bytes]] = []
        self.speech = 0
        self.goal_key = wire.data_key(0, "/goal_pose", "geometry_msgs/msg/PoseStamped")
        self.subs = [
            session.declare_subscriber(self.goal_key, self._on_goal),
            session.declare_subscriber(wire.data_key(0, "/speech", "std_msgs/msg/String"),
                                       lambda s: setattr(self, "speech", self.speech + 1)),
        ]
        self.odom = session.declare_publisher(
            wire.data_key(0, "/odom", "nav_msgs/msg/Odometry"))
        self._odom_bytes = self._odometry()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._publish_odom, daemon=True)

    def _on_goal(self, sample: Any) -> None:
        self.goals.append((time.perf_counter_ns(), sample.payload.to_bytes()))

    def _odometry(self) -> bytes:
        import numpy as np

        t = self.ts.types
        x, y, theta = self.home
        vec = t["geometry_msgs/msg/Vector3"]
        msg = t["nav_msgs/msg/Odometry"](
            header=t["std_msgs/msg/Header"](
                stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="odom"),
            child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=t["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))),
                covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](linear=vec(x=0.0, y=0.0, z=0.0),
                                                   angular=vec(x=0.0, y=0.0, z=0.0)),
                covariance=np.zeros(36)))
        return bytes(self.ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))

    def _publish_odom(self) -> None:
        seq = 0
        while not self._stop.wait(0.1):
            seq += 1
            attachment = self.ext.z_serialize(
                (self.ext.Int64(seq), self.ext.Int64(time.time_ns()), bytes(16)))
            self.odom.put(self._odom_bytes, attachment=attachment)

    def goal_xy(self, payload: bytes) -> tuple[float, float]:
        goal = self.ts.deserialize_cdr(payload, "geometry_msgs/msg/PoseStamped")
        return goal.pose.position.x, goal.pose.position.y

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        for sub in self.subs:
            sub.undeclare()
        self.odom.undeclare()


def run(args: argparse.Namespace) -> dict[str, Any]:
    from netrobot import keys
    from netrobot.bus.local import free_port, loopback_endpoint, wait_connected
    from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
    from netrobot.bus.session import SessionSettings, open_session
    from netrobot.messages import Location, RobotAction, ServiceHealth
    from netrobot.shop.site import load_site, write_site

    wall0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="netrobot-ros2-"))
    children = Children()
    try:
        site = msgspec.structs.replace(load_site("camera-shop"), name=SITE)
        site_file = write_site(site, tmp / "site.yaml")
        hub = loopback_endpoint()
        nr = _netrobot()
        with open_session(SessionSettings(listen=(hub,), site=SITE)) as session:
            adapter = children.start("ros2", [
                nr, "ros2", "--robot-id", ROBOT, "-e", hub, "-l",
                f"tcp/127.0.0.1:{free_port()}", "--site", str(site_file)])
            children.start("echo", [sys.executable, str(Path(__file__).with_name("latency.py")),
                                    "--echo", "-e", hub, "-l", f"tcp/127.0.0.1:{free_port()}"])
            wait_connected(session, 2, timeout=30)
            home = site.robot_home
            robot = FakeRobot(session, (home.x, home.y, math.radians(home.facing_deg)))
            robot.start()
            health: dict[str, ServiceHealth] = {}
            pongs: dict[int, int] = {}
            subs = [
                subscribe_samples(session, keys.kind_expr("system", "health", site=SITE),
                                  lambda k, s: health.__setitem__(s.service, s)),
                session.declare_subscriber(PONG_KEY, lambda s: pongs.__setitem__(
                    int.from_bytes(s.payload.to_bytes()[:8], "little"), time.perf_counter_ns())),
            ]
            ping = session.declare_publisher(PING_KEY)
            actions = SamplePublisher(session, keys.key("behaviour", "action", ROBOT, site=SITE),
                                      RobotAction.schema_name, source="bench")
            if not actions.wait_for_subscribers(30):
                raise SystemExit("the adapter never subscribed to its actions")
            deadline = time.monotonic() + 30
            while not (ping.matching_status.matching and "ros2-robot" in health):
                if time.monotonic() > deadline:
                    raise SystemExit("the echo process or the adapter's health never came")
                time.sleep(0.05)
            children.check()

            def action(i: int) -> RobotAction:
                name, x, y = PRODUCTS[i % 2]
                return RobotAction(
                    stamp_ns=0, frame_id="world", source="bench", seq=0, action_id=f"a{i}",
                    robot_id=ROBOT, target_formation="present_object",
                    target_location=Location(name=name, x=x, y=y), model_version="bench",
                    speech_text=f"This is the {name.title()} camera.")

            period = 1.0 / args.rate
            for i in range(args.warmup):  # the first steps pay for imports and caches
                actions.put(action(i))
                time.sleep(period)
            deadline = time.monotonic() + 30
            while len(robot.goals) < args.warmup and time.monotonic() < deadline:
                time.sleep(0.05)
            if len(robot.goals) < args.warmup:
                raise SystemExit(f"warm-up: {len(robot.goals)} of {args.warmup} goals")
            payload = robot.goals[-1][1]
            log(f"warm-up: {args.warmup} goals; measuring {args.samples} at {args.rate:g}/s")
            time.sleep(period)
            robot.goals.clear()
            speech0 = robot.speech

            sent: list[int] = []
            pinged: dict[int, int] = {}
            cpu0, t0 = cpu_s(adapter.pid), time.perf_counter()
            start = time.perf_counter() + period
            for i in range(args.samples):
                slot_t = start + i * period
                _sleep_until(slot_t)
                msg = action(args.warmup + i)
                sent.append(time.perf_counter_ns())
                actions.put(msg)
                _sleep_until(slot_t + period / 2)
                pinged[i] = time.perf_counter_ns()
                ping.put(i.to_bytes(8, "little") + payload[8:])
                if (i + 1) % 100 == 0:
                    log(f"  {i + 1}/{args.samples} actions, {len(robot.goals)} goals")
            t_sent = time.perf_counter()
            deadline = time.monotonic() + 5
            while len(robot.goals) < args.samples and time.monotonic() < deadline:
                time.sleep(0.05)
            adapter_cpu = (cpu_s(adapter.pid) - cpu0) / (t_sent - t0)
            time.sleep(1.2)  # one more health period
            children.check()
            goals = list(robot.goals)
            speech = robot.speech - speech0
            robot.stop()
            for sub in subs:
                sub.undeclare()
            ping.undeclare()
        children.stop()

        latency, wrong = [], 0
        for i, (t, goal) in enumerate(goals[: len(sent)]):
            _, px, py = PRODUCTS[(args.warmup + i) % 2]
            gx, gy = robot.goal_xy(goal)
            if math.dist((gx, gy), (px, py)) > 1.6:  # beside that product, not the other
                wrong += 1
            latency.append(t - sent[i])
        raw = [pongs[i] - t for i, t in pinged.items() if i in pongs]
        out: dict[str, Any] = {}
        out.update(ms_stats(latency, "goal"))
        out.update(ms_stats(raw, "raw"))
        out["ratio_p99"] = (round(out["goal_p99_ms"] / out["raw_p99_ms"], 2)
                            if latency and raw and out["raw_p99_ms"] else None)
        counters = health["ros2-robot"].counters if "ros2-robot" in health else {}
        out.update({
            "bar_ratio_p99": 2.0,
            "samples": len(sent),
            "goals": len(goals),
            "lost": len(sent) - min(len(goals), len(sent)),
            "wrong_goal": wrong,
            "pings": len(pinged),
            "pongs": len(raw),
            "speech": speech,
            "rate_per_s": args.rate,
            "payload_bytes": len(payload),
            "adapter_cpu_cores": round(adapter_cpu, 3),
            "adapter_errors": counters.get("errors", 0),
            "adapter_invalid": sum(v for k, v in counters.items() if k.startswith("invalid.")),
            "wall_s": round(time.perf_counter() - wall0, 1),
        })
        return out
    finally:
        children.stop()
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--samples", type=int, default=500, help="Measured actions.")
    p.add_argument("--rate", type=float, default=20.0, help="Actions (and pings) per s.")
    p.add_argument("--warmup", type=int, default=10)
    args = p.parse_args()
    with contextlib.suppress(KeyboardInterrupt):
        print(json.dumps(run(args)), flush=True)


if __name__ == "__main__":
    main()
