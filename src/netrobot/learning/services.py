"""Bus wiring of the learned shopkeeper: segments, formations, speech clusters, behaviour.

Thin services around the pure cores of :mod:`netrobot.learning`, so that what the robot sees
online is what the model was trained on offline (:mod:`netrobot.learning.episodes` builds
the training rows with the same cores):

* :class:`SegmentationService`: tracks -> :class:`~netrobot.messages.MotionSegment`
  ``start``/``end`` events (``behaviour/segment/<track>``), one
  :class:`~netrobot.learning.segmentation.Segmenter` per track, stops named by the model's
  :class:`~netrobot.learning.stops.StopLocations`.
* :class:`FormationService`: tracks -> :class:`~netrobot.messages.FormationState`
  (``behaviour/formation/shop``) whenever the held formation changes
  (:class:`~netrobot.learning.formations.FormationClassifier`).
* :class:`UtteranceClusterService`: shopkeeper utterances ->
  :class:`~netrobot.messages.UtteranceClusterAssignment` (``speech/cluster/<device>``).
* :class:`BehaviourService`: tracks, segments, formations and customer utterances ->
  one :class:`~netrobot.messages.CustomerAction` and one
  :class:`~netrobot.messages.RobotAction` (``behaviour/action/<robot>``) per customer action.

Common rules:

* Time is the samples' ``stamp_ns`` (so a replay at any rate behaves as the live shop did);
  "now" is the newest stamp seen.
* Samples are decoded in Zenoh's callback and handed, in arrival order, to one worker
  thread per service; a full inbox drops the sample (counted ``dropped``).
* Bad samples never stop a service: undecodable ones are counted by
  :func:`~netrobot.bus.pubsub.subscribe_samples` (``invalid.<reason>``), a sample of the
  wrong type on a key ``invalid.wrong_schema``, a non-finite position
  ``invalid.non_finite``, a handler failure ``errors``.
* **Hot swap**: every model-using service subscribes ``learning/model/*``. An announcement
  of another version is loaded on a loader thread (never in the callback, never in the
  worker), then swapped in with one reference assignment: a sample is processed entirely
  with the model it started with. Success counts ``model_swaps`` and health carries the new
  version; a model that fails to load counts ``model_load_failed`` and the old one stays.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import zenoh

from netrobot import keys
from netrobot.bus.pubsub import subscribe_samples
from netrobot.errors import ConfigError
from netrobot.learning.features import TrialHistory
from netrobot.learning.formations import (
    KIND_OF_TRUTH,
    NO_FORMATION,
    WAITING,
    Formation,
    FormationClassifier,
    FormationConfig,
    Pose,
)
from netrobot.learning.model import ShopkeeperModel
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.segmentation import Segment, Segmenter
from netrobot.learning.stops import StopLocations
from netrobot.messages import (
    AsrUtterance,
    CustomerAction,
    FormationState,
    Location,
    ModelAnnouncement,
    MotionSegment,
    PersonTrack,
    RobotAction,
    SpeakerAssociation,
    UtteranceClusterAssignment,
)
from netrobot.service import Service

log = logging.getLogger(__name__)

TRACK_KINDS = ("perception", "truth")
"""Where tracks come from: the tracker (``perception/track``) or, for simulator recordings,
the ground truth (``truth/track``)."""
STALE_S = 0.5
"""A track's last sample is its position for this long (as in
:mod:`netrobot.learning.episodes`)."""
EXPIRE_S = 3.0
"""A track not heard of for this long (in stamp time) has left: its segment is closed, its
interaction over. Simulated truth tracks simply stop; tracker tracks also say ``lost``."""
KIND_OF_LABEL = {label: kind for kind, label in KIND_OF_TRUTH.items()}
"""Dataset formation label -> bus :data:`~netrobot.messages.FormationKind` (the inverse of
:data:`~netrobot.learning.formations.KIND_OF_TRUTH`)."""


def model_version_of(model: ShopkeeperModel | None) -> str | None:
    if model is None:
        return None
    manifest = getattr(model, "manifest_", None) or {}
    return str(manifest.get("version") or "unversioned")


def model_dir_of(uri: str) -> Path:
    """A model announcement's ``uri`` as a directory: a path or a ``file://`` URI."""
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
    if not uri or "://" in uri:
        raise ValueError(f"model uri {uri!r} is not a local directory")
    return Path(uri)


