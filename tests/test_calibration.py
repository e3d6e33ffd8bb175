"""Sensor calibration: the pose fit on detections whose true poses are known, the floor fit,
and the command's refusals."""

from __future__ import annotations

import math
import subprocess
import sys

import msgspec
import numpy as np
import pytest

from netrobot.errors import ConfigError
from netrobot.perception.calibration import PoseCalibrator, floor_fit
from netrobot.perception.types import Detection
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import load_site
from netrobot.sim.installation import installed_site

SITE = load_site("camera-shop")
MARKS = [(1.0, 1.2), (4.2, 1.4), (2.2, 3.0)]


def detections_of(truth, people_at, t_ns: int, rng) -> list[Detection]:
    """What each sensor reports of ``people_at``: seen from its true pose, placed in the
    world through its nominal one (as a detector knowing only the site file does)."""
    out = []
    for nominal, true in zip(SITE.sensors, truth.sensors, strict=True):
        cam = CameraModel.from_sensor(true)
        for x, y in people_at:
            if not cam.sees(x, y, 1.7):
                continue
            ty = math.radians(true.yaw_deg)
            dx, dy = x - true.x, y - true.y
            lx = math.cos(ty) * dx + math.sin(ty) * dy + rng.normal(0, 0.004)
            ly = -math.sin(ty) * dx + math.cos(ty) * dy + rng.normal(0, 0.004)
            ny = math.radians(nominal.yaw_deg)
            wx = nominal.x + math.cos(ny) * lx - math.sin(ny) * ly
            wy = nominal.y + math.sin(ny) * lx + math.cos(ny) * ly
            out.append(Detection(nominal.id, t_ns, wx, wy, 1.7, (1.6e-5, 0, 0, 1.6e-5), 1.0))
    return out


def test_poses_are_recovered_from_people_in_the_overlaps():
    truth = installed_site(SITE, seed=4)
    rng = np.random.default_rng(0)
    dets, t = [], 0
    for mark in MARKS:  # the installer alone on each mark
        for _ in range(20):
            dets += detections_of(truth, [mark], t, rng)
            t += 33_333_333
    until = t
    for _ in range(3000):  # then people anywhere, one at a time
        dets += detections_of(truth, [(rng.uniform(0.3, 5.7), rng.uniform(0.3, 4.2))], t, rng)
        t += 33_333_333
    fit = PoseCalibrator(SITE.sensors, marks=MARKS, marks_until_ns=until).fit(dets)
    for true in truth.sensors:
        pose = fit.poses_[true.id]
        assert math.hypot(pose.x - true.x, pose.y - true.y) < 0.005, true.id
        assert abs(math.degrees(pose.yaw_rad) - true.yaw_deg) < 0.2, true.id
        assert pose.sigma_x_m < 0.05 and pose.observations > 0


def test_a_frame_needs_an_anchor_or_two_marks():
    with pytest.raises(ConfigError, match="anchor"):
        PoseCalibrator(SITE.sensors, marks=[(1.0, 1.0)])
    with pytest.raises(ConfigError, match="not a sensor"):
        PoseCalibrator(SITE.sensors, anchor="nope")


def test_floor_fit_gives_height_and_tilt():
    sensor = msgspec.structs.replace(SITE.sensors[0], height_m=2.93)
    cam = CameraModel.from_sensor(sensor)
    _, u = np.mgrid[0:cam.height, 0:cam.width]
    a = (u - cam.cx) / cam.fx
    depth = 2.93 / (1 - math.tan(math.radians(1.5)) * a)  # floor seen 1.5 deg tilted
    depth[:50, :80] = 2.0  # a table
    fit = floor_fit(depth * 1000, cam)
    assert fit.height_m == pytest.approx(2.93, abs=0.005)
    assert fit.tilt_deg == pytest.approx(1.5, abs=0.1)


def test_calibrate_refuses_a_file_that_is_not_a_recording(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_text("not mcap")
    proc = subprocess.run(
        [sys.executable, "-m", "netrobot", "calibrate", "--site", "camera-shop", str(bad),
         "--anchor", "kinect-1", "-o", str(tmp_path / "out.yaml")],
        capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not an MCAP" in proc.stderr
    assert "Traceback" not in proc.stderr
