"""Body cues: skeletons -> gestures (HMMs), pointing cone, attention, pose teaching,
repetition counting, and the gesture service on in-process peers."""

import math

import msgspec
import numpy as np
import pytest
from helpers import wait_until

from netrobot import keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.clock import ServiceClock
from netrobot.demo.body import NOT_GESTURES, simulated_recognizer
from netrobot.messages import Attention, Gesture, Joint, PersonTrack, Skeleton
from netrobot.perception.attention import AttentionTracker, Candidate
from netrobot.perception.body import SkeletonError, body_frame, skeleton_frame
from netrobot.perception.cue_service import BodyCueService
from netrobot.perception.gestures import GestureTracker
from netrobot.perception.pointing import Ray, Target, display_targets, in_cone, pointed_target
from netrobot.perception.teaching import (
    Command,
    count_repetitions,
    label_frames,
    leave_users_out,
    parse_command,
    periodic_signal,
)
from netrobot.shop.site import load_site
from netrobot.sim.body import POSE_NAMES, Body, BodyPose, BodyStyle, joints
from netrobot.sim.body_clips import clip, users

SITE = load_site("camera-shop")


def _frames(c):
    return [skeleton_frame(s) for s in c.skeletons]


@pytest.fixture(scope="module")
def recognizer():
    return simulated_recognizer(SITE, n_users=5, seed=1, rates_hz=(15.0,), n_iter=10)


def _recognised(recognizer, c):
    tracker = GestureTracker(recognizer, 1)
    events = [e for s in c.skeletons for e in tracker.update(skeleton_frame(s))]
    return [e for e in events if e.label != "none"]


def test_hmms_tell_nods_from_shakes_of_users_never_seen(recognizer):
    rng = np.random.default_rng(7)
    fillers = {f"none:{kind or 'still'}" for kind in NOT_GESTURES}
    assert set(recognizer.states_) == {"nod", "shake", "point", *fillers}
    assert all(1 <= k <= recognizer.max_states for k in recognizer.states_.values())
    right = total = 0
    for style in users(3, rng):
        for kind in ("nod", "shake"):
            for _ in range(3):
                got = _recognised(recognizer, clip(SITE, style, kind, rng))
                total += 1
                right += bool(got) and got[0].label == kind
    assert right / total >= 0.85, f"{right}/{total}"


def test_motion_that_is_no_gesture_is_rejected(recognizer):
    rng = np.random.default_rng(8)
    fooled = total = 0
    for style in users(3, rng):
        for kind in NOT_GESTURES:
            total += 1
            fooled += bool(_recognised(recognizer, clip(SITE, style, kind, rng)))
    assert fooled / total <= 0.15, f"{fooled}/{total}"


def test_the_pointing_cone_meets_the_display_pointed_at():
    targets = display_targets(SITE)
    canon = next(t for t in targets if t.name == "canon")
    hand = (canon.x - 1.5, canon.y + 0.5, 1.3)
    d = np.subtract((canon.x, canon.y, canon.z), hand)
    d /= np.linalg.norm(d)
    hit, angle = in_cone(Ray(hand, tuple(d)), targets, math.radians(15))
    assert hit == canon and angle < 1e-6
    # 40 degrees off to the side: nothing is inside a 15 degree cone
    c, s = math.cos(math.radians(40)), math.sin(math.radians(40))
    off = (c * d[0] - s * d[1], s * d[0] + c * d[1], d[2])
    assert in_cone(Ray(hand, off), [canon], math.radians(15))[0] is None


def test_a_simulated_arm_points_at_the_product_it_aims_at():
    rng = np.random.default_rng(3)
    targets = display_targets(SITE)
    for product in ("sony", "panasonic", "canon"):
        c = clip(SITE, BodyStyle(), "point", rng, product=product)
        frames = [f for f in _frames(c) if c.start_ns <= f.stamp_ns <= c.end_ns]
        assert pointed_target(frames, targets).name == product


def test_a_skeleton_without_the_joints_needed_is_refused():
    pose = BodyPose(0.0, 0.0)
    full = joints(1.0, 1.0, 0.0, 1.7, 0.44, pose)
    body_frame(full)
    del full["nose"]  # OpenNI's 15 joints: no head direction
    with pytest.raises(SkeletonError, match="nose"):
        body_frame(full)


