"""No sample stops the recorder: out-of-range stamps, schema-valid nonsense, a writer that
breaks. Each bad sample is kept raw and named; a broken writer says so at once and the
command exits non-zero (its supervisor then starts a fresh one)."""

import subprocess
import sys
import time

import msgspec
import numpy as np
import pytest
from helpers import wait_until
from mcap_core import check_with_mcap_core
from samples import EXAMPLES, HEADER

from netrobot import codec, keys
from netrobot import messages as m
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.recording.channels import to_entry
from netrobot.recording.reader import read_messages
from netrobot.recording.recorder import Recorder, RecorderConfig
from netrobot.recording.writer import RecordingWriter, RotationPolicy

SITE = "test"
YEAR_2065_NS = 3_000_000_000 * 10**9
DEPTH = codec.DEPTH_SCHEMA
DEPTH_ENCODING = codec.encoding_for(DEPTH)


def _raw(schema: str, **changes: object) -> tuple[bytes, str, bytes | None]:
    """The example sample of ``schema`` with ``changes``, as bytes on the bus (no check)."""
    if schema == DEPTH:
        header = {**msgspec.to_builtins(EXAMPLES[DEPTH]), "width": 8, "height": 8, **changes}
        size = header["width"] * header["height"] * 2 if isinstance(header["width"], int) else 8
        return bytes(size), DEPTH_ENCODING, msgspec.json.encode(header)
    body = {**msgspec.to_builtins(EXAMPLES[schema]), **changes}
    return msgspec.json.encode(body), codec.encoding_for(schema), None


def _markers(session, n: int) -> None:
    pub = SamplePublisher(session, keys.key("robot", "state", "marker", site=SITE),
                          m.RobotState.schema_name, source="marker")
    assert pub.wait_for_subscribers()
    for _ in range(n):
        pub.put(EXAMPLES["netrobot.RobotState"])


def _recorded(paths, key_part: str):
    return [msg for msg in read_messages(paths, include_invalid=True) if key_part in msg.topic]


def test_no_stamp_stops_the_recorder(zenoh_peers, tmp_path):
    """Every recorded kind stamped 2^64 - 1, 2^63 - 1 and in 2065: before, the first of them
    stopped the writer thread for good (health still ok, every later sample lost). Now the
    first two are outside the schemas' window, the third far ahead of the recorder's clock:
    all kept raw and counted, and the 200 samples after them recorded."""
    recorder_peer, publisher_peer, observer = zenoh_peers(3)
    health = []
    subscribe_samples(observer, keys.kind_expr("system", "health", site=SITE),
                      lambda _k, s: health.append(s))
    recorder = Recorder(recorder_peer, RecorderConfig(output=tmp_path / "stamps.mcap",
                                                      key_exprs=(keys.site_root(SITE),)),
                        site=SITE, health_period_s=0.2)
    poison = {2**64 - 1: "schema", 2**63 - 1: "schema", YEAR_2065_NS: "clock"}
    with recorder:
        _markers(publisher_peer, 1)  # the route exists
        for (domain, kind), schema in keys.KINDS.items():
            key = keys.key(domain, kind, "poisoned", site=SITE)
            for stamp in poison:
                payload, encoding, attachment = _raw(schema, stamp_ns=stamp)
                publisher_peer.put(key, payload, encoding=encoding, attachment=attachment)
        _markers(publisher_peer, 200)
        wait_until(lambda: recorder.counters["recorded"] >= 201 + 3 * len(keys.KINDS),
                   what="everything written")
        wait_until(lambda: any(h.counters.get("invalid.clock") == len(keys.KINDS)
                               and h.counters.get("invalid.schema") == 2 * len(keys.KINDS)
                               for h in health), what="health showing the refusals")
        assert recorder.status()[0] == "ok"
    paths = recorder.writer.paths
    markers = _recorded(paths, "/robot/state/marker")
    assert [msg.invalid_reason for msg in markers] == [None] * 201
    assert [msg.sequence for msg in markers] == [0, *range(200)]  # two publishers
    poisoned = _recorded(paths, "/poisoned")
    assert len(poisoned) == 3 * len(keys.KINDS)
    for msg in poisoned:  # kept byte for byte, with the reason
        stamp = msgspec.json.decode(msg.wire().attachment or msg.wire().payload)["stamp_ns"]
        assert msg.invalid_reason == poison[stamp], msg.topic
    [js] = check_with_mcap_core(*paths)
    assert js["ok"], js


