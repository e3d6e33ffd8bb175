"""Bus wiring of the learned shopkeeper: segments, formations, speech clusters, behaviour.

Thin services around the pure cores of :mod:`netrobot.learning`; the decisions are in the
cores, so that what the robot sees online is what the model was trained on offline:

* :class:`SegmentationService`: tracks -> :class:`~netrobot.messages.MotionSegment`
  ``start``/``end`` events (``behaviour/segment/<track>``), one
  :class:`~netrobot.learning.segmentation.Segmenter` per track, stops named by the model's
  :class:`~netrobot.learning.stops.StopLocations`.
* :class:`FormationService`: tracks -> :class:`~netrobot.messages.FormationState`
  (``behaviour/formation/shop``) whenever the held formation changes
  (:class:`~netrobot.learning.online.ShopFormation`).
* :class:`UtteranceClusterService`: shopkeeper utterances ->
  :class:`~netrobot.messages.UtteranceClusterAssignment` (``speech/cluster/<device>``).
* :class:`BehaviourService`: tracks, associations and customer utterances ->
  one :class:`~netrobot.messages.CustomerAction` and one
  :class:`~netrobot.messages.RobotAction` (``behaviour/action/<robot>``) per customer action;
  the rows come from :class:`~netrobot.learning.online.OnlineRows`, the builder training
  uses (:mod:`netrobot.learning.episodes`).

Common rules:

* Time is the samples' ``stamp_ns`` (so a replay at any rate behaves as the live shop did),
  judged by the service's own :class:`~netrobot.clock.ServiceClock`: a sample stamped too far
  ahead of it or behind it is refused (``invalid.clock``), and "now" is the newest stamp
  seen, never later than that clock.
* Samples are decoded in Zenoh's callback and handed, in arrival order, to one worker
  thread per service (:meth:`~netrobot.service.Service.follow`).
* Bad samples never stop a service: undecodable ones are counted ``invalid.<reason>``, a
  sample of the wrong type on a key ``invalid.wrong_schema``, a non-finite position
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import zenoh

from netrobot import keys
from netrobot.bus.pubsub import subscribe_samples
from netrobot.errors import ConfigError
from netrobot.learning.formations import (
    KIND_OF_TRUTH,
    Formation,
    FormationConfig,
)
from netrobot.learning.model import Prediction, ShopkeeperModel
from netrobot.learning.online import (
    EXPIRE_S,
    CustomerTurn,
    OnlineRows,
    Presence,
    Roles,
    Seen,
    ShopFormation,
)
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.segmentation import Segment, Segmenter
from netrobot.learning.stops import StopLocations
from netrobot.messages import (
    AsrUtterance,
    CustomerAction,
    FormationState,
    Gesture,
    Location,
    ModelAnnouncement,
    MotionSegment,
    PersonTrack,
    RobotAction,
    RobotState,
    SpeakerAssociation,
    UtteranceClusterAssignment,
)
from netrobot.service import Service
from netrobot.shop.site import Product, load_site

log = logging.getLogger(__name__)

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
        if track_kind not in keys.TRACK_SOURCES:
            raise ValueError(f"track_kind must be one of {keys.TRACK_SOURCES}, "
                             f"not {track_kind!r}")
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
        if not self._good_track(track) or track.state == "tentative":
            return  # tentative: not yet anyone (as for the row builder)
        self.roles.see_track(track)
        self._now_ns = self.clock.latest(self._now_ns, track.stamp_ns)
        if track.state != "lost":  # lost is only unseen: it may be re-acquired, else expires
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
def site_products(service: Service, products: dict[str, tuple[float, float]] | None
                  ) -> dict[str, tuple[float, float]]:
    """The products a service's formations are about: given, else its site's."""
    if products is not None:
        return products
    if service.site_description is None:
        raise ConfigError(f"{service.name} needs the site (its products), not only the "
                          f"site's name {service.site!r}")
    return service.site_description.product_positions()


class FormationService(ModelService):
    """Tracks in; the formation of the customer and the shopkeeper (or robot) out, whenever
    the held formation changes (``behaviour/formation/shop``).

    The pair is picked as the behaviour service picks it
    (:class:`~netrobot.learning.online.ShopFormation`): the shopkeeper side present now, and
    of the customers present the one nearest it. Products come from the site (``site=`` a
    :class:`~netrobot.shop.site.Site`, unless ``products`` are given); face-to-face targets
    are named by the model's stop locations.
    """

    name = "formation"
    formation_id = "shop"

    def __init__(self, session: zenoh.Session, model: ShopkeeperModel | None = None, *,
                 track_kind: str = "perception",
                 products: dict[str, tuple[float, float]] | None = None,
                 config: FormationConfig | None = None, **kwargs: Any) -> None:
        super().__init__(session, model, **kwargs)
        self.track_kind = track_kind
        self.products = site_products(self, products)
        self.presence = Presence(now_of=self.clock.latest)
        self.roles = self.presence.roles
        self.formation = ShopFormation(self.presence, self.products, config, stops=self.stops)

    def subscribe(self) -> None:
        self._follow_tracks()

    def on_model(self, model: ShopkeeperModel) -> None:
        self.formation.stops = model.stops

    def _on_track(self, key: str, track: Any) -> None:
        if not self._good_track(track):
            return
        self.presence.see(track)
        if self.formation.step():
            self._publish(self.formation.state, self.formation.participants,
                          self.presence.now_ns)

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
class BehaviourService(ModelService):
    """The robot's decision loop: every customer action -> the model's next robot action.

    Tracks, speaker associations and utterances are fed, in arrival order, to the same
    :class:`~netrobot.learning.online.OnlineRows` that builds the training rows: every customer
    action it sees (a customer's motion start or utterance) comes with its
    :class:`~netrobot.learning.rows.ActionPair` input. Each is published as a
    :class:`~netrobot.messages.CustomerAction`; the model predicts from the interaction's
    earlier turns and this one, and the answer goes out as a
    :class:`~netrobot.messages.RobotAction` replying to it. The interaction's history is its
    rows with **the robot's own actions as the shopkeeper responses**, since on the robot
    those are what followed. ``on_turn(row, prediction)`` (tools, tests) sees every row the
    model was asked about.

    **Initiative**: a customer who stands still in silence for the model's ``yield_s`` is a
    customer action too (a *yield*, :mod:`~netrobot.learning.initiative`), raised by the row
    builder at a track sample; the robot's own speech (its state's ``speaking``) counts as
    the shop side being heard, as a shopkeeper's utterance does in training. Models without
    ``yield_s`` get no yields.

    **Products**: the robot states product facts from the site's current product table
    (:meth:`ShopkeeperModel.use_products`): with ``site_source`` (the site's name or file, as
    ``--site`` gave it) the file is read again when it changed (one ``stat`` per action), so an
    edited price is said without a restart; a site file that no longer loads keeps the last
    good table (counted ``site_reload_failed``).
    """

    name = "behaviour"

    def __init__(self, session: zenoh.Session, model: ShopkeeperModel | None = None, *,
                 robot_id: str = "robot-1", track_kind: str = "perception",
                 products: dict[str, tuple[float, float]] | None = None,
                 on_turn: Callable[[ActionPair, Prediction | None], None] | None = None,
                 site_source: str | Path | None = None, **kwargs: Any) -> None:
        super().__init__(session, model, **kwargs)
        self.site_source = site_source
        self._products = (None if self.site_description is None
                          else self.site_description.products)
        self.robot_id = robot_id
        self.track_kind = track_kind
        self.on_turn = on_turn
        self.rows = OnlineRows(site_products(self, products), stops=self.stops,
                               robot_id=robot_id, now_of=self.clock.latest,
                               yield_s=None if model is None else model.yield_s)
        self.roles = self.rows.presence.roles
        self._actions = 0
        self.counters.track("interactions", lambda: self.rows.started)
        self._ended = 0

    def subscribe(self) -> None:
        self._follow_tracks()
        self.follow(keys.kind_expr("speech", "utterance", site=self.site), self._on_utterance)
        self.follow(keys.key("robot", "state", self.robot_id, site=self.site),
                    self._on_robot_state)
        self.follow(keys.kind_expr("behaviour", "gesture", site=self.site), self._on_gesture)

    def on_model(self, model: ShopkeeperModel) -> None:
        self.rows.use_stops(model.stops)
        self.rows.yields.yield_s = model.yield_s

    def _on_robot_state(self, key: str, state: Any) -> None:
        if self.expect(state, RobotState) and state.speaking:
            self.rows.hear_shop_side(state.stamp_ns)

    def current_products(self) -> Sequence[Product] | None:
        """The product table as the site file says now (see the class docstring)."""
        if self.site_source is not None:
            try:
                self._products = load_site(self.site_source).products
            except ConfigError as exc:
                self.counters.incr("site_reload_failed")
                log.warning("%s: site %s not reloaded: %s", self.instance, self.site_source, exc)
        return self._products

    def _on_gesture(self, key: str, gesture: Any) -> None:
        if not self.expect(gesture, Gesture):
            return
        self.counters.incr(f"gestures.{gesture.gesture}")
        for turn in self.rows.see_gesture(gesture):
            self._act(turn)

    def _on_role(self, key: str, sample: Any) -> None:
        if self.expect(sample, SpeakerAssociation):
            self.rows.see_association(sample)

    def _on_track(self, key: str, track: Any) -> None:
        if not self._good_track(track):
            return
        for turn in self.rows.see_track(track):
            self._act(turn)
        ended = len(self.rows.ended)
        if ended > self._ended:
            self.counters.incr("interactions_ended", ended - self._ended)
            self._ended = ended
            del self.rows.ended[:-100]  # only offline pairing reads them all

    def _on_utterance(self, key: str, utt: Any) -> None:
        if not self.expect(utt, AsrUtterance):
            return
        turn = self.rows.see_utterance(utt)
        if turn is not None:
            self._act(turn)
        elif utt.speaker_role == "customer":
            self.counters.incr("speech_without_customer")

    def _act(self, turn: CustomerTurn) -> None:
        model = self.model  # one model for the whole action, whatever is swapped meanwhile
        row, inter = turn.row, turn.interaction
        self._actions += 1
        action_id = f"{self.instance}-{self._actions}"
        self.publish("behaviour", "customer_action", inter.customer_track_id, CustomerAction(
            stamp_ns=turn.stamp_ns, frame_id="world", source=self.instance, seq=0,
            action_id=action_id, interaction_id=inter.interaction_id,
            customer_track_id=inter.customer_track_id, trigger=turn.trigger,
            formation=KIND_OF_LABEL.get(row.formation, "waiting"),  # type: ignore[arg-type]
            speech_text=None if row.customer_speech == NONE else row.customer_speech,
            location=_located(turn.customer, row.customer_location),
            shopkeeper_location=_located(turn.shopkeeper, row.shopkeeper_location),
            gesture=(None if row.customer_gesture == NONE  # type: ignore[arg-type]
                     else row.customer_gesture.lower())))
        self.counters.incr(f"customer_actions.{turn.trigger}")
        if model is None:
            self.counters.incr("no_model")
            inter.add(row)
            if self.on_turn is not None:
                self.on_turn(row, None)
            return
        products = self.current_products()
        if products is not None and model.products is not products:
            model.use_products(products)
        prediction = model.predict_next(inter.memory, row, prefix=inter.history)
        if self.on_turn is not None:
            self.on_turn(row, prediction)
        self.publish("behaviour", "action", self.robot_id, self._robot_action(
            model, prediction, turn.stamp_ns, action_id))
        self.counters.incr("robot_actions")
        inter.add(responded(row, prediction))

    def _robot_action(self, model: ShopkeeperModel, prediction: Prediction, stamp_ns: int,
                      action_id: str) -> RobotAction:
        cluster = (None if prediction.speech_cluster == NONE
                   else _int_or_none(prediction.speech_cluster))
        confidence = prediction.confidence
        return RobotAction(
            stamp_ns=stamp_ns, frame_id="world", source=self.instance, seq=0,
            action_id=f"{action_id}-reply", robot_id=self.robot_id,
            target_formation=KIND_OF_LABEL.get(prediction.formation,  # type: ignore[arg-type]
                                               "waiting"),
            target_location=location_of(model.stops, "shopkeeper", prediction.location),
            model_version=model_version_of(model) or "unversioned",
            speech_text=prediction.utterance or None, speech_cluster_id=cluster,
            in_reply_to=action_id,
            confidence=(min(max(confidence, 0.0), 1.0) if math.isfinite(confidence)
                        else None))


def responded(row: ActionPair, prediction: Prediction) -> ActionPair:
    """``row`` with the robot's own action as its response: the turn the robot remembers."""
    moved = prediction.location not in (NONE, row.shopkeeper_location)
    return msgspec.structs.replace(
        row, out_formation=prediction.formation, out_formation_target=prediction.target,
        out_shopkeeper_location=prediction.location,
        out_shopkeeper_from=row.shopkeeper_location if moved else NONE,
        out_shopkeeper_to=prediction.location if moved else NONE,
        shopkeeper_speech=prediction.utterance or NONE)


def _located(seen: Seen | None, name: str) -> Location | None:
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
    "location_of",
    "model_dir_of",
    "model_version_of",
]
