"""Turn simulation frames into the samples real sensors, phones and ground truth would publish.

Sensors publish what a real system would: depth frames per ceiling sensor, phone utterances
when the phone sends them (at the tap after speaking). Ground truth goes on ``truth/*`` keys:
true tracks, formations, utterances (true and recognised text, intent) and interaction events.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from netrobot import keys
from netrobot.messages import (
    AsrUtterance,
    DepthFrame,
    FormationState,
    InteractionEvent,
    Joint,
    Location,
    PersonTrack,
    Sample,
    Skeleton,
    TrueUtterance,
)
from netrobot.shop.site import Sensor, Site
from netrobot.sim.body import joints, tracked
from netrobot.sim.depth import DepthRenderer, PersonPose
from netrobot.sim.detections import DetectionErrors, DetectionModel
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Frame, Utterance

SOURCE = "simulator"
WARMUP_FRAMES = 40
"""Frames every sensor renders before ``in_view_only`` skips any: a detector learns the
empty shop's background from its first frames."""
DEFAULT_EPOCH_NS = 1_767_225_600 * 10**9  # 2026-01-01T00:00:00Z: deterministic stamps


@dataclass(frozen=True)
class Keyed:
    """A sample and the key it goes on (``pixels`` set for depth frames)."""

    key: str
    sample: Sample
    pixels: np.ndarray | None = None


def device_id(person_id: int) -> str:
    """The phone a simulated person carries."""
    return f"phone-{person_id}"


