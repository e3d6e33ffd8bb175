"""Depth-camera drivers behind one source interface, so every camera publishes the same way.

A :class:`DepthSource` opens a device (or the vendor's own replay of one), hands out
:class:`DeviceFrame` s with the device's intrinsics and depth unit, and says when the device
went away (:class:`DeviceLost`) so the caller can reopen it. Each driver imports its vendor
library only when opened: a missing SDK or device is one :class:`~netrobot.errors.ConfigError`
naming the package or the device.

Drivers: ``freenect`` (Kinect v1, libfreenect; its replay library *fakenect* plays a dump),
``realsense`` (Intel RealSense, ``pyrealsense2``; plays an SDK recording through the same
pipeline), ``orbbec`` (``pyorbbecsdk2``).
"""

from __future__ import annotations

from pathlib import Path

from netrobot.errors import ConfigError
from netrobot.perception.drivers.source import (
    DepthSource,
    DeviceFrame,
    DeviceLost,
    Intrinsics,
    PlaybackEnded,
)

DRIVERS = ("freenect", "realsense", "orbbec")
__all__ = ["DRIVERS", "DepthSource", "DeviceFrame", "DeviceLost", "Intrinsics", "PlaybackEnded",
           "make_source"]


def make_source(driver: str, *, index: int = 0, serial: str | None = None,
                playback: Path | None = None) -> DepthSource:
    """The source of ``driver`` (one of :data:`DRIVERS`) for device ``index`` / ``serial``,
    or replaying ``playback`` (a fakenect dump directory, a RealSense SDK recording)."""
    if driver == "freenect":
        from netrobot.perception.drivers.freenect import FreenectSource
        return FreenectSource(index=index, dump=playback)
    if driver == "realsense":
        from netrobot.perception.drivers.realsense import RealSenseSource
        return RealSenseSource(serial=serial, playback=playback)
    if driver == "orbbec":
        if playback is not None:
            raise ConfigError("--playback is not supported by the orbbec driver")
        from netrobot.perception.drivers.orbbec import OrbbecSource
        return OrbbecSource(index=index)
    raise ConfigError(f"unknown depth driver {driver!r}; known: {', '.join(DRIVERS)}")