@pytest.mark.parametrize("stamp", [m.MIN_STAMP_NS, m.MAX_STAMP_NS])
def test_the_writer_takes_every_time_the_schemas_allow(tmp_path, stamp):
    """At both ends of the window, every kind (a depth frame's CDR stamp included) is written
    and read back with its stamp, by our reader and @mcap/core."""
    path = tmp_path / "bounds.mcap"
    with RecordingWriter(path, site=SITE) as writer:
        for (domain, kind), schema in keys.KINDS.items():
            payload, encoding, attachment = _raw(schema, stamp_ns=stamp)
            entry = to_entry(keys.key(domain, kind, "x", site=SITE), payload, encoding,
                             attachment, stamp)
            assert entry.channel.invalid is None, schema
            writer.write(entry, stamp)
    messages = list(read_messages([path], include_invalid=True))
    assert len(messages) == len(keys.KINDS)
    for msg in messages:
        assert msg.invalid_reason is None and msg.log_ns == msg.publish_ns == stamp
        wire = msg.wire()
        decoded = codec.decode(wire, key=msg.topic)
        header = decoded[0] if isinstance(decoded, tuple) else decoded
        assert header.stamp_ns == stamp, msg.topic
    [js] = check_with_mcap_core(path)
    assert js["ok"], js


def test_schema_valid_nonsense_is_recorded_as_invalid_by_name(zenoh_peers, tmp_path):
    """What used to be recorded as valid (each named in issue 23), and the reason each is
    kept raw under now."""
    recorder_peer, publisher_peer = zenoh_peers(2)
    track_key = keys.key("perception", "track", 7, site=SITE)
    utterance_key = keys.key("speech", "utterance", "phone-1", site=SITE)
    depth_key = keys.key("perception", "depth", "k1", site=SITE)
    state = _raw(m.RobotState.schema_name)
    track = m.PersonTrack.schema_name
    utterance = m.AsrUtterance.schema_name
    pixels8, _, header8 = _raw(DEPTH)
    cases = [  # (what, key, (payload, encoding, attachment), reason)
        *[("another schema on a track key", track_key, state, "wrong_schema")] * 600,
        ("x = 1e308", track_key, _raw(track, x=1e308), "schema"),
        ("vy = -1e308", track_key, _raw(track, vy=-1e308), "schema"),
        ("a track id of 2^70", track_key, _raw(track, track_id=2**70), "schema"),
        ("a 2x2 depth frame", depth_key, _raw(DEPTH, width=2, height=2), "schema"),
        ("an unknown depth encoding", depth_key, _raw(DEPTH, encoding="32FC1"), "schema"),
        ("depth under another Zenoh encoding", depth_key,
         (pixels8, "text/plain;netrobot.DepthFrame", header8), "bad_encoding"),
        ("depth of the wrong size", depth_key, (pixels8[:-2], DEPTH_ENCODING, header8),
         "depth_size"),
        ("a key ending in a newline", track_key + "\n", _raw(track), "bad_key"),
        ("a language ending in a newline", utterance_key,
         _raw(utterance, language="en-US\n"), "schema"),
        ("an id with a control character", utterance_key,
         _raw(utterance, utterance_id="u\x1b[2J"), "schema"),
    ]
    recorder = Recorder(recorder_peer, RecorderConfig(output=tmp_path / "nonsense.mcap",
                                                      key_exprs=(keys.site_root(SITE),)),
                        site=SITE)
    with recorder:
        _markers(publisher_peer, 1)
        for _, key, (payload, encoding, attachment), _ in cases:
            publisher_peer.put(key, payload, encoding=encoding, attachment=attachment)
        _markers(publisher_peer, 1)
        wait_until(lambda: recorder.counters["recorded"] >= len(cases) + 2,
                   what="everything written")
        counts = recorder.counters.snapshot()
    expected: dict[str, int] = {}
    for *_, reason in cases:
        expected[f"invalid.{reason}"] = expected.get(f"invalid.{reason}", 0) + 1
    assert {k: v for k, v in counts.items() if k.startswith("invalid.")} == expected
    recorded = [msg for msg in read_messages(recorder.writer.paths, include_invalid=True)
                if "/robot/state/" not in msg.topic]
    assert [(msg.topic, msg.invalid_reason) for msg in recorded] == [
        (key, reason) for _, key, _, reason in cases]
    assert [msg.wire().payload for msg in recorded] == [raw[0] for _, _, raw, _ in cases]


