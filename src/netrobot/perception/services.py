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
from netrobot.messages import DepthFrame, PersonDetections, RobotState
from netrobot.perception.stream import TrackStream, detection_message
from netrobot.service import Service

log = logging.getLogger(__name__)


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


class TrackerService(Service):
    """Detections from every sensor in, one set of tracks out, updated per detection message.

    Robot poses (``robot/state/*``) are passed to the tracker so the robot's own track carries
    its label. The work is :class:`~netrobot.perception.stream.TrackStream`'s (batch
    perception feeds the same core); it runs in the Zenoh callback thread under a lock: a
    tracker update costs well under a millisecond, and a second thread would only add latency.
    """

    name = "tracker"
    express = True

    def __init__(self, session: zenoh.Session, tracker, **kwargs: object) -> None:
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.tracker = tracker
        self._lock = threading.Lock()
        self._decoder = msgspec.json.Decoder(PersonDetections)
        self._closed = False

    def setup(self) -> None:
        site = self.site
        self._stream = TrackStream(self.tracker, source=self.instance)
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
            with self._lock:
                self._stream.see_robot(state)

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
            for track in self._stream.see(message):
                self.publish("perception", "track", track.track_id, track)
        self.counters.incr("updates")
