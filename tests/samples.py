"""One valid example of every sample type, for round-trip and schema tests."""

from __future__ import annotations

from netrobot import codec, keys
from netrobot import messages as m
from netrobot.recording.channels import to_entry
from netrobot.recording.writer import RecordingWriter

T0 = 1_700_000_000_000_000_000
HEADER = {"stamp_ns": T0, "frame_id": "world", "source": "test-1", "seq": 7}
SHELF = m.Location(name="sony", x=1.0, y=2.5)

EXAMPLES: dict[str, m.Sample] = {
    s.schema_name: s
    for s in [
        m.DepthFrame(**HEADER, width=512, height=424),
        m.PersonDetections(
            **HEADER,
            sensor_id="kinect-1",
            detections=[
                m.PersonDetection(
                    x=1.0,
                    y=2.0,
                    head_height_m=1.7,
                    covariance=[0.01, 0, 0, 0.01],
                    score=0.9,
                    orientation_rad=0.3,
                )
            ],
        ),
        m.PersonTrack(
            **HEADER,
            track_id=17,
            x=1.0,
            y=2.0,
            vx=0.5,
            vy=0.0,
            speed=0.5,
            motion_angle_rad=0.0,
            height_m=1.72,
            state="confirmed",
            role="customer",
        ),
        m.AsrUtterance(
            **HEADER,
            utterance_id="u-1",
            device_id="phone-3",
            speaker_role="customer",
            tap_start_ns=T0 - 2_000_000_000,
            tap_end_ns=T0,
            text="how much is this",
            confidence=0.8,
            language="en-US",
            alternatives=["how much is it"],
            track_id=17,
        ),
        m.SpeakerAssociation(
            **HEADER,
            device_id="phone-3",
            speaker_role="customer",
            track_id=17,
            method="nearest_shopkeeper",
            distance_m=1.2,
            display_name="Ann",
        ),
        m.MotionSegment(
            **HEADER,
            segment_id="s-1",
            track_id=17,
            role="customer",
            motion="stopped",
            event="start",
            start_ns=T0,
            x=1.0,
            y=2.0,
            stop_location="sony",
        ),
        m.FormationState(
            **HEADER,
            formation_id="f-1",
            kind="present_object",
            participants=[17, 3],
            since_ns=T0,
            target=SHELF,
        ),
        m.UtteranceClusterAssignment(
            **HEADER,
            utterance_id="u-1",
            cluster_id=4,
            typical_utterance="this one has 20x zoom",
            is_junk=False,
            model_version="v1",
        ),
        m.CustomerAction(
            **HEADER,
            action_id="a-1",
            interaction_id="i-1",
            customer_track_id=17,
            trigger="speech",
            formation="present_object",
            speech_text="how much is this",
            location=SHELF,
        ),
        m.RobotAction(
            **HEADER,
            action_id="r-1",
            robot_id="robot-1",
            target_formation="present_object",
            target_location=SHELF,
            model_version="v1",
            speech_text="It is 300 dollars.",
            speech_cluster_id=4,
            in_reply_to="a-1",
            confidence=0.7,
        ),
        m.RobotState(
            **HEADER, robot_id="robot-1", x=0.0, y=0.0, theta_rad=1.0, speaking=False, moving=True
        ),
        m.ServiceHealth(
            **HEADER,
            service="recorder",
            instance="recorder-1",
            host="h",
            pid=1,
            uptime_s=3.0,
            status="ok",
            counters={"received": 3},
            rates={"received": 1.0},
        ),
        m.ModelAnnouncement(
            **HEADER,
            model_name="predictor",
            version="v1",
            created_ns=T0,
            uri="file:///tmp/model",
            trained_on=["a.mcap"],
            metrics={"acc": 0.6},
        ),
        m.TrueUtterance(**HEADER, utterance_id="u-1", interaction_id="i-1", speaker_track_id=17,
                        role="customer", true_text="can it shoot video",
                        recognised_text="can it should video", outcome="minor",
                        intent="ask_video", start_ns=T0 - 2_000_000_000, end_ns=T0, product="sony"),
        m.InteractionEvent(**HEADER, interaction_id="i-1", track_id=17, role="customer",
                           event="motion_start", place_from="door", place_to="sony",
                           shopkeeper_style="proactive"),
        m.Skeleton(**HEADER, sensor_id="kinect-1", body_id=2, track_id=17, joints=[
            m.Joint(name="head", x=1.0, y=2.0, z=1.6, confidence=1.0),
            m.Joint(name="hand_right", x=1.3, y=2.1, z=1.2, confidence=0.67)]),
        m.Gesture(**HEADER, track_id=17, gesture="point", confidence=0.9,
                  start_ns=T0 - 1_000_000_000, end_ns=T0, target=SHELF, log_likelihood=-3.5),
        m.Attention(**HEADER, track_id=17, attending="robot", since_ns=T0,
                    target_track_id=3, angle_rad=0.1),
    ]
}


def write_recording(path, n=30, *, site="t"):
    """A small recording: ``n`` tracks on three keys 0.1 s apart, then one invalid sample."""
    wire = codec.encode(EXAMPLES["netrobot.PersonTrack"])
    with RecordingWriter(path, site=site) as writer:
        for i in range(n):
            key = keys.key("perception", "track", i % 3, site=site)
            writer.write(
                to_entry(key, wire.payload, wire.encoding, None, 10**18 + i * 10**8),
                10**18 + i * 10**8,
            )
        writer.write(
            to_entry(f"netrobot/{site}/perception/track/9", b"{oops", wire.encoding, None,
                     10**18 + n * 10**8),
            10**18 + n * 10**8,
        )
    return path
