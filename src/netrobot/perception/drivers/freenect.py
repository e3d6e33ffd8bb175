"""Kinect v1 through libfreenect's Python binding ``freenect``, live or replayed by *fakenect*.

The driver reads 11-bit disparity (``DEPTH_11BIT``, the one format every libfreenect build
and its replay library fakenect agree on) and converts it to millimetres with the usual
Kinect v1 fit ``d = 1 / (raw * A + B)`` (OpenKinect's, good to about a centimetre at 3 m;
calibration measures each sensor's height from the floor anyway). Intrinsics are the
Kinect v1's nominal depth camera (libfreenect's zero-plane constants: fx = fy = 575.8 px).

A fakenect dump is a directory of ``d-<time s>-<device ms>.pgm`` files listed in
``INDEX.txt``; :func:`write_fakenect_dump` writes one from depth images (simulated frames
in the tests), and ``FreenectSource(dump=DIR)`` loads fakenect's ``libfreenect`` in place
of the real one before the binding is imported, so the binding and its sync API run
unchanged on the recording. Debian's fakenect lags its sync library by one symbol
(``freenect_camera_to_world``, never called for depth), so the binding is imported with
lazy symbol binding. Fakenect reads one frame ahead and its sync thread does not survive
the end of its index, so a dump carries :data:`PAD_FRAMES` trailing frames the driver never
hands out (``netrobot.json`` says how many frames are real).
"""

from __future__ import annotations

import ctypes
import glob
import json
import os
import sys
import time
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

RAW_A = -0.0030711016
RAW_B = 3.3309495161
NO_READING = 2047
WIDTH, HEIGHT = 640, 480
INTRINSICS = Intrinsics(WIDTH, HEIGHT, 575.8, 575.8, (WIDTH - 1) / 2, (HEIGHT - 1) / 2)
PAD_FRAMES = 30
FAKENECT_GLOB = "/usr/lib/*/fakenect/libfreenect.so.0.5"
INSTALL = ("Debian: apt install libfreenect-dev libfreenect-bin, then pip install freenect "
           "into this environment")


def _mm_table() -> NDArray[np.uint16]:
    r = np.arange(65536, dtype=np.float64)
    with np.errstate(divide="ignore"):
        d = 1000.0 / (r * RAW_A + RAW_B)
    ok = (r < NO_READING) & (d > 0) & (d < 10_000)
    return np.where(ok, np.rint(d), 0).astype(np.uint16)


_MM = _mm_table()


def raw_to_mm(raw: NDArray[np.uint16]) -> NDArray[np.uint16]:
    """11-bit Kinect disparity to depth in mm (0 where the device had no reading); a table
    lookup, so a frame costs about a millisecond."""
    return _MM[raw]


def mm_to_raw(mm: NDArray[np.uint16]) -> NDArray[np.uint16]:
    """Depth in mm to the 11-bit disparity a Kinect v1 would report (2047: no reading)."""
    d = mm.astype(np.float64) / 1000.0
    with np.errstate(divide="ignore"):
        r = (1.0 / d - RAW_B) / RAW_A
    ok = (mm > 0) & (r >= 0) & (r < NO_READING)
    return np.where(ok, np.rint(r), NO_READING).astype(np.uint16)


def write_fakenect_dump(frames: list[NDArray[np.uint16]], directory: Path, *,
                        rate_hz: float = 30.0, start_s: float = 1.0) -> Path:
    """Write depth images (uint16 mm, 640x480) as a fakenect dump fakenect replays."""
    directory.mkdir(parents=True, exist_ok=True)
    if not frames:
        raise ConfigError("a fakenect dump needs at least one frame")
    names = []
    padded = [*frames, *[frames[-1]] * PAD_FRAMES]
    for i, mm in enumerate(padded):
        if mm.shape != (HEIGHT, WIDTH):
            raise ConfigError(f"fakenect replays {WIDTH}x{HEIGHT} depth, not {mm.shape[::-1]}")
        t = start_s + i / rate_hz
        name = f"d-{t:.6f}-{round(t * 1000) % 2**32}.pgm"
        (directory / name).write_bytes(
            b"P5 %d %d 65535\n" % (WIDTH, HEIGHT) + mm_to_raw(mm).astype("<u2").tobytes())
        names.append(name)
    (directory / "INDEX.txt").write_text("\n".join(names) + "\n")
    (directory / "netrobot.json").write_text(json.dumps({"frames": len(frames)}))
    return directory


def _dump_frames(dump: Path) -> int:
    """How many frames of a dump may be handed out (see the module docstring)."""
    index = dump / "INDEX.txt"
    if not index.is_file():
        raise ConfigError(f"{dump}: not a fakenect dump (no INDEX.txt)")
    meta = dump / "netrobot.json"
    if meta.is_file():
        return int(json.loads(meta.read_text())["frames"])
    return max(0, sum(line.startswith("d-") for line in index.read_text().split()) - 1)


def _binding(dump: Path | None) -> Any:
    if dump is not None:
        if "freenect" in sys.modules:
            raise ConfigError("fakenect must be loaded before the freenect binding")
        libs = glob.glob(FAKENECT_GLOB)
        if not libs:
            raise ConfigError(f"replaying a Kinect dump needs fakenect ({INSTALL})")
        os.environ["FAKENECT_PATH"] = str(dump.resolve())
        ctypes.CDLL(libs[0], mode=os.RTLD_GLOBAL | os.RTLD_LAZY)
    flags = sys.getdlopenflags()
    sys.setdlopenflags(os.RTLD_LAZY | os.RTLD_GLOBAL)
    try:
        import freenect  # type: ignore[import-not-found]
    except ImportError as exc:
        raise missing_sdk("libfreenect's Python binding 'freenect'", INSTALL) from exc
    finally:
        sys.setdlopenflags(flags)
    return freenect


class FreenectSource:
    """A Kinect v1 (device ``index``) or a fakenect dump, as a depth source."""

    driver = "freenect"

    def __init__(self, *, index: int = 0, dump: Path | None = None) -> None:
        self.index = index
        self.dump = dump
        self._fn: Any = None
        self._left: int | None = None

    def open(self) -> None:
        if self.dump is not None:
            self._left = _dump_frames(self.dump)
        self._fn = self._fn or _binding(self.dump)
        if self.dump is None and self._fn.sync_get_depth(self.index,
                                                         self._fn.DEPTH_11BIT) is None:
            raise ConfigError(f"no Kinect v1 at index {self.index} (is it plugged in, powered "
                              "and readable: udev rules of libfreenect?)")

    def read(self, timeout_s: float = 1.0) -> DeviceFrame | None:
        if self._left is not None:
            if self._left <= 0:
                raise PlaybackEnded(f"{self.dump}: end of the dump")
            self._left -= 1
        result = self._fn.sync_get_depth(self.index, self._fn.DEPTH_11BIT)
        if result is None:
            raise DeviceLost(f"Kinect {self.index} stopped answering")
        raw, _device_clock = result  # the camera's own clock, not a frame counter
        return DeviceFrame(stamp_ns=time.time_ns(), pixels=raw_to_mm(np.asarray(raw)),
                           depth_unit_m=0.001, intrinsics=INTRINSICS)

    def close(self) -> None:
        if self._fn is not None:
            self._fn.sync_stop()
