"""Orbbec depth cameras (Femto, Astra, Gemini) through ``pyorbbecsdk2``.

Not a netrobot dependency: its wheel installs on this platform but pulls in open3d, pygame,
pynput and the GUI build of OpenCV (which clashes with ``opencv-python-headless``), and the
SDK has no software device, so without a camera only the missing-device path is tested.
Install it on a sensor PC with an Orbbec camera: ``pip install pyorbbecsdk2``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from netrobot.errors import ConfigError
from netrobot.perception.drivers.source import DeviceFrame, DeviceLost, Intrinsics, missing_sdk

INSTALL = "pip install pyorbbecsdk2"
LOST_AFTER_TIMEOUTS = 3


def _ob() -> Any:
    try:
        import pyorbbecsdk as ob  # type: ignore[import-not-found]
    except ImportError as exc:
        raise missing_sdk("Orbbec's 'pyorbbecsdk2'", INSTALL) from exc
    return ob


class OrbbecSource:
    """The ``index``-th Orbbec camera's default depth stream, as a depth source."""

    driver = "orbbec"

    def __init__(self, *, index: int = 0) -> None:
        self.index = index
        self._pipeline: Any = None
        self._intrinsics: Intrinsics | None = None
        self._timeouts = 0

    def open(self) -> None:
        ob = _ob()
        devices = ob.Context().query_devices()
        if devices.get_count() <= self.index:
            raise ConfigError(f"no Orbbec camera at index {self.index} "
                              f"({devices.get_count()} connected)")
        pipeline = ob.Pipeline(devices.get_device_by_index(self.index))
        config = ob.Config()
        profiles = pipeline.get_stream_profile_list(ob.OBSensorType.DEPTH_SENSOR)
        config.enable_stream(profiles.get_default_video_stream_profile())
        pipeline.start(config)
        d = pipeline.get_camera_param().depth_intrinsic
        self._intrinsics = Intrinsics(d.width, d.height, d.fx, d.fy, d.cx, d.cy)
        self._pipeline = pipeline
        self._timeouts = 0

    def read(self, timeout_s: float = 1.0) -> DeviceFrame | None:
        frames = self._pipeline.wait_for_frames(int(timeout_s * 1000))
        depth = frames.get_depth_frame() if frames is not None else None
        if depth is None:
            self._timeouts += 1
            if self._timeouts >= LOST_AFTER_TIMEOUTS:
                raise DeviceLost(f"Orbbec camera {self.index} sent no frame")
            return None
        self._timeouts = 0
        pixels = np.frombuffer(depth.get_data(), dtype=np.uint16).reshape(
            depth.get_height(), depth.get_width()).copy()
        assert self._intrinsics is not None
        return DeviceFrame(stamp_ns=time.time_ns(), pixels=pixels,
                           depth_unit_m=float(depth.get_depth_scale()) / 1000.0,
                           intrinsics=self._intrinsics, device_seq=int(depth.get_index()))

    def close(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
            self._pipeline = None
