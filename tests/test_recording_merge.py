"""netrobot merge: a central and a per-host buffer recording of one bus become one file in
which every sample is exactly once, in log-time order, with schemas, channels and gaps kept."""

import json
import subprocess
import sys

import msgspec
import numpy as np
import pytest
from click.testing import CliRunner
from helpers import wait_until
from mcap.reader import make_reader
from mcap_core import check_with_mcap_core
from samples import EXAMPLES, HEADER

from netrobot import codec, keys
from netrobot import messages as m
from netrobot.bus.pubsub import SamplePublisher
from netrobot.cli import cli
from netrobot.errors import RecordingError
from netrobot.recording.channels import to_entry
from netrobot.recording.merge import (
    MERGE_META,
    Logged,
    MergeStats,
    merge_entries,
    merge_files,
    read_entries,
    sequence_gaps,
)
from netrobot.recording.reader import read_messages
from netrobot.recording.recorder import GAP_META, Recorder, RecorderConfig, read_link_gaps
from netrobot.recording.writer import RecordingWriter

SITE = "merge"
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
TRACK = keys.key("perception", "track", 1, site=SITE)
DEPTH = keys.key("perception", "depth", "k1", site=SITE)
HEALTH = keys.key("system", "health", "buffer-1", site=SITE)


def _track(seq: int, source: str = "tracker-1") -> codec.Wire:
    track = msgspec.structs.replace(
        EXAMPLES["netrobot.PersonTrack"], seq=seq, source=source, stamp_ns=T0 + seq * 10 * MS
    )
    return codec.encode(track)


def _depth(seq: int) -> codec.Wire:
    header = m.DepthFrame(**{**HEADER, "seq": seq, "source": "k1", "stamp_ns": T0 + seq * MS},
                          width=8, height=8)
    return codec.encode_depth(header, np.full((8, 8), 1000 + seq, dtype=np.uint16))


def _put(writer: RecordingWriter, key: str, wire: codec.Wire, log_ns: int) -> None:
    writer.write(to_entry(key, wire.payload, wire.encoding, wire.attachment, log_ns), log_ns)


