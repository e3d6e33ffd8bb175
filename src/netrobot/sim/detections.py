"""A detection-level sensor model: what a ceiling sensor's detector would report, without
rendering depth.

Rendering every sensor's depth and running the detector on it costs about 3 ms a frame; a
training corpus of hundreds of interactions needs millions. :class:`DetectionModel` stands in
for render + detect: each person whose head a sensor sees (:meth:`CameraModel.sees`, no
occlusion) is reported with Gaussian position noise, missed now and then, and the sensor
sometimes reports a head where there is none. Its default rates are the real detector's on
rendered frames of the simulated shop (``bench/perceived_learning.py`` measures both on the
same people). What the detections go through next is the real tracker.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from netrobot.messages import PersonDetection, PersonDetections
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import Sensor, Site
from netrobot.sim.depth import PersonPose


@dataclass(frozen=True)
class DetectionErrors:
    """The modelled detector's errors: ``sigma_m`` position noise per axis (m), ``miss`` the
    share of people in view not reported in a frame, ``false_per_frame`` the mean number of
    heads reported where there is nobody, ``height_sigma_m`` head height noise (m),
    ``orientation_sigma_rad`` noise of the facing axis (reported mod pi, as the detector's)."""

    sigma_m: float = 0.004
    miss: float = 0.005
    false_per_frame: float = 0.001
    height_sigma_m: float = 0.01
    orientation_sigma_rad: float = 0.2


class DetectionModel:
    """One sensor's detections of the people around it (module docstring); seeded."""

    def __init__(self, site: Site, sensor: Sensor, *, errors: DetectionErrors | None = None,
                 seed: int = 0) -> None:
        self.site = site
        self.sensor = sensor
        self.camera = CameraModel.from_sensor(sensor)
        self.errors = errors or DetectionErrors()
        self.rng = np.random.default_rng(seed)
        self._cos, self._sin = math.cos(self.camera.yaw_rad), math.sin(self.camera.yaw_rad)
        footprint = self.camera.floor_footprint(1.7)
        self._lo, self._hi = footprint.min(axis=0), footprint.max(axis=0)

    def in_view(self, people: Sequence[PersonPose]) -> list[PersonPose]:
        """The people whose head top this sensor sees (:meth:`CameraModel.sees`, in scalar
        arithmetic: a frame has a handful of people, and numpy's overhead would dominate)."""
        return [p for p in people if self._sees(p.x, p.y, p.height_m)]

    def _sees(self, x: float, y: float, z: float) -> bool:
        cam = self.camera
        d = cam.height_m - z
        if not cam.min_m <= d <= cam.max_m:
            return False
        ox, oy = x - cam.x, y - cam.y
        u = cam.cx + cam.fx * (ox * self._cos + oy * self._sin) / d
        v = cam.cy + cam.fy * (ox * self._sin - oy * self._cos) / d
        return -0.5 <= u < cam.width - 0.5 and -0.5 <= v < cam.height - 0.5

    def detect(self, people: Sequence[PersonPose], stamp_ns: int, *,
               in_view_only: bool = True) -> PersonDetections | None:
        """This sensor's detections at ``stamp_ns`` of ``people`` (world frame); None when
        nobody is in view and ``in_view_only`` (a frame with nothing to find is skipped, as
        batch perception skips rendering it)."""
        e, rng = self.errors, self.rng
        found = []
        seen = self.in_view(people)
        if in_view_only and not seen:
            return None
        for p in seen:
            if rng.random() < e.miss:
                continue
            dx, dy = rng.normal(0.0, e.sigma_m, 2)
            axis = p.heading_rad + rng.normal(0.0, e.orientation_sigma_rad)
            found.append(self._detection(p.x + dx, p.y + dy,
                                         p.height_m + rng.normal(0.0, e.height_sigma_m),
                                         _wrap_pi(axis)))
        for _ in range(rng.poisson(e.false_per_frame)):
            x, y = rng.uniform(self._lo, self._hi)
            found.append(self._detection(float(x), float(y), float(rng.uniform(1.0, 1.9)), None,
                                         score=0.3))
        return PersonDetections(stamp_ns=stamp_ns, frame_id="world", source=self.sensor.id,
                                seq=0, sensor_id=self.sensor.id, detections=found)

    def _detection(self, x: float, y: float, height: float, orientation: float | None, *,
                   score: float = 0.9) -> PersonDetection:
        var = self.errors.sigma_m ** 2
        return PersonDetection(x=float(x), y=float(y), head_height_m=float(height),
                               covariance=[var, 0.0, 0.0, var], score=score,
                               orientation_rad=orientation)


def _wrap_pi(a: float) -> float:
    """A facing known only up to pi, in [-pi/2, pi/2) as the detector reports it."""
    return (a + math.pi / 2) % math.pi - math.pi / 2


__all__ = ["DetectionErrors", "DetectionModel"]
