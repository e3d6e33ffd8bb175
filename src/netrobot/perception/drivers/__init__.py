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

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from netrobot.errors import ConfigError, NetrobotError

DRIVERS = ("freenect", "realsense", "orbbec")


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Pinhole intrinsics of a depth image, in pixels (principal point from the top left)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


@dataclass(frozen=True, slots=True)
class DeviceFrame:
    """One depth image as a device gave it.

    ``pixels`` is (height, width) uint16 in units of ``depth_unit_m`` metres, 0 = no reading;
    ``stamp_ns`` the capture time in ns since the Unix epoch; ``device_seq`` the device's
    own frame counter (gaps in it are frames the device or the link dropped), or None."""

    stamp_ns: int
    pixels: NDArray[np.uint16]
    depth_unit_m: float
    intrinsics: Intrinsics
    device_seq: int | None = None


class DeviceLost(NetrobotError):
    """The device stopped answering or went away mid-stream; reopening may bring it back."""


class PlaybackEnded(NetrobotError):
    """A replayed recording has no more frames."""


class DepthSource(Protocol):
    """What every driver offers (see the module docstring)."""

    driver: str

    def open(self) -> None:
        """Open the device; :class:`ConfigError` when its SDK or the device is missing."""

    def read(self, timeout_s: float = 1.0) -> DeviceFrame | None:
        """The next frame, None when none came in ``timeout_s``; raises :class:`DeviceLost`
        or, for a replay, :class:`PlaybackEnded`."""

    def close(self) -> None:
        """Release the device (idempotent)."""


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


def missing_sdk(package: str, install: str) -> ConfigError:
    """The one-line error of a driver whose vendor library is not installed."""
    return ConfigError(f"the depth driver needs {package}, which is not installed here "
                       f"({install})")
