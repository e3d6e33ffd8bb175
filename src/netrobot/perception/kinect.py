"""A real Kinect as a depth source, through libfreenect's optional ``freenect`` module.

Only Kinect v1 is reachable this way (640x480, depth in millimetres via ``DEPTH_MM``).
``freenect`` is not on PyPI; it comes with libfreenect's Python bindings (Debian:
``python3-freenect``), so it is imported only when a Kinect is actually opened.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from netrobot.errors import ConfigError

INSTALL_HINT = (
    "the Kinect driver needs libfreenect's Python module 'freenect', which is not installed; "
    "install libfreenect with its Python bindings (Debian/Ubuntu: apt install python3-freenect) "
    "into this environment, or publish depth frames from the simulator instead"
)


def _freenect():
    try:
        import freenect  # type: ignore[import-not-found]
    except ImportError:
        raise ConfigError(INSTALL_HINT) from None
    return freenect


def kinect_frames(index: int = 0) -> Iterator[tuple[int, np.ndarray]]:
    """(capture time ns since the epoch, uint16 depth in mm, 0 = no reading) forever."""
    freenect = _freenect()
    while True:
        result = freenect.sync_get_depth(index=index, format=freenect.DEPTH_MM)
        if result is None:
            raise ConfigError(f"no Kinect at index {index} (is it plugged in and powered?)")
        depth, _ = result
        yield time.time_ns(), np.ascontiguousarray(depth, dtype=np.uint16)
