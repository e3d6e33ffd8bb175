"""publishers -> recorder -> MCAP -> play -> second recorder, on real in-process Zenoh peers."""

import numpy as np
from helpers import wait_until
from samples import EXAMPLES, HEADER

from netrobot import keys
from netrobot import messages as m
from netrobot.bus.pubsub import Counters, SamplePublisher, subscribe_samples
from netrobot.cli.live import live_services
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.reader import read_messages
from netrobot.recording.recorder import Recorder, RecorderConfig

SITE = "test"


def _publish_mixed(session, n: int = 50) -> int:
    """Tracks, utterances and depth frames on several keys; returns samples published."""
    tracks = [
        SamplePublisher(
            session,
            keys.key("perception", "track", i, site=SITE),
            m.PersonTrack.schema_name,
            source="tracker-t",
        )
        for i in range(3)
    ]
    phone = SamplePublisher(
        session,
        keys.key("speech", "utterance", "phone-1", site=SITE),
        m.AsrUtterance.schema_name,
        source="asr-t",
    )
    depth = SamplePublisher(
        session,
        keys.key("perception", "depth", "k1", site=SITE),
        m.DepthFrame.schema_name,
        source="k1",
    )
    for pub in [*tracks, phone, depth]:
        assert pub.wait_for_subscribers()
    rng = np.random.default_rng(0)
    count = 0
    for i in range(n):
        for pub in tracks:
            pub.put(EXAMPLES["netrobot.PersonTrack"])
            count += 1
        if i % 5 == 0:
            phone.put(EXAMPLES["netrobot.AsrUtterance"])
            depth.put_depth(
                m.DepthFrame(**HEADER, width=64, height=48),
                rng.integers(500, 4000, (48, 64), dtype=np.uint16),
            )
            count += 2
    return count


def _robot_state_publisher(session) -> SamplePublisher:
    """A robot-state publisher that already reaches a subscriber."""
    pub = SamplePublisher(session, keys.key("robot", "state", "r", site=SITE),
                          m.RobotState.schema_name, source="r")
    assert pub.wait_for_subscribers()
    return pub


def _samples(paths, exclude_health=True):
    return [
        (msg.topic, msg.wire())
        for msg in read_messages(paths)
        if not (exclude_health and "/system/health/" in msg.topic)
    ]


def test_record_play_record_preserves_payloads_keys_and_order(zenoh_peers, tmp_path):
    recorder_peer, publisher_peer, player_peer = zenoh_peers(3)
    first = Recorder(
        recorder_peer,
        RecorderConfig(output=tmp_path / "first.mcap", key_exprs=(keys.site_root(SITE),)),
        site=SITE,
    )
    with first:
        wait_until(lambda: first._subscribers, what="recorder subscription")
        published = _publish_mixed(publisher_peer)
        wait_until(lambda: first.counters["received"] >= published, what="first recording")
    original = _samples(first.writer.paths)
    assert len(original) == published
    assert first.counters["dropped"] == 0

    second = Recorder(
        recorder_peer,
        RecorderConfig(output=tmp_path / "second.mcap", key_exprs=(keys.site_root(SITE),)),
        site=SITE,
        instance="second",
    )
    with second:
        options = PlayOptions(
            rate=0, topics=(f"netrobot/{SITE}/perception/**", f"netrobot/{SITE}/speech/**")
        )
        stats = Player(player_peer, first.writer.paths, options).run()
        assert stats.published == published
        wait_until(lambda: second.counters["received"] >= published + 0, what="second recording")
    replayed = _samples(second.writer.paths)
    assert [k for k, _ in replayed] == [k for k, _ in original]
    assert [(w.payload, w.encoding, w.attachment) for _, w in replayed] == [
        (w.payload, w.encoding, w.attachment) for _, w in original
    ]


