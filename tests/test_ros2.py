"""ROS 2 robots on the bus with no bridge: rmw_zenoh's wire format, checked against what ROS 2
itself publishes, and a fake Nav2 (raw Zenoh + rosbags, none of netrobot.ros2) in the loop."""

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
import zenoh.ext
from click.testing import CliRunner
from helpers import wait_until
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from rosbags.typesys import Stores, get_typestore
from test_deploy_render import exec_start

from netrobot import keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.cli import cli
from netrobot.deploy import render
from netrobot.deploy.topology import load_topology
from netrobot.errors import ConfigError, SampleError
from netrobot.messages import Location, PersonTrack, RobotAction, RobotState
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.recorder import Recorder, RecorderConfig
from netrobot.robot.client import RobotController
from netrobot.ros2 import wire
from netrobot.ros2.adapter import Ros2Robot
from netrobot.shop.site import load_site

SHOP = load_site("camera-shop")
ROS2_SHOP = Path(__file__).resolve().parents[1] / "deploy" / "ros2-shop.yaml"
SITE = "test"
SONY_SPOT = (1.95, 3.45)

# Type hashes as ROS 2 publishes them. std_msgs/String: ros2/rmw_zenoh docs/design.md (the
# chatter example keys and tokens). The others as `ros2 topic info -v` reports them on a
# Jazzy robot (rmw_zenoh keys and rosbag2 metadata carry the same values).
PUBLISHED_HASHES = {
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "geometry_msgs/msg/PoseWithCovarianceStamped":
        "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
    "nav_msgs/msg/Odometry":
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
}
GOAL_KEY = ("0/goal_pose/geometry_msgs::msg::dds_::PoseStamped_/"
            + PUBLISHED_HASHES["geometry_msgs/msg/PoseStamped"])
SPEECH_KEY = "0/speech/std_msgs::msg::dds_::String_/" + PUBLISHED_HASHES["std_msgs/msg/String"]
ODOM_KEY = "0/odom/nav_msgs::msg::dds_::Odometry_/" + PUBLISHED_HASHES["nav_msgs/msg/Odometry"]


@pytest.mark.parametrize("msgtype", sorted(PUBLISHED_HASHES))
def test_type_hashes_are_the_ones_ros2_publishes(msgtype):
    assert wire.type_hash(msgtype) == PUBLISHED_HASHES[msgtype]


def test_keys_and_tokens_are_rmw_zenohs():
    # design.md's examples, reproduced character for character
    assert wire.data_key(0, "/chatter", "std_msgs/msg/String") == \
        "0/chatter/std_msgs::msg::dds_::String_/" + PUBLISHED_HASHES["std_msgs/msg/String"]
    assert wire.data_key(0, "/robot1/chatter", "std_msgs/msg/String").startswith(
        "0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_")
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    assert wire.node_token(2, zid, 0, "listener") == f"@ros2_lv/2/{zid}/0/0/NN/%/%/listener"
    assert wire.entity_token(2, zid, 0, 10, wire.SUBSCRIPTION, "listener", "/chatter",
                             "std_msgs/msg/String") == (
        f"@ros2_lv/2/{zid}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
        + PUBLISHED_HASHES["std_msgs/msg/String"] + "/::,10:,:,:,,")
    parsed = wire.parse_data_key(GOAL_KEY)
    assert parsed == wire.DataKey(0, "/goal_pose", "geometry_msgs/msg/PoseStamped",
                                  PUBLISHED_HASHES["geometry_msgs/msg/PoseStamped"])
    assert wire.parse_data_key("netrobot/test/robot/state/robot-1") is None
    with pytest.raises(ConfigError, match="fully qualified"):
        wire.data_key(0, "goal pose", "geometry_msgs/msg/PoseStamped")


def test_attachment_is_what_zenohs_own_serializer_makes():
    """rmw_zenoh writes the attachment with zenoh-cpp's ext serializer (int64, int64, the gid
    array): zenoh-python's decodes ours the same way."""
    gid = wire.gid_of("@ros2_lv/0/x/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/h/::,10:,:,:,,")
    raw = wire.Attachment(42, 1_700_000_000_123_456_789, gid).encode()
    seq, stamp, got = zenoh.ext.z_deserialize(tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes],
                                              zenoh.ZBytes(raw))
    assert (seq, stamp, got) == (42, 1_700_000_000_123_456_789, gid)
    assert wire.decode_attachment(raw).sequence_number == 42
    with pytest.raises(SampleError, match="33 bytes"):
        wire.decode_attachment(raw[:-1])