def test_attention_follows_the_head_to_the_robot_after_a_few_frames():
    robot = Candidate("robot", Target("robot", 2.0, -0.8, 1.1), 9)
    sony = Candidate("product", Target("sony", 2.0, 2.8, 1.0))
    body = Body()
    tracker = AttentionTracker(hold=3)
    seen = []
    for i, look in enumerate([(2.0, 2.8, 1.0)] * 10 + [(2.0, -0.8, 1.1)] * 25):
        body.look_at(look)
        body.step(0.1, i * 0.1, 1.0, 1.0, 0.0, 1.7, np.random.default_rng(i))
        frame = body_frame(joints(1.0, 1.0, 0.0, 1.7, 0.44, body.pose(i * 0.1, 1.0, 1.0, 0.0,
                                                                      1.7)), (i + 1) * 10**8)
        moved = tracker.update(frame, [robot, sony])
        if moved is not None:
            seen.append(moved.kind)
    assert "product" in seen and seen[-1] == "robot"
    assert tracker.state_.candidate == robot


@pytest.mark.parametrize(("text", "command"), [
    ("This is the T pose", Command("label", "t pose")),
    ("okay this is called arms up.", Command("label", "arms up")),
    ("that's a wave", Command("label", "wave")),
    ("next pose", Command("next")),
    ("Stop", Command("stop")),
    ("how much is this", None),
    ("this is great value isn't it for the price you pay every day", None),
])
def test_the_teaching_grammar(text, command):
    assert parse_command(text) == command


def test_the_grammar_labels_the_frames_between_naming_and_next():
    rng = np.random.default_rng(4)
    data = []
    for u, style in enumerate(users(3, rng)):
        for p, name in enumerate(POSE_NAMES):
            c = clip(SITE, style, "pose", rng, pose=p)
            said = [(c.start_ns + 500_000_000, f"this is {name}"),
                    (c.start_ns + 600_000_000, "how much is this"),  # no command: ignored
                    (c.end_ns - 300_000_000, "next pose")]
            got = label_frames(_frames(c), said, user=f"user-{u}")
            assert got and {g.label for g in got} == {name}
            assert all(c.start_ns + 500_000_000 <= g.frame.stamp_ns < c.end_ns - 300_000_000
                       for g in got)
            data += got
    assert leave_users_out(data) >= 0.8


def test_the_repetition_counter_counts_a_noisy_sine():
    rng = np.random.default_rng(5)
    for cycles in (2, 5, 9):
        t = np.arange(0, cycles / 1.3, 1 / 30)
        x = np.sin(2 * math.pi * 1.3 * t - math.pi / 2) + rng.normal(0, 0.2, len(t))
        assert abs(count_repetitions(x, 30.0) - cycles) <= 1


def test_nods_are_counted_on_head_pitch():
    rng = np.random.default_rng(6)
    errors = []
    for style in users(8, rng):
        c = clip(SITE, style, "nod", rng, repeat=2, rate_hz=30.0)
        errors.append(abs(count_repetitions(periodic_signal(_frames(c), "nod"), 30.0)
                          - c.repetitions))
    assert np.mean(errors) <= 0.5


