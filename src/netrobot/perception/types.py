"""Values passed between the detector and the tracker (no I/O, no bus)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

TrackState = Literal["tentative", "confirmed", "lost"]


@dataclass(frozen=True, slots=True)
class Detection:
    """One person seen by one sensor at one time, in the shop's world frame.

    ``x, y`` in metres (head centre projected to the floor), ``head_height_m`` above the
    floor, ``covariance`` the 2x2 row-major position covariance in m^2, ``orientation_rad``
    the body axis from the shoulders (ambiguous by pi; None when not estimable), ``score`` in
    [0, 1]. ``stamp_ns`` is the capture time, ns since the Unix epoch.
    """

    sensor_id: str
    stamp_ns: int
    x: float
    y: float
    head_height_m: float
    covariance: tuple[float, float, float, float]
    score: float
    orientation_rad: float | None = None


@dataclass(frozen=True, slots=True)
class TrackEstimate:
    """A fused track after one tracker update (SI units, world frame)."""

    track_id: int
    stamp_ns: int
    x: float
    y: float
    vx: float
    vy: float
    height_m: float
    state: TrackState
    facing_rad: float | None = None
    label: str | None = None
    """Set when the track is associated with a known agent, e.g. ``"robot-1"``."""
