"""Batch perception: a recording in, the same recording out with what the live perception
services would have published on it, computed as fast as the cores allow.

``netrobot perceive IN.mcap... -o OUT.mcap`` runs

1. the **detector** of every ceiling sensor over its recorded depth frames
   (:class:`~netrobot.perception.detector.PersonDetector`, one per sensor), the sensors split
   into groups, one worker process per group (a detector is independent of the others, and
   the frames are most of the work); a recording that already holds detections (a live
   site's, or the simulator's detection-level sensor model) and no depth keeps them;
2. the **tracker** over every sensor's detections in time order
   (:class:`~netrobot.perception.stream.TrackStream`, the core the live tracker service
   runs), the robot labelled from its ``robot/state``;
3. the **speaker association** of the phones
   (:class:`~netrobot.phones.association.SpeakerAssociator`, the phone service's core): each
   phone heard in ``speech/utterance`` is registered with the role it sent (a shopkeeper's
   phone with the shopkeeper home as its spot, as the shop registers it), its utterances get
   their speaker's track and its associations are published on ``speech/association``.

Everything else is copied as it was; tracks and associations already in the input are
replaced. Outputs are written with the log time of the sample they follow from, as a
recorder on the live bus would (within a frame's processing time).
"""

from __future__ import annotations

import collections
import heapq
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import msgspec

from netrobot import codec, keys
from netrobot.messages import (
    AsrUtterance,
    PersonDetections,
    RobotState,
    Sample,
)
from netrobot.perception.detector import PersonDetector
from netrobot.perception.services import millimetres
from netrobot.perception.stream import TrackStream, detection_message, tracker_for
from netrobot.perception.tracker import Tracker
from netrobot.phones.association import SpeakerAssociator
from netrobot.recording.channels import to_entry
from netrobot.recording.reader import read_messages
from netrobot.recording.writer import RecordingWriter
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import Site

SOURCE = "perceive"
REPLACED = ("perception/track", "speech/association")
"""Kinds the output recomputes: the input's samples of them are not copied."""


@dataclass
class PerceiveResult:
    """What a run did: files written, depth frames detected (and how fast), samples out."""

    paths: list[Path]
    frames: int = 0
    detect_s: float = 0.0
    workers: int = 1
    tracks: int = 0
    associations: int = 0
    counts: collections.Counter[str] = field(default_factory=collections.Counter)

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.detect_s if self.detect_s > 0 else 0.0


@dataclass(frozen=True, order=True)
class Detected:
    """A detector's output for one frame, ordered as the frames were logged."""

    log_ns: int
    sensor_id: str
    payload: bytes = field(compare=False)


def _kind(topic: str) -> str:
    parts = topic.split("/")
    return "/".join(parts[2:4]) if len(parts) >= 4 else ""


def _detect_group(paths: Sequence[str], site: Site, sensor_ids: Sequence[str]
                  ) -> tuple[list[Detected], int]:
    """Run one detector per sensor of the group over its depth frames (a worker's job)."""
    detectors = {
        s.id: PersonDetector(camera=CameraModel.from_sensor(s), sensor_id=s.id)
        for s in site.sensors if s.id in sensor_ids}
    topics = [keys.key("perception", "depth", s, site=site.name) for s in sensor_ids]
    out: list[Detected] = []
    frames = 0
    for msg in read_messages(paths, topics=topics, include_invalid=False):
        header, pixels = codec.decode_depth(msg.wire(), key=msg.topic)
        detector = detectors.get(header.frame_id) or detectors.get(msg.topic.rsplit("/", 1)[1])
        if detector is None:
            continue
        found = detector.detect(millimetres(header, pixels), header.stamp_ns)
        message = detection_message(detector.sensor_id, header.stamp_ns, found)
        out.append(Detected(msg.log_ns, detector.sensor_id, codec.encode(message).payload))
        frames += 1
    return out, frames


