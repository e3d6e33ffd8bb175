"""Bus wiring of the perception cores: one detector per ceiling sensor, one tracker per site.

Heavy work never runs in a Zenoh callback: the callback only hands the newest frame to a
worker thread through a one-slot mailbox (a newer frame replaces an unprocessed one, and the
replaced frame is counted as ``dropped``), so a slow detector sheds load instead of queueing
latency. Bad frames are counted by reason and never stop the service.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

import msgspec
import numpy as np
import zenoh

from netrobot import codec, keys
from netrobot.bus.pubsub import RawSample, SamplePublisher, to_raw
from netrobot.errors import SampleError
from netrobot.messages import PersonDetection, PersonDetections, PersonTrack, RobotState
from netrobot.perception.types import Detection, TrackEstimate
from netrobot.service import Service

log = logging.getLogger(__name__)
PUBLISH_PERIOD_NS = 30_000_000
"""Tracks are published at most once per 30 ms each (sensor rate), state changes at once."""
T = TypeVar("T")


class Mailbox(Generic[T]):
    """One slot: ``put`` replaces what is there (returns True when it replaced something)."""

    def __init__(self) -> None:
        self._item: T | None = None
        self._cond = threading.Condition()

    def put(self, item: T) -> bool:
        with self._cond:
            replaced = self._item is not None
            self._item = item
            self._cond.notify()
            return replaced

    def take(self, timeout: float) -> T | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item


class _Worker(Service):
    """A service whose samples are processed on one worker thread, newest first."""

    def __init__(self, session: zenoh.Session, **kwargs: object) -> None:
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self._mailbox: Mailbox[RawSample] = Mailbox()

    def _listen(self, key_expr: str, callback: Callable[[zenoh.Sample], None] | None = None
                ) -> None:
        self.subscribers.append(self.session.declare_subscriber(key_expr,
                                                                callback or self._enqueue))

    def _enqueue(self, sample: zenoh.Sample) -> None:
        if self._mailbox.put(to_raw(sample)):
            self.counters.incr("dropped")

    def setup(self) -> None:
        self.start_worker(self._loop)

    def _loop(self) -> None:
        while not self.stopping:
            raw = self._mailbox.take(timeout=0.2)
            if raw is None:
                continue
            try:
                self.process(raw)
            except SampleError as exc:
                self.counters.incr(f"invalid.{exc.reason}")
                log.warning("%s: %s", self.instance, exc)
            except Exception:
                self.counters.incr("errors")
                log.exception("%s failed on %s", self.instance, raw.key)

    def process(self, raw: RawSample) -> None:
        raise NotImplementedError


def detection_message(sensor_id: str, stamp_ns: int, detections: list[Detection]
                      ) -> PersonDetections:
    return PersonDetections(
        stamp_ns=stamp_ns, frame_id="world", source=sensor_id, seq=0, sensor_id=sensor_id,
        detections=[PersonDetection(x=d.x, y=d.y, head_height_m=d.head_height_m,
                                    covariance=list(d.covariance), score=d.score,
                                    orientation_rad=d.orientation_rad) for d in detections])


def detections_of(message: PersonDetections) -> list[Detection]:
    return [Detection(message.sensor_id, message.stamp_ns, d.x, d.y, d.head_height_m,
                      tuple(d.covariance), d.score, d.orientation_rad)  # type: ignore[arg-type]
            for d in message.detections]


class DetectorService(_Worker):
    """Depth frames of one sensor in, person detections of that sensor out."""

    name = "detector"

    def __init__(self, session: zenoh.Session, detector, *, sensor_id: str,
                 **kwargs: object) -> None:
        super().__init__(session, **kwargs)
        self.detector = detector
        self.sensor_id = sensor_id
        self._out = SamplePublisher(
            session, keys.key("perception", "detections", sensor_id, site=self.site),
            PersonDetections.schema_name, source=self.instance, express=True)

    def setup(self) -> None:
        super().setup()
        self._listen(keys.key("perception", "depth", self.sensor_id, site=self.site))

    def process(self, raw: RawSample) -> None:
        header, pixels = codec.decode_depth(raw.wire, key=raw.key)
        found = self.detector.detect(np.asarray(pixels), header.stamp_ns)
        self._out.put(detection_message(self.sensor_id, header.stamp_ns, found))
        self.counters.incr("frames")


def track_message(track: TrackEstimate, source: str) -> PersonTrack:
    # The tracker holds the motion angle while a person stands; recomputing it from a
    # near-zero velocity would make it jump.
    speed = getattr(track, "speed_mps", float(np.hypot(track.vx, track.vy)))
    angle = getattr(track, "motion_angle_rad", float(np.arctan2(track.vy, track.vx)))
    return PersonTrack(
        stamp_ns=track.stamp_ns, frame_id="world", source=source, seq=0,
        track_id=track.track_id, x=track.x, y=track.y, vx=track.vx, vy=track.vy, speed=speed,
        motion_angle_rad=angle, height_m=track.height_m,
        state=track.state, facing_angle_rad=track.facing_rad,
        role="robot" if track.label else "unknown", agent_id=track.label)


class TrackerService(Service):
    """Detections from every sensor in, one set of tracks out, updated per detection message.

    Robot poses (``robot/state/*``) are passed to the tracker so the robot's own track carries
    its label. Processing runs in the Zenoh callback thread under a lock: a tracker update
    costs well under a millisecond, and a second thread would only add latency.
    """

    name = "tracker"

    def __init__(self, session: zenoh.Session, tracker, **kwargs: object) -> None:
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.tracker = tracker
        self._lock = threading.Lock()
        self._publishers: dict[int, SamplePublisher] = {}
        self._poses: dict[str, tuple[float, float]] = {}
        self._last_sent: dict[int, tuple[int, str]] = {}  # id -> (stamp_ns, state) last sent
        self._decoder = msgspec.json.Decoder(PersonDetections)

    def setup(self) -> None:
        site = self.site
        self.subscribers += [
            self.session.declare_subscriber(keys.kind_expr("perception", "detections", site=site),
                                            self._on_detections),
            self.session.declare_subscriber(keys.kind_expr("robot", "state", site=site),
                                            self._on_robot),
        ]

    def _on_robot(self, sample: zenoh.Sample) -> None:
        raw = to_raw(sample)
        try:
            state = codec.decode(raw.wire, key=raw.key)
        except SampleError as exc:
            self.counters.incr(f"invalid.{exc.reason}")
            return
        if isinstance(state, RobotState):
            self._poses[state.robot_id] = (state.x, state.y)

    def _on_detections(self, sample: zenoh.Sample) -> None:
        raw = to_raw(sample)
        try:
            message = codec.decode(raw.wire, key=raw.key)
            assert isinstance(message, PersonDetections)
        except (SampleError, AssertionError) as exc:
            self.counters.incr(f"invalid.{getattr(exc, 'reason', 'schema')}")
            return
        with self._lock:
            tracks = self.tracker.update(detections_of(message), message.stamp_ns,
                                         known_poses=dict(self._poses))
            for track in tracks:
                # Every sensor's message updates every track; one sample per track per
                # sensor period is what consumers need, not one per sensor.
                last_stamp, last_state = self._last_sent.get(track.track_id, (None, None))
                if (last_state == track.state and last_stamp is not None
                        and track.stamp_ns - last_stamp < PUBLISH_PERIOD_NS):
                    continue
                self._last_sent[track.track_id] = (track.stamp_ns, track.state)
                self._publisher(track.track_id).put(track_message(track, self.instance))
            alive = {t.track_id for t in tracks}
            for gone in self._last_sent.keys() - alive:
                del self._last_sent[gone]
        self.counters.incr("updates")

    def _publisher(self, track_id: int) -> SamplePublisher:
        pub = self._publishers.get(track_id)
        if pub is None:
            pub = self._publishers[track_id] = SamplePublisher(
                self.session, keys.key("perception", "track", track_id, site=self.site),
                PersonTrack.schema_name, source=self.instance, express=True)
        return pub
