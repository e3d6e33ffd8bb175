"""Intel RealSense depth through ``pyrealsense2`` (the wheel ships librealsense itself).

One pipeline for a camera and for a recording: ``RealSenseSource(playback=FILE)`` gives the
SDK's own recording (``.db3``, ``.bag``) to ``rs.config.enable_device_from_file`` and runs
the very pipeline, stream profile, depth-unit and intrinsics code a connected camera runs.
The tests make such a recording with the SDK itself (:func:`record_software_device`: a
``rs.software_device`` fed simulated frames, recorded by ``rs.recorder``).

Stamps: a live camera's frames carry the host's clock when their timestamp domain is
``system_time`` or ``global_time`` (the SDK's default for USB cameras); otherwise, and for a
recording, the frame is stamped when it arrives. Gaps in the device's frame numbers are
frames dropped before they reached the host.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from netrobot.errors import ConfigError
from netrobot.perception.drivers.source import (
    DeviceFrame,
    DeviceLost,
    Intrinsics,
    PlaybackEnded,
    missing_sdk,
)

INSTALL = "pip install pyrealsense2"
LOST_AFTER_TIMEOUTS = 3
"""Consecutive timeouts of a live camera after which it counts as lost (and is reopened)."""


def _rs() -> Any:
    try:
        import pyrealsense2 as rs  # type: ignore[import-not-found]
    except ImportError as exc:
        raise missing_sdk("Intel's 'pyrealsense2'", INSTALL) from exc
    return rs


def intrinsics_of(profile: Any) -> Intrinsics:
    """The SDK's intrinsics of a depth stream profile."""
    i = profile.as_video_stream_profile().get_intrinsics()
    return Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy)


class RealSenseSource:
    """A RealSense camera (the first, or ``serial``) or an SDK recording, as a depth source."""

    driver = "realsense"

    def __init__(self, *, serial: str | None = None, playback: Path | None = None,
                 fps: int = 30) -> None:
        self.serial = serial
        self.playback = playback
        self.fps = fps
        self._pipeline: Any = None
        self._unit = 0.001
        self._intrinsics: Intrinsics | None = None
        self._timeouts = 0
        self._rs: Any = None

    def open(self) -> None:
        rs = self._rs = _rs()
        config = rs.config()
        if self.playback is not None:
            if not self.playback.is_file():
                raise ConfigError(f"{self.playback}: no such RealSense recording")
            config.enable_device_from_file(str(self.playback), repeat_playback=False)
        else:
            serials = [d.get_info(rs.camera_info.serial_number) for d in rs.context().devices]
            if not serials or (self.serial is not None and self.serial not in serials):
                want = f"with serial {self.serial} " if self.serial else ""
                raise ConfigError(f"no RealSense camera {want}connected (found: "
                                  f"{', '.join(serials) or 'none'})")
            if self.serial is not None:
                config.enable_device(self.serial)
            config.enable_stream(rs.stream.depth, rs.format.z16, self.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise ConfigError(f"RealSense {self.playback or self.serial or 'camera'}: "
                              f"{exc}") from None
        if self.playback is not None:  # every recorded frame, as fast as they are read
            profile.get_device().as_playback().set_real_time(False)
        self._pipeline = pipeline
        self._unit = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._intrinsics = intrinsics_of(profile.get_stream(rs.stream.depth))
        self._timeouts = 0

    def read(self, timeout_s: float = 1.0) -> DeviceFrame | None:
        ok, frames = self._pipeline.try_wait_for_frames(int(timeout_s * 1000))
        if not ok:
            if self.playback is not None:
                raise PlaybackEnded(f"{self.playback}: end of the recording")
            self._timeouts += 1
            if self._timeouts >= LOST_AFTER_TIMEOUTS:
                raise DeviceLost(f"RealSense sent no frame in {self._timeouts} x {timeout_s} s")
            return None
        self._timeouts = 0
        depth = frames.get_depth_frame()
        if not depth:
            return None
        rs = self._rs
        stamp = time.time_ns()
        if self.playback is None and depth.get_frame_timestamp_domain() in (
                rs.timestamp_domain.system_time, rs.timestamp_domain.global_time):
            stamp = round(depth.get_timestamp() * 1e6)
        pixels = np.asanyarray(depth.get_data()).copy()
        return DeviceFrame(stamp_ns=stamp, pixels=pixels, depth_unit_m=self._unit,
                           intrinsics=self._intrinsics or intrinsics_of(depth.profile),
                           device_seq=int(depth.get_frame_number()))

    def close(self) -> None:
        if self._pipeline is not None:
            with contextlib.suppress(RuntimeError):  # already stopped: a camera gone away
                self._pipeline.stop()
            self._pipeline = None


def record_software_device(path: Path, frames: Iterable[NDArray[np.uint16]],
                           intrinsics: Intrinsics, *, depth_unit_m: float = 0.001,
                           fps: int = 30, skip: Iterable[int] = ()) -> Path:
    """Record depth images through the SDK: a ``rs.software_device`` with one Z16 stream,
    fed ``frames`` and recorded by ``rs.recorder`` to ``path`` (``.db3``). Frame numbers in
    ``skip`` are left out, as a camera's dropped frames are."""
    rs = _rs()
    device = rs.software_device()
    sensor = device.add_sensor("Depth")
    intr = rs.intrinsics()
    intr.width, intr.height = intrinsics.width, intrinsics.height
    intr.fx, intr.fy, intr.ppx, intr.ppy = (intrinsics.fx, intrinsics.fy, intrinsics.cx,
                                            intrinsics.cy)
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = rs.stream.depth, 0, 0
    stream.width, stream.height, stream.fps = intrinsics.width, intrinsics.height, fps
    stream.bpp, stream.fmt, stream.intrinsics = 2, rs.format.z16, intr
    profile = sensor.add_video_stream(stream)
    sensor.add_read_only_option(rs.option.depth_units, depth_unit_m)
    recorder = rs.recorder(str(path), device)
    recorded = recorder.query_sensors()[0]
    recorded.open(profile)
    queue = rs.frame_queue(64)
    recorded.start(queue)
    skipped = set(skip)
    start_ms = time.time() * 1000.0
    try:
        for n, pixels in enumerate(frames):
            if n in skipped:
                continue
            frame = rs.software_video_frame()
            frame.pixels = np.ascontiguousarray(pixels, dtype=np.uint16)
            frame.bpp, frame.stride = 2, intrinsics.width * 2
            frame.timestamp = start_ms + n * 1000.0 / fps
            frame.domain = rs.timestamp_domain.system_time
            frame.frame_number = n
            frame.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(frame)
            queue.wait_for_frame(2000)
    finally:
        recorded.stop()
        recorded.close()
        del recorded, recorder
    return path
