"""Simulated recordings as a shop's sensor network records them: the simulated sensors'
output put through the real perception (:func:`~netrobot.perception.batch.perceive`), so the
recording has the tracker's ``perception/track`` and the phones' ``speech/association``
beside the simulator's ground truth (which only scores). The simulated samples are
perceived as they are made: only the perceived recording is written.

Two sensor paths: ``"depth"`` renders ceiling depth (only for sensors with someone in view)
and runs the real detector on it; ``"model"`` reports each sensor's detections from the
detection-level sensor model (:mod:`netrobot.sim.detections`), a hundred times cheaper. Both
go through the same tracker and speaker association.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from tqdm import tqdm

from netrobot import codec
from netrobot.perception.batch import Detected, PerceiveResult, groups_of, perceive_messages
from netrobot.perception.detector import PersonDetector
from netrobot.perception.stream import detection_message
from netrobot.shop.camera import CameraModel
from netrobot.sim.batch import BatchResult, Sequencer, run_frames, wire_of
from netrobot.sim.depth import DepthRenderer, PersonPose
from netrobot.sim.detections import DetectionModel
from netrobot.sim.samples import DEFAULT_EPOCH_NS, FrameEncoder
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Frame

Sensors = Literal["model", "depth"]


def detect_simulated(scenario: Scenario, interactions: int, seed: int, rate_hz: float,
                     sensor_ids: Sequence[str]) -> tuple[list[Detected], int]:
    """One worker's share of ``sensors="depth"``: the same simulation again (seeded, so the
    same people), depth rendered for its sensors while someone is in view, the detector
    run on each frame; nothing is written. The detectors learn the empty shop first (the
    sensors were on before the shop opened)."""
    site = scenario.site
    index = {s.id: i for i, s in enumerate(site.sensors)}
    sensors = [site.sensor(s) for s in sensor_ids]
    renderers = {s.id: DepthRenderer(site, s, seed=seed + index[s.id]) for s in sensors}
    views = {s.id: DetectionModel(site, s) for s in sensors}
    detectors = {s.id: PersonDetector(camera=CameraModel.from_sensor(s), sensor_id=s.id)
                 for s in sensors}
    for sid, detector in detectors.items():
        while not detector.ready:
            empty = renderers[sid].render([])
            if empty is not None:
                detector.learn_background(empty)
    _, frames = run_frames(scenario, interactions, seed, rate_hz=rate_hz)
    out: list[Detected] = []
    rendered = 0
    for frame in frames:
        stamp = DEFAULT_EPOCH_NS + round(frame.t_s * 1e9)
        poses = [PersonPose(p.x, p.y, p.heading, p.height_m, p.shoulder_width_m)
                 for p in frame.people]
        for sid, renderer in renderers.items():
            if not views[sid].in_view(poses):
                continue
            pixels = renderer.render(poses)
            if pixels is None:
                continue  # the sensor dropped this frame
            rendered += 1
            message = detection_message(sid, stamp, detectors[sid].detect(pixels, stamp))
            out.append(Detected(stamp, sid, codec.encode(message).payload))
    return out, rendered


def detect_simulated_depth(scenario: Scenario, interactions: int, seed: int, rate_hz: float,
                           *, workers: int | None = None) -> tuple[list[Detected], int, float]:
    """:func:`detect_simulated` over every sensor, the sensors split over ``workers``
    processes (default: every core); the detections in time order, frames, wall seconds."""
    groups = groups_of([s.id for s in scenario.site.sensors], workers or os.cpu_count() or 1)
    t0 = time.perf_counter()
    if len(groups) == 1:
        results = [detect_simulated(scenario, interactions, seed, rate_hz, groups[0])]
    else:
        n = len(groups)
        with ProcessPoolExecutor(max_workers=n) as pool:
            results = list(pool.map(detect_simulated, [scenario] * n, [interactions] * n,
                                    [seed] * n, [rate_hz] * n, groups))
    elapsed = time.perf_counter() - t0
    return sorted(d for found, _ in results for d in found), sum(n for _, n in results), elapsed


@dataclass(frozen=True, slots=True)
class _Made:
    """A simulated sample as batch perception reads a recorded one (nothing is written)."""

    topic: str
    log_ns: int
    wire_: codec.Wire
    invalid_reason: None = None

    def wire(self) -> codec.Wire:
        return self.wire_


def _made(sim_frames: Iterator[Frame], encoder: FrameEncoder, result: BatchResult,
          keep_frames: bool) -> Iterator[_Made]:
    """Every sample the simulation makes, as a recorder would log it (its stamp)."""
    sequencer = Sequencer()
    last_t = 0.0
    for frame in sim_frames:
        last_t = frame.t_s
        for keyed in encoder.encode(frame):
            keyed = sequencer.stamp(keyed)
            result.samples += 1
            yield _Made(keyed.key, keyed.sample.stamp_ns, wire_of(keyed))
        if keep_frames:
            result.frames.append(frame)
    for keyed in encoder.flush(last_t):
        keyed = sequencer.stamp(keyed)
        result.samples += 1
        yield _Made(keyed.key, keyed.sample.stamp_ns, wire_of(keyed))


def simulate_perceived(scenario: Scenario, output: str | Path, *, interactions: int,
                       seed: int = 0, sensors: Sensors = "model", rate_hz: float | None = None,
                       workers: int | None = None, keep_frames: bool = False,
                       progress: bool = False,
                       skeletons: bool = False) -> tuple[BatchResult, PerceiveResult]:
    """Simulate ``interactions`` and perceive them into ``output`` (one ``.mcap`` file) at
    ``rate_hz`` sensor frames per second (default 10): the simulation's samples go straight
    into batch perception (:func:`~netrobot.perception.batch.perceive_messages`), the
    perceived recording is the only file written. With ``sensors="depth"`` the depth is
    rendered and detected in ``workers`` processes (:func:`detect_simulated_depth`)."""
    rate_hz = rate_hz or 10.0
    detected: list[Detected] = []
    run = PerceiveResult([])
    if sensors == "depth":
        detected, run.frames, run.detect_s = detect_simulated_depth(
            scenario, interactions, seed, rate_hz, workers=workers)
        run.workers = len(groups_of([s.id for s in scenario.site.sensors],
                                    workers or os.cpu_count() or 1))
    sim, frames = run_frames(scenario, interactions, seed, rate_hz=rate_hz)
    encoder = FrameEncoder(scenario, site=scenario.site.name, seed=seed,
                           detections=sensors == "model", skeletons=skeletons)
    result = BatchResult([], interactions, 0.0, 0)
    frames = tqdm(frames, disable=not progress, unit="frame", desc="simulating")
    perceive_messages(_made(frames, encoder, result, keep_frames), output, scenario.site,
                      rate_hz=rate_hz, detected=detected, result=run,
                      inputs=f"simulated {scenario.name}, {interactions} interactions, "
                             f"seed {seed}, sensors {sensors}, {rate_hz:g} Hz")
    result.paths, result.simulated_s = run.paths, sim.t
    return result, run


__all__ = ["Sensors", "simulate_perceived"]
