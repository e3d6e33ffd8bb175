"""Calibration benchmark: sensors hung off the site plan, calibrated from people walking.

The default shop (12 Kinect v2 at 3 m) with an installation error on every sensor (5 cm in
x, y and height, 2 deg in yaw, seeded: :mod:`netrobot.sim.installation`). Depth is rendered
from the true poses; the detectors and the calibration only know the site file's nominal
ones. The recording calibration reads: the empty shop for the detectors' warm-up, an
installer standing 2 s on each of three marked floor points, then ``--people`` people
walking and browsing for ``--duration`` s.

- ``position_error_cm_p95``, ``angle_error_deg_p95``: calibrated pose vs true pose, 95th
  percentile over sensors (``height_error_cm_p95`` too); ``nominal_*`` the same for the
  uncalibrated site file (the baseline).
- ``nominal``, ``calibrated``, ``true_poses``: ``{rmse_m, duplicate_tracks,
  id_switches_per_10_person_min}`` of the tracker (bench/tracking.py's offline pipeline) on
  a second scene of the same shop, with detectors assuming each set of poses.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

import numpy as np
from tracking import EPOCH_NS, RATE_HZ, crowd_scene, poses_of, track_offline

from netrobot.perception.calibration import calibrate
from netrobot.shop.site import Site
from netrobot.sim.depth import DepthRenderer, PersonPose
from netrobot.sim.installation import installed_site
from netrobot.sim.scenario import load_scenario

MARKS = [(1.0, 1.2), (4.2, 1.4), (2.2, 3.0)]
"""Floor points the installer marked and stood on (away from the counter and displays)."""


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def calibration_frames(installed: Site, frames, seed: int, rng: np.random.Generator):
    """(sensor id, stamp ns, pixels) in time order, rendered from the installed poses."""
    renderers = [DepthRenderer(installed, s, seed=seed + 100 + i)
                 for i, s in enumerate(installed.sensors)]
    scenes: list[list[PersonPose]] = [[] for _ in range(int(2 * RATE_HZ))]  # empty shop
    for mx, my in MARKS:  # the installer on each mark, swaying a little
        for _ in range(int(2 * RATE_HZ)):
            dx, dy = rng.normal(0.0, 0.005, 2)
            scenes.append([PersonPose(mx + dx, my + dy, 0.0, 1.75, 0.45)])
    scenes += [poses_of(f) for f in frames]
    for n, people in enumerate(scenes):
        stamp = EPOCH_NS + round(n / RATE_HZ * 1e9)
        for r in renderers:
            pixels = r.render(people)
            if pixels is not None:
                yield r.sensor.id, stamp, pixels


def pose_errors(estimate: Site, truth: Site) -> dict[str, float]:
    pos, ang, hgt = [], [], []
    for e, t in zip(estimate.sensors, truth.sensors, strict=True):
        pos.append(math.hypot(e.x - t.x, e.y - t.y) * 100)
        ang.append(abs((e.yaw_deg - t.yaw_deg + 180) % 360 - 180))
        hgt.append(abs(e.height_m - t.height_m) * 100)
    p95 = lambda xs: round(float(np.percentile(xs, 95)), 3)  # noqa: E731
    return {"position_error_cm_p95": p95(pos), "angle_error_deg_p95": p95(ang),
            "height_error_cm_p95": p95(hgt)}


TRACK_KEYS = ("rmse_m", "duplicate_tracks", "id_switches_per_10_person_min", "mota")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--people", type=int, default=8)
    p.add_argument("--duration", type=float, default=60.0, help="calibration walk, s")
    p.add_argument("--track-duration", type=float, default=40.0, help="tracking scene, s")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    scenario = load_scenario("camera-shop")
    nominal = scenario.site
    truth = installed_site(nominal, seed=args.seed)
    log(f"simulating {args.people} people for {args.duration:g} s ...")
    walk = crowd_scene(scenario, args.seed, args.people, args.duration)
    log("calibrating ...")
    t0 = time.perf_counter()
    result = calibrate(nominal, calibration_frames(truth, walk, args.seed,
                                                   np.random.default_rng(args.seed)),
                       marks=MARKS, marks_until_s=8.0)
    spent = time.perf_counter() - t0
    calibrated = result.site(nominal)
    out: dict[str, Any] = {"sensors": len(nominal.sensors), "people": args.people,
                           "duration_s": args.duration, "landmarks": result.landmarks,
                           "calibration_s": round(spent, 1)}
    out.update(pose_errors(calibrated, truth))
    out.update({f"nominal_{k}": v for k, v in pose_errors(nominal, truth).items()})
    log("tracking with nominal, calibrated and true poses ...")
    scene = crowd_scene(scenario, args.seed + 1, args.people, args.track_duration)
    for name, assumed in (("nominal", nominal), ("calibrated", calibrated),
                          ("true_poses", truth)):
        metrics = track_offline(scenario, scene, args.seed, installed=truth, assumed=assumed)
        out[name] = {k: metrics[k] for k in TRACK_KEYS}
        log(f"  {name}: {out[name]}")
    t, c = out["true_poses"], out["calibrated"]
    out["meets_bar"] = bool(
        out["position_error_cm_p95"] <= 1.0 and out["angle_error_deg_p95"] <= 0.3
        and c["rmse_m"] <= 1.1 * t["rmse_m"] and c["duplicate_tracks"] <= t["duplicate_tracks"]
        and c["id_switches_per_10_person_min"] <= t["id_switches_per_10_person_min"])
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
