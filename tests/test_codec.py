import math

import msgspec
import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic
from samples import EXAMPLES, HEADER

from netrobot import codec
from netrobot import messages as m
from netrobot.errors import SampleError
from netrobot.recording import cdr


@pytest.mark.parametrize("name", sorted(set(EXAMPLES) - {"netrobot.DepthFrame"}))
def test_structured_round_trip(name):
    sample = EXAMPLES[name]
    wire = codec.encode(sample)
    assert wire.encoding == f"application/json;{name}"
    assert codec.decode(wire) == sample


def test_depth_round_trip_is_zero_copy():
    header = m.DepthFrame(**HEADER, width=12, height=8)
    pixels = np.arange(96, dtype=np.uint16).reshape(8, 12)
    wire = codec.encode_depth(header, pixels)
    assert wire.payload == pixels.tobytes() and wire.attachment
    got_header, got = codec.decode(wire)
    assert got_header == header
    np.testing.assert_array_equal(got, pixels)
    assert not got.flags.owndata  # a view on the payload, not a copy


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers_are_refused_even_where_null_is_allowed(bad):
    with pytest.raises(SampleError, match="non_finite"):
        codec.encode(
            msgspec.structs.replace(EXAMPLES["netrobot.PersonTrack"], facing_angle_rad=bad)
        )
    nested = m.PersonDetection(x=1, y=1, head_height_m=1.7, covariance=[1, 0, 0, bad], score=1)
    with pytest.raises(SampleError, match=r"covariance\[3\]"):
        codec.encode(m.PersonDetections(**HEADER, sensor_id="k", detections=[nested]))


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"{not json", "bad_json"),
        (b'{"x": 1}', "schema"),
        (b"[]", "schema"),
        (b'{"a": "' + b"x" * (codec.MAX_JSON_BYTES + 1) + b'"}', "oversized"),
    ],
)
def test_bad_payloads_name_their_reason(payload, reason):
    with pytest.raises(SampleError) as err:
        codec.decode(codec.Wire(payload, "application/json;netrobot.PersonTrack"), key="k/1")
    assert err.value.reason == reason and "k/1" in str(err.value)


def test_unknown_schema_and_wrong_mime():
    with pytest.raises(SampleError, match="unknown_schema"):
        codec.decode(codec.Wire(b"{}", "application/json;netrobot.Nope"))
    with pytest.raises(SampleError, match="bad_encoding"):
        codec.decode(codec.Wire(b"{}", "text/plain;netrobot.PersonTrack"))


def test_depth_payload_size_must_match_header():
    wire = codec.encode_depth(
        m.DepthFrame(**HEADER, width=16, height=8), np.zeros((8, 16), np.uint16)
    )
    for payload in (wire.payload[:-2], wire.payload + b"\0\0", b""):
        with pytest.raises(SampleError, match="header says 16x8x2") as err:
            codec.decode(codec.Wire(payload, wire.encoding, wire.attachment))
        assert err.value.reason == "depth_size"
    with pytest.raises(SampleError, match="shape"):
        codec.encode_depth(m.DepthFrame(**HEADER, width=16, height=8),
                           np.zeros((9, 16), np.uint16))


def test_depth_frames_of_implausible_size_or_encoding_are_refused():
    good = codec.encode_depth(m.DepthFrame(**HEADER, width=8, height=8), np.zeros((8, 8), "u2"))
    tiny = m.DepthFrame(**HEADER, width=2, height=2)
    with pytest.raises(SampleError, match="width"):
        codec.encode_depth(tiny, np.zeros((2, 2), np.uint16))
    attachment = msgspec.json.encode(tiny)
    with pytest.raises(SampleError, match="width") as err:
        codec.decode(codec.Wire(bytes(8), good.encoding, attachment))
    assert err.value.reason == "schema"
    header = msgspec.json.decode(good.attachment)
    with pytest.raises(SampleError, match="encoding") as err:
        codec.decode(codec.Wire(good.payload, good.encoding,
                                msgspec.json.encode({**header, "encoding": "32FC1"})))
    assert err.value.reason == "schema"
    with pytest.raises(SampleError, match="octet-stream") as err:  # the Zenoh encoding
        codec.decode(codec.Wire(good.payload, "text/plain;netrobot.DepthFrame",
                                good.attachment))
    assert err.value.reason == "bad_encoding"


