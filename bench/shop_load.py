"""A full shop's bus traffic, shared by ``bench/recorder.py`` and ``bench/replay.py``.

The reference shop has twelve ceiling Kinect v2 (512x424 16-bit depth at 30 fps: 360 frames/s,
about 156 MB/s raw) and, on top of that, what the services publish from them: one
``PersonDetections`` per sensor frame, one ``PersonTrack`` per person per tracker cycle
(30 Hz), phone utterances, and a health sample per service each second. :func:`shop_streams`
describes those streams; :func:`schedule` lays them out in time (each stream at its rate,
streams staggered within a period), the same way for a publisher on the bus and for a
recording written directly.
"""

from __future__ import annotations

import heapq
import math
import random
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from netrobot import codec
from netrobot import messages as m

WIDTH, HEIGHT = 512, 424
SENSORS = 12
FPS = 30.0
PEOPLE = 10
PHONES = 10
UTTERANCE_PERIOD_S = 5.0  # per phone
SERVICES = 20
DEPTH_FRAMES = 30  # distinct frames, cycled


def make_depth_frames(count: int = DEPTH_FRAMES, seed: int = 2) -> list[np.ndarray]:
    """Ceiling-sensor-like depth images: tilted floor ~3 m, moving people, noise, holes."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    floor = 3000.0 + 60.0 * (yy / HEIGHT - 0.5) + 25.0 * (xx / WIDTH - 0.5)
    # a shelf along one side (constant height, closer to the sensor)
    shelf = (xx > WIDTH * 0.85) & (yy > HEIGHT * 0.1) & (yy < HEIGHT * 0.9)
    blobs = [  # x0, y0, vx, vy (px/frame), head distance mm, radius px
        (80.0, 100.0, 4.0, 1.5, 1350.0, 38.0),
        (300.0, 320.0, -3.0, -2.0, 1500.0, 42.0),
        (420.0, 80.0, -1.0, 3.5, 1700.0, 35.0),
    ]
    frames: list[np.ndarray] = []
    for f in range(count):
        depth = floor.copy()
        depth[shelf] = 1900.0
        for x0, y0, vx, vy, head, r in blobs:
            cx, cy = x0 + vx * f, y0 + vy * f
            d2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (r * r)
            body = head + 450.0 * d2  # head on top, shoulders fall off towards the floor
            mask = d2 < 2.2
            depth[mask] = np.minimum(depth[mask], body[mask])
        noise_sigma = 1.5 + depth * 0.001  # ~ 3-5 mm, grows with distance
        depth += rng.normal(0.0, 1.0, depth.shape).astype(np.float32) * noise_sigma
        img = np.clip(depth, 0, 65535).astype(np.uint16)
        img[rng.random(img.shape) < 0.01] = 0  # invalid pixels
        img[:, :6] = 0  # dark border of the lens
        frames.append(img)
    return frames


@dataclass(frozen=True)
class Stream:
    """One key of the shop: its sample type, rate and a builder of its n-th sample."""

    key: str
    schema_name: str
    period_s: float
    phase_s: float
    make: Callable[[int, int], m.Sample]
    """(n, stamp_ns) -> sample; for depth the header only (pixels come from the frames)."""
    frame_offset: int = 0
    """Depth: which of the cycled frames comes first, so sensors do not send the same one."""

    @property
    def is_depth(self) -> bool:
        return self.schema_name == m.DepthFrame.schema_name


def _depth(sensor: int) -> Callable[[int, int], m.Sample]:
    def make(n: int, stamp_ns: int) -> m.Sample:
        return m.DepthFrame(
            stamp_ns=stamp_ns, frame_id=f"kinect-{sensor}", source=f"kinect-{sensor}", seq=n,
            width=WIDTH, height=HEIGHT,
        )

    return make


def _detections(sensor: int) -> Callable[[int, int], m.Sample]:
    def make(n: int, stamp_ns: int) -> m.Sample:
        rng = random.Random(sensor * 100_003 + n)
        people = [
            m.PersonDetection(
                x=rng.uniform(0, 12), y=rng.uniform(0, 9), head_height_m=rng.uniform(1.5, 1.9),
                covariance=[0.01, 0.0, 0.0, 0.01], score=rng.uniform(0.6, 1.0),
                orientation_rad=rng.uniform(-3.1, 3.1),
            )
            for _ in range(rng.randrange(4))
        ]
        return m.PersonDetections(
            stamp_ns=stamp_ns, frame_id="world", source=f"detector-{sensor}", seq=n,
            sensor_id=f"kinect-{sensor}", detections=people,
        )

    return make


def _track(person: int) -> Callable[[int, int], m.Sample]:
    def make(n: int, stamp_ns: int) -> m.Sample:
        angle = 0.1 * n / FPS + person
        return m.PersonTrack(
            stamp_ns=stamp_ns, frame_id="world", source="tracker", seq=n, track_id=person,
            x=6.0 + 4.0 * math.sin(angle), y=4.5 - 3.0 * math.cos(angle),
            vx=0.8 * math.cos(angle), vy=0.8 * math.sin(angle), speed=0.8, motion_angle_rad=angle,
            height_m=1.7, state="confirmed", facing_angle_rad=0.0, role="customer",
        )

    return make


def _utterance(phone: int) -> Callable[[int, int], m.Sample]:
    def make(n: int, stamp_ns: int) -> m.Sample:
        return m.AsrUtterance(
            stamp_ns=stamp_ns, frame_id="world", source=f"phone-{phone}", seq=n,
            utterance_id=f"p{phone}-u{n}", device_id=f"phone-{phone}",
            speaker_role="customer", tap_start_ns=stamp_ns - 2_500_000_000,
            tap_end_ns=stamp_ns - 100_000_000, text="how much is this camera with the zoom lens",
            confidence=0.8, language="en-US", track_id=phone,
        )

    return make


def _health(service: int) -> Callable[[int, int], m.Sample]:
    def make(n: int, stamp_ns: int) -> m.Sample:
        counters = {f"counter_{i}": n * (i + 1) for i in range(8)}
        return m.ServiceHealth(
            stamp_ns=stamp_ns, frame_id="world", source=f"svc-{service}", seq=n,
            service=f"svc-{service}", instance=f"svc-{service}", host="shop-host", pid=1000,
            uptime_s=float(n), status="ok", counters=counters,
            rates={k: float(i) for i, k in enumerate(counters)},
        )

    return make


def shop_streams(site: str, *, sensors: int = SENSORS, fps: float = FPS) -> list[Stream]:
    """Every stream of a shop with ``sensors`` ceiling depth sensors at ``fps``."""
    period = 1.0 / fps
    key = f"netrobot/{site}/{{}}"
    streams = []
    for i in range(sensors):  # sensors staggered within a frame period
        phase = i * period / sensors
        streams.append(
            Stream(key.format(f"perception/depth/kinect-{i}"), m.DepthFrame.schema_name,
                   period, phase, _depth(i), frame_offset=7 * i)
        )
        streams.append(
            Stream(key.format(f"perception/detections/kinect-{i}"),
                   m.PersonDetections.schema_name, period, phase + period / 2, _detections(i))
        )
    streams += [
        Stream(key.format(f"perception/track/{p}"), m.PersonTrack.schema_name, period,
               0.9 * period * p / PEOPLE, _track(p))
        for p in range(PEOPLE)
    ]
    streams += [
        Stream(key.format(f"speech/utterance/phone-{p}"), m.AsrUtterance.schema_name,
               UTTERANCE_PERIOD_S, UTTERANCE_PERIOD_S * p / PHONES, _utterance(p))
        for p in range(PHONES)
    ]
    streams += [
        Stream(key.format(f"system/health/svc-{s}"), m.ServiceHealth.schema_name, 1.0,
               s / SERVICES, _health(s))
        for s in range(SERVICES)
    ]
    return streams


def schedule(streams: list[Stream], duration_s: float) -> list[tuple[float, int, int]]:
    """(offset s, stream index, n) of every sample in ``duration_s``, by offset."""
    heads = [(s.phase_s, i, 0) for i, s in enumerate(streams)]
    heapq.heapify(heads)
    out = []
    while heads and heads[0][0] < duration_s:
        offset, i, n = heapq.heappop(heads)
        out.append((offset, i, n))
        heapq.heappush(heads, (streams[i].phase_s + (n + 1) * streams[i].period_s, i, n + 1))
    return out


def wire(stream: Stream, n: int, stamp_ns: int, frames: list[np.ndarray]) -> codec.Wire:
    """The bytes, encoding and attachment of a stream's n-th sample, as a publisher sends it."""
    sample = stream.make(n, stamp_ns)
    if stream.is_depth:
        return codec.encode_depth(sample, frames[(n + stream.frame_offset) % len(frames)])
    return codec.encode(sample)


def rates(streams: list[Stream]) -> dict[str, float]:
    """Samples per second by kind (``depth``, ``detections``, ``track``, ...)."""
    out: dict[str, float] = {}
    for s in streams:
        kind = s.key.split("/")[3]
        out[kind] = out.get(kind, 0.0) + 1.0 / s.period_s
    return out