@dataclass
class FrameEncoder:
    """Stateful: holds utterances until their phone sends them, and per-sensor renderers."""

    scenario: Scenario
    site: str = keys.DEFAULT_SITE
    epoch_ns: int = DEFAULT_EPOCH_NS
    depth: bool = False
    skeletons: bool = False
    """Also publish body-tracking skeletons (``perception/skeleton/<sensor>``)."""
    seed: int = 0
    installed: Site | None = None
    """The site as truly installed (:mod:`netrobot.sim.installation`): depth is rendered
    from its sensor poses; None renders from the scenario's site file."""
    detections: bool = False
    """Also publish each sensor's detections from the detection-level sensor model
    (:mod:`netrobot.sim.detections`), as a detector per sensor would."""
    detection_errors: DetectionErrors | None = None
    in_view_only: bool = False
    """Render depth only for sensors with someone in view (for batch perception)."""
    _pending: list[Utterance] = field(default_factory=list)
    _renderers: list[DepthRenderer] = field(default_factory=list)
    _detectors: list[DetectionModel] = field(default_factory=list)
    _rendered: int = 0

    def __post_init__(self) -> None:
        site = self.scenario.site
        self._joint_rng = np.random.default_rng(self.seed + 7919)
        if self.depth:
            rendered = self.installed or site
            self._renderers = [DepthRenderer(rendered, sensor, seed=self.seed + i)
                               for i, sensor in enumerate(rendered.sensors)]
        if self.detections or self.in_view_only:
            self._detectors = [
                DetectionModel(site, sensor, errors=self.detection_errors,
                               seed=self.seed + 1000 + i)
                for i, sensor in enumerate(site.sensors)
            ]

    def ns(self, t_s: float) -> int:
        return self.epoch_ns + round(t_s * 1e9)

    def _key(self, domain: str, kind: str, entity: str | int) -> str:
        return keys.key(domain, kind, entity, site=self.site)

    def encode(self, frame: Frame) -> Iterator[Keyed]:
        stamp = self.ns(frame.t_s)
        header = {"stamp_ns": stamp, "source": SOURCE, "seq": 0}
        for p in frame.people:
            speed = math.hypot(p.vx, p.vy)
            yield Keyed(
                self._key("truth", "track", p.id),
                PersonTrack(
                    **header,
                    frame_id="world",
                    track_id=p.id,
                    x=p.x,
                    y=p.y,
                    vx=p.vx,
                    vy=p.vy,
                    speed=speed,
                    motion_angle_rad=math.atan2(p.vy, p.vx) if speed > 0.05 else p.heading,
                    height_m=p.height_m,
                    state="confirmed",
                    facing_angle_rad=p.heading,
                    role=p.role,
                ),
            )
        yield Keyed(self._key("truth", "formation", "shop"), self._formation(frame, header))
        for event in frame.events:
            if event.utterance is not None:
                self._pending.append(event.utterance)
            yield Keyed(
                self._key("truth", "event", event.interaction_id or "none"),
                InteractionEvent(
                    **header,
                    frame_id="world",
                    interaction_id=event.interaction_id,
                    track_id=event.person_id,
                    role=event.role,
                    event=event.kind,
                    place_from=event.place_from,
                    place_to=event.place_to,
                    utterance_id=event.utterance.utterance_id if event.utterance else None,
                    shopkeeper_style=event.style,
                ),
            )  # type: ignore[arg-type]
        yield from self._sent_utterances(frame.t_s)
        poses = [
            PersonPose(p.x, p.y, p.heading, p.height_m, p.shoulder_width_m)
            for p in frame.people
        ]
        if self.detections:
            for model in self._detectors:
                message = model.detect(poses, stamp)
                if message is not None:
                    yield Keyed(self._key("perception", "detections", model.sensor.id),
                                message)
        if self.skeletons:
            yield from self._skeletons(frame, stamp)
        if self._renderers:
            self._rendered += 1
            for i, renderer in enumerate(self._renderers):
                if (self.in_view_only and self._rendered > WARMUP_FRAMES
                        and not self._detectors[i].in_view(poses)):
                    continue
                pixels = renderer.render(poses)
                if pixels is None:
                    continue  # the sensor dropped this frame
                yield self._depth(renderer.sensor, stamp, pixels)

    def warm_up(self, t_s: float, rate_hz: float) -> Iterator[Keyed]:
        """:data:`WARMUP_FRAMES` depth frames of every sensor of the empty shop, stamped at
        ``rate_hz`` just before ``t_s``: the sensors were on before the shop opened, so the
        detectors learn the background without the people (and the robot) already in it."""
        for i in range(WARMUP_FRAMES):
            stamp = self.ns(t_s - (WARMUP_FRAMES - i) / rate_hz)
            for renderer in self._renderers:
                pixels = renderer.render([])
                if pixels is not None:
                    yield self._depth(renderer.sensor, stamp, pixels)
        self._rendered = WARMUP_FRAMES

    def _depth(self, sensor: Sensor, stamp: int, pixels: np.ndarray) -> Keyed:
        return Keyed(
            self._key("perception", "depth", sensor.id),
            DepthFrame(stamp_ns=stamp, frame_id=sensor.id, source=sensor.id, seq=0,
                       width=sensor.width, height=sensor.height),
            pixels,
        )

    def _skeletons(self, frame: Frame, stamp: int) -> Iterator[Keyed]:
        """Each person's skeleton from the ceiling sensor nearest them (a body tracker
        running on it): joints with Kinect-like noise, the person's track id."""
        sensors = self.scenario.site.sensors
        for p in frame.people:
            if p.body is None or not sensors:
                continue
            sensor = min(sensors, key=lambda s: math.hypot(s.x - p.x, s.y - p.y))
            true = joints(p.x, p.y, p.heading, p.height_m, p.shoulder_width_m, p.body)
            yield Keyed(
                self._key("perception", "skeleton", sensor.id),
                Skeleton(stamp_ns=stamp, frame_id="world", source=sensor.id, seq=0,
                         sensor_id=sensor.id, body_id=p.id, track_id=p.id,
                         joints=[Joint(name=n, x=x, y=y, z=z, confidence=c)  # type: ignore[arg-type]
                                 for n, x, y, z, c in tracked(true, self._joint_rng)]),
            )

    def _formation(self, frame: Frame, header: dict) -> FormationState:
        f = frame.formation
        target = None
        if f.target is not None:
            place = self.scenario.site.places[f.target]
            target = Location(name=f.target, x=place.x, y=place.y)
        return FormationState(
            **header,
            frame_id="world",
            formation_id="shop",
            kind=f.kind,
            participants=list(f.participants),
            since_ns=self.ns(f.since_s),
            target=target,
        )

    def _sent_utterances(self, t_s: float) -> Iterator[Keyed]:
        """Utterances whose phone tap ended by ``t_s``: the phone sends them now."""
        due = [u for u in self._pending if u.tap_end_s <= t_s]
        self._pending = [u for u in self._pending if u.tap_end_s > t_s]
        for u in due:
            phone = device_id(u.speaker_id)
            r = u.recognition
            stamp = self.ns(u.tap_end_s)
            yield Keyed(
                self._key("speech", "utterance", phone),
                AsrUtterance(
                    stamp_ns=stamp,
                    frame_id="world",
                    source=phone,
                    seq=0,
                    utterance_id=u.utterance_id,
                    device_id=phone,
                    speaker_role=u.role,
                    tap_start_ns=self.ns(u.tap_start_s),
                    tap_end_ns=stamp,
                    text=r.text,
                    confidence=r.confidence,
                    language="en-US",
                    alternatives=list(r.alternatives),
                ),
            )
            yield Keyed(
                self._key("truth", "utterance", phone),
                TrueUtterance(
                    stamp_ns=stamp,
                    frame_id="world",
                    source=SOURCE,
                    seq=0,
                    utterance_id=u.utterance_id,
                    interaction_id=u.interaction_id,
                    speaker_track_id=u.speaker_id,
                    role=u.role,
                    true_text=u.true_text,
                    recognised_text=r.text,
                    outcome=r.outcome,
                    intent=u.intent,
                    start_ns=self.ns(u.start_s),
                    end_ns=self.ns(u.end_s),
                    product=u.product,
                ),
            )

    def flush(self, t_s: float) -> Iterator[Keyed]:
        """Whatever phones still hold at the end of a run."""
        yield from self._sent_utterances(max(t_s, *(u.tap_end_s for u in self._pending), 0.0))
