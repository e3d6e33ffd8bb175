"""A depth camera on the bus: one :class:`~netrobot.perception.drivers.DepthSource` in,
``netrobot.DepthFrame`` s with the device's intrinsics and depth unit out, on the sensor's key.

A camera that goes away (unplugged, a USB reset, a driver that stops answering) is closed
and reopened every ``reopen_s`` until it answers again; health says ``degraded`` meanwhile.
The service's counters outlive every reconnection: ``frames`` published, ``dropped`` (gaps
in the device's frame numbers), ``timeouts``, ``resets`` (the device was lost) and
``reopen_failures``.
"""

from __future__ import annotations

import logging
import threading

import zenoh

from netrobot import keys
from netrobot.errors import ConfigError
from netrobot.messages import DepthFrame
from netrobot.perception.drivers.source import DepthSource, DeviceFrame, DeviceLost, PlaybackEnded
from netrobot.service import Service

log = logging.getLogger(__name__)


class DepthCameraService(Service):
    """Publishes one sensor's depth frames from its driver (see the module docstring)."""

    name = "depth-camera"
    express = True

    def __init__(self, session: zenoh.Session, source: DepthSource, *, sensor_id: str,
                 reopen_s: float = 1.0, read_timeout_s: float = 0.5,
                 **kwargs: object) -> None:
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.source = source
        self.sensor_id = sensor_id
        self.reopen_s = reopen_s
        self.read_timeout_s = read_timeout_s
        self.finished = threading.Event()
        """Set when a replayed recording has no more frames."""
        self._last_seq: int | None = None
        self._lost: str | None = None

    def setup(self) -> None:
        self.source.open()  # a missing SDK or device fails here, before anything runs
        self.start_worker(self._run, "camera")

    def teardown(self) -> None:
        self.source.close()

    def status(self) -> tuple[str, str]:
        if self._lost is not None:
            return "degraded", f"{self.source.driver}: {self._lost}; reopening"
        return "ok", ""

    def _run(self) -> None:
        while not self.stopping:
            try:
                frame = self.source.read(self.read_timeout_s)
            except PlaybackEnded:
                self.finished.set()
                return
            except DeviceLost as exc:
                self.counters.incr("resets")
                log.warning("%s: %s", self.instance, exc)
                self._reopen(str(exc))
                continue
            if frame is None:
                self.counters.incr("timeouts")
                continue
            self._publish(frame)

    def _reopen(self, why: str) -> None:
        self._lost = why
        self.source.close()
        while not self.wait(self.reopen_s):
            try:
                self.source.open()
            except (ConfigError, DeviceLost) as exc:
                self.counters.incr("reopen_failures")
                log.warning("%s: reopening: %s", self.instance, exc)
                continue
            self._lost = None
            self._last_seq = None  # a reopened device counts its frames afresh
            return

    def _publish(self, frame: DeviceFrame) -> None:
        if frame.device_seq is not None:
            if self._last_seq is not None and frame.device_seq > self._last_seq + 1:
                self.counters.incr("dropped", frame.device_seq - self._last_seq - 1)
            self._last_seq = frame.device_seq
        i = frame.intrinsics
        height, width = frame.pixels.shape
        header = DepthFrame(stamp_ns=frame.stamp_ns, frame_id=self.sensor_id,
                            source=self.sensor_id, seq=0, width=width, height=height,
                            depth_unit_m=frame.depth_unit_m, fx=i.fx, fy=i.fy, cx=i.cx, cy=i.cy)
        key = keys.key("perception", "depth", self.sensor_id, site=self.site)
        self.publishers.put(key, header, frame.pixels)
        self.counters.incr("frames")
