"""Replay timing, filters and loops against a subscriber on a second peer."""

import time

from samples import EXAMPLES

from netrobot import codec
from netrobot.recording.channels import to_entry
from netrobot.recording.player import Pacer, Player, PlayOptions
from netrobot.recording.writer import RecordingWriter

T0 = 1_800_000_000 * 10**9


def _recording(path, offsets_s, topic="netrobot/test/robot/state/r"):
    wire = codec.encode(EXAMPLES["netrobot.RobotState"])
    with RecordingWriter(path, site="test") as writer:
        for dt in offsets_s:
            t = T0 + int(dt * 1e9)
            writer.write(to_entry(topic, wire.payload, wire.encoding, None, t), t)
    return path


def test_pacer_is_pure_timing():
    pacer = Pacer(2.0)
    assert pacer.delay(T0, now=100.0) == 0.0
    assert abs(pacer.delay(T0 + 10**9, now=100.1) - 0.4) < 1e-9
    assert Pacer(0).delay(T0 + 10**12, now=5.0) == 0.0


def _arrivals(peers, paths, options):
    player_peer, sub_peer = peers
    got = []
    sub = sub_peer.declare_subscriber(
        "netrobot/**", lambda s: got.append((time.monotonic(), str(s.key_expr)))
    )
    time.sleep(0.1)
    stats = Player(player_peer, paths, options).run()
    time.sleep(0.1)
    sub.undeclare()
    return got, stats


def test_replay_reproduces_inter_sample_timing(zenoh_peers, tmp_path):
    offsets = [0, 0.05, 0.06, 0.3, 0.55, 0.56, 0.8]
    path = _recording(tmp_path / "t.mcap", offsets)
    got, stats = _arrivals(zenoh_peers(2), [path], PlayOptions(rate=1.0))
    assert stats.published == len(offsets) == len(got)
    errors = [abs((t - got[0][0]) - dt) for (t, _), dt in zip(got, offsets, strict=True)]
    assert max(errors) < 0.02, errors
    got2, _ = _arrivals(zenoh_peers(2), [path], PlayOptions(rate=2.0))
    assert abs((got2[-1][0] - got2[0][0]) - 0.4) < 0.02


def test_start_end_topics_loop_and_merge(zenoh_peers, tmp_path):
    a = _recording(tmp_path / "a.mcap", [0, 1, 2, 3], topic="netrobot/test/robot/state/a")
    b = _recording(tmp_path / "b.mcap", [0.5, 1.5, 2.5], topic="netrobot/test/robot/state/b")
    peers = zenoh_peers(2)
    got, _ = _arrivals(peers, [a, b], PlayOptions(rate=0))
    assert [k[-1] for _, k in got] == list("abababa")
    got, _ = _arrivals(
        peers, [a, b], PlayOptions(rate=0, start_ns=T0 + 10**9, end_ns=T0 + 2 * 10**9)
    )
    assert [k[-1] for _, k in got] == list("ab")
    got, _ = _arrivals(peers, [a, b], PlayOptions(rate=0, topics=("**/state/b",)))
    assert [k[-1] for _, k in got] == list("bbb")
    player = Player(peers[0], [b], PlayOptions(rate=0, loop=True))
    stats = player.run(should_stop=lambda: player.stats.published >= 9)
    assert stats.loops >= 2 and stats.published == 9


def _payloads(peers, path, options):
    player_peer, sub_peer = peers
    got = []
    sub = sub_peer.declare_subscriber("netrobot/**", lambda s: got.append(s.payload.to_bytes()))
    time.sleep(0.1)
    stats = Player(player_peer, [path], options).run()
    time.sleep(0.1)
    sub.undeclare()
    return got, stats


def test_invalid_samples_are_skipped_unless_asked_for(zenoh_peers, tmp_path):
    """Each channel is routed once: valid ones published, invalid ones skipped or sent raw."""
    path = tmp_path / "mixed.mcap"
    wire = codec.encode(EXAMPLES["netrobot.RobotState"])
    sent = [wire.payload if i % 2 else b"{broken" for i in range(6)]
    with RecordingWriter(path, site="test") as writer:
        for i, payload in enumerate(sent):
            t = T0 + i * 10**6
            entry = to_entry("netrobot/test/robot/state/r", payload, wire.encoding, None, t)
            writer.write(entry, t)
    peers = zenoh_peers(2)
    got, stats = _payloads(peers, path, PlayOptions(rate=0))
    assert got == [wire.payload] * 3 and stats.skipped_invalid == 3
    got, stats = _payloads(peers, path, PlayOptions(rate=0, include_invalid=True))
    assert got == sent and stats.published == 6 and stats.skipped_invalid == 0
