"""Tracking benchmark: simulated ceiling depth -> per-sensor detectors -> one tracker.

Scenes of the default shop (12 Kinect v2 at 3 m) with up to ``--people`` people (one
customer-shopkeeper interaction plus browsers), rendered with Kinect noise and frame drops.

- Accuracy (offline, no bus): CLEAR MOT against ground truth with a 0.3 m match radius:
  ``mota``, ``rmse_m``, ``id_switches_per_10_person_min``; ``duplicate_tracks`` = confirmed
  tracks that shadow a person (with nobody else within 0.6 m) whom another track already
  follows (what sensor overlaps cause when fusion fails); ``close_pairs_detected`` of
  ``close_pairs_total`` = pairs of people standing 40 cm apart (under a sensor and in an
  overlap) where both are tracked.
- Cost: ``cpu_ms_per_frame`` = detector + tracker time per sensor frame on this thread, and
  ``sensors_per_core_at_30fps`` = 1000 / (30 x that).
- Latency over the bus: depth frames published on a loopback Zenoh peer, a DetectorService
  and the TrackerService on another, tracks received on a third: ``latency_p99_ms`` = track
  receive time - frame stamp, beside ``bus_latency_p99_ms`` of the same frames published
  straight to a subscriber (the raw bus) in the same run.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

import numpy as np

from netrobot import keys
from netrobot.bus.local import local_peers
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.messages import DepthFrame, PersonTrack
from netrobot.perception.detector import PersonDetector
from netrobot.perception.metrics import clear_mot
from netrobot.perception.services import DetectorService, TrackerService
from netrobot.perception.tracker import Tracker
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import Site
from netrobot.sim.behaviour import browser, shop_day
from netrobot.sim.depth import DepthRenderer, PersonPose
from netrobot.sim.scenario import Scenario, load_scenario
from netrobot.sim.world import Simulation

RATE_HZ = 30.0
EPOCH_NS = 1_767_225_600 * 10**9


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def make_pipeline(scenario: Scenario, seed: int, *, installed: Site | None = None,
                  assumed: Site | None = None
                  ) -> tuple[list[DepthRenderer], list[PersonDetector]]:
    """Renderers from the ``installed`` poses (default: the site's), detectors that assume
    the ``assumed`` ones (default: the site's), sensor by sensor."""
    installed, assumed = installed or scenario.site, assumed or scenario.site
    renderers = [DepthRenderer(installed, s, seed=seed + i)
                 for i, s in enumerate(installed.sensors)]
    detectors = []
    for r, sensor in zip(renderers, assumed.sensors, strict=True):
        det = PersonDetector(camera=CameraModel.from_sensor(sensor), sensor_id=sensor.id)
        learn_empty_shop(det, r)
        detectors.append(det)
    return renderers, detectors


def learn_empty_shop(detector: PersonDetector, renderer: DepthRenderer) -> None:
    """The empty shop, as at installation: frames until the background is learned."""
    while not detector.ready:
        frame = renderer.render([])
        if frame is not None:
            detector.learn_background(frame)


def poses_of(frame) -> list[PersonPose]:
    return [PersonPose(p.x, p.y, p.heading, p.height_m, p.shoulder_width_m) for p in frame.people]


def crowd_scene(scenario: Scenario, seed: int, people: int, duration_s: float):
    sim = Simulation(scenario, seed=seed, dt=1 / RATE_HZ)
    sim.run_script(shop_day(sim, 1))
    for k in range(max(0, people - 2)):
        sim.run_script(_delayed(browser(sim, visits=3), 1.5 * k))
    return [f for _, f in zip(range(int(duration_s * RATE_HZ)), sim.frames(), strict=False)]


def _delayed(script, delay_s: float):
    yield delay_s
    yield from script


def track_offline(scenario: Scenario, frames, seed: int, *, installed: Site | None = None,
                  assumed: Site | None = None) -> dict[str, Any]:
    renderers, detectors = make_pipeline(scenario, seed, installed=installed, assumed=assumed)
    tracker = Tracker()
    gt_frames, hyp_frames, costs = [], [], []
    duplicates: set[int] = set()
    for frame in frames:
        stamp = EPOCH_NS + round(frame.t_s * 1e9)
        poses = poses_of(frame)
        found, spent, seen = [], 0.0, 0
        for r, det in zip(renderers, detectors, strict=True):
            pixels = r.render(poses)
            if pixels is None:
                continue  # dropped frame
            t0 = time.perf_counter()
            found += det.detect(pixels, stamp)
            spent += time.perf_counter() - t0
            seen += 1
        t0 = time.perf_counter()
        tracks = tracker.update(found, stamp)  # the frames of one instant, fused
        costs.append((spent + time.perf_counter() - t0) / max(seen, 1))
        confirmed = {t.track_id: (t.x, t.y) for t in tracks if t.state == "confirmed"}
        gt = {p.id: (p.x, p.y) for p in frame.people}
        gt_frames.append(gt)
        hyp_frames.append(confirmed)
        for gid, xy in gt.items():
            if any(math.dist(xy, other) < 0.6 for oid, other in gt.items() if oid != gid):
                continue  # two real people close together are not a duplicate
            near = sorted((math.dist(xy, h), tid) for tid, h in confirmed.items())
            duplicates.update(tid for d, tid in near[1:] if d < 0.3)
    mot = clear_mot(gt_frames, hyp_frames, 0.3)
    person_min = sum(len(g) for g in gt_frames) / RATE_HZ / 60
    cpu_ms = float(np.mean(costs)) * 1000
    return {
        "mota": round(mot.mota, 4), "rmse_m": round(mot.rmse_m, 4), "id_switches": mot.idsw,
        "person_minutes": round(person_min, 2),
        "id_switches_per_10_person_min": round(mot.idsw / person_min * 10, 3),
        "false_negatives": mot.fn, "false_positives": mot.fp,
        "duplicate_tracks": len(duplicates), "cpu_ms_per_frame": round(cpu_ms, 3),
        "sensors_per_core_at_30fps": round(1000 / RATE_HZ / cpu_ms, 2),
    }


def close_pairs(scenario: Scenario, seed: int) -> tuple[int, int]:
    """Two people 40 cm apart standing still, under a sensor and in an overlap."""
    renderers, detectors = make_pipeline(scenario, seed)
    spots = [(1.0, 1.15), (2.0, 1.15), (3.0, 3.3), (2.0, 2.2)]
    found = 0
    for cx, cy in spots:
        tracker = Tracker()
        pair = [PersonPose(cx - 0.2, cy, math.pi / 2, 1.70, 0.44),
                PersonPose(cx + 0.2, cy, math.pi / 2, 1.62, 0.42)]
        tracks = []
        for n in range(60):
            stamp = EPOCH_NS + round(n / RATE_HZ * 1e9)
            for r, det in zip(renderers, detectors, strict=True):
                pixels = r.render(pair)
                if pixels is not None:
                    tracks = tracker.update(det.detect(pixels, stamp), stamp)
        confirmed = [(t.x, t.y) for t in tracks if t.state == "confirmed"]
        if len(confirmed) == 2 and all(min(math.dist((p.x, p.y), c) for c in confirmed) < 0.15
                                       for p in pair):
            found += 1
    return found, len(spots)


def bus_latency(scenario: Scenario, seed: int, frames, sensor_index: int = 0) -> dict[str, float]:
    """Frame on the bus -> track on the bus, beside frame on the bus -> frame received."""
    renderer = DepthRenderer(scenario.site, scenario.site.sensors[sensor_index], seed=seed)
    sensor = renderer.sensor
    detector = PersonDetector(camera=CameraModel.from_sensor(sensor), sensor_id=sensor.id)
    learn_empty_shop(detector, renderer)
    site = scenario.site.name
    track_lat, raw_lat = [], []
    with local_peers(3, site=site) as (camera_peer, service_peer, viewer_peer):
        subscribe_samples(viewer_peer, keys.kind_expr("perception", "track", site=site),
                          lambda key, t: track_lat.append(time.time_ns() - t.stamp_ns)
                          if isinstance(t, PersonTrack) and t.state == "confirmed" else None)
        subscribe_samples(viewer_peer, keys.kind_expr("perception", "depth", site=site),
                          lambda key, d: raw_lat.append(time.time_ns() - d[0].stamp_ns))
        with DetectorService(service_peer, detector, sensor_id=sensor.id, site=site), \
                TrackerService(service_peer, Tracker(), site=site):
            pub = SamplePublisher(camera_peer, keys.key("perception", "depth", sensor.id,
                                                        site=site),
                                  DepthFrame.schema_name, source=sensor.id)
            pub.wait_for_subscribers()
            time.sleep(0.3)
            start = time.monotonic()
            for n, frame in enumerate(frames):
                pixels = renderer.render(poses_of(frame))
                if pixels is not None:
                    pub.put_depth(DepthFrame(stamp_ns=0, frame_id=sensor.id, source=sensor.id,
                                             seq=0, width=sensor.width, height=sensor.height),
                                  pixels)
                time.sleep(max(0.0, start + (n + 1) / RATE_HZ - time.monotonic()))
            time.sleep(0.3)
    ms = lambda xs, q: round(float(np.percentile(np.asarray(xs) / 1e6, q)), 3)  # noqa: E731
    return {"latency_p50_ms": ms(track_lat, 50), "latency_p99_ms": ms(track_lat, 99),
            "bus_latency_p50_ms": ms(raw_lat, 50), "bus_latency_p99_ms": ms(raw_lat, 99),
            "latency_samples": len(track_lat)}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--people", type=int, default=10)
    p.add_argument("--duration", type=float, default=60.0, help="scene length, s")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--latency-s", type=float, default=20.0)
    args = p.parse_args(argv)
    scenario = load_scenario("camera-shop")
    log(f"simulating {args.people} people for {args.duration:g} s ...")
    frames = crowd_scene(scenario, args.seed, args.people, args.duration)
    log("detecting and tracking ...")
    result: dict[str, Any] = {"people": args.people, "duration_s": args.duration}
    result.update(track_offline(scenario, frames, args.seed))
    found, total = close_pairs(scenario, args.seed)
    result.update(close_pairs_detected=found, close_pairs_total=total)
    log("measuring latency over the bus ...")
    result.update(bus_latency(scenario, args.seed, frames[: int(args.latency_s * RATE_HZ)]))
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
