"""Bus wiring of the perception cores: one detector per ceiling sensor, one tracker per site.

A detector follows only its sensor's newest depth frame
(:meth:`~netrobot.service.Service.follow_latest`: a newer frame replaces an unprocessed one,
counted ``dropped``), so a slow detector sheds load instead of queueing latency. Bad frames
are counted by reason and never stop the service; so are frames whose stamp the service's
clock does not believe (``invalid.clock``): one frame stamped in 2065 would otherwise become
the tracker's "now" and age every real frame after it.
"""

from __future__ import annotations

import logging
import threading

import msgspec
import numpy as np
import zenoh

from netrobot import codec, keys
from netrobot.bus.pubsub import RawSample, to_raw
from netrobot.errors import SampleError
from netrobot.messages import DepthFrame, PersonDetection, PersonDetections, PersonTrack, RobotState
from netrobot.perception.types import Detection, TrackEstimate
from netrobot.service import Service

log = logging.getLogger(__name__)
PUBLISH_PERIOD_NS = 30_000_000
"""Tracks are published at most once per 30 ms each (sensor rate), state changes at once."""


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


def millimetres(header: DepthFrame, pixels: np.ndarray) -> np.ndarray:
    """A frame's pixels in millimetres, what the detector reads (cameras whose unit is not
    1 mm, e.g. a RealSense at 0.1 mm, are rescaled)."""
    if abs(header.depth_unit_m - 0.001) < 1e-9:
        return np.asarray(pixels)
    mm = np.rint(pixels * (header.depth_unit_m * 1000.0))
    return np.clip(mm, 0, 65535).astype(np.uint16)


class DetectorService(Service):
    """Depth frames of one sensor in, person detections of that sensor out."""

    name = "detector"
    express = True

    def __init__(self, session: zenoh.Session, detector, *, sensor_id: str,
                 **kwargs: object) -> None:
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.detector = detector
        self.sensor_id = sensor_id

    def setup(self) -> None:
        self.follow_latest(keys.key("perception", "depth", self.sensor_id, site=self.site),
                           self.process)

    def process(self, raw: RawSample) -> None:
        header, pixels = codec.decode_depth(raw.wire, key=raw.key)
        if not self.clock.admits(header.stamp_ns):
            raise SampleError("clock", f"frame stamped {header.stamp_ns}", key=raw.key)
        found = self.detector.detect(millimetres(header, pixels), header.stamp_ns)
        self.publish("perception", "detections", self.sensor_id,
                     detection_message(self.sensor_id, header.stamp_ns, found))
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
    express = True

    def __init__(self, session: zenoh.Session, tracker, **kwargs: object) -> None:
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.tracker = tracker
        self._lock = threading.Lock()
        self._poses: dict[str, tuple[float, float]] = {}
        self._last_sent: dict[int, tuple[int, str]] = {}  # id -> (stamp_ns, state) last sent
        self._decoder = msgspec.json.Decoder(PersonDetections)
        self._closed = False

    def setup(self) -> None:
        site = self.site
        self.subscribers += [
            self.session.declare_subscriber(keys.kind_expr("perception", "detections", site=site),
                                            self._on_detections),
            self.session.declare_subscriber(keys.kind_expr("robot", "state", site=site),
                                            self._on_robot),
        ]

    def teardown(self) -> None:
        with self._lock:  # a detections callback in flight finishes before the publishers go
            self._closed = True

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
        if not self.clock.admits(message.stamp_ns):
            self.counters.incr("invalid.clock")
            return
        with self._lock:
            if self._closed:  # a callback still in flight after stop(): nothing to publish on
                return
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
                self.publish("perception", "track", track.track_id,
                             track_message(track, self.instance))
            alive = {t.track_id for t in tracks}
            for gone in self._last_sent.keys() - alive:
                del self._last_sent[gone]
        self.counters.incr("updates")