def test_a_key_carries_only_its_own_schema():
    state = codec.encode(EXAMPLES["netrobot.RobotState"])
    track_key = "netrobot/shop1/perception/track/17"
    with pytest.raises(SampleError, match=r"carries netrobot\.PersonTrack") as err:
        codec.decode(state, key=track_key)
    assert err.value.reason == "wrong_schema"
    track = codec.encode(EXAMPLES["netrobot.PersonTrack"])
    assert codec.decode(track, key=track_key) == EXAMPLES["netrobot.PersonTrack"]
    assert codec.decode(track, key="elsewhere/any") == EXAMPLES["netrobot.PersonTrack"]
    for bad_key in (track_key + "\n", "netrobot/shop1/perception/trak/17",
                    "netrobot/shop1/perception/track", "netrobot/sh\x00p/perception/track/1"):
        with pytest.raises(SampleError) as err:
            codec.decode(track, key=bad_key)
        assert err.value.reason == "bad_key", bad_key


def _with(name: str, **changes: object) -> bytes:
    return msgspec.json.encode({**msgspec.to_builtins(EXAMPLES[name]), **changes})


@pytest.mark.parametrize(
    ("name", "changes"),
    [
        ("netrobot.PersonTrack", {"stamp_ns": 2**64 - 1}),
        ("netrobot.PersonTrack", {"stamp_ns": 2**63 - 1}),
        ("netrobot.PersonTrack", {"stamp_ns": m.MIN_STAMP_NS - 1}),
        ("netrobot.PersonTrack", {"x": 1e308}),
        ("netrobot.PersonTrack", {"vy": -1e308}),
        ("netrobot.PersonTrack", {"track_id": 2**70}),
        ("netrobot.PersonTrack", {"track_id": -3}),
        ("netrobot.PersonTrack", {"agent_id": "robot-1\n"}),
        ("netrobot.PersonTrack", {"source": "tracker 1"}),
        ("netrobot.AsrUtterance", {"language": "en-US\n"}),
        ("netrobot.AsrUtterance", {"language": "english please"}),
        ("netrobot.AsrUtterance", {"utterance_id": "u-1\n"}),
        ("netrobot.AsrUtterance", {"device_id": "phone\x1b[2J"}),
        ("netrobot.AsrUtterance", {"tap_end_ns": 2**63 - 1}),
        ("netrobot.AsrUtterance", {"text": "x" * (m.MAX_TEXT + 1)}),
        ("netrobot.FormationState", {"participants": [2**70]}),
        ("netrobot.FormationState", {"participants": list(range(65))}),
        ("netrobot.ServiceHealth", {"counters": {"received": 2**70}}),
        ("netrobot.ServiceHealth", {"counters": {"bad\nname": 1}}),
        ("netrobot.ServiceHealth", {"rates": {"received": 1e308}}),
        ("netrobot.RobotState", {"theta_rad": 1e308}),
        ("netrobot.MotionSegment", {"start_ns": 2**64 - 1}),
        ("netrobot.ModelAnnouncement", {"created_ns": -1}),
    ],
)
def test_schema_valid_nonsense_is_now_schema_invalid(name, changes):
    with pytest.raises(SampleError) as err:
        codec.decode_json(_with(name, **changes), name)
    assert err.value.reason == "schema"


@pytest.mark.parametrize("stamp", [m.MIN_STAMP_NS, m.MAX_STAMP_NS])
def test_both_bounds_of_the_time_window_decode(stamp):
    name = "netrobot.PersonTrack"
    sample = codec.decode_json(_with(name, stamp_ns=stamp), name)
    assert sample.stamp_ns == stamp


@pytest.mark.parametrize("frame_id", ["", "k", "kinect-12", "abc"])
def test_cdr_image_matches_an_independent_ros2_decoder(frame_id):
    """(Up to 2038: ROS 2's seconds are int32, ours the same bytes read as unsigned.)"""
    pixels = np.random.default_rng(1).integers(0, 4000, (5, 7), dtype=np.uint16)
    data = cdr.encode_image(
        cdr.Image(1_700_000_000_123_456_789, frame_id, 5, 7, "16UC1", 14, pixels.tobytes())
    )
    ref = generate_dynamic(cdr.SCHEMA_NAME, cdr.SCHEMA_TEXT.decode())[cdr.SCHEMA_NAME](data)
    assert ref.header.frame_id == frame_id
    assert (ref.header.stamp.sec, ref.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert (ref.height, ref.width, ref.encoding, ref.step) == (5, 7, "16UC1", 14)
    assert bytes(ref.data) == pixels.tobytes()
    ours = cdr.decode_image(data)
    assert (ours.frame_id, ours.stamp_ns, bytes(ours.data)) == (
        frame_id,
        1_700_000_000_123_456_789,
        pixels.tobytes(),
    )


@pytest.mark.parametrize("stamp", [m.MIN_STAMP_NS, 2**31 * 10**9 + 5, m.MAX_STAMP_NS])
def test_cdr_image_stamps_every_time_the_schemas_allow(stamp):
    data = cdr.encode_image(cdr.Image(stamp, "k", 1, 1, "16UC1", 2, b"\0\0"))
    assert cdr.decode_image(data).stamp_ns == stamp