class FakeNav2:
    """A Nav2 robot as rmw_zenoh shows it, from raw Zenoh and rosbags alone: announces its
    node, a /goal_pose subscription and an /odom publisher; drives at 0.5 m/s towards each
    goal and publishes odometry at 20 Hz."""

    def __init__(self, session: zenoh.Session, start=(5.2, 1.65, math.pi)):
        self.ts = get_typestore(Stores.ROS2_HUMBLE)  # another store than the adapter's
        self.session = session
        self.x, self.y, self.theta = start
        self.goals: list = []
        self.speech: list[str] = []
        self.attachments: list[bytes] = []
        self.bad = 0
        zid = str(session.info.zid())
        lv = session.liveliness()
        self.tokens = [
            lv.declare_token(f"@ros2_lv/0/{zid}/0/0/NN/%/%/bt_navigator"),
            lv.declare_token(f"@ros2_lv/0/{zid}/0/1/MS/%/%/bt_navigator/%goal_pose/"
                             f"geometry_msgs::msg::dds_::PoseStamped_/"
                             f"{PUBLISHED_HASHES['geometry_msgs/msg/PoseStamped']}/::,10:,:,:,,"),
        ]
        self.subs = [session.declare_subscriber(GOAL_KEY, self._on_goal),
                     session.declare_subscriber(SPEECH_KEY, self._on_speech)]
        self.odom = session.declare_publisher(ODOM_KEY)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drive, daemon=True)
        self._thread.start()

    def _on_goal(self, sample):
        try:
            msg = self.ts.deserialize_cdr(sample.payload.to_bytes(),
                                          "geometry_msgs/msg/PoseStamped")
        except Exception:
            self.bad += 1
            return
        self.attachments.append(sample.attachment.to_bytes())
        self.goals.append(msg)

    def _on_speech(self, sample):
        self.speech.append(self.ts.deserialize_cdr(sample.payload.to_bytes(),
                                                   "std_msgs/msg/String").data)

    def _drive(self):
        T = self.ts.types
        seq = 0
        while not self._stop.wait(0.05):
            v = 0.0
            if self.goals:
                g = self.goals[-1].pose
                dx, dy = g.position.x - self.x, g.position.y - self.y
                d = math.hypot(dx, dy)
                step = min(d, 0.5 * 0.05)
                if d > 1e-6:
                    self.x += dx / d * step
                    self.y += dy / d * step
                    v = step / 0.05
                if d < 0.01:
                    q = g.orientation
                    self.theta = math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)
            now = time.time_ns()
            header = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=now // 10**9, nanosec=now % 10**9),
                frame_id="odom")
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=self.x, y=self.y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(self.theta / 2), w=math.cos(self.theta / 2)))
            vec = T["geometry_msgs/msg/Vector3"]
            msg = T["nav_msgs/msg/Odometry"](
                header=header, child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                               covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=vec(x=v, y=0.0, z=0.0),
                                                       angular=vec(x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36)))
            seq += 1
            attachment = zenoh.ext.z_serialize(
                (zenoh.ext.Int64(seq), zenoh.ext.Int64(now), bytes(16)))
            self.last_odom = bytes(self.ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            self.odom.put(self.last_odom, attachment=attachment)

    def close(self):
        self._stop.set()
        self._thread.join()
        for s in self.subs:
            s.undeclare()
        for t in self.tokens:
            t.undeclare()
        self.odom.undeclare()


def customer():
    return PersonTrack(stamp_ns=0, frame_id="world", source="t", seq=0, track_id=7, x=1.2,
                       y=3.2, vx=0.0, vy=0.0, speed=0.0, motion_angle_rad=0.0, height_m=1.7,
                       state="confirmed", role="customer")


def present(action_id="a1", text="This is the Sony RX100, a pocket camera."):
    return RobotAction(stamp_ns=0, frame_id="world", source="t", seq=0, action_id=action_id,
                       robot_id="robot-1", target_formation="present_object",
                       target_location=Location(name="SONY", x=1.9, y=3.4), model_version="v",
                       speech_text=text)


def test_a_fake_nav2_receives_goals_and_its_odometry_closes_the_loop(zenoh_peers, tmp_path):
    adapter_peer, nav2_peer, shop_peer = zenoh_peers(3, site=SITE)
    recorder = Recorder(shop_peer, RecorderConfig(output=tmp_path / "shop.mcap", key_exprs=(
        keys.site_root(SITE), "0/**")), site=SITE)
    recorder.start()
    states: list[RobotState] = []
    subscribe_samples(shop_peer, keys.kind_expr("robot", "state", site=SITE),
                      lambda key, s: states.append(s))
    nav2 = FakeNav2(nav2_peer)
    ctl = RobotController.from_site(SHOP, robot_id="robot-1")
    try:
        with Ros2Robot(adapter_peer, ctl, site=SITE) as robot:
            # the adapter is a ROS 2 node to the robot: its tokens carry the published hashes
            def tokens():
                return [str(r.ok.key_expr) for r in
                        nav2_peer.liveliness().get("@ros2_lv/0/**", timeout=2)]
            wait_until(lambda: any("/MP/" in t and "%goal_pose" in t for t in tokens()),
                       what="the adapter's /goal_pose publisher token")
            found = tokens()
            assert any("/NN/%/%/netrobot_robot_1" in t for t in found)
            assert any("/MS/" in t and "%odom/nav_msgs::msg::dds_::Odometry_/"
                       + PUBLISHED_HASHES["nav_msgs/msg/Odometry"] in t for t in found)
            wait_until(lambda: states, what="robot state from the fake robot's odometry")
            assert math.dist((states[-1].x, states[-1].y), (5.2, 1.65)) < 0.05  # at home
            # garbage on /odom is counted and the loop goes on
            nav2_peer.put(ODOM_KEY, b"\x00\x01\x00\x00garbage",
                          attachment=wire.Attachment(1, 0, bytes(16)).encode())
            wait_until(lambda: robot.counters["invalid.bad_cdr"] == 1, what="bad odometry")
            # good odometry with no attachment (an older rmw_zenoh's) is counted, and used
            odom_before = robot.counters["ros2.odom"]
            nav2_peer.put(ODOM_KEY, nav2.last_odom)
            wait_until(lambda: robot.counters["invalid.bad_attachment"] == 1
                       and robot.counters["ros2.odom"] > odom_before, what="no attachment")
            actions = SamplePublisher(shop_peer, keys.key("behaviour", "action", "robot-1",
                                                          site=SITE),
                                      RobotAction.schema_name, source="behaviour")
            tracks = SamplePublisher(shop_peer, keys.key("perception", "track", 7, site=SITE),
                                     PersonTrack.schema_name, source="tracker")
            assert actions.wait_for_subscribers() and tracks.wait_for_subscribers()
            tracks.put(customer())
            wait_until(lambda: robot.counters["steps"] > 0 and robot._tracks, what="customer")
            actions.put(present())
            wait_until(lambda: nav2.goals, what="a goal on /goal_pose")
            goal = nav2.goals[0]
            assert goal.header.frame_id == "map"
            assert math.dist((goal.pose.position.x, goal.pose.position.y), SONY_SPOT) < 0.1
            seq, stamp, gid = zenoh.ext.z_deserialize(
                tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], zenoh.ZBytes(nav2.attachments[0]))
            assert seq == 1 and abs(stamp - time.time_ns()) < 5e9 and len(gid) == 16
            wait_until(lambda: nav2.speech == ["This is the Sony RX100, a pocket camera."],
                       what="the speech on /speech")
            wait_until(lambda: states[-1].moving and states[-1].current_action_id == "a1",
                       what="the robot moving under the action")
            def arrived():
                tracks.put(customer())  # the tracker keeps publishing the customer
                return math.dist((states[-1].x, states[-1].y), SONY_SPOT) < 0.15 \
                    and not states[-1].moving
            wait_until(arrived, timeout=30,
                       what="the robot at the Sony display, by its own odometry")
            assert nav2.bad == 0
            assert robot.counters["ros2.goals"] >= 1 and robot.counters["ros2.odom"] > 10
            goals = len(nav2.goals)
    finally:
        nav2.close()
        recorder.stop()
    check_recording(recorder.writer.paths, goals=goals)


