"""Bus wiring of body cues (``netrobot gestures``): skeletons in, gestures and attention out.

:class:`BodyCueService` follows ``perception/skeleton/*`` and the person tracks, and feeds
them, in arrival order, to :class:`~netrobot.perception.cues.BodyCues`; what it returns goes
out on ``behaviour/gesture/<track>`` (nod, shake, point with the pointed product, none when a
gesture ends) and ``behaviour/attention/<track>`` (whenever attention moves).

A skeleton missing a joint the cores need counts ``invalid.joints``, one without a track
``skipped.no_track``, one out of order ``out_of_order``; none stops the service. Without a
gesture model only attention is published (health ``degraded``).
"""

from __future__ import annotations

import logging
from typing import Any

import zenoh

from netrobot import keys
from netrobot.messages import Gesture, PersonTrack, Skeleton
from netrobot.perception.body import SkeletonError
from netrobot.perception.cues import BodyCues, OutOfOrder
from netrobot.perception.gestures import GestureRecognizer
from netrobot.perception.pointing import Target, display_targets
from netrobot.service import Service

log = logging.getLogger(__name__)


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
        self.cues = BodyCues(recognizer, targets, source=self.instance)

    def setup(self) -> None:
        self.follow(keys.kind_expr(self.track_kind, "track", site=self.site), self._on_track)
        self.follow(keys.kind_expr("perception", "skeleton", site=self.site), self._on_skeleton)

    def status(self) -> tuple[str, str]:
        if self.recognizer is None:
            return "degraded", "no gesture model: attention only"
        return "ok", ""

    def _on_track(self, key: str, track: Any) -> None:
        if self.expect(track, PersonTrack):
            self.cues.see_track(track)

    def _on_skeleton(self, key: str, skeleton: Any) -> None:
        if not self.expect(skeleton, Skeleton):
            return
        if skeleton.track_id is None:
            self.counters.incr("skipped.no_track")
            return
        try:
            out = self.cues.see_skeleton(skeleton)
        except SkeletonError as exc:
            self.counters.incr(f"invalid.{exc.reason}")
            log.debug("%s: %s", key, exc)
            return
        except OutOfOrder:
            self.counters.incr("out_of_order")
            return
        self.counters.incr("skeletons")
        for sample in out:
            if isinstance(sample, Gesture):
                self.publish("behaviour", "gesture", sample.track_id, sample)
                self.counters.incr(f"gestures.{sample.gesture}")
            else:
                self.publish("behaviour", "attention", sample.track_id, sample)
                self.counters.incr(f"attention.{sample.attending}")
