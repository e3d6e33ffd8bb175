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
    header = m.DepthFrame(**HEADER, width=6, height=4)
    pixels = np.arange(24, dtype=np.uint16).reshape(4, 6)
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
        m.DepthFrame(**HEADER, width=4, height=2), np.zeros((2, 4), np.uint16)
    )
    with pytest.raises(SampleError, match="header says 4x2x2"):
        codec.decode(codec.Wire(wire.payload[:-2], wire.encoding, wire.attachment))
    with pytest.raises(SampleError, match="shape"):
        codec.encode_depth(m.DepthFrame(**HEADER, width=4, height=2), np.zeros((3, 4), np.uint16))


@pytest.mark.parametrize("frame_id", ["", "k", "kinect-12", "abc"])
def test_cdr_image_matches_an_independent_ros2_decoder(frame_id):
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