def check_recording(paths, *, goals):
    """The recording holds the ROS 2 topics as cdr under ros2msg definitions: mcap's own ROS
    2 decoder (not netrobot's) reads every message, beside netrobot's JSON channels."""
    by_topic: dict[str, list] = {}
    schemas = {}
    for path in paths:
        with open(path, "rb") as f:
            reader = make_reader(f)
            factory = Ros2DecoderFactory()
            for schema, channel, message in reader.iter_messages(
                    topics=[GOAL_KEY, SPEECH_KEY, ODOM_KEY]):
                if "netrobot.invalid" in channel.metadata:
                    continue
                assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
                decoded = factory.decoder_for(channel.message_encoding, schema)(message.data)
                schemas[channel.topic] = (schema.name, channel.metadata["ros2.type_hash"])
                by_topic.setdefault(channel.topic, []).append((message, decoded))
            channels = list(reader.get_summary().channels.values())
    assert schemas == {
        GOAL_KEY: ("geometry_msgs/msg/PoseStamped",
                   PUBLISHED_HASHES["geometry_msgs/msg/PoseStamped"]),
        SPEECH_KEY: ("std_msgs/msg/String", PUBLISHED_HASHES["std_msgs/msg/String"]),
        ODOM_KEY: ("nav_msgs/msg/Odometry", PUBLISHED_HASHES["nav_msgs/msg/Odometry"])}
    assert len(by_topic[GOAL_KEY]) == goals
    assert [d.data for _, d in by_topic[SPEECH_KEY]] == [
        "This is the Sony RX100, a pocket camera."]
    first_goal, decoded = by_topic[GOAL_KEY][0]
    assert decoded.header.frame_id == "map" and first_goal.sequence == 1
    assert any(c.topic.endswith("/robot/state/robot-1") and c.message_encoding == "json"
               for c in channels)
    # the invalid odometry is kept raw on channels of its own, not on the good one
    assert {c.metadata.get("netrobot.invalid") for c in channels if c.topic == ODOM_KEY} == {
        None, "bad_cdr", "bad_attachment"}


