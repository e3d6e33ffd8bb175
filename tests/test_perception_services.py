"""Perception on the bus: depth frames -> detector service -> tracker service -> tracks."""

import math
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import wait_until

from netrobot import keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.clock import ServiceClock
from netrobot.messages import DepthFrame, PersonTrack, RobotState
from netrobot.perception.detector import PersonDetector
from netrobot.perception.services import DetectorService, TrackerService
from netrobot.perception.tracker import Tracker
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.recorder import Recorder, RecorderConfig
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import load_site
from netrobot.sim.depth import DepthNoise, DepthRenderer, PersonPose

SHOP = load_site("camera-shop")
SENSOR = SHOP.sensors[5]
SITE = "test"
T0 = 1_750_000_000 * 10**9  # in the past: a recorder keeps stamps far ahead of it raw


@pytest.fixture
def pipeline(zenoh_peers):
    camera_peer, service_peer, viewer_peer = zenoh_peers(3, site=SITE)
    renderer = DepthRenderer(SHOP, SENSOR, seed=3, noise=DepthNoise(frame_drop=0.0))
    detector = PersonDetector(camera=CameraModel.from_sensor(SENSOR), sensor_id=SENSOR.id)
    while not detector.ready:
        detector.learn_background(renderer.render([]))
    tracks: list[PersonTrack] = []
    subscribe_samples(viewer_peer, keys.kind_expr("perception", "track", site=SITE),
                      lambda key, t: tracks.append(t))
    unpaced = ServiceClock(speed=0)  # synthetic stamps, sent as fast as rendered
    det = DetectorService(service_peer, detector, sensor_id=SENSOR.id, site=SITE, clock=unpaced)
    trk = TrackerService(service_peer, Tracker(), site=SITE, clock=unpaced)
    with det, trk:
        pub = SamplePublisher(camera_peer, keys.key("perception", "depth", SENSOR.id, site=SITE),
                              DepthFrame.schema_name, source=SENSOR.id)
        assert pub.wait_for_subscribers()
        yield renderer, pub, camera_peer, det, trk, tracks


def _send(renderer, pub, pose, n, t0=0.0, pace=False):
    for i in range(n):
        if pace:
            time.sleep(1 / 30)  # as a camera does: the recording keeps the frame rate
        pixels = renderer.render([pose] if pose else [])
        stamp = T0 + round((t0 + i / 30) * 1e9)
        pub.put_depth(DepthFrame(stamp_ns=stamp, frame_id=SENSOR.id, source=SENSOR.id, seq=0,
                                 width=SENSOR.width, height=SENSOR.height), pixels)


def test_a_person_under_a_sensor_becomes_a_confirmed_track_at_the_right_place(pipeline):
    renderer, pub, *_, tracks = pipeline
    pose = PersonPose(SENSOR.x + 0.2, SENSOR.y - 0.1, 0.0, 1.72, 0.44)
    _send(renderer, pub, pose, 30)
    wait_until(lambda: any(t.state == "confirmed" for t in tracks), what="confirmed track")
    confirmed = [t for t in tracks if t.state == "confirmed"]
    assert {t.track_id for t in confirmed} == {confirmed[0].track_id}
    last = confirmed[-1]
    assert math.dist((last.x, last.y), (pose.x, pose.y)) < 0.05
    assert abs(last.height_m - 1.72) < 0.05


def test_bad_frames_are_counted_and_the_service_goes_on(pipeline):
    renderer, pub, camera_peer, det, _, tracks = pipeline
    key = keys.key("perception", "depth", SENSOR.id, site=SITE)
    header = DepthFrame(stamp_ns=T0, frame_id=SENSOR.id, source=SENSOR.id, seq=0,
                        width=SENSOR.width, height=SENSOR.height)
    import msgspec

    attachment = msgspec.json.encode(header)
    garbage = np.full((SENSOR.height, SENSOR.width), 65535, np.uint16).tobytes()
    bad = [(b"\x00" * 100, attachment),  # wrong size for the header
           (garbage, attachment),  # every pixel far beyond range: not a depth image
           (b"junk", None)]  # no header at all
    def invalid() -> dict[str, int]:
        return {k: v for k, v in det.counters.snapshot().items() if k.startswith("invalid.")}

    for n, (payload, att) in enumerate(bad, start=1):
        camera_peer.put(key, payload, encoding="application/octet-stream;netrobot.DepthFrame",
                        attachment=att)
        wait_until(lambda n=n: sum(invalid().values()) == n, what=f"bad frame {n} counted")
    assert invalid() == {"invalid.depth_size": 1, "invalid.schema": 2}
    _send(renderer, pub, PersonPose(SENSOR.x, SENSOR.y, 0.0, 1.7, 0.44), 20)
    wait_until(lambda: any(t.state == "confirmed" for t in tracks), what="still tracking")


