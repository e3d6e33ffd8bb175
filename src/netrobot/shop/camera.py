"""Pinhole model of a ceiling depth camera looking straight down: a fact of the shop that
the depth renderer and the detector both rely on.

Units: metres for world coordinates and depth, pixels for image coordinates, radians for yaw.

Convention (the contract between the depth simulator and the tracking detector): the image is
what a physical camera looking straight down records. Shown the usual way (row 0 at the top),
a yaw-0 image looks like a plan drawn with +x to the right and +y up the page; as an array it
is therefore *not* indexed ``[y, x]`` (rows run along -y).

* World frame: x, y on the floor, z up (right-handed). The camera centre is at world
  ``(X, Y, H) = (sensor.x, sensor.y, sensor.height_m)``; the optical axis ``z_cam`` points
  straight down (world ``-z``).
* Depth is the Kinect depth ``d``: the distance along the optical axis, so a point at height
  ``z`` has depth ``d = H - z`` wherever it is in the image (a flat floor has constant depth).
* Pixel ``(u, v)`` is column ``u``, row ``v`` of an ``(height, width)`` array (row 0 at the
  top); integer values are pixel centres and the principal point is the image centre
  ``cx = (width - 1) / 2``, ``cy = (height - 1) / 2``.
* The camera frame is right-handed: ``x_cam`` (growing ``u``) is world ``e_u = (cos yaw,
  sin yaw, 0)``, ``z_cam`` is ``(0, 0, -1)``, hence ``y_cam = z_cam x x_cam`` (growing ``v``)
  is ``e_v = (sin yaw, -cos yaw, 0)``. At yaw 0, ``u`` increases along world ``+x`` and ``v``
  along world ``-y`` (a person further into the room, at larger y, is at a *smaller* row).
  Yaw turns the camera about the vertical, counter-clockwise seen from above: at yaw 90 deg,
  ``u`` increases along world ``+y`` and ``v`` along world ``+x``.

Pixel to world (``a``, ``b`` are metres along ``e_u``, ``e_v``)::

    a = (u - cx) * d / fx          b = (v - cy) * d / fy
    x = X + a * cos(yaw) + b * sin(yaw)
    y = Y + a * sin(yaw) - b * cos(yaw)
    z = H - d

World to pixel::

    d = H - z
    u = cx + fx * ( (x - X) * cos(yaw) + (y - Y) * sin(yaw)) / d
    v = cy + fy * ( (x - X) * sin(yaw) - (y - Y) * cos(yaw)) / d
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netrobot.shop.site import Sensor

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
        return a * c + b * s, a * s - b * c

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
            v = self.cy + self.fy * (ox * s - oy * c) / d
        return u, v, d

    def floor_footprint(self, z: float = 0.0) -> FloatArray:
        """World (x, y) of the image's outer corners at height ``z``: shape (4, 2), in image
        order bottom-left, bottom-right, top-right, top-left, which is counter-clockwise in
        world x, y (as image rows grow along -y at yaw 0, see the module docstring).
        At yaw 0 that is (min x, min y), (max x, min y), (max x, max y), (min x, max y)."""
        u = np.array([-0.5, self.width - 0.5, self.width - 0.5, -0.5])
        v = np.array([self.height - 0.5, self.height - 0.5, -0.5, -0.5])
        wx, wy, _ = self.pixel_to_world(u, v, np.full(4, self.height_m - z))
        return np.stack([wx, wy], axis=1)

    def sees(self, x: ArrayLike, y: ArrayLike, z: ArrayLike) -> NDArray[np.bool_]:
        """Whether world points fall inside the image and the sensor's depth range
        (occlusion is not considered)."""
        u, v, d = self.world_to_pixel(x, y, z)
        with np.errstate(invalid="ignore"):
            return ((u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)
                    & (d >= self.min_m) & (d <= self.max_m))