def test_a_recorded_ros2_topic_cats_and_plays_back_as_it_was(zenoh_peers, tmp_path):
    """A goal put by hand (raw Zenoh, zenoh's serializer) is recorded, printed by cat as the
    message, and replayed on its key with the attachment it had."""
    publisher_peer, recorder_peer, listener_peer = zenoh_peers(3)
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    goal = T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=1_800_000_000, nanosec=5), frame_id="map"),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1.5, y=2.5, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    payload = bytes(ts.serialize_cdr(goal, "geometry_msgs/msg/PoseStamped"))
    gid = bytes(range(16))
    stamp = time.time_ns()
    attachment = zenoh.ext.z_serialize((zenoh.ext.Int64(7), zenoh.ext.Int64(stamp), gid))
    recorder = Recorder(recorder_peer, RecorderConfig(output=tmp_path / "goal.mcap",
                                                      key_exprs=("0/**",)))
    with recorder:
        wait_until(lambda: recorder._subscribers, what="recorder subscription")
        time.sleep(0.2)
        publisher_peer.put(GOAL_KEY, payload, attachment=attachment)
        wait_until(lambda: recorder.counters["recorded"] == 1, what="the goal recorded")
    path = recorder.writer.paths[0]
    lines = CliRunner().invoke(cli, ["cat", str(path)]).output.splitlines()
    printed = json.loads(lines[0])
    assert printed["schema"] == "geometry_msgs/msg/PoseStamped"
    assert printed["sequence"] == 7 and printed["publish_time_ns"] == stamp
    assert printed["data"]["pose"]["position"] == {"x": 1.5, "y": 2.5, "z": 0.0}
    got = []
    listener_peer.declare_subscriber(
        "0/**", lambda s: got.append((str(s.key_expr), s.payload.to_bytes(),
                                      s.attachment.to_bytes())))
    time.sleep(0.2)
    Player(publisher_peer, [path], PlayOptions(rate=0)).run()
    wait_until(lambda: got, what="the replayed goal")
    assert got == [(GOAL_KEY, payload, attachment.to_bytes())]


