"""Simulator benchmark: depth rendering on one core, and batch interactions per minute.

Part 1, depth rendering: can one core simulate the shop's ceiling sensors in real time?

Each of the scenario's sensors (``--scenario``, default the camera shop; ``phone-shop`` mixes
Kinect v1 and v2) gets a :class:`netrobot.sim.depth.DepthRenderer` (default Kinect v2 noise,
frame drops off so that cheap dropped frames do not flatter the number).
64 scenes per sensor are drawn up front, each with 2-6 bodies standing inside that sensor's
view (random height, shoulders and heading; one in five scenes includes the robot), and the
renderers are cycled round-robin on the calling thread until ``seconds`` have passed.

Measured: ``render_ms_per_frame`` (mean wall time of one :meth:`render`), its p95,
``render_fps_per_sensor`` = 1000 / mean and ``sensors_at_30fps`` = that / 30, the number of
30 fps sensors one core keeps up with (the target is at least 4). ``construct_ms`` is the
one-off cost of building one renderer (static scene and noise bank).

Baseline in the same run: ``copy_fps`` = full 512x424 uint16 frame copies per second (the
least a renderer must do per frame), so ``render_fps_per_sensor / copy_fps`` compares across
machines.

Part 2, batch: ``netrobot simulate`` of ``--interactions`` (default 178, the reference
paper's count) human-human interactions without depth into a temporary MCAP file:
``interactions_per_min``. Baseline: the same seed simulated without encoding or writing
(``sim_only_interactions_per_min``), so the cost of validation and recording shows.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from netrobot.sim.depth import DepthNoise, DepthRenderer, PersonPose
from netrobot.sim.scenario import Scenario, load_scenario

SCENES_PER_SENSOR = 64


def _clipped(rng: np.random.Generator, mean: float, sd: float, low: float, high: float) -> float:
    return float(np.clip(rng.normal(mean, sd), low, high))


def random_scene(scenario: Scenario, renderer: DepthRenderer, rng: np.random.Generator
                 ) -> list[PersonPose]:
    """2-6 bodies whose heads the renderer's sensor sees, on free floor inside the room."""
    b, room, cam = scenario.behaviour, scenario.site.room, renderer.camera
    people: list[PersonPose] = []
    want = int(rng.integers(2, 7))
    while len(people) < want:
        x, y = rng.uniform(0.3, room.width - 0.3), rng.uniform(0.3, room.depth - 0.3)
        height = _clipped(rng, b.body_height.mean, b.body_height.sd, b.body_height.low,
                          b.body_height.high)
        blocked = any(o.contains(x, y, 0.3) for o in scenario.site.obstacles)
        if not cam.sees(x, y, height) or blocked:
            continue
        robot = not people and rng.random() < 0.2
        people.append(PersonPose(
            x, y, float(rng.uniform(-np.pi, np.pi)), height,
            _clipped(rng, b.shoulder_width.mean, b.shoulder_width.sd, b.shoulder_width.low,
                     b.shoulder_width.high), kind="robot" if robot else "person"))
    return people


def measure_render(seconds: float, scenario_name: str = "camera-shop", seed: int = 0
                   ) -> dict[str, Any]:
    """Render frames single-threaded for about ``seconds`` and return the timing summary."""
    scenario = load_scenario(scenario_name)
    rng = np.random.default_rng(seed)
    noise = DepthNoise(frame_drop=0.0)
    t0 = time.perf_counter()
    renderers = [DepthRenderer(scenario.site, s, seed=seed + i, noise=noise)
                 for i, s in enumerate(scenario.site.sensors)]
    construct_ms = (time.perf_counter() - t0) * 1000 / len(renderers)
    scenes = [[random_scene(scenario, r, rng) for _ in range(SCENES_PER_SENSOR)]
              for r in renderers]
    times: list[float] = []
    bodies: list[int] = []
    deadline = time.perf_counter() + seconds
    i = 0
    while time.perf_counter() < deadline:
        k = i % len(renderers)
        scene = scenes[k][(i // len(renderers)) % SCENES_PER_SENSOR]
        start = time.perf_counter()
        renderers[k].render(scene)
        times.append(time.perf_counter() - start)
        bodies.append(len(scene))
        i += 1
    ms = np.asarray(times) * 1000
    mean_ms = float(ms.mean())
    return {
        "render_ms_per_frame": round(mean_ms, 3),
        "render_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "render_fps_per_sensor": round(1000 / mean_ms, 1),
        "sensors_at_30fps": round(1000 / mean_ms / 30, 2),
        "frames": len(times),
        "bodies_in_view_mean": round(float(np.mean(bodies)), 2),
        "sensors": len(renderers),
        "construct_ms": round(construct_ms, 1),
    }


def measure_copy(seconds: float = 1.0) -> float:
    """Frames per second of a bare full-frame copy: the floor under any renderer."""
    src = np.full((424, 512), 3000, np.uint16)
    dst = np.empty_like(src)
    n, deadline = 0, time.perf_counter() + seconds
    start = time.perf_counter()
    while time.perf_counter() < deadline:
        np.copyto(dst, src)
        n += 1
    return n / (time.perf_counter() - start)


def measure_batch(interactions: int, scenario_name: str, seed: int) -> dict[str, Any]:
    """Interactions per minute written to MCAP, beside simulation alone."""
    from netrobot.sim.batch import run_frames, simulate_to_mcap

    scenario = load_scenario(scenario_name)
    start = time.perf_counter()
    _sim, frames = run_frames(scenario, interactions, seed, rate_hz=10.0)
    for _ in frames:
        pass
    sim_only_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        result = simulate_to_mcap(scenario, Path(tmp) / "batch.mcap", interactions=interactions,
                                  seed=seed, progress=True)
        batch_s = time.perf_counter() - start
        size = sum(p.stat().st_size for p in result.paths)
    return {
        "interactions": interactions,
        "batch_s": round(batch_s, 2),
        "interactions_per_min": round(interactions / batch_s * 60, 1),
        "sim_only_interactions_per_min": round(interactions / sim_only_s * 60, 1),
        "simulated_hours": round(result.simulated_s / 3600, 2),
        "samples": result.samples,
        "mcap_mb": round(size / 1e6, 1),
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="rendering time to measure")
    p.add_argument("--interactions", type=int, default=178, help="batch interactions")
    p.add_argument("--scenario", default="camera-shop")
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    print(f"rendering depth frames for {args.seconds:g} s ...", file=sys.stderr)
    result = measure_render(args.seconds, args.scenario, args.seed)
    result["copy_fps"] = round(measure_copy(), 1)
    result["render_vs_copy"] = round(result["render_fps_per_sensor"] / result["copy_fps"], 4)
    print(f"simulating {args.interactions} interactions ...", file=sys.stderr)
    result.update(measure_batch(args.interactions, args.scenario, args.seed))
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
