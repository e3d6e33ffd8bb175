"""Body cues of everyone in the shop: skeletons and tracks in, gestures and attention out.

:class:`BodyCues` (pure: no I/O, time is the samples' stamps) holds, per person (a
skeleton's ``track_id``), a :class:`~netrobot.perception.gestures.GestureTracker` (pointing
resolved to the product its cone meets, :mod:`netrobot.perception.pointing`) and an
:class:`~netrobot.perception.attention.AttentionTracker` whose candidates are the robot and
the shopkeeper (from their tracks; their skeleton's head when there is one) and the site's
products. The bus service (:mod:`netrobot.perception.cue_service`) and offline training
(``netrobot train --gestures``) both feed it, so a model learns from the gestures it will see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from netrobot.messages import Attention, Gesture, Location, PersonTrack, Skeleton
from netrobot.perception.attention import Attending, AttentionTracker, Candidate
from netrobot.perception.body import skeleton_frame
from netrobot.perception.gestures import GestureEvent, GestureRecognizer, GestureTracker
from netrobot.perception.pointing import Target, pointed_target

FORGET_S = 3.0
WALKING_M_S = 0.3
"""Nobody nods or points in passing here: gestures are recognised of people standing."""
FACE_HEIGHT_M = {"robot": 1.1, "shopkeeper": 1.55}
"""Where to look for a face when there is no skeleton's head (the robot has none)."""


class OutOfOrder(ValueError):
    """A skeleton no newer than the last of its person."""


@dataclass
class _Person:
    gestures: GestureTracker | None
    attention: AttentionTracker
    last_ns: int = 0


class BodyCues:
    """Everyone's gestures and attention (module docstring)."""

    def __init__(self, recognizer: GestureRecognizer | None, targets: list[Target], *,
                 source: str = "gestures") -> None:
        self.recognizer = recognizer
        self.targets = targets
        self.source = source
        self._people: dict[int, _Person] = {}
        self._agents: dict[int, tuple[str, PersonTrack]] = {}
        self._heads: dict[int, tuple[float, float, float]] = {}
        self._walking: set[int] = set()

    def see_track(self, track: PersonTrack) -> None:
        """Who the robot and the shopkeeper are, and where."""
        if track.state == "lost":
            self._agents.pop(track.track_id, None)
            self._walking.discard(track.track_id)
            return
        if track.role in FACE_HEIGHT_M:
            self._agents[track.track_id] = (track.role, track)
        if track.speed > WALKING_M_S:
            self._walking.add(track.track_id)
        else:
            self._walking.discard(track.track_id)

    def _candidates(self, me: int) -> list[Candidate]:
        out = []
        for tid, (role, track) in self._agents.items():
            if tid == me:
                continue
            head = self._heads.get(tid, (track.x, track.y, FACE_HEIGHT_M[role]))
            out.append(Candidate(role, Target(role, *head), tid))
        return out + [Candidate("product", t) for t in self.targets]

    def see_skeleton(self, skeleton: Skeleton) -> list[Gesture | Attention]:
        """One skeleton with a ``track_id``: the gestures that started or ended and the
        attention that moved because of it. Raises
        :class:`~netrobot.perception.body.SkeletonError` (a joint missing) or
        :class:`OutOfOrder`."""
        assert skeleton.track_id is not None
        frame = skeleton_frame(skeleton)
        tid = skeleton.track_id
        person = self._people.get(tid)
        if person is None:
            shop_side = tid in self._agents  # the shopkeeper's cues are not the customer's
            tracker = (GestureTracker(self.recognizer, tid)
                       if self.recognizer is not None and not shop_side else None)
            person = self._people[tid] = _Person(tracker, AttentionTracker())
        if frame.stamp_ns <= person.last_ns:
            raise OutOfOrder(f"skeleton of track {tid} at {frame.stamp_ns} is not newer")
        person.last_ns = frame.stamp_ns
        self._heads[tid] = frame.head
        out: list[Gesture | Attention] = []
        moved = person.attention.update(frame, self._candidates(tid))
        if moved is not None:
            out.append(self._attention(tid, moved, frame.stamp_ns))
        if person.gestures is not None:
            if tid in self._walking:
                if person.gestures.current_ != "none":
                    out.append(self._gesture(person.gestures.interrupt(frame.stamp_ns),
                                             frame.stamp_ns))
                person.gestures.reset()
            else:
                out += [self._gesture(e, frame.stamp_ns) for e in person.gestures.update(frame)]
        for gone in [t for t, p in self._people.items()
                     if frame.stamp_ns - p.last_ns > FORGET_S * 1e9]:
            del self._people[gone]
            self._heads.pop(gone, None)
        return out

    def _gesture(self, event: GestureEvent, stamp_ns: int) -> Gesture:
        target = None
        if event.label == "point":
            pointed = pointed_target(event.frames, self.targets)
            if pointed is not None:
                target = Location(name=pointed.name, x=pointed.x, y=pointed.y)
        ll = event.log_likelihood
        return Gesture(
            stamp_ns=stamp_ns, frame_id="world", source=self.source, seq=0,
            track_id=event.track_id, gesture=event.label,  # type: ignore[arg-type]
            confidence=min(max(event.confidence, 0.0), 1.0), start_ns=event.start_ns,
            end_ns=event.end_ns, target=target,
            log_likelihood=ll if math.isfinite(ll) and abs(ll) < 1e12 else None)

    def _attention(self, tid: int, state: Attending, stamp_ns: int) -> Attention:
        candidate = state.candidate
        target = None if candidate is None else Location(
            name=candidate.target.name, x=candidate.target.x, y=candidate.target.y)
        return Attention(
            stamp_ns=stamp_ns, frame_id="world", source=self.source, seq=0, track_id=tid,
            attending=state.kind,  # type: ignore[arg-type]
            since_ns=state.since_ns or stamp_ns, target=target,
            target_track_id=None if candidate is None else candidate.track_id,
            angle_rad=state.angle)