def test_a_broken_writer_says_so_at_once(zenoh_peers, tmp_path):
    """The next file of a rotation cannot be opened (a file of that name exists: recordings
    are never overwritten), so not even raw bytes can be written: the writer stops, the
    sample is counted dropped, health says error at once, and on_failure is called."""
    recorder_peer, publisher_peer, observer = zenoh_peers(3)
    (tmp_path / "rec_001.mcap").write_bytes(b"someone else's recording")
    health = []
    subscribe_samples(observer, keys.kind_expr("system", "health", site=SITE),
                      lambda _k, s: health.append((time.monotonic(), s)))
    failed = []
    config = RecorderConfig(output=tmp_path / "rec.mcap", key_exprs=(keys.site_root(SITE),),
                            rotation=RotationPolicy(max_duration_s=0.2), flush_interval_s=0.1)
    recorder = Recorder(recorder_peer, config, site=SITE, health_period_s=30.0,
                        on_failure=lambda exc: failed.append(time.monotonic()))
    with recorder:
        _markers(publisher_peer, 5)
        wait_until(lambda: recorder.counters["recorded"] == 5, what="the first file written")
        wait_until(lambda: recorder.writer.path is None, what="the first file rotated out")
        _markers(publisher_peer, 1)
        wait_until(lambda: failed, what="the writer's failure reported")
        assert "exists" in recorder.failure_reason
        wait_until(lambda: any(s.status == "error" for _, s in health), timeout=2,
                   what="an error health sample (not the 30 s period)")
        at, sample = next((t, s) for t, s in health if s.status == "error")
        assert at - failed[0] < 1.0 and "rec_001.mcap exists" in sample.message
        assert sample.counters["dropped.unwritable"] == 1
        assert recorder.status()[0] == "error"
    assert [msg.sequence for msg in read_messages([tmp_path / "rec.mcap"])
            if "/marker" in msg.topic] == list(range(5))  # the first file is whole


def test_the_record_command_exits_non_zero_when_its_writer_breaks(tmp_path):
    """Its first file rotates out after 0.2 s and the next cannot be opened: the first sample
    after that (its own health, a second in) stops the writer, and the command ends with a
    one-line error and exit code 2, for its supervisor to start a fresh recorder."""
    (tmp_path / "rec_001.mcap").write_bytes(b"in the way")
    proc = subprocess.run(
        [sys.executable, "-m", "netrobot", "record", f"netrobot/{SITE}/**", "-o",
         str(tmp_path / "rec.mcap"), "--max-duration-s", "0.2", "--flush-interval-s", "0.1",
         "-l", loopback_endpoint(), "--site", SITE, "--duration", "30"],
        capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "error: recorder stopped after" in proc.stderr
    assert "rec_001.mcap exists" in proc.stderr and "Traceback" not in proc.stderr


def test_depth_frames_stamped_after_2038_are_recorded(zenoh_peers, tmp_path):
    """The CDR image header's seconds, int32 in ROS 2, overflowed in 2038 and stopped the
    recorder; a frame stamped in 2065 (a recorder told to keep such stamps) is written."""
    recorder_peer, publisher_peer = zenoh_peers(2)
    config = RecorderConfig(output=tmp_path / "depth.mcap", key_exprs=(keys.site_root(SITE),),
                            max_ahead_s=100 * 365 * 86_400.0)
    recorder = Recorder(recorder_peer, config, site=SITE)
    with recorder:
        pub = SamplePublisher(publisher_peer, keys.key("perception", "depth", "k1", site=SITE),
                              DEPTH, source="k1")
        assert pub.wait_for_subscribers()
        pixels = np.arange(64, dtype=np.uint16).reshape(8, 8)
        pub.put_depth(m.DepthFrame(**{**HEADER, "stamp_ns": YEAR_2065_NS}, width=8, height=8),
                      pixels)
        _markers(publisher_peer, 3)
        wait_until(lambda: recorder.counters["recorded"] >= 4, what="written")
    [frame] = _recorded(recorder.writer.paths, "/perception/depth/k1")
    assert frame.invalid_reason is None and frame.publish_ns == YEAR_2065_NS
    header, got = codec.decode(frame.wire(), key=frame.topic)
    assert header.stamp_ns == YEAR_2065_NS and (got == pixels).all()