def test_the_gesture_service_turns_skeletons_into_gestures_and_counts_bad_ones(zenoh_peers,
                                                                               recognizer):
    sensors, service_peer, viewer = zenoh_peers(3, site="test")
    got: list[Gesture | Attention] = []
    subscribe_samples(viewer, keys.kind_expr("behaviour", "gesture", site="test"),
                      lambda k, s: got.append(s))
    subscribe_samples(viewer, keys.kind_expr("behaviour", "attention", site="test"),
                      lambda k, s: got.append(s))
    rng = np.random.default_rng(11)
    nod = clip(SITE, BodyStyle(), "nod", rng, track_id=4)
    service = BodyCueService(service_peer, recognizer, site=SITE, clock=ServiceClock(speed=0),
                             instance="gestures-test", track_kind="perception")
    service.site = "test"
    with service:
        pub = SamplePublisher(sensors, keys.key("perception", "skeleton", "kinect-1",
                                                site="test"), Skeleton.schema_name,
                              source="kinect-1")
        tracks = SamplePublisher(sensors, keys.key("perception", "track", 9, site="test"),
                                 PersonTrack.schema_name, source="tracker")
        assert pub.wait_for_subscribers()
        first = nod.skeletons[0]
        robot_at = (first.joints[0].x + 1.5, first.joints[0].y)
        tracks.put(PersonTrack(stamp_ns=first.stamp_ns, frame_id="world", source="t", seq=0,
                               track_id=9, x=robot_at[0], y=robot_at[1], vx=0.0, vy=0.0,
                               speed=0.0, motion_angle_rad=0.0, height_m=1.2, state="confirmed",
                               role="robot", agent_id="robot-1"))
        no_nose = msgspec.structs.replace(first, joints=[j for j in first.joints
                                                         if j.name != "nose"])
        pub.put(no_nose)
        pub.put(msgspec.structs.replace(first, track_id=None))
        pub.put(Skeleton(stamp_ns=first.stamp_ns, frame_id="world", source="k", seq=0,
                         sensor_id="kinect-1", body_id=1, track_id=5,
                         joints=[Joint(name="head", x=0.0, y=0.0, z=1.6, confidence=1.0)]))
        for skeleton in nod.skeletons:
            pub.put(skeleton)
        wait_until(lambda: any(isinstance(s, Gesture) and s.gesture == "nod" for s in got),
                   what="a nod on behaviour/gesture/4")
        wait_until(lambda: service.idle, what="the service to drain")
        assert service.counters["invalid.joints"] == 2
        assert service.counters["skipped.no_track"] == 1
        nods = [s for s in got if isinstance(s, Gesture) and s.gesture == "nod"]
        assert nods[0].track_id == 4 and 0 < nods[0].confidence <= 1
        assert nod.start_ns - 1.5e9 <= nods[0].start_ns <= nod.end_ns
        assert any(isinstance(s, Attention) for s in got)


def _lesson_recording(path, rng, n_users=3):
    """A recorded lesson: each teacher holds the poses in turn, naming each into their phone."""
    from netrobot import codec
    from netrobot.messages import AsrUtterance
    from netrobot.recording.channels import to_entry
    from netrobot.recording.writer import RecordingWriter

    samples = []
    offset = 0
    for u, style in enumerate(users(n_users, rng)):
        for p, name in enumerate(POSE_NAMES):
            c = clip(SITE, style, "pose", rng, pose=p, track_id=10 + u)
            shift = offset - c.skeletons[0].stamp_ns + 10**18
            moved = [msgspec.structs.replace(s, stamp_ns=s.stamp_ns + shift)
                     for s in c.skeletons]
            samples += [(keys.key("perception", "skeleton", "kinect-1", site="t"), s)
                        for s in moved]
            for at, text in ((c.start_ns + 500_000_000, f"this is {name}"),
                             (c.end_ns - 300_000_000, "next pose")):
                stamp = at + shift
                samples.append((keys.key("speech", "utterance", f"phone-{u}", site="t"),
                                AsrUtterance(stamp_ns=stamp + 400_000_000, frame_id="world",
                                             source=f"phone-{u}", seq=0,
                                             utterance_id=f"u{u}-{p}-{at}",
                                             device_id=f"phone-{u}", speaker_role="customer",
                                             tap_start_ns=stamp, tap_end_ns=stamp + 400_000_000,
                                             text=text, confidence=0.9, language="en-US",
                                             track_id=10 + u)))
            offset = moved[-1].stamp_ns + 10**9 - 10**18
    samples.sort(key=lambda ks: ks[1].stamp_ns)
    with RecordingWriter(path, site="t") as writer:
        for key, sample in samples:
            wire = codec.encode(sample)
            writer.write(to_entry(key, wire.payload, wire.encoding, None, sample.stamp_ns),
                         sample.stamp_ns)
    return path


def test_netrobot_teach_evaluates_and_writes_a_pose_model(tmp_path):
    import json
    import subprocess
    import sys

    from netrobot.perception.body_model import BodyModel

    recording = _lesson_recording(tmp_path / "lesson.mcap", np.random.default_rng(12))
    out = subprocess.run([sys.executable, "-m", "netrobot", "teach", str(recording),
                          "--evaluate", "-o", str(tmp_path / "body")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.splitlines()[0])
    assert report["users"] == 3 and report["pose_accuracy_leave_users_out"] >= 0.8
    assert report["pose_accuracy_within_users"] >= 0.9
    model = BodyModel.load(tmp_path / "body")
    assert model.poses is not None and set(model.poses.classes_) == set(POSE_NAMES)