def test_malformed_samples_are_recorded_raw_counted_and_crash_nothing(zenoh_peers, tmp_path):
    recorder_peer, publisher_peer, consumer_peer = zenoh_peers(3)
    consumer_counts = Counters()
    decoded = []
    subscribe_samples(
        consumer_peer,
        keys.kind_expr("perception", "track", site=SITE),
        lambda key, s: decoded.append(s),
        counters=consumer_counts,
    )
    recorder = Recorder(
        recorder_peer,
        RecorderConfig(output=tmp_path / "bad.mcap", key_exprs=(keys.site_root(SITE),)),
        site=SITE,
    )
    bad = [
        (b"{not json", "application/json;netrobot.PersonTrack", "bad_json"),
        (b'{"track_id": "x"}', "application/json;netrobot.PersonTrack", "schema"),
        (b"\x00" * (2 << 20), "application/json;netrobot.PersonTrack", "oversized"),
        (b"[1, 2]", "application/json;netrobot.Unknown", "unknown_schema"),
    ]
    with recorder:
        wait_until(lambda: recorder._subscribers, what="subscription")
        key = keys.key("perception", "track", 9, site=SITE)
        good = SamplePublisher(publisher_peer, key, m.PersonTrack.schema_name, source="t")
        assert good.wait_for_subscribers()
        wait_until(lambda: len(list(consumer_peer.info.peers_zid())) == 2, what="mesh")
        for payload, encoding, _ in bad:
            publisher_peer.put(key, payload, encoding=encoding)
        good.put(EXAMPLES["netrobot.PersonTrack"])

        def all_invalid_counted() -> bool:
            counts = recorder.counters.snapshot()
            return sum(v for k, v in counts.items() if k.startswith("invalid.")) == len(bad)

        wait_until(all_invalid_counted, what="every bad sample counted")
        wait_until(lambda: len(decoded) == 1, what="consumer")
        counts = recorder.counters.snapshot()
        assert recorder.status()[0] == "ok"
    for _, _, reason in bad:
        assert counts[f"invalid.{reason}"] == 1
        assert consumer_counts[f"invalid.{reason}"] == 1
    assert consumer_counts["received"] == 1
    recorded = [msg for msg in read_messages(recorder.writer.paths) if msg.topic == key]
    assert [msg.invalid_reason for msg in recorded] == [r for *_, r in bad] + [None]
    assert [msg.wire().payload for msg in recorded[:-1]] == [p for p, *_ in bad]


def test_services_announce_liveliness_and_health(zenoh_peers, tmp_path):
    service_peer, observer = zenoh_peers(2)
    health = []
    subscribe_samples(
        observer, keys.kind_expr("system", "health", site=SITE), lambda key, s: health.append(s)
    )
    recorder = Recorder(
        service_peer,
        RecorderConfig(output=tmp_path),
        site=SITE,
        instance="rec-live",
        health_period_s=0.1,
    )
    with recorder:
        wait_until(
            lambda: (
                live_services(observer, SITE) == [f"netrobot/{SITE}/system/alive/recorder/rec-live"]
            ),
            what="liveliness",
        )
        wait_until(lambda: health, what="health sample")
    wait_until(lambda: live_services(observer, SITE) == [], what="token gone after stop")
    assert health[0].service == "recorder" and health[0].instance == "rec-live"
    assert {"received", "dropped", "late_after_stop"} <= set(health[-1].counters)


def test_queue_overflow_drops_are_counted_reported_and_written(zenoh_peers, tmp_path):
    recorder_peer, publisher_peer = zenoh_peers(2)
    config = RecorderConfig(
        output=tmp_path / "drops.mcap", key_exprs=(keys.site_root(SITE),), max_queue=4
    )
    recorder = Recorder(recorder_peer, config, site=SITE)
    with recorder:
        wait_until(lambda: recorder._subscribers, what="subscription")
        pub = _robot_state_publisher(publisher_peer)
        for _ in range(3000):
            pub.put(EXAMPLES["netrobot.RobotState"])
        wait_until(lambda: recorder.counters["received"] + recorder.counters["dropped"] >= 3000)
        status, message = recorder.status()
    dropped = recorder.counters["dropped"]
    assert dropped > 0 and status == "degraded" and str(dropped) in message
    from netrobot.recording.summary import summarize

    summary = summarize(recorder.writer.paths)
    assert summary.drops == dropped
    recorded = sum(c.count for c in summary.channels if c.topic.endswith("/robot/state/r"))
    assert recorded + dropped == 3000


def test_stop_while_samples_arrive_loses_nothing(zenoh_peers, tmp_path):
    """Every sample counted as received is in the file, even when stop() races arrivals."""
    import threading

    recorder_peer, publisher_peer = zenoh_peers(2)
    recorder = Recorder(
        recorder_peer,
        RecorderConfig(output=tmp_path / "race.mcap", key_exprs=(keys.site_root(SITE),)),
        site=SITE,
    )
    recorder.start()
    wait_until(lambda: recorder._subscribers, what="subscription")
    pub = _robot_state_publisher(publisher_peer)
    stop = threading.Event()

    def flood():
        while not stop.is_set():
            pub.put(EXAMPLES["netrobot.RobotState"])

    thread = threading.Thread(target=flood)
    thread.start()
    wait_until(lambda: recorder.counters["received"] > 2000, what="traffic")
    recorder.stop()
    stop.set()
    thread.join()
    in_file = sum(
        1 for msg in read_messages(recorder.writer.paths) if msg.topic.endswith("/robot/state/r")
    )
    assert in_file == recorder.counters["received"] == recorder.counters["recorded"]
