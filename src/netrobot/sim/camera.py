"""Pinhole model of a ceiling depth camera looking straight down.

Units: metres for world coordinates and depth, pixels for image coordinates, radians for yaw.

Convention (the contract between the depth simulator and the tracking detector):

* The camera centre is at world ``(sensor.x, sensor.y, sensor.height_m)``; the optical axis
  points straight down (world ``-z``).
* Depth is the Kinect depth: the distance along the optical axis, so a point at height ``z``
  has depth ``height_m - z`` wherever it is in the image (a flat floor has constant depth).
* Pixel ``(u, v)`` is column ``u``, row ``v`` of an ``(height, width)`` array; integer values
  are pixel centres and the principal point is the image centre
  ``cx = (width - 1) / 2``, ``cy = (height - 1) / 2``.
* ``u`` grows along ``e_u = (cos yaw, sin yaw)`` (world +x rotated by yaw counter-clockwise)
  and ``v`` grows along ``e_v = (-sin yaw, cos yaw)`` (world +y rotated by yaw). With yaw 0
  the image is a top-down map: column = x, row = y. This is a mirror image of what a physical
  camera would record (for a real downward camera with u along +x, v runs along -y); the
  simulator defines the image this way so that image and floor plan share one handedness.
* Hence ``x = X + a cos(yaw) - b sin(yaw)``, ``y = Y + a sin(yaw) + b cos(yaw)``,
  ``z = height_m - depth`` with ``a = (u - cx) depth / fx`` and ``b = (v - cy) depth / fy``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netrobot.sim.scenario import Sensor

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics (pixels) and extrinsics (metres, radians) of one ceiling sensor."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    x: float
    y: float
    height_m: float
    yaw_rad: float
    min_m: float
    max_m: float

    @classmethod
    def from_sensor(cls, sensor: Sensor) -> CameraModel:
        fx, fy = sensor.focal
        min_m, max_m = sensor.range_m
        return cls(width=sensor.width, height=sensor.height, fx=fx, fy=fy,
                   cx=(sensor.width - 1) / 2, cy=(sensor.height - 1) / 2,
                   x=sensor.x, y=sensor.y, height_m=sensor.height_m,
                   yaw_rad=math.radians(sensor.yaw_deg), min_m=min_m, max_m=max_m)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape as numpy wants it: (rows, columns) = (height, width)."""
        return self.height, self.width

    def ray_slopes(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """World (dx, dy) a pixel's ray moves per metre of depth; the ray is
        ``(x, y, height_m) + depth * (dx, dy, -1)``, which is what ray casting needs."""
        a = (np.asarray(u, dtype=np.float64) - self.cx) / self.fx
        b = (np.asarray(v, dtype=np.float64) - self.cy) / self.fy
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return a * c - b * s, a * s + b * c

    def pixel_to_world(self, u: ArrayLike, v: ArrayLike, depth_m: ArrayLike
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Back-project pixels with their Kinect depth (metres) to world (x, y, z) metres."""
        d = np.asarray(depth_m, dtype=np.float64)
        dx, dy = self.ray_slopes(u, v)
        return self.x + d * dx, self.y + d * dy, self.height_m - d

    def world_to_pixel(self, x: ArrayLike, y: ArrayLike, z: ArrayLike
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Project world points (metres) to (u, v) pixels and depth (metres).

        Points at or above the camera (depth <= 0) get non-finite or meaningless pixels;
        use :meth:`sees` to filter.
        """
        ox = np.asarray(x, dtype=np.float64) - self.x
        oy = np.asarray(y, dtype=np.float64) - self.y
        d = self.height_m - np.asarray(z, dtype=np.float64)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cx + self.fx * (ox * c + oy * s) / d
            v = self.cy + self.fy * (-ox * s + oy * c) / d
        return u, v, d

    def floor_footprint(self, z: float = 0.0) -> FloatArray:
        """World (x, y) of the image's outer corners at height ``z``: shape (4, 2), in image
        order top-left, top-right, bottom-right, bottom-left (counter-clockwise on the floor
        plan, thanks to the mirrored convention)."""
        u = np.array([-0.5, self.width - 0.5, self.width - 0.5, -0.5])
        v = np.array([-0.5, -0.5, self.height - 0.5, self.height - 0.5])
        wx, wy, _ = self.pixel_to_world(u, v, np.full(4, self.height_m - z))
        return np.stack([wx, wy], axis=1)

    def sees(self, x: ArrayLike, y: ArrayLike, z: ArrayLike) -> NDArray[np.bool_]:
        """Whether world points fall inside the image and the sensor's depth range
        (occlusion is not considered)."""
        u, v, d = self.world_to_pixel(x, y, z)
        with np.errstate(invalid="ignore"):
            return ((u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)
                    & (d >= self.min_m) & (d <= self.max_m))