def test_a_bad_topic_is_one_line_before_any_session():
    proc = subprocess.run([sys.executable, "-m", "netrobot", "ros2", "--goal-topic", "goal pose"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "fully qualified" in proc.stderr and "Traceback" not in proc.stderr


def test_a_shop_with_a_ros2_robot_renders(tmp_path, monkeypatch):
    """deploy/ros2-shop.yaml: the adapter's unit runs `netrobot ros2` with the real options,
    the recorder keeps domain 0, and the ROS 2 robot's host (no netrobot service) gets a
    client config and a user of its own for its rmw_zenohd to link to the site router."""
    topology = load_topology(ROS2_SHOP)
    files = render.render(topology, {h: f"pw-{h}" for h in topology.hosts})
    argv = exec_start(files["compute/systemd/netrobot-ros2-robot.service"])
    assert argv[2] == "ros2"
    with cli.commands["ros2"].make_context("ros2", argv[3:]) as ctx:
        assert ctx.params["robot_id"] == "robot-1" and ctx.params["domain_id"] == 0
    recorder = exec_start(files["compute/systemd/netrobot-recorder.service"])
    with cli.commands["record"].make_context("record", recorder[3:]) as ctx:
        assert ctx.params["ros2_domains"] == (0,)
    robot = zenoh.Config.from_json5(files["nav2-robot/client.json5"])
    assert json.loads(robot.get_json("connect/endpoints")) == ["tls/10.0.0.1:7447"]
    router = json.loads(files["compute/router.json5"].split("\n", 1)[1])
    free = next(p for p in router["access_control"]["policies"] if p["id"] == "unrestricted")
    assert "nav2-robot" in free["subjects"] and "compute" in free["subjects"]


def amcl_pose(ts, x, y, frame="map"):
    T = ts.types
    now = time.time_ns()
    msg = T["geometry_msgs/msg/PoseWithCovarianceStamped"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=now // 10**9, nanosec=now % 10**9),
            frame_id=frame),
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36)))
    return bytes(ts.serialize_cdr(msg, "geometry_msgs/msg/PoseWithCovarianceStamped"))


def test_localisation_wins_over_odometry_while_it_arrives(zenoh_peers):
    adapter_peer, nav2_peer, shop_peer = zenoh_peers(3, site=SITE)
    states: list[RobotState] = []
    subscribe_samples(shop_peer, keys.kind_expr("robot", "state", site=SITE),
                      lambda key, s: states.append(s))
    nav2 = FakeNav2(nav2_peer)  # odometry at the robot's home, (5.2, 1.65)
    amcl_key = ("0/amcl_pose/geometry_msgs::msg::dds_::PoseWithCovarianceStamped_/"
                + PUBLISHED_HASHES["geometry_msgs/msg/PoseWithCovarianceStamped"])
    ctl = RobotController.from_site(SHOP, robot_id="robot-1")
    try:
        with Ros2Robot(adapter_peer, ctl, site=SITE, localisation_timeout_s=0.5) as robot:
            wait_until(lambda: states and math.dist((states[-1].x, states[-1].y),
                                                    (5.2, 1.65)) < 0.05, what="odometry")
            attachment = wire.Attachment(1, time.time_ns(), bytes(16)).encode()

            def localised():
                nav2_peer.put(amcl_key, amcl_pose(nav2.ts, 3.0, 2.0), attachment=attachment)
                return math.dist((states[-1].x, states[-1].y), (3.0, 2.0)) < 0.01
            wait_until(localised, what="the state at the localisation's pose")
            wait_until(lambda: math.dist((states[-1].x, states[-1].y), (5.2, 1.65)) < 0.05,
                       what="odometry again once localisation stops")
            nav2_peer.put(amcl_key, amcl_pose(nav2.ts, 3.0, 2.0, frame="odom"),
                          attachment=attachment)
            wait_until(lambda: robot.counters["ros2.other_frame"] == 1, what="another frame")
    finally:
        nav2.close()
