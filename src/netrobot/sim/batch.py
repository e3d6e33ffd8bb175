"""``netrobot simulate``: N human-human interactions straight into an MCAP recording.

No bus in between: samples are encoded and validated as a publisher would, given per-key
sequence numbers and written with their simulated stamps as log times, so the file is what a
recorder would have written had the shop been live.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
from tqdm import tqdm

from netrobot import __version__, codec
from netrobot.messages import DepthFrame
from netrobot.recording.channels import to_entry
from netrobot.recording.writer import RecordingWriter
from netrobot.shop.site import Site
from netrobot.sim.behaviour import shop_day
from netrobot.sim.samples import FrameEncoder, Keyed
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Frame, Simulation


@dataclass
class BatchResult:
    paths: list[Path]
    interactions: int
    simulated_s: float
    samples: int
    frames: list[Frame] = field(default_factory=list)


class Sequencer:
    """Per-key sequence numbers, as each publisher would count."""

    def __init__(self) -> None:
        self._next: collections.Counter[str] = collections.Counter()

    def stamp(self, keyed: Keyed) -> Keyed:
        seq = self._next[keyed.key]
        self._next[keyed.key] += 1
        return Keyed(keyed.key, msgspec.structs.replace(keyed.sample, seq=seq), keyed.pixels)


def wire_of(keyed: Keyed) -> codec.Wire:
    if keyed.pixels is not None:
        assert isinstance(keyed.sample, DepthFrame)
        return codec.encode_depth(keyed.sample, keyed.pixels)
    return codec.encode(keyed.sample)


def run_frames(
    scenario: Scenario, interactions: int, seed: int, *, rate_hz: float
) -> tuple[Simulation, Iterator[Frame]]:
    sim = Simulation(scenario, seed=seed, dt=1.0 / rate_hz)
    sim.run_script(shop_day(sim, interactions))
    return sim, sim.frames()


def simulate_to_mcap(
    scenario: Scenario,
    output: str | Path,
    *,
    interactions: int,
    seed: int = 0,
    depth: bool = False,
    detections: bool = False,
    in_view_only: bool = False,
    skeletons: bool = False,
    rate_hz: float | None = None,
    keep_frames: bool = False,
    progress: bool = True,
    on_frame: Callable[[Frame], None] | None = None,
    installed: Site | None = None,
) -> BatchResult:
    """Simulate and record; tracks at ``rate_hz`` (default 10 Hz, 30 Hz with depth); depth
    rendered from ``installed``'s sensor poses when given (an installation error).
    ``detections``: each sensor's detections from the detection-level sensor model;
    ``in_view_only``: depth only of sensors with someone in view (after a warm-up)."""
    rate_hz = rate_hz or (30.0 if depth else 10.0)
    sim, frames = run_frames(scenario, interactions, seed, rate_hz=rate_hz)
    encoder = FrameEncoder(scenario, site=scenario.site.name, depth=depth, seed=seed,
                           installed=installed, detections=detections,
                           in_view_only=in_view_only, skeletons=skeletons)
    sequencer = Sequencer()
    result = BatchResult([], interactions, 0.0, 0)
    metadata = {
        "scenario": scenario.name,
        "seed": str(seed),
        "interactions": str(interactions),
        "depth": str(depth),
        "detections": str(detections),
        "skeletons": str(skeletons),
        "rate_hz": str(rate_hz),
        "simulator": f"netrobot {__version__}",
    }
    bar = tqdm(total=interactions, unit="interaction", disable=not progress, desc="simulating")
    with RecordingWriter(output, site=scenario.site.name, metadata=metadata) as writer:
        last_t = 0.0
        for frame in frames:
            last_t = frame.t_s
            for keyed in encoder.encode(frame):
                _write(writer, sequencer.stamp(keyed))
                result.samples += 1
            bar.update(sum(1 for e in frame.events if e.kind == "leave"))
            if keep_frames:
                result.frames.append(frame)
            if on_frame is not None:
                on_frame(frame)
        for keyed in encoder.flush(last_t):
            _write(writer, sequencer.stamp(keyed))
            result.samples += 1
    bar.close()
    result.paths = writer.paths
    result.simulated_s = sim.t
    return result


def _write(writer: RecordingWriter, keyed: Keyed) -> None:
    wire = wire_of(keyed)
    stamp = keyed.sample.stamp_ns
    writer.write(to_entry(keyed.key, wire.payload, wire.encoding, wire.attachment, stamp), stamp)