def _finite(*values: float | None) -> bool:
    return all(v is None or math.isfinite(v) for v in values)


def _s(ns: int) -> float:
    return ns / 1e9


def _ns(s: float) -> int:
    return round(s * 1e9)


class Roles:
    """A track's role: its own ``role`` when known, else the latest speaker association
    that names it, else ``customer`` (anyone unaccounted for in a shop is a customer)."""

    def __init__(self) -> None:
        self._own: dict[int, str] = {}
        self._associated: dict[int, str] = {}

    def see_track(self, track: PersonTrack) -> None:
        if track.role != "unknown":
            self._own[track.track_id] = track.role

    def see_association(self, assoc: SpeakerAssociation) -> None:
        if assoc.track_id is not None and assoc.speaker_role != "unknown":
            self._associated[assoc.track_id] = assoc.speaker_role

    def of(self, track_id: int) -> str:
        return self._own.get(track_id) or self._associated.get(track_id) or "customer"

    def forget(self, track_id: int) -> None:
        self._own.pop(track_id, None)


# -- the common frame ------------------------------------------------------------------------
class ModelService(Service):
    """A service that uses the trained model, swapped for a newer one without a restart."""

    uses_model: bool = True

    def __init__(self, session: zenoh.Session, model: ShopkeeperModel | None = None,
                 **kwargs: Any) -> None:
        super().__init__(session, **kwargs)
        self.model: ShopkeeperModel | None = model
        self.model_version = model_version_of(model)
        self._announcements = itertools.count()
        self._applied = -1
        self._swap_lock = threading.Lock()
        self._loaders: list[threading.Thread] = []

    def setup(self) -> None:
        if self.uses_model:
            self.subscribers.append(subscribe_samples(
                self.session, keys.kind_expr("learning", "model", site=self.site),
                self._on_announcement, counters=self.counters))
        self.subscribe()

    def subscribe(self) -> None:
        """Declare the service's own inputs (with :meth:`~netrobot.service.Service.follow`)."""

    def _follow_tracks(self) -> None:
        """Tracks into ``self._on_track``, and who is who (a phone's association) into
        ``self.roles``: the services that reason about people need both."""
        self.follow(self._track_expr(self.track_kind), self._on_track)
        self.follow(keys.kind_expr("speech", "association", site=self.site), self._on_role)

    def _on_role(self, key: str, sample: Any) -> None:
        if self.expect(sample, SpeakerAssociation):
            self.roles.see_association(sample)

    def teardown(self) -> None:
        for loader in self._loaders:
            loader.join(timeout=5)

    # -- hot swap ----------------------------------------------------------------------------
    def _on_announcement(self, key: str, sample: Any) -> None:
        if not isinstance(sample, ModelAnnouncement):
            self.counters.incr("invalid.wrong_schema")
            return
        if sample.version and sample.version == self.model_version:
            self.counters.incr("model_unchanged")
            return
        n = next(self._announcements)
        loader = threading.Thread(target=self._load, args=(n, sample),
                                  name=f"{self.instance}-load-{n}", daemon=True)
        self._loaders = [t for t in self._loaders if t.is_alive()] + [loader]
        loader.start()

    def _load(self, n: int, announcement: ModelAnnouncement) -> None:
        try:
            model = ShopkeeperModel.load(model_dir_of(announcement.uri))
            self.check_model(model)
        except Exception as exc:  # a bad model never replaces a good one
            self.counters.incr("model_load_failed")
            log.warning("%s: model %s (%s) not loaded: %s", self.instance,
                        announcement.model_name, announcement.uri, exc)
            return
        with self._swap_lock:
            if n < self._applied:  # a newer announcement already won
                self.counters.incr("model_superseded")
                return
            self._applied = n
            self.model = model
            self.model_version = model_version_of(model)
            self.on_model(model)
        self.counters.incr("model_swaps")
        log.info("%s now uses model %s version %s", self.instance, announcement.model_name,
                 self.model_version)

    def check_model(self, model: ShopkeeperModel) -> None:
        """Raise if ``model`` lacks what this service needs (it is then not swapped in)."""

    def on_model(self, model: ShopkeeperModel) -> None:
        """Called (under the swap lock) once ``model`` is the current one."""

    def status(self) -> tuple[str, str]:
        if self.uses_model and self.model is None:
            return "degraded", "no model loaded"
        return "ok", f"model {self.model_version}" if self.model_version else ""

    @property
    def stops(self) -> StopLocations | None:
        model = self.model
        return None if model is None else model.stops

    def _track_expr(self, track_kind: str) -> str:
        if track_kind not in TRACK_KINDS:
            raise ValueError(f"track_kind must be one of {TRACK_KINDS}, not {track_kind!r}")
        return keys.kind_expr(track_kind, "track", site=self.site)

    def _good_track(self, sample: Any) -> bool:
        if not self.expect(sample, PersonTrack):
            return False
        if not _finite(sample.x, sample.y, sample.vx, sample.vy, sample.motion_angle_rad,
                       sample.facing_angle_rad):
            self.counters.incr("invalid.non_finite")
            return False
        return True