def groups_of(sensor_ids: Sequence[str], workers: int) -> list[list[str]]:
    """Sensors split into ``workers`` groups of nearly equal size (round robin)."""
    workers = max(1, min(workers, len(sensor_ids)))
    return [list(sensor_ids[i::workers]) for i in range(workers)]


def detect_depth(paths: Sequence[Path], site: Site, *, workers: int | None = None
                 ) -> tuple[list[Detected], int, float, int]:
    """Every sensor's detections of the recorded depth, in log-time order; the frames
    detected, the wall time it took and the worker processes used (1: in this process)."""
    workers = workers or os.cpu_count() or 1
    groups = groups_of([s.id for s in site.sensors], workers)
    names = [str(p) for p in paths]
    t0 = time.perf_counter()
    if len(groups) == 1:
        results = [_detect_group(names, site, groups[0])]
    else:
        with ProcessPoolExecutor(max_workers=len(groups)) as pool:
            results = list(pool.map(_detect_group, [names] * len(groups), [site] * len(groups),
                                    groups))
    elapsed = time.perf_counter() - t0
    detected = sorted(d for found, _ in results for d in found)
    return detected, sum(n for _, n in results), elapsed, len(groups)


class _Output:
    """The output writer with per-key sequence numbers for the samples computed here."""

    def __init__(self, writer: RecordingWriter, counts: collections.Counter[str]) -> None:
        self.writer = writer
        self.counts = counts
        self._seq: collections.Counter[str] = collections.Counter()

    def copy(self, msg) -> None:
        wire = msg.wire()
        self.writer.write(to_entry(msg.topic, wire.payload, wire.encoding, wire.attachment,
                                   msg.log_ns), msg.log_ns)
        self.counts["copied"] += 1

    def put(self, key: str, sample: Sample, log_ns: int, *, keep_seq: bool = False) -> None:
        if not keep_seq:
            sample = msgspec.structs.replace(sample, seq=self._seq[key])
            self._seq[key] += 1
        wire = codec.encode(sample)
        self.writer.write(to_entry(key, wire.payload, wire.encoding, None, log_ns), log_ns)
        self.counts[_kind(key)] += 1


class Perception:
    """Steps 2 and 3 of the module docstring as one pure core: samples in recorded order
    in, the samples the tracker and the phone service would publish out."""

    def __init__(self, site: Site, *, tracker: Tracker | None = None,
                 source: str = SOURCE) -> None:
        self.site = site
        self.stream = TrackStream(tracker or Tracker(), source=source)
        self.associator = SpeakerAssociator()
        home = site.room.shopkeeper_home
        self._home = (home.x, home.y)

    def see_detections(self, message: PersonDetections) -> list[tuple[str, Sample]]:
        tracks = self.stream.see(message)
        out: list[tuple[str, Sample]] = [
            (keys.key("perception", "track", t.track_id, site=self.site.name), t)
            for t in tracks]
        if tracks:
            self.associator.update_tracks(tracks)
            out += self._associations()
        return out

    def see_robot(self, state: RobotState) -> None:
        self.stream.see_robot(state)

    def see_utterance(self, utt: AsrUtterance) -> list[tuple[str, Sample]]:
        """The utterance with its speaker's track, and any association that changed."""
        try:
            association = self.associator.associate(utt.device_id, utt.stamp_ns)
        except KeyError:
            spot = self._home if utt.speaker_role == "shopkeeper" else None
            self.associator.register(utt.device_id, utt.speaker_role, spot=spot)
            association = self.associator.associate(utt.device_id, utt.stamp_ns)
        utt = msgspec.structs.replace(utt, track_id=association.track_id)
        out: list[tuple[str, Sample]] = [
            (keys.key("speech", "utterance", utt.device_id, site=self.site.name), utt)]
        return out + self._associations()

    def _associations(self) -> list[tuple[str, Sample]]:
        return [(keys.key("speech", "association", a.device_id, site=self.site.name), a)
                for a in self.associator.changed()]