def _write_pair(tmp_path):
    """The central recorder lost its link for track seqs 60..79; the buffer started at 40."""
    central = RecordingWriter(tmp_path / "central.mcap", site=SITE, metadata={"recorder": "c"})
    buffer = RecordingWriter(tmp_path / "buffer.mcap", site=SITE, metadata={"recorder": "b"})
    expected = []  # (topic, payload) of every distinct sample, in log-time order
    with central, buffer:
        central.add_metadata(GAP_META, {"recorder": "c", "gap": "1", "state": "closed",
                                        "since_ns": str(T0 + 595 * MS),
                                        "until_ns": str(T0 + 795 * MS),
                                        "reason": "link_lost", "ended_by": "link_restored"})
        for seq in range(100):
            wire, log = _track(seq), T0 + seq * 10 * MS
            if seq < 60 or seq >= 80:
                _put(central, TRACK, wire, log + MS)
            if seq >= 40:
                _put(buffer, TRACK, wire, log + 2 * MS)  # the other host hears it a bit later
            expected.append((TRACK, wire.payload))
            if seq == 50:  # a second publisher on the same key with the same seq: not a copy
                other = _track(seq, source="tracker-2")
                _put(central, TRACK, other, log + 3 * MS)
                _put(buffer, TRACK, other, log + 4 * MS)
                expected.append((TRACK, other.payload))
            if seq % 10 == 0:
                depth = _depth(seq // 10)
                _put(central, DEPTH, depth, log + 5 * MS)
                _put(buffer, DEPTH, depth, log + 5 * MS)
                expected.append((DEPTH, depth.payload))
            if seq % 25 == 0:  # only the buffer host hears its own recorder's health
                health = codec.encode(msgspec.structs.replace(
                    EXAMPLES["netrobot.ServiceHealth"], seq=seq, stamp_ns=log))
                _put(buffer, HEALTH, health, log + 6 * MS)
                expected.append((HEALTH, health.payload))
        bad_log = T0 + 999 * MS  # an invalid sample, recorded raw by the central one only
        central.write(to_entry(TRACK, b"{oops", _track(0).encoding, None, bad_log), bad_log)
        expected.append((TRACK, b"{oops"))
    return central.paths[0], buffer.paths[0], expected


def test_merge_keeps_every_sample_once_in_time_order(tmp_path):
    central, buffer, expected = _write_pair(tmp_path)
    out = tmp_path / "merged.mcap"
    ticks = []
    report = merge_files([central, buffer], out, progress=ticks.append)

    merged = list(read_messages([out]))
    assert sorted((msg.topic, msg.wire().payload) for msg in merged) == sorted(expected)
    assert len(merged) == len(expected) == report.stats.written
    assert [msg.log_ns for msg in merged] == sorted(msg.log_ns for msg in merged)
    inputs = sum(1 for _ in read_messages([central, buffer]))
    assert report.stats.read == inputs == sum(ticks)
    assert report.stats.duplicates == inputs - len(expected)
    depth = [msg for msg in merged if msg.topic == DEPTH]
    header, pixels = codec.decode(depth[3].wire(), key=DEPTH)
    assert header.seq == 3 and header.source == "k1" and int(pixels[0, 0]) == 1003
    assert [msg.invalid_reason for msg in merged if msg.invalid_reason] == ["bad_json"]

    # the mcap library reads it too: one channel per key and kind, one schema per type
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(expected)
        topics = sorted(c.topic for c in summary.channels.values())
        assert topics == sorted([TRACK, TRACK, DEPTH, HEALTH])  # track: valid and invalid
        assert sorted(s.name for s in summary.schemas.values()) == [
            "netrobot.PersonTrack", "netrobot.ServiceHealth", "sensor_msgs/msg/Image"]
        assert sum(1 for _ in reader.iter_messages()) == len(expected)
        metadata = {r.name: r.metadata for r in reader.iter_metadata()}
    assert metadata[MERGE_META]["duplicates"] == str(report.stats.duplicates)
    assert metadata["netrobot"]["merged_from"] == "central.mcap,buffer.mcap"

    [gap] = read_link_gaps([out])  # the central recorder's link gap is kept
    assert gap.recorder == "c" and gap.duration_s == pytest.approx(0.2)
    assert sequence_gaps(read_messages([central]))[TRACK].missing == 20
    after = sequence_gaps(read_messages([out]))
    assert after[TRACK].missing == 0 and after[TRACK].publishers == 2
    assert after[DEPTH].missing == 0


def test_merged_file_reads_in_the_typescript_reader(tmp_path):
    central, buffer, expected = _write_pair(tmp_path)
    merge_files([central, buffer], tmp_path / "merged.mcap")
    [js] = check_with_mcap_core(tmp_path / "merged.mcap")
    assert js["ok"], js
    assert js["messageCount"] == len(expected) == int(js["statisticsMessageCount"])


def test_merge_entries_core_dedupes_within_the_window_only(tmp_path):
    central, buffer, _ = _write_pair(tmp_path)
    a, b = list(read_entries(central)), list(read_entries(buffer))
    stats = MergeStats()
    out = list(merge_entries([a, b], stats=stats))
    assert stats.read == len(a) + len(b) and stats.written == len(out)
    assert [x.log_ns for x in out] == sorted(x.log_ns for x in out)
    # the same sample seen again long after: a second sample (a replay), not a copy
    first = a[0]
    late = Logged(first.log_ns + 120 * 10**9, first.entry)
    assert len(list(merge_entries([[first], [late]], window_s=60))) == 2
    assert len(list(merge_entries([[first], [late]], window_s=200))) == 1
    # invalid samples have no header to trust: never merged
    invalid = [x for x in a if x.entry.channel.invalid]
    assert len(list(merge_entries([invalid, invalid]))) == 2 * len(invalid)


def test_merge_cli_and_bad_inputs(tmp_path):
    central, buffer, expected = _write_pair(tmp_path)
    out = tmp_path / "cli.mcap"
    result = CliRunner().invoke(cli, ["merge", str(central), str(buffer), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert f"{len(expected)} messages" in result.output and "duplicates dropped" in result.output
    info = json.loads(CliRunner().invoke(cli, ["info", "--json", str(out)]).output)
    assert info["message_count"] == len(expected) and len(info["link_gaps"]) == 1

    again = CliRunner().invoke(cli, ["merge", str(central), "-o", str(out)])
    assert again.exit_code == 2 and "refusing to overwrite" in again.output

    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n" * 10)
    with pytest.raises(RecordingError, match="not an MCAP recording"):
        merge_files([central, text], tmp_path / "x.mcap")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(central.read_bytes()[: central.stat().st_size // 2])
    with pytest.raises(RecordingError, match=r"truncated.*netrobot recover"):
        merge_files([truncated, buffer], tmp_path / "y.mcap")
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "y.mcap").exists()
    assert not list(tmp_path.glob(".*.part")), "no temporary file left behind"

    proc = subprocess.run(
        [sys.executable, "-m", "netrobot", "merge", str(truncated), "-o", str(tmp_path / "z")],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2 and proc.stderr.startswith("error: ")
    assert "truncated" in proc.stderr and "recover" in proc.stderr


def test_merge_two_real_recorders_overlapping_in_time(zenoh_peers, tmp_path):
    """A central recorder for the whole run and a buffer recorder for the middle of it."""
    central_peer, buffer_peer, publisher_peer = zenoh_peers(3, site=SITE)
    key = keys.key("robot", "state", "r", site=SITE)
    config = lambda name: RecorderConfig(output=tmp_path / f"{name}.mcap",  # noqa: E731
                                         key_exprs=(keys.site_root(SITE),))
    central = Recorder(central_peer, config("central"), site=SITE, instance="central")
    buffer = Recorder(buffer_peer, config("buffer"), site=SITE, instance="buffer")
    pub = SamplePublisher(publisher_peer, key, m.RobotState.schema_name, source="r")
    state = EXAMPLES["netrobot.RobotState"]

    def publish(n: int, *recorders: Recorder) -> None:
        before = [r.counters["received"] for r in recorders]
        for _ in range(n):
            pub.put(state)
        wait_until(lambda: all(r.counters["received"] >= b + n
                               for r, b in zip(recorders, before, strict=True)),
                   timeout=20, what="recorders got the samples")

    central.start()
    assert pub.wait_for_subscribers(10)
    publish(40, central)
    buffer.start()
    wait_until(lambda: len(buffer._subscribers) == 1, what="buffer subscription")
    wait_until(lambda: len(publisher_peer.info.peers_zid()) == 2, what="mesh")
    publish(40, central, buffer)
    central.stop()
    publish(40, buffer)
    buffer.stop()

    out = tmp_path / "merged.mcap"
    report = merge_files([*central.writer.paths, *buffer.writer.paths], out)
    seqs = [msg.sequence for msg in read_messages([out]) if msg.topic == key]
    assert seqs == list(range(120))
    assert report.stats.duplicates >= 40
    assert read_link_gaps([out]) == []
