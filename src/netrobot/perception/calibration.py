"""Where each ceiling sensor truly hangs, from the shop's own data (no I/O; gtsam).

A site plan is never exact: a sensor 5 cm or 2 deg off its planned pose puts one person in
two places in an overlap, and the tracker splits them into two tracks. Calibration measures
the poses instead:

* **Height** from the floor plane in the depth image of the empty shop (the detector's
  learned background): a plane fitted to the floor pixels in the camera frame gives the
  depth at the optical axis (the height) and the tilt, which is reported (the camera model
  assumes a level sensor, so a tilt over a degree or so needs the sensor re-hung).
* **x, y and yaw** from people walking through overlapping views. A detection is a person's
  head in the world *as the nominal pose places it*; undone through that pose it is where the
  sensor itself saw the person (``local``), which no pose error changes. Detections of two
  or more sensors in one frame period that lie within ``match_gate_m`` of each other, with
  nobody else within ``isolation_m``, are one person: a landmark. A gtsam factor graph holds
  a Pose2 per sensor and a Point2 per landmark, one bearing-range factor per detection
  (Huber-robust), a weak prior on every nominal pose, and the gauge fixed by one ``anchor``
  sensor or by ``marks``: floor points someone stood on, alone, whose landmarks are tied to
  the mark. Levenberg-Marquardt solves it; the marginals give each pose's uncertainty.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import gtsam
import msgspec
import numpy as np
from numpy.typing import NDArray

from netrobot.errors import ConfigError
from netrobot.geometry import XY, wrap_angle
from netrobot.perception.detector import PersonDetector
from netrobot.perception.types import Detection
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import Sensor, SensorCalibration, Site

FRAME_NS = 33_333_333
"""Detections of different sensors whose stamps share a 1/30 s period are simultaneous."""


@dataclass(frozen=True)
class FloorFit:
    """The empty floor as one sensor sees it: depth at the optical axis (its height above
    the floor, m), the tilt of its optical axis from the vertical (deg), pixels used."""

    height_m: float
    tilt_deg: float
    pixels: int


def floor_fit(background_mm: NDArray[np.floating], camera: CameraModel, stride: int = 1,
              band_m: float = 0.04) -> FloorFit:
    """Fit the floor plane to the empty shop's depth (mm, subsampled by ``stride``).

    Floor pixels are those within ``band_m`` of the most common depth (the floor is most of
    a ceiling sensor's view); the plane is fitted in the camera frame as
    ``Z = p X + q Y + h`` (X, Y, Z camera coordinates, metres), so ``h`` is the depth at the
    optical axis and ``atan(hypot(p, q))`` the tilt."""
    d = np.asarray(background_mm, dtype=np.float64) / 1000.0
    valid = d > 0
    if valid.sum() < 100:
        raise ConfigError("too few depth readings of the empty shop to find the floor")
    hist, edges = np.histogram(d[valid], bins=np.arange(0.0, camera.max_m + 0.02, 0.01))
    peak = edges[np.argmax(hist)] + 0.005
    floor = valid & (np.abs(d - peak) < band_m)
    rows, cols = np.nonzero(floor)
    z = d[rows, cols]
    x = (cols * stride - camera.cx) / camera.fx * z
    y = (rows * stride - camera.cy) / camera.fy * z
    design = np.column_stack([x, y, np.ones_like(x)])
    (p, q, h), *_ = np.linalg.lstsq(design, z, rcond=None)
    return FloorFit(float(h), math.degrees(math.atan(math.hypot(p, q))), int(floor.sum()))


@dataclass(frozen=True)
class CalibratedPose:
    """One sensor's estimated pose (metres, radians) with its 1-sigma uncertainty."""

    sensor_id: str
    x: float
    y: float
    yaw_rad: float
    sigma_x_m: float
    sigma_y_m: float
    sigma_yaw_rad: float
    observations: int
    residual_rms_m: float


@dataclass
class _Landmark:
    members: list[tuple[str, XY, NDArray[np.float64]]]
    """(sensor, local position, its 2x2 covariance in the sensor's frame, m^2)"""
    world: XY  # where the nominal poses put it (initial guess)
    mark: XY | None = None


def _local(sensor: Sensor, d: Detection) -> tuple[XY, NDArray[np.float64]]:
    """A detection (nominal world frame) in the sensor's own frame, undoing the nominal
    pose, with its covariance turned alike (a head cut by the image border is uncertain
    across that border only, and says so)."""
    yaw = math.radians(sensor.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = d.x - sensor.x, d.y - sensor.y
    rot = np.array([[c, s], [-s, c]])
    cov = rot @ np.array(d.covariance, dtype=np.float64).reshape(2, 2) @ rot.T
    return (c * dx + s * dy, -s * dx + c * dy), cov


def _bearing_range_cov(lx: float, ly: float, cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """A local-frame position covariance as (bearing, range) covariance (first order)."""
    r2 = max(lx * lx + ly * ly, 0.05 ** 2)
    r = math.sqrt(r2)
    jac = np.array([[-ly / r2, lx / r2], [lx / r, ly / r]])
    return jac @ cov @ jac.T


class PoseCalibrator:
    """Estimates sensors' x, y and yaw from their detections (see the module docstring).

    ``fit(detections)`` takes every sensor's detections (world frame under the nominal
    poses, as the detectors publish them) and sets ``poses_`` (sensor id ->
    :class:`CalibratedPose`), ``landmarks_`` (how many) and ``residuals_`` (sensor id ->
    world residual vectors, m, of its detections at the solution).
    """

    def __init__(self, sensors: Sequence[Sensor], *, anchor: str | None = None,
                 marks: Sequence[XY] = (), match_gate_m: float = 0.35,
                 isolation_m: float = 0.9, mark_radius_m: float = 0.3,
                 sigma_m: float = 0.02, mark_sigma_m: float = 0.01,
                 prior_sigma_m: float = 0.3, prior_sigma_deg: float = 10.0,
                 max_sigma_m: float = 0.05, max_landmarks: int = 6000,
                 marks_until_ns: int | None = None) -> None:
        self.sensors = {s.id: s for s in sensors}
        if anchor is not None and anchor not in self.sensors:
            raise ConfigError(f"anchor {anchor!r} is not a sensor of the site; known: "
                              f"{', '.join(self.sensors)}")
        if anchor is None and len(marks) < 2:
            raise ConfigError("calibration needs an anchor sensor or at least two marked "
                              "floor points to fix the shop's frame")
        self.anchor = anchor
        self.marks = [tuple(m) for m in marks]
        self.match_gate_m = match_gate_m
        self.isolation_m = isolation_m
        self.mark_radius_m = mark_radius_m
        self.sigma_m = sigma_m
        self.mark_sigma_m = mark_sigma_m
        self.prior_sigma_m = prior_sigma_m
        self.prior_sigma_deg = prior_sigma_deg
        self.max_sigma_m = max_sigma_m
        self.marks_until_ns = marks_until_ns
        """Marks hold for detections up to this stamp (the installer alone on them)."""
        self.max_landmarks = max_landmarks

    # -- association -----------------------------------------------------------------------
    def landmarks(self, detections: Iterable[Detection]) -> list[_Landmark]:
        """Simultaneous detections grouped into unambiguous people (see the docstring)."""
        bins: dict[int, list[Detection]] = defaultdict(list)
        for d in detections:
            if d.sensor_id in self.sensors and max(d.covariance[0], d.covariance[3]) <= \
                    self.max_sigma_m ** 2:
                bins[(d.stamp_ns + FRAME_NS // 2) // FRAME_NS].append(d)
        out = []
        for group in bins.values():
            out += self._group(group, marks=self.marks_until_ns is None
                               or group[0].stamp_ns <= self.marks_until_ns)
        if len(out) > self.max_landmarks:  # consecutive frames say much the same
            marked = [lm for lm in out if lm.mark is not None]
            plain = [lm for lm in out if lm.mark is None]
            keep = max(self.max_landmarks - len(marked), 0)
            step = len(plain) / max(keep, 1)
            out = marked + [plain[int(i * step)] for i in range(keep)]
        return out

    def _group(self, dets: list[Detection], marks: bool) -> list[_Landmark]:
        n = len(dets)
        parent = list(range(n))

        def root(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        xy = np.array([(d.x, d.y) for d in dets])
        dist = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        for i in range(n):
            for j in range(i + 1, n):
                if dets[i].sensor_id != dets[j].sensor_id and dist[i, j] < self.match_gate_m:
                    parent[root(i)] = root(j)
        clusters: dict[int, list[int]] = defaultdict(list)
        for i in range(n):
            clusters[root(i)].append(i)
        out = []
        for members in clusters.values():
            sensors = [dets[i].sensor_id for i in members]
            if len(set(sensors)) != len(sensors):
                continue  # one sensor saw two heads here: ambiguous
            others = [i for i in range(n) if i not in members]
            if others and dist[np.ix_(members, others)].min() < self.isolation_m:
                continue  # someone else close by: which is which is not certain
            centre = tuple(xy[members].mean(axis=0))
            mark = next((m for m in self.marks if marks
                         and math.dist(m, centre) < self.mark_radius_m), None)
            if len(members) < 2 and mark is None:
                continue
            out.append(_Landmark(
                [(dets[i].sensor_id, *_local(self.sensors[dets[i].sensor_id], dets[i]))
                 for i in members], (float(centre[0]), float(centre[1])), mark))
        return out

    # -- solve -----------------------------------------------------------------------------
    def fit(self, detections: Iterable[Detection]) -> PoseCalibrator:
        found = self.landmarks(detections)
        if not found:
            raise ConfigError("no person was seen by two sensors at once (or on a mark): "
                              "calibration needs people walking through the overlaps")
        ids = list(self.sensors)
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        prior = gtsam.noiseModel.Diagonal.Sigmas(np.array(
            [self.prior_sigma_m, self.prior_sigma_m, math.radians(self.prior_sigma_deg)]))
        fixed = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-4, 1e-4, 1e-5]))
        for k, sid in enumerate(ids):
            s = self.sensors[sid]
            pose = gtsam.Pose2(s.x, s.y, math.radians(s.yaw_deg))
            values.insert(gtsam.symbol("x", k), pose)
            graph.add(gtsam.PriorFactorPose2(gtsam.symbol("x", k), pose,
                                             fixed if sid == self.anchor else prior))
        huber = gtsam.noiseModel.mEstimator.Huber.Create(1.345)
        mark_noise = gtsam.noiseModel.Isotropic.Sigma(2, self.mark_sigma_m)
        index = {sid: k for k, sid in enumerate(ids)}
        seen: dict[str, int] = defaultdict(int)
        for n, lm in enumerate(found):
            key = gtsam.symbol("l", n)
            values.insert(key, gtsam.Point2(*lm.world))
            if lm.mark is not None:
                graph.add(gtsam.PriorFactorPoint2(key, gtsam.Point2(*lm.mark), mark_noise))
            for sid, (lx, ly), cov in lm.members:
                r = max(math.hypot(lx, ly), 0.05)
                noise = gtsam.noiseModel.Robust.Create(
                    huber, gtsam.noiseModel.Gaussian.Covariance(_bearing_range_cov(
                        lx, ly, cov + self.sigma_m ** 2 * np.eye(2))))
                graph.add(gtsam.BearingRangeFactor2D(
                    gtsam.symbol("x", index[sid]), key, gtsam.Rot2(math.atan2(ly, lx)), r,
                    noise))
                seen[sid] += 1
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(100)
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        try:
            marginals = gtsam.Marginals(graph, result)
        except RuntimeError:
            marginals = None
        residuals: dict[str, list[XY]] = defaultdict(list)
        for n, lm in enumerate(found):
            p = result.atPoint2(gtsam.symbol("l", n))
            for sid, local, _ in lm.members:
                w = result.atPose2(gtsam.symbol("x", index[sid])).transformFrom(
                    gtsam.Point2(*local))
                residuals[sid].append((float(w[0] - p[0]), float(w[1] - p[1])))
        self.landmarks_ = len(found)
        self.residuals_ = {sid: np.array(residuals[sid]).reshape(-1, 2) for sid in ids}
        self.poses_ = {}
        for sid in ids:
            key = gtsam.symbol("x", index[sid])
            pose = result.atPose2(key)
            cov = (marginals.marginalCovariance(key) if marginals is not None
                   else np.full((3, 3), np.nan))
            res = self.residuals_[sid]
            self.poses_[sid] = CalibratedPose(
                sid, float(pose.x()), float(pose.y()), wrap_angle(float(pose.theta())),
                *(float(math.sqrt(max(cov[i, i], 0.0))) for i in range(3)),
                observations=seen[sid],
                residual_rms_m=float(np.sqrt((res ** 2).sum(axis=1).mean())) if len(res) else
                float("nan"))
        return self


@dataclass
class SiteCalibration:
    """A site's calibration: the fitted poses, each sensor's floor, and what was matched."""

    poses: dict[str, CalibratedPose]
    floors: dict[str, FloorFit]
    landmarks: int
    residuals: dict[str, NDArray[np.float64]] = field(repr=False)

    def site(self, nominal: Site) -> Site:
        """``nominal`` with every calibrated sensor's pose and its uncertainty written in."""
        sensors = []
        for sensor in nominal.sensors:
            pose, floor = self.poses.get(sensor.id), self.floors.get(sensor.id)
            if pose is None or floor is None:
                sensors.append(sensor)
                continue
            sensors.append(msgspec.structs.replace(
                sensor, x=round(pose.x, 4), y=round(pose.y, 4),
                height_m=round(floor.height_m, 4),
                yaw_deg=round(math.degrees(pose.yaw_rad), 3),
                calibration=SensorCalibration(
                    sigma_x_m=round(pose.sigma_x_m, 5), sigma_y_m=round(pose.sigma_y_m, 5),
                    sigma_yaw_deg=round(math.degrees(pose.sigma_yaw_rad), 4),
                    tilt_deg=round(floor.tilt_deg, 3), observations=pose.observations,
                    residual_rms_m=round(pose.residual_rms_m, 4))))
        return msgspec.structs.replace(nominal, sensors=sensors)


def calibrate(site: Site, frames: Iterable[tuple[str, int, NDArray[np.uint16]]], *,
              anchor: str | None = None, marks: Sequence[XY] = (),
              marks_until_s: float | None = None) -> SiteCalibration:
    """Calibrate ``site``'s sensors from depth frames ``(sensor id, stamp ns, uint16 mm)`` in
    time order, starting with the empty shop (what the detectors learn their background
    from, and the floor is fitted to); ``marks`` were stood on during the first
    ``marks_until_s`` seconds (None: throughout)."""
    detectors = {s.id: PersonDetector(camera=CameraModel.from_sensor(s), sensor_id=s.id)
                 for s in site.sensors}
    floors: dict[str, FloorFit] = {}
    detections: list[Detection] = []
    start_ns: int | None = None
    for sensor_id, stamp_ns, pixels in frames:
        start_ns = stamp_ns if start_ns is None else start_ns
        detector = detectors.get(sensor_id)
        if detector is None:
            continue
        detections += detector.detect(pixels, stamp_ns)
        if detector.ready and sensor_id not in floors:
            floors[sensor_id] = floor_fit(detector.background_, detector.camera,
                                          detector.stride)
    missing = [s.id for s in site.sensors if s.id not in floors]
    if len(missing) == len(site.sensors):
        raise ConfigError("no sensor saw enough frames of the empty shop to learn its floor")
    until = (None if marks_until_s is None or start_ns is None
             else start_ns + round(marks_until_s * 1e9))
    fit = PoseCalibrator(site.sensors, anchor=anchor, marks=marks,
                         marks_until_ns=until).fit(detections)
    return SiteCalibration(fit.poses_, floors, fit.landmarks_, fit.residuals_)


def plot_residuals(result: SiteCalibration, path: str | Path) -> Path:
    """Each sensor's residuals at the solution (cm, world frame), one panel per sensor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = list(result.residuals)
    cols = min(4, len(ids))
    rows = -(-len(ids) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3 * rows), squeeze=False)
    for ax, sid in zip(axes.ravel(), ids, strict=False):
        res = result.residuals[sid] * 100
        ax.scatter(res[:, 0], res[:, 1], s=4, alpha=0.5)
        pose = result.poses[sid]
        ax.set_title(f"{sid}: {pose.observations} obs, rms {pose.residual_rms_m * 100:.1f} cm",
                     fontsize=8)
        ax.set_xlim(-5, 5)
        ax.set_ylim(-5, 5)
        ax.set_aspect("equal")
        ax.axhline(0, lw=0.5, color="grey")
        ax.axvline(0, lw=0.5, color="grey")
    for ax in axes.ravel()[len(ids):]:
        ax.axis("off")
    fig.suptitle("calibration residuals (cm, world x / y)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