def _label(stops: StopLocations | None, role: str, x: float, y: float) -> str | None:
    if stops is None:
        return None
    label = stops.label(x, y, "shopkeeper" if role == "robot" else role)
    return None if label == NONE else label


# -- segmentation ----------------------------------------------------------------------------
@dataclass
class _Segmenting:
    segmenter: Segmenter
    role: str
    last_ns: int
    number: int = 0
    open_id: str | None = None
    open_start_ns: int = 0


class SegmentationService(ModelService):
    """Tracks in, walking/stopped segment ``start`` and ``end`` events out, per track.

    A stop's events carry ``stop_location`` (the model's name for the place, by the track's
    role); ``x, y`` of an ``end`` event is the segment's mean position (where a stop was),
    of a ``start`` event where the segment starts. The first segment of a track is announced
    with ``start`` like the others; a walk that starts by leaving a stop follows that stop's
    ``end`` event, which is how consumers tell a motion start from a track appearing.
    """

    name = "segmentation"

    def __init__(self, session: zenoh.Session, model: ShopkeeperModel | None = None, *,
                 track_kind: str = "perception", segment_params: dict[str, float] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(session, model, **kwargs)
        self.track_kind = track_kind
        self.segment_params = dict(segment_params or {})
        self.roles = Roles()
        self._tracks: dict[int, _Segmenting] = {}
        self._now_ns = 0

    def subscribe(self) -> None:
        self._follow_tracks()

    def _on_track(self, key: str, track: Any) -> None:
        if not self._good_track(track):
            return
        self.roles.see_track(track)
        self._now_ns = max(self._now_ns, track.stamp_ns)
        if track.state == "lost":
            self._close(track.track_id)
        else:
            self._step(track)
        for tid in [t for t, s in self._tracks.items()
                    if _s(self._now_ns - s.last_ns) > EXPIRE_S]:
            self._close(tid)

    def _step(self, track: PersonTrack) -> None:
        state = self._tracks.get(track.track_id)
        if state is None:
            state = self._tracks[track.track_id] = _Segmenting(
                Segmenter(**self.segment_params), self.roles.of(track.track_id), track.stamp_ns)
        state.role = self.roles.of(track.track_id)
        if track.stamp_ns <= state.last_ns and state.segmenter.current is not None:
            self.counters.incr("out_of_order")
            return
        state.last_ns = track.stamp_ns
        try:
            events = state.segmenter.step(_s(track.stamp_ns), track.x, track.y)
        except ValueError:
            self.counters.incr("out_of_order")
            return
        for event in events:
            assert event.closed is not None
            self._end(track.track_id, state, event.closed, track.stamp_ns)
            current = state.segmenter.current
            if current is not None:
                self._start(track.track_id, state, current, track.stamp_ns)
            self.counters.incr(f"events.{event.kind}")
        if state.open_id is None and state.segmenter.current is not None:
            self._start(track.track_id, state, state.segmenter.current, track.stamp_ns)

    def _start(self, tid: int, state: _Segmenting, seg: Segment, stamp_ns: int) -> None:
        state.number += 1
        state.open_id = f"{tid}.{state.number}"
        state.open_start_ns = _ns(seg.start_s)
        x, y = seg.start_xy if seg.motion == "walking" else (seg.x, seg.y)
        self._put(tid, state, seg, "start", stamp_ns, x, y, None)

    def _end(self, tid: int, state: _Segmenting, seg: Segment, stamp_ns: int) -> None:
        if state.open_id is None:
            return
        self._put(tid, state, seg, "end", stamp_ns, seg.x, seg.y, _ns(seg.end_s))
        state.open_id = None

    def _put(self, tid: int, state: _Segmenting, seg: Segment, event: str, stamp_ns: int,
             x: float, y: float, end_ns: int | None) -> None:
        stop = _label(self.stops, state.role, x, y) if seg.motion == "stopped" else None
        self.publish("behaviour", "segment", tid, MotionSegment(
            stamp_ns=stamp_ns, frame_id="world", source=self.instance, seq=0,
            segment_id=state.open_id or f"{tid}.{state.number}", track_id=tid,
            role=state.role, motion=seg.motion, event=event,  # type: ignore[arg-type]
            start_ns=state.open_start_ns, x=x, y=y, end_ns=end_ns, stop_location=stop))
        self.counters.incr("segments_published")

    def _close(self, tid: int) -> None:
        state = self._tracks.pop(tid, None)
        self.roles.forget(tid)
        if state is None:
            return
        segments = state.segmenter.finish()
        if segments and state.open_id is not None:
            self._end(tid, state, segments[-1], state.last_ns)


# -- formations ------------------------------------------------------------------------------
@dataclass
class _Seen:
    track_id: int
    stamp_ns: int
    x: float
    y: float
    vx: float
    vy: float
    heading: float
    agent_id: str | None = None

    @property
    def pose(self) -> Pose:
        return Pose(self.x, self.y, self.heading)


def _seen(track: PersonTrack) -> _Seen:
    heading = (track.facing_angle_rad if track.facing_angle_rad is not None
               else track.motion_angle_rad)
    return _Seen(track.track_id, track.stamp_ns, track.x, track.y, track.vx, track.vy,
                 heading, track.agent_id)


def _nearest(candidates: list[_Seen], near: _Seen | None) -> _Seen | None:
    if not candidates:
        return None
    if near is None or len(candidates) == 1:
        return candidates[0]
    return min(candidates, key=lambda c: math.hypot(c.x - near.x, c.y - near.y))


class FormationService(ModelService):
    """Tracks in; the formation of the customer and the shopkeeper (or robot) out, whenever
    the held formation changes (``behaviour/formation/shop``).

    The pair is picked as offline: the shopkeeper side (role ``shopkeeper`` or ``robot``)
    present now, and of the customers present the one nearest it. Products come from the
    site (``site=`` a :class:`~netrobot.shop.site.Site`, unless ``products`` are given);
    face-to-face targets are named by the model's stop locations.
    """

    name = "formation"
    formation_id = "shop"

    def __init__(self, session: zenoh.Session, model: ShopkeeperModel | None = None, *,
                 track_kind: str = "perception",
                 products: dict[str, tuple[float, float]] | None = None,
                 config: FormationConfig | None = None, **kwargs: Any) -> None:
        super().__init__(session, model, **kwargs)
        self.track_kind = track_kind
        if products is None:
            if self.site_description is None:
                raise ConfigError("FormationService needs the site (its products), not only "
                                  f"the site's name {self.site!r}")
            products = self.site_description.product_positions()
        self.products = products
        self.classifier = FormationClassifier(products, config, locate=self._locate)
        self.roles = Roles()
        self._seen: dict[int, _Seen] = {}
        self._participants: tuple[int, ...] = ()
        self._now_ns = 0

    def _locate(self, x: float, y: float) -> str:
        return _label(self.stops, "shopkeeper", x, y) or NONE

    def subscribe(self) -> None:
        self._follow_tracks()

    def _on_track(self, key: str, track: Any) -> None:
        if not self._good_track(track):
            return
        self.roles.see_track(track)
        if track.state == "lost":
            self._seen.pop(track.track_id, None)
        else:
            self._seen[track.track_id] = _seen(track)
        now = self._now_ns = max(self._now_ns, track.stamp_ns)
        for gone in [t for t, s in self._seen.items() if _s(now - s.stamp_ns) > EXPIRE_S]:
            del self._seen[gone]
        present = [s for s in self._seen.values() if _s(now - s.stamp_ns) <= STALE_S]
        shop = _nearest([s for s in present
                         if self.roles.of(s.track_id) in ("shopkeeper", "robot")], None)
        customer = _nearest([s for s in present if self.roles.of(s.track_id) == "customer"],
                            shop)
        before = self.classifier.state
        state = self.classifier.step(_s(now), customer.pose if customer else None,
                                     shop.pose if shop else None)
        participants = tuple(s.track_id for s in (customer, shop) if s is not None)
        if state != before or (state.kind != NONE and participants != self._participants):
            self._participants = participants
            self._publish(state, participants, now)

    def _publish(self, state: Formation, participants: tuple[int, ...], now: int) -> None:
        target: Location | None = None
        if state.target != NONE:
            if state.target in self.products:
                x, y = self.products[state.target]
                target = Location(name=state.target, x=x, y=y)
            else:
                target = location_of(self.stops, "shopkeeper", state.target)
        self.publish("behaviour", "formation", self.formation_id, FormationState(
            stamp_ns=now, frame_id="world", source=self.instance, seq=0,
            formation_id=self.formation_id,
            kind=KIND_OF_LABEL.get(state.kind, "waiting"),  # type: ignore[arg-type]
            participants=list(participants), since_ns=now, target=target))
        self.counters.incr("formations_published")


def location_of(stops: StopLocations | None, role: str, name: str) -> Location | None:
    """A named stop location of ``role`` with its centre, or None when unknown."""
    if stops is None or name == NONE:
        return None
    names = stops.names_.get(role, [])
    if name not in names:
        return None
    x, y = stops.centres_[role][names.index(name)]
    return Location(name=name, x=float(x), y=float(y))


# -- speech clusters -------------------------------------------------------------------------
class UtteranceClusterService(ModelService):
    """Shopkeeper utterances in, their speech cluster (and its typical utterance) out.

    A shopkeeper is an utterance's ``speaker_role``, or, when that is unknown, the role of
    the track it is associated with.
    """

    name = "clusters"

    def __init__(self, session: zenoh.Session, model: ShopkeeperModel | None = None,
                 **kwargs: Any) -> None:
        super().__init__(session, model, **kwargs)
        self._roles: dict[int, str] = {}

    def subscribe(self) -> None:
        self.follow(keys.kind_expr("speech", "utterance", site=self.site),
                        self._on_utterance)
        self.follow(keys.kind_expr("speech", "association", site=self.site),
                        self._on_association)

    def _on_association(self, key: str, sample: Any) -> None:
        if self.expect(sample, SpeakerAssociation) and sample.track_id is not None:
            self._roles[sample.track_id] = sample.speaker_role

    def _on_utterance(self, key: str, utt: Any) -> None:
        if not self.expect(utt, AsrUtterance):
            return
        role = utt.speaker_role
        if role == "unknown" and utt.track_id is not None:
            role = self._roles.get(utt.track_id, "unknown")
        if role not in ("shopkeeper", "robot"):
            self.counters.incr("skipped_not_shopkeeper")
            return
        model = self.model
        if model is None:
            self.counters.incr("no_model")
            return
        clusterer = model.clusterer
        label = int(clusterer.predict([utt.text])[0])
        junk = bool(clusterer.junk_mask([label])[0])
        typical = clusterer.typical_utterance(label) or ""
        self.publish("speech", "cluster", utt.device_id, UtteranceClusterAssignment(
            stamp_ns=utt.stamp_ns, frame_id="world", source=self.instance, seq=0,
            utterance_id=utt.utterance_id, cluster_id=label, typical_utterance=typical,
            is_junk=junk, model_version=model_version_of(model) or "unversioned"))
        self.counters.incr("assignments")


# -- behaviour -------------------------------------------------------------------------------
@dataclass
class _Interaction:
    interaction_id: str
    customer_track_id: int
    start_ns: int
    history: list[ActionPair] = field(default_factory=list)
    turns: TrialHistory = field(default_factory=TrialHistory)
    """The same history folded into the predictor's features: each prediction costs the
    same whatever the length of the conversation."""

    def add(self, row: ActionPair) -> None:
        self.history.append(row)
        self.turns.update(row)


@dataclass
class _Motion:
    walking: bool = False
    last_stop: str | None = None
    """Where the person last stood (the stop location of their last stopped segment)."""
    left_stop: bool = False
    """Whether the last stopped segment has ended (a walk then is a motion start)."""


def destination(stops: StopLocations | None, role: str, x: float, y: float, vx: float,
                vy: float, *, leaving: str | None = None, min_cos: float = 0.7) -> str:
    """Where a walk that just started is heading: the stop location of ``role`` whose
    direction is closest to the walking direction (within ``acos(min_cos)``), other than
    the one being left; :data:`NONE` when none is ahead.

    Offline rows know where a walk ended; online, at the motion start, only its direction is
    known, so this is the causal stand-in for ``customer_to`` / ``shopkeeper_to``."""
    if stops is None or role not in stops.centres_:
        return NONE
    speed = math.hypot(vx, vy)
    if speed <= 1e-6:
        return NONE
    best, best_cos = NONE, min_cos
    for name, (cx, cy) in zip(stops.names_[role], stops.centres_[role].tolist(), strict=True):
        d = math.hypot(cx - x, cy - y)
        if name == leaving or d < 0.3:
            continue
        cos = ((cx - x) * vx + (cy - y) * vy) / (d * speed)
        if cos > best_cos:
            best, best_cos = name, cos
    return best


class BehaviourService(ModelService):
    """The robot's decision loop: every customer action -> the model's next robot action.

    State kept from the bus: the latest pose of every track, who is walking and where they
    last stood (``behaviour/segment``), the held formation (``behaviour/formation``).
    A customer action is a customer's motion start (a walk leaving a stop) or a customer
    utterance (``speech/utterance``). Each becomes an :class:`ActionPair` row (inputs as
    :mod:`netrobot.learning.episodes` fills them offline), published as a
    :class:`CustomerAction`; the model predicts from the interaction's earlier rows and
    this one, and the answer goes out as a :class:`RobotAction` replying to it.

    An interaction starts when a customer track appears and ends when it leaves; its history
    is the rows so far with **the robot's own actions as the shopkeeper responses**, since
    on the robot those are what followed. An utterance without a track goes to the customer
    nearest the robot (or shopkeeper).
    """

    name = "behaviour"

    def __init__(self, session: zenoh.Session, model: ShopkeeperModel | None = None, *,
                 robot_id: str = "robot-1", track_kind: str = "perception",
                 **kwargs: Any) -> None:
        super().__init__(session, model, **kwargs)
        self.robot_id = robot_id
        self.track_kind = track_kind
        self.roles = Roles()
        self._seen: dict[int, _Seen] = {}
        self._motion: dict[int, _Motion] = {}
        self._interactions: dict[int, _Interaction] = {}
        self._formation = NO_FORMATION
        self._now_ns = 0
        self._actions = 0

    def subscribe(self) -> None:
        site = self.site
        self._follow_tracks()
        self.follow(keys.kind_expr("behaviour", "segment", site=site), self._on_segment)
        self.follow(keys.kind_expr("behaviour", "formation", site=site),
                        self._on_formation)
        self.follow(keys.kind_expr("speech", "utterance", site=site), self._on_utterance)

    # -- state -------------------------------------------------------------------------------
    def _robot_side(self, tid: int) -> bool:
        seen = self._seen.get(tid)
        return ((seen is not None and seen.agent_id == self.robot_id)
                or self.roles.of(tid) in ("shopkeeper", "robot"))

    def _on_track(self, key: str, track: Any) -> None:
        if not self._good_track(track):
            return
        self.roles.see_track(track)
        self._now_ns = max(self._now_ns, track.stamp_ns)
        tid = track.track_id
        if track.state == "lost":
            self._leave(tid)
        else:
            self._seen[tid] = _seen(track)
            if self.roles.of(tid) == "customer" and not self._robot_side(tid):
                self._interaction(tid, track.stamp_ns)
        for gone in [t for t, s in self._seen.items()
                     if _s(self._now_ns - s.stamp_ns) > EXPIRE_S]:
            self._leave(gone)

    def _leave(self, tid: int) -> None:
        self._seen.pop(tid, None)
        self._motion.pop(tid, None)
        self.roles.forget(tid)
        if self._interactions.pop(tid, None) is not None:
            self.counters.incr("interactions_ended")

    def _interaction(self, tid: int, stamp_ns: int) -> _Interaction:
        inter = self._interactions.get(tid)
        if inter is None:
            inter = self._interactions[tid] = _Interaction(
                f"{tid}-{uuid.uuid4().hex[:6]}", tid, stamp_ns)
            self.counters.incr("interactions")
        return inter

    def _on_formation(self, key: str, sample: Any) -> None:
        if not self.expect(sample, FormationState):
            return
        label = KIND_OF_TRUTH.get(sample.kind, NONE)
        target = sample.target.name.upper() if sample.target is not None else NONE
        self._formation = Formation(label, target if label != NONE else NONE)

    def _on_segment(self, key: str, seg: Any) -> None:
        if not self.expect(seg, MotionSegment):
            return
        if not _finite(seg.x, seg.y):
            self.counters.incr("invalid.non_finite")
            return
        motion = self._motion.setdefault(seg.track_id, _Motion())
        if seg.motion == "stopped":
            motion.walking = False
            if seg.stop_location is not None:
                motion.last_stop = seg.stop_location
            else:  # a segmentation service without stop locations: name it here
                role = "shopkeeper" if self._robot_side(seg.track_id) else "customer"
                motion.last_stop = _label(self.stops, role, seg.x, seg.y)
            motion.left_stop = seg.event == "end"
            return
        if seg.event != "start":
            return
        motion.walking = True
        started = motion.left_stop
        motion.left_stop = False
        role = self.roles.of(seg.track_id) if seg.role == "unknown" else seg.role
        if started and role == "customer" and not self._robot_side(seg.track_id):
            seen = self._seen.get(seg.track_id)
            vx, vy = (seen.vx, seen.vy) if seen is not None else (0.0, 0.0)
            origin = motion.last_stop or _label(self.stops, "customer", seg.x, seg.y) or NONE
            to = destination(self.stops, "customer", seg.x, seg.y, vx, vy, leaving=origin)
            self._act(seg.track_id, seg.stamp_ns, "motion_start", from_=origin, to=to)

    def _on_utterance(self, key: str, utt: Any) -> None:
        if not self.expect(utt, AsrUtterance):
            return
        role = utt.speaker_role
        if role == "unknown" and utt.track_id is not None:
            role = self.roles.of(utt.track_id)
        if role != "customer":
            return
        tid = utt.track_id if utt.track_id in self._interactions else self._speaker()
        if tid is None:
            self.counters.incr("speech_without_customer")
            return
        self._act(tid, utt.stamp_ns, "speech", text=utt.text.strip() or NONE)

    def _speaker(self) -> int | None:
        """The customer an anonymous utterance is from: the one nearest the robot side."""
        if not self._interactions:
            return None
        shop = self._shopkeeper(None)
        customers = [self._seen[t] for t in self._interactions if t in self._seen]
        best = _nearest(customers, shop)
        return best.track_id if best is not None else next(reversed(self._interactions))

    def _shopkeeper(self, near: _Seen | None) -> _Seen | None:
        mine = [s for s in self._seen.values() if s.agent_id == self.robot_id]
        if mine:
            return mine[0]
        return _nearest([s for s in self._seen.values() if self._robot_side(s.track_id)], near)

    # -- acting ------------------------------------------------------------------------------
    def _location(self, seen: _Seen | None, role: str) -> str:
        if seen is None or _s(self._now_ns - seen.stamp_ns) > STALE_S:
            return NONE
        return _label(self.stops, role, seen.x, seen.y) or NONE

    def _act(self, tid: int, stamp_ns: int, trigger: str, *, from_: str = NONE,
             to: str = NONE, text: str = NONE) -> None:
        inter = self._interaction(tid, stamp_ns)
        model = self.model  # one model for the whole action, whatever is swapped meanwhile
        stops = None if model is None else model.stops
        customer = self._seen.get(tid)
        shop = self._shopkeeper(customer)
        sk_from = sk_to = NONE
        if shop is not None:
            sk_motion = self._motion.get(shop.track_id)
            if sk_motion is not None and sk_motion.walking:
                sk_from = sk_motion.last_stop or NONE
                sk_to = destination(stops, "shopkeeper", shop.x, shop.y, shop.vx, shop.vy,
                                    leaving=sk_from)
        formation = (Formation(WAITING, NONE) if self._formation.kind == NONE
                     else self._formation)
        customer_location = from_ if trigger == "motion_start" else self._location(
            customer, "customer")
        shop_location = self._location(shop, "shopkeeper")
        row = ActionPair(
            trial=inter.interaction_id.upper(), index=len(inter.history),
            timestamp_s=round(_s(stamp_ns - inter.start_ns), 3),
            formation=formation.kind, formation_target=formation.target,
            customer_from=from_, customer_to=to, customer_location=customer_location,
            shopkeeper_from=sk_from, shopkeeper_to=sk_to, shopkeeper_location=shop_location,
            customer_speech=text)
        self._actions += 1
        action_id = f"{self.instance}-{self._actions}"
        self.publish("behaviour", "customer_action", tid, CustomerAction(
            stamp_ns=stamp_ns, frame_id="world", source=self.instance, seq=0,
            action_id=action_id, interaction_id=inter.interaction_id, customer_track_id=tid,
            trigger=trigger,  # type: ignore[arg-type]
            formation=KIND_OF_LABEL.get(formation.kind, "waiting"),  # type: ignore[arg-type]
            speech_text=None if text == NONE else text,
            location=_located(customer, customer_location),
            shopkeeper_location=_located(shop, shop_location)))
        self.counters.incr(f"customer_actions.{trigger}")
        if model is None:
            self.counters.incr("no_model")
            inter.add(row)
            return
        prediction = model.predict_next(inter.turns, row, prefix=inter.history)
        target = location_of(stops, "shopkeeper", prediction.location)
        cluster = (None if prediction.speech_cluster == NONE
                   else _int_or_none(prediction.speech_cluster))
        confidence = prediction.confidence
        self.publish("behaviour", "action", self.robot_id, RobotAction(
            stamp_ns=stamp_ns, frame_id="world", source=self.instance, seq=0,
            action_id=f"{action_id}-reply", robot_id=self.robot_id,
            target_formation=KIND_OF_LABEL.get(prediction.formation,  # type: ignore[arg-type]
                                               "waiting"),
            target_location=target, model_version=model_version_of(model) or "unversioned",
            speech_text=prediction.utterance or None, speech_cluster_id=cluster,
            in_reply_to=action_id,
            confidence=(min(max(confidence, 0.0), 1.0) if math.isfinite(confidence)
                        else None)))
        self.counters.incr("robot_actions")
        moved = prediction.location not in (NONE, shop_location)
        inter.add(msgspec.structs.replace(
            row, out_formation=prediction.formation, out_formation_target=prediction.target,
            out_shopkeeper_location=prediction.location,
            out_shopkeeper_from=shop_location if moved else NONE,
            out_shopkeeper_to=prediction.location if moved else NONE,
            shopkeeper_speech=prediction.utterance or NONE))


def _located(seen: _Seen | None, name: str) -> Location | None:
    if seen is None:
        return None
    return Location(name=name, x=seen.x, y=seen.y)


def _int_or_none(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None


__all__ = [
    "KIND_OF_LABEL",
    "BehaviourService",
    "FormationService",
    "SegmentationService",
    "UtteranceClusterService",
    "destination",
    "location_of",
    "model_dir_of",
    "model_version_of",
]
