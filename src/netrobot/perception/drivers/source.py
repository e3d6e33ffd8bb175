"""The one interface every depth-camera driver offers (see :mod:`netrobot.perception.drivers`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from netrobot.errors import ConfigError, NetrobotError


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


def missing_sdk(package: str, install: str) -> ConfigError:
    """The one-line error of a driver whose vendor library is not installed."""
    return ConfigError(f"the depth driver needs {package}, which is not installed here "
                       f"({install})")
