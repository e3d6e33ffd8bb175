"""Bus wiring of body cues (``netrobot gestures``): skeletons in, gestures and attention out.

:class:`BodyCueService` follows ``perception/skeleton/*`` and the person tracks (who is the
robot or the shopkeeper, and where). Per person (a skeleton's ``track_id``), the pure cores
do the work: :func:`~netrobot.perception.body.skeleton_frame`, a
:class:`~netrobot.perception.gestures.GestureTracker` (its gestures go out on
``behaviour/gesture/<track>``, pointing with the product its cone meets,
:mod:`netrobot.perception.pointing`) and an
:class:`~netrobot.perception.attention.AttentionTracker` (``behaviour/attention/<track>``
whenever it moves: to the robot, the shopkeeper, a product, or nothing).

A skeleton missing a joint the cores need counts ``invalid.joints``, one without a track
``skipped.no_track``, one out of order ``out_of_order``; none stops the service. Without a
gesture model only attention is published (health ``degraded``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import zenoh

from netrobot import keys
from netrobot.messages import Attention, Gesture, Location, PersonTrack, Skeleton
from netrobot.perception.attention import Attending, AttentionTracker, Candidate
from netrobot.perception.body import SkeletonError, skeleton_frame
from netrobot.perception.gestures import GestureEvent, GestureRecognizer, GestureTracker
from netrobot.perception.pointing import Target, display_targets, pointed_target
from netrobot.service import Service

log = logging.getLogger(__name__)
FORGET_S = 3.0
FACE_HEIGHT_M = {"robot": 1.1, "shopkeeper": 1.55}
"""Where to look for a face when there is no skeleton's head (the robot has none)."""


@dataclass
class _Person:
    gestures: GestureTracker | None
    attention: AttentionTracker
    last_ns: int = 0


class BodyCueService(Service):
    """Skeletons and tracks in; gestures and attention out (module docstring)."""

    name = "gestures"

    def __init__(self, session: zenoh.Session, recognizer: GestureRecognizer | None = None, *,
                 track_kind: str = "perception", targets: list[Target] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(session, **kwargs)
        if track_kind not in keys.TRACK_SOURCES:
            raise ValueError(f"track_kind must be one of {keys.TRACK_SOURCES}")
        self.recognizer = recognizer
        self.track_kind = track_kind
        if targets is None:
            targets = display_targets(self.site_description) if self.site_description else []
        self.targets = targets
        self._people: dict[int, _Person] = {}
        self._agents: dict[int, tuple[str, PersonTrack]] = {}
        self._heads: dict[int, tuple[float, float, float]] = {}

    def setup(self) -> None:
        if self.recognizer is not None:
            from threadpoolctl import threadpool_limits

            threadpool_limits(1)  # small matrices, many calls: BLAS threads only contend
        self.follow(keys.kind_expr(self.track_kind, "track", site=self.site), self._on_track)
        self.follow(keys.kind_expr("perception", "skeleton", site=self.site), self._on_skeleton)

    def status(self) -> tuple[str, str]:
        if self.recognizer is None:
            return "degraded", "no gesture model: attention only"
        return "ok", ""

    def _on_track(self, key: str, track: Any) -> None:
        if not self.expect(track, PersonTrack):
            return
        if track.state == "lost":
            self._agents.pop(track.track_id, None)
            return
        if track.role in FACE_HEIGHT_M:
            self._agents[track.track_id] = (track.role, track)

    def _candidates(self, me: int) -> list[Candidate]:
        out = []
        for tid, (role, track) in self._agents.items():
            if tid == me:
                continue
            head = self._heads.get(tid, (track.x, track.y, FACE_HEIGHT_M[role]))
            out.append(Candidate(role, Target(role, *head), tid))
        return out + [Candidate("product", t) for t in self.targets]

    def _on_skeleton(self, key: str, skeleton: Any) -> None:
        if not self.expect(skeleton, Skeleton):
            return
        if skeleton.track_id is None:
            self.counters.incr("skipped.no_track")
            return
        try:
            frame = skeleton_frame(skeleton)
        except SkeletonError as exc:
            self.counters.incr(f"invalid.{exc.reason}")
            log.debug("%s: %s", key, exc)
            return
        tid = skeleton.track_id
        self._heads[tid] = frame.head
        person = self._people.get(tid)
        if person is None:
            tracker = (GestureTracker(self.recognizer, tid) if self.recognizer is not None
                       else None)
            person = self._people[tid] = _Person(tracker, AttentionTracker())
        if frame.stamp_ns <= person.last_ns:
            self.counters.incr("out_of_order")
            return
        person.last_ns = frame.stamp_ns
        self.counters.incr("skeletons")
        moved = person.attention.update(frame, self._candidates(tid))
        if moved is not None:
            self._publish_attention(tid, moved, frame.stamp_ns)
        if person.gestures is not None:
            for event in person.gestures.update(frame):
                self._publish_gesture(event, frame.stamp_ns)
        self._forget(frame.stamp_ns)

    def _forget(self, now_ns: int) -> None:
        for tid in [t for t, p in self._people.items() if now_ns - p.last_ns > FORGET_S * 1e9]:
            del self._people[tid]
            self._heads.pop(tid, None)

    def _publish_gesture(self, event: GestureEvent, stamp_ns: int) -> None:
        target = None
        if event.label == "point":
            pointed = pointed_target(event.frames, self.targets)
            if pointed is not None:
                target = Location(name=pointed.name, x=pointed.x, y=pointed.y)
        self.publish("behaviour", "gesture", event.track_id, Gesture(
            stamp_ns=stamp_ns, frame_id="world", source=self.instance, seq=0,
            track_id=event.track_id, gesture=event.label,  # type: ignore[arg-type]
            confidence=min(max(event.confidence, 0.0), 1.0), start_ns=event.start_ns,
            end_ns=event.end_ns, target=target,
            log_likelihood=(event.log_likelihood if math.isfinite(event.log_likelihood)
                            and abs(event.log_likelihood) < 1e12 else None)))
        self.counters.incr(f"gestures.{event.label}")

    def _publish_attention(self, tid: int, state: Attending, stamp_ns: int) -> None:
        candidate = state.candidate
        target = None if candidate is None else Location(
            name=candidate.target.name, x=candidate.target.x, y=candidate.target.y)
        self.publish("behaviour", "attention", tid, Attention(
            stamp_ns=stamp_ns, frame_id="world", source=self.instance, seq=0, track_id=tid,
            attending=state.kind,  # type: ignore[arg-type]
            since_ns=state.since_ns or stamp_ns, target=target,
            target_track_id=None if candidate is None else candidate.track_id,
            angle_rad=state.angle))
        self.counters.incr(f"attention.{state.kind}")