def _ordered(messages: Iterable, detected: Sequence[Detected]) -> Iterator[tuple[int, object]]:
    """Recorded messages and computed detections merged by log time (detections after the
    frame they come from)."""
    recorded = ((m.log_ns, 0, i, m) for i, m in enumerate(messages))
    computed = ((d.log_ns, 1, i, d) for i, d in enumerate(detected))
    for log_ns, _, _, item in heapq.merge(recorded, computed):
        yield log_ns, item


def perceive(paths: Sequence[str | Path], output: str | Path, site: Site, *,
             workers: int | None = None, rate_hz: float = Tracker.TUNED_HZ,
             detected: Sequence[Detected] | None = None) -> PerceiveResult:
    """Batch perception of ``paths`` into ``output`` (module docstring); ``rate_hz`` is the
    sensors' frame rate (the tracker's time-outs follow it); ``detected``: detections
    computed elsewhere (from depth never written to a file) instead of the recording's."""
    paths = [Path(p) for p in paths]
    if detected is None:
        detected, frames, detect_s, used = detect_depth(paths, site, workers=workers)
    else:
        frames, detect_s, used = len(detected), 0.0, 0
    result = PerceiveResult([], frames=frames, detect_s=detect_s, workers=used)
    return perceive_messages(read_messages(paths, include_invalid=True), output, site,
                             rate_hz=rate_hz, detected=detected, result=result,
                             inputs=", ".join(map(str, paths)))


class Message(Protocol):
    """What batch perception reads of a recorded message (a
    :class:`~netrobot.recording.reader.RecordedMessage`, or a sample not written yet)."""

    topic: str
    log_ns: int
    invalid_reason: str | None

    def wire(self) -> codec.Wire: ...


def perceive_messages(messages: Iterable[Message], output: str | Path, site: Site, *,
                      rate_hz: float = Tracker.TUNED_HZ, detected: Sequence[Detected] = (),
                      result: PerceiveResult | None = None, inputs: str = "") -> PerceiveResult:
    """:func:`perceive` of messages in log-time order (a recording, or a simulation's
    samples as they are made), ``detected`` merged in."""
    result = result or PerceiveResult([])
    core = Perception(site, tracker=tracker_for(site, rate_hz))
    recomputed = set(REPLACED) | ({"perception/detections"} if detected else set())
    metadata = {"perceived": "netrobot perceive", "inputs": inputs, "rate_hz": str(rate_hz)}
    with RecordingWriter(output, site=site.name, metadata=metadata) as writer:
        out = _Output(writer, result.counts)
        for log_ns, item in _ordered(messages, detected):
            if isinstance(item, Detected):
                message = msgspec.json.decode(item.payload, type=PersonDetections)
                out.put(keys.key("perception", "detections", item.sensor_id, site=site.name),
                        message, log_ns)
                produced = core.see_detections(message)
            else:
                kind = _kind(item.topic)
                if item.invalid_reason is not None or kind not in (
                        *recomputed, "perception/detections", "speech/utterance", "robot/state"):
                    out.copy(item)
                    continue
                if kind in recomputed:
                    continue
                sample = codec.decode(item.wire(), key=item.topic)
                if kind == "perception/detections":
                    out.copy(item)
                    produced = core.see_detections(sample)  # type: ignore[arg-type]
                elif kind == "robot/state":
                    out.copy(item)
                    core.see_robot(sample)  # type: ignore[arg-type]
                    continue
                else:
                    [(key, utt), *produced] = core.see_utterance(sample)  # type: ignore[arg-type]
                    out.put(key, utt, log_ns, keep_seq=True)
            for key, sample in produced:
                out.put(key, sample, log_ns)
    result.paths = writer.paths
    result.tracks = result.counts["perception/track"]
    result.associations = result.counts["speech/association"]
    return result


__all__ = ["Detected", "Message", "PerceiveResult", "Perception", "detect_depth", "groups_of",
           "perceive", "perceive_messages"]