def test_a_silent_sensor_degrades_tracks_instead_of_crashing(pipeline):
    renderer, pub, _, det, trk, tracks = pipeline
    pose = PersonPose(SENSOR.x, SENSOR.y, 0.0, 1.7, 0.44)
    _send(renderer, pub, pose, 20)
    wait_until(lambda: any(t.state == "confirmed" for t in tracks), what="confirmed")
    first = next(t for t in tracks if t.state == "confirmed").track_id
    _send(renderer, pub, None, 25, t0=20 / 30 + 0.8)  # the person vanishes (sensor sees nobody)
    wait_until(lambda: any(t.state == "lost" for t in tracks), what="lost state")
    _send(renderer, pub, pose, 15, t0=20 / 30 + 0.8 + 25 / 30)
    wait_until(lambda: tracks[-1].state == "confirmed", what="re-acquired")
    assert tracks[-1].track_id == first, "identity kept through a short gap"
    assert det.counters["errors"] == 0 and trk.counters["updates"] > 0


def test_export_atc_of_a_simulated_recording(tmp_path):
    from netrobot.perception.atc import read_atc_csv
    from netrobot.sim.batch import simulate_to_mcap
    from netrobot.sim.scenario import load_scenario

    result = simulate_to_mcap(load_scenario("camera-shop"), tmp_path / "s.mcap", interactions=1,
                              seed=1, progress=False)
    out = tmp_path / "atc.csv"
    proc = subprocess.run([sys.executable, "-m", "netrobot", "export-atc", *map(str, result.paths),
                           "--truth", "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    rows = read_atc_csv(out)
    assert len(rows) > 100
    assert {r.person_id for r in rows} >= {1, 2}
    assert all(0 <= r.x <= SHOP.room.width and 0 <= r.y <= SHOP.room.depth for r in rows)


def test_the_robot_publishing_its_pose_labels_its_track(pipeline):
    renderer, pub, camera_peer, *_, tracks = pipeline
    robot_xy = (SENSOR.x - 0.3, SENSOR.y + 0.2)
    state = SamplePublisher(camera_peer, keys.key("robot", "state", "robot-1", site=SITE),
                            RobotState.schema_name, source="robot-1")
    state.wait_for_subscribers()
    body = PersonPose(*robot_xy, 0.0, 1.20, 0.50)  # seen from above
    for i in range(30):  # the robot publishes its pose as it goes, beside the frames
        state.put(RobotState(stamp_ns=T0 + round(i / 30 * 1e9), frame_id="map",
                             source="robot-1", seq=0, robot_id="robot-1",
                             x=robot_xy[0] + 0.03, y=robot_xy[1], theta_rad=0.0,
                             speaking=False, moving=False))
        _send(renderer, pub, body, 1, t0=i / 30)
    wait_until(lambda: any(t.state == "confirmed" and t.agent_id for t in tracks),
               what="labelled robot track")
    robot = [t for t in tracks if t.agent_id]
    assert {t.agent_id for t in robot} == {"robot-1"}
    assert math.dist((robot[-1].x, robot[-1].y), robot_xy) < 0.1
    assert robot[-1].role == "robot"


def test_tracks_from_a_replayed_recording(zenoh_peers, tmp_path):
    """Depth frames recorded from the bus, replayed later into fresh services."""
    recorder_peer, camera_peer, player_peer, service_peer, viewer_peer = zenoh_peers(5, site=SITE)
    renderer = DepthRenderer(SHOP, SENSOR, seed=4, noise=DepthNoise(frame_drop=0.0))
    recorder = Recorder(recorder_peer, RecorderConfig(output=tmp_path / "depth.mcap",
                                                      key_exprs=(keys.site_root(SITE),)),
                        site=SITE)
    pose = PersonPose(SENSOR.x + 0.1, SENSOR.y + 0.15, 1.0, 1.68, 0.44)
    with recorder:
        pub = SamplePublisher(camera_peer, keys.key("perception", "depth", SENSOR.id, site=SITE),
                              DepthFrame.schema_name, source=SENSOR.id)
        assert pub.wait_for_subscribers()
        _send(renderer, pub, None, 40, pace=True)  # the empty shop first: the detector learns it
        _send(renderer, pub, pose, 45, t0=40 / 30, pace=True)
        wait_until(lambda: recorder.counters["received"] >= 85, what="recorded frames")
        time.sleep(0.3)  # "received" counts health samples too: let the last frames land
    paths = recorder.writer.paths

    detector = PersonDetector(camera=CameraModel.from_sensor(SENSOR), sensor_id=SENSOR.id)
    tracks: list[PersonTrack] = []
    subscribe_samples(viewer_peer, keys.kind_expr("perception", "track", site=SITE),
                      lambda key, t: tracks.append(t))
    replay = ServiceClock(speed=1.0)  # the recording's timeline, at the replay's rate
    with DetectorService(service_peer, detector, sensor_id=SENSOR.id, site=SITE,
                         clock=replay) as det, \
            TrackerService(service_peer, Tracker(), site=SITE, clock=replay):
        time.sleep(0.5)  # the services' subscriptions reach the player's peer
        stats = Player(player_peer, paths, PlayOptions(rate=1.0, topics=(
            keys.kind_expr("perception", "depth", site=SITE),))).run()
        assert stats.published == 85
        wait_until(lambda: any(t.state == "confirmed" for t in tracks),
                   what="replayed track")
        assert det.counters["errors"] == 0
    confirmed = [t for t in tracks if t.state == "confirmed"]
    assert {t.track_id for t in confirmed} == {confirmed[0].track_id}
    assert math.dist((confirmed[-1].x, confirmed[-1].y), (pose.x, pose.y)) < 0.05
