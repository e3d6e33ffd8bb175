"""Batch perception matches the live services: the same recording of two ceiling sensors'
depth, replayed into detector and tracker services on the bus and run through ``netrobot
perceive`` (detectors in worker processes), gives the same detections and the same tracks."""

import math
import subprocess
import sys
import time
from collections import defaultdict

import msgspec
import pytest
from helpers import wait_until

from netrobot import codec, keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.clock import ServiceClock
from netrobot.messages import DepthFrame, PersonDetections, PersonTrack
from netrobot.perception.detector import PersonDetector
from netrobot.perception.services import DetectorService, TrackerService
from netrobot.perception.stream import tracker_for
from netrobot.recording.channels import to_entry
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.reader import read_messages
from netrobot.recording.writer import RecordingWriter
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import load_site, write_site
from netrobot.sim.depth import DepthNoise, DepthRenderer, PersonPose

FULL = load_site("camera-shop")
SHOP = msgspec.structs.replace(FULL, name="perceive-test", sensors=FULL.sensors[5:7])
T0 = 1_750_000_000 * 10**9
RATE_HZ = 30.0
OFFSET_NS = 9_000_000
"""The second sensor's frames come 9 ms after the first's (cameras are not synchronised)."""
REPLAY_RATE = 0.25


def _walk(i: int) -> list[PersonPose]:
    """One person walking across both sensors' views (from frame 40 on)."""
    if i < 40:
        return []  # the empty shop first: the detectors learn it
    s = (i - 40) / 80
    a, b = SHOP.sensors
    return [PersonPose(a.x + s * (b.x - a.x), a.y + 0.2 + s * (b.y - a.y), 0.0, 1.7, 0.44)]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("perceive") / "depth.mcap"
    renderers = [DepthRenderer(SHOP, s, seed=3 + k, noise=DepthNoise(frame_drop=0.0))
                 for k, s in enumerate(SHOP.sensors)]
    with RecordingWriter(path, site=SHOP.name) as writer:
        for i in range(120):
            for k, renderer in enumerate(renderers):
                sensor = renderer.sensor
                stamp = T0 + round(i / RATE_HZ * 1e9) + k * OFFSET_NS
                wire = codec.encode_depth(
                    DepthFrame(stamp_ns=stamp, frame_id=sensor.id, source=sensor.id, seq=i,
                               width=sensor.width, height=sensor.height),
                    renderer.render(_walk(i)))
                key = keys.key("perception", "depth", sensor.id, site=SHOP.name)
                writer.write(to_entry(key, wire.payload, wire.encoding, wire.attachment, stamp),
                             stamp)
    return path


@pytest.fixture(scope="module")
def perceived(recording, tmp_path_factory):
    site_file = write_site(SHOP, tmp_path_factory.mktemp("site") / "site.yaml")
    out = recording.with_name("perceived.mcap")
    proc = subprocess.run([sys.executable, "-m", "netrobot", "perceive", str(recording), "-o",
                           str(out), "--workers", "2", "--site", str(site_file),
                           "--frame-rate", str(RATE_HZ)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "240 depth frames detected" in proc.stderr and "2 processes" in proc.stderr
    samples = defaultdict(list)
    for msg in read_messages([out]):
        sample = codec.decode(msg.wire(), key=msg.topic) if "depth" not in msg.topic else None
        samples["/".join(msg.topic.split("/")[2:4])].append(sample)
    return samples


@pytest.fixture(scope="module")
def live(recording):
    from netrobot.bus.local import local_peers

    with local_peers(3, site=SHOP.name) as (player_peer, service_peer, viewer_peer):
        return _replay_live(recording, player_peer, service_peer, viewer_peer)


def _replay_live(recording, player_peer, service_peer, viewer_peer):
    got: dict[str, list] = defaultdict(list)
    for kind in ("detections", "track"):
        subscribe_samples(viewer_peer, keys.kind_expr("perception", kind, site=SHOP.name),
                          lambda key, s, kind=kind: got[kind].append(s))
    replay = ServiceClock(speed=REPLAY_RATE)
    detectors = [DetectorService(service_peer, PersonDetector(
        camera=CameraModel.from_sensor(s), sensor_id=s.id), sensor_id=s.id, site=SHOP.name,
        clock=replay) for s in SHOP.sensors]
    tracker = TrackerService(service_peer, tracker_for(SHOP, RATE_HZ), site=SHOP.name,
                             clock=replay)
    with detectors[0], detectors[1], tracker:
        for s in SHOP.sensors:  # every detector's subscription has reached the player's peer
            probe = SamplePublisher(player_peer, keys.key("perception", "depth", s.id,
                                                          site=SHOP.name),
                                    DepthFrame.schema_name, source="test")
            assert probe.wait_for_subscribers(), f"no detector follows {s.id}"
            probe.undeclare()
        stats = Player(player_peer, [recording], PlayOptions(rate=REPLAY_RATE)).run()
        assert stats.published == 240
        wait_until(lambda: len(got["detections"]) >= 240, timeout=120, what="live detections")
        time.sleep(0.5)
        dropped = sum(d.counters["dropped"] for d in detectors)
    return got, dropped


def test_perceive_detects_what_the_live_detectors_detect(perceived, live):
    got, dropped = live
    assert dropped == 0, "a live detector shed frames: the comparison needs every frame"
    batch = {(d.sensor_id, d.stamp_ns): d.detections for d in perceived["perception/detections"]}
    online = {(d.sensor_id, d.stamp_ns): d.detections for d in got["detections"]}
    assert batch == online
    assert sum(len(d) for d in batch.values()) > 50


def test_perceive_tracks_what_the_live_tracker_tracks(perceived, live):
    got, _ = live
    batch = [t for t in perceived["perception/track"] if isinstance(t, PersonTrack)]
    online = got["track"]
    confirmed = {t.track_id for t in batch if t.state == "confirmed"}
    assert confirmed == {t.track_id for t in online if t.state == "confirmed"}
    assert len(confirmed) == 1  # one person, one track, through the overlap
    by_key = {(t.track_id, t.stamp_ns): t for t in online}
    common = [(t, by_key[t.track_id, t.stamp_ns]) for t in batch
              if (t.track_id, t.stamp_ns) in by_key]
    # the bus may deliver the two sensors' detections of one moment in either order, which
    # moves the publishing throttle (one sample per track per 30 ms) by a frame now and then
    assert len(common) >= 0.8 * len(batch)
    assert max(math.dist((a.x, a.y), (b.x, b.y)) for a, b in common) < 0.01
    assert all(a.state == b.state for a, b in common)
    for t in batch:  # every batch sample has a live one of the same moment, give or take
        near = min(online, key=lambda o: abs(o.stamp_ns - t.stamp_ns))
        assert abs(near.stamp_ns - t.stamp_ns) <= 40_000_000
        assert math.dist((near.x, near.y), (t.x, t.y)) < 0.05


def test_the_perceived_recording_keeps_what_it_read(perceived):
    assert not [k for k in perceived if k.startswith("truth/")]
    assert set(perceived) == {"perception/depth", "perception/detections", "perception/track"}
    assert all(isinstance(d, PersonDetections) for d in perceived["perception/detections"])
