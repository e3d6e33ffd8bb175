"""What the robot knows at each customer action: the predictor's input row, built as samples
arrive. One pure builder that the behaviour service feeds from the bus and training feeds
from recordings, so the rows a model is trained on are the rows it is asked about.

:class:`OnlineRows` takes person tracks, speaker associations and recognised utterances in
arrival order (no I/O, no clock: time is the samples' ``stamp_ns``) and returns a
:class:`CustomerTurn` for every customer action:

* a **motion start**: a customer track's walk leaving a stop (the
  :class:`~netrobot.learning.segmentation.Segmenter` of that track says so), from the stop's
  location to where the walk is heading (:func:`destination`: online, at the moment the walk
  starts, only its direction is known, so training uses that too);
* an **utterance** of a customer (the track it is associated with, else the customer nearest
  the shopkeeper side);
* a **yield**: a customer who has stood still for ``yield_s`` with nobody speaking and the
  shop side not acting (:class:`~netrobot.learning.initiative.YieldTimer`), the cue a
  proactive shopkeeper answers; checked at every track sample. What the shop side says is
  heard from utterances or, for the robot itself, :meth:`OnlineRows.hear_shop_side`.

Around it:

* :class:`Presence`: who is in the shop and where, as of the newest sample; a track not seen
  for :data:`EXPIRE_S` has left (``lost`` is only unseen: the tracker may re-acquire it, and
  deletes it when the person has gone). Roles come from
  :class:`Roles`; the robot (its own id, or role ``robot``) counts as the shopkeeper side.
* :class:`ShopFormation`: the held formation of the customer and the shopkeeper side present
  (:class:`~netrobot.learning.formations.FormationClassifier`), stepped once per track sample;
  what the formation service publishes and what the rows read.
* An :class:`Interaction` per customer track, from its first sample until it leaves: the
  trial its rows belong to.
* **Body cues** (``behaviour/gesture/*``, :meth:`OnlineRows.see_gesture`): a customer's head
  nod or shake is a customer action of its own (trigger ``gesture``) unless speech of the
  same customer follows within :data:`GESTURE_MERGE_S`, when it joins that utterance's row
  (a shake with "no thanks" is one action); a pointed product is the row's
  ``customer_location`` when the next utterance says "this one" / "that one" / "that".
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, TypeVar

from netrobot.geometry import Pose
from netrobot.learning.features import TrialHistory
from netrobot.learning.formations import (
    NO_FORMATION,
    WAITING,
    Formation,
    FormationClassifier,
    FormationConfig,
)
from netrobot.learning.initiative import YIELD_S, YieldTimer
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.segmentation import Segmenter
from netrobot.learning.stops import StopLocations
from netrobot.messages import AsrUtterance, Gesture, PersonTrack, SpeakerAssociation

STALE_S = 0.5
"""A track's last sample is where the person is for this long; after that they are unseen."""
EXPIRE_S = 3.0
"""A track not heard of for this long (in stamp time) has left the shop."""
SHOP_SIDE = ("shopkeeper", "robot")
GESTURE_MERGE_S = 2.5
"""A head gesture waits this long for speech of the same customer to join, in stamp time."""
POINTED_S = 6.0
"""A pointed product is what "that one" means for this long after the pointing."""
DEICTIC = re.compile(r"\b(this|that|these|those)( one| camera)?\b|\bit\b")
"""Speech that refers to something shown rather than named."""

Trigger = Literal["motion_start", "speech", "yield", "gesture"]


def _s(ns: int) -> float:
    return ns / 1e9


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


@dataclass(frozen=True, slots=True)
class Seen:
    """A track's latest sample, as the row builder needs it."""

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

    @classmethod
    def of(cls, track: PersonTrack) -> Seen:
        heading = (track.facing_angle_rad if track.facing_angle_rad is not None
                   else track.motion_angle_rad)
        return cls(track.track_id, track.stamp_ns, track.x, track.y, track.vx, track.vy,
                   heading, track.agent_id)


class _Located(Protocol):
    x: float
    y: float


L = TypeVar("L", bound=_Located)


def nearest(candidates: Sequence[L], near: _Located | None) -> L | None:
    """The candidate nearest ``near`` (the first when ``near`` is unknown): of several people
    of one role, the one the other party is with."""
    if not candidates:
        return None
    if near is None or len(candidates) == 1:
        return candidates[0]
    return min(candidates, key=lambda c: math.hypot(c.x - near.x, c.y - near.y))


class Presence:
    """Who is in the shop, where, and on which side, as of the newest track sample."""

    def __init__(self, *, robot_id: str | None = None,
                 now_of: Callable[[int, int], int] = max) -> None:
        """``now_of(now_ns, stamp_ns)``: "now" after a sample (the newest stamp seen; a live
        service's :meth:`~netrobot.clock.ServiceClock.latest` keeps it from running ahead of
        the service's clock)."""
        self.robot_id = robot_id
        self.roles = Roles()
        self.seen: dict[int, Seen] = {}
        self.now_ns = 0
        self._now_of = now_of

    def see(self, track: PersonTrack) -> list[int]:
        """Take a track sample; returns the tracks that have left because of it (any not seen
        for :data:`EXPIRE_S`; a ``lost`` sample keeps where the person was last seen)."""
        self.roles.see_track(track)
        self.now_ns = self._now_of(self.now_ns, track.stamp_ns)
        if track.state != "lost":
            self.seen[track.track_id] = Seen.of(track)
        gone = [t for t, s in self.seen.items()
                if t != track.track_id and _s(self.now_ns - s.stamp_ns) > EXPIRE_S]
        for tid in gone:
            self.seen.pop(tid, None)
        return gone

    def forget(self, track_id: int) -> None:
        self.seen.pop(track_id, None)
        self.roles.forget(track_id)

    def shop_side(self, track_id: int) -> bool:
        """Whether a track is the shopkeeper or the robot (this robot, by its id)."""
        seen = self.seen.get(track_id)
        if seen is not None and self.robot_id is not None and seen.agent_id == self.robot_id:
            return True
        return self.roles.of(track_id) in SHOP_SIDE

    def is_customer(self, track_id: int) -> bool:
        return not self.shop_side(track_id) and self.roles.of(track_id) == "customer"

    def fresh(self, seen: Seen | None) -> Seen | None:
        """``seen`` if it is recent enough to say where the person is now."""
        if seen is None or _s(self.now_ns - seen.stamp_ns) > STALE_S:
            return None
        return seen

    def present(self) -> list[Seen]:
        return [s for s in self.seen.values() if self.fresh(s) is not None]

    def shopkeeper(self, near: Seen | None = None) -> Seen | None:
        """The shopkeeper side: this robot's own track when it is in the shop, else the
        shopkeeper-side track nearest ``near``."""
        mine = [s for s in self.seen.values()
                if self.robot_id is not None and s.agent_id == self.robot_id]
        if mine:
            return max(mine, key=lambda s: s.stamp_ns)  # the newest, if its id changed
        return nearest([s for s in self.seen.values() if self.shop_side(s.track_id)], near)


class ShopFormation:
    """The formation of the shopkeeper side present and the customer present nearest it,
    held with hysteresis (:class:`~netrobot.learning.formations.FormationClassifier`)."""

    def __init__(self, presence: Presence, products: Mapping[str, tuple[float, float]],
                 config: FormationConfig | None = None, *,
                 stops: StopLocations | None = None) -> None:
        self.presence = presence
        self.stops = stops
        self.classifier = FormationClassifier(products, config, locate=self._locate)
        self.participants: tuple[int, ...] = ()

    def _locate(self, x: float, y: float) -> str:
        return NONE if self.stops is None else self.stops.label(x, y, "shopkeeper")

    @property
    def state(self) -> Formation:
        return self.classifier.state

    def step(self) -> bool:
        """Classify the present pair at the newest time; True when the held formation or
        (while in one) its participants changed."""
        p = self.presence
        present = p.present()
        shop = nearest([s for s in present if p.shop_side(s.track_id)], None)
        customer = nearest([s for s in present if p.is_customer(s.track_id)], shop)
        before = self.classifier.state
        state = self.classifier.step(_s(p.now_ns), customer.pose if customer else None,
                                     shop.pose if shop else None)
        participants = tuple(s.track_id for s in (customer, shop) if s is not None)
        changed = state != before or (state.kind != NONE and participants != self.participants)
        if changed:
            self.participants = participants
        return changed


def destination(stops: StopLocations | None, role: str, x: float, y: float, vx: float,
                vy: float, *, leaving: str | None = None, min_cos: float = 0.7) -> str:
    """Where a walk that just started is heading: the stop location of ``role`` whose
    direction is closest to the walking direction (within ``acos(min_cos)``), other than
    the one being left; :data:`NONE` when none is ahead."""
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


WALKED_M = 0.08
BORN_WALKED_M = 0.5
"""How far a track first seen walking goes before its walk counts (and says its way)."""
"""A walk this far from its stop says its direction better than the velocity estimate."""


def walk_direction(track: PersonTrack, stop_x: float, stop_y: float) -> tuple[float, float]:
    """Which way a walk that just left the stop at (stop_x, stop_y) goes: the way from the
    stop when the walker is :data:`WALKED_M` from it (a tracker's velocity lags and wobbles
    as a walk starts), else the track's velocity."""
    dx, dy = track.x - stop_x, track.y - stop_y
    if math.hypot(dx, dy) >= WALKED_M:
        return dx, dy
    return track.vx, track.vy


@dataclass
class Interaction:
    """One customer's visit: the trial its rows belong to, and what the robot remembers."""

    interaction_id: str
    customer_track_id: int
    start_ns: int
    turns: int = 0
    """Customer actions so far (the next row's index)."""
    history: list[ActionPair] = field(default_factory=list)
    """The finished turns with their responses (on the robot: its own actions)."""
    memory: TrialHistory = field(default_factory=TrialHistory)
    """The same turns folded into the predictor's history features."""

    def add(self, row: ActionPair) -> None:
        """Remember a finished turn (the row with the response it got)."""
        self.history.append(row)
        self.memory.update(row)


@dataclass(frozen=True)
class CustomerTurn:
    """A customer action and the predictor's input row for it."""

    trigger: Trigger
    stamp_ns: int
    interaction: Interaction
    row: ActionPair
    customer: Seen | None
    shopkeeper: Seen | None


@dataclass
class _Walker:
    """A track's segmentation and where it last stood."""

    segmenter: Segmenter
    last_ns: int = -1
    last_stop: str = NONE
    """The location of the stop the current walk left (NONE before any)."""
    first: tuple[float, float] | None = None
    """Where the track was first seen."""
    born: bool = False
    """Whether its first segment (stopped, or walking in) is known."""

    @property
    def walking(self) -> bool:
        return self.segmenter.motion == "walking"


class OnlineRows:
    """Samples in, one :class:`CustomerTurn` per customer action out (module docstring)."""

    def __init__(self, products: Mapping[str, tuple[float, float]], *,
                 stops: StopLocations | None = None, robot_id: str | None = None,
                 formation_config: FormationConfig | None = None,
                 segment_params: Mapping[str, float] | None = None,
                 now_of: Callable[[int, int], int] = max,
                 yield_s: float | None = None) -> None:
        """``yield_s``: how long a customer stands still in silence before that is a yield
        (:data:`~netrobot.learning.initiative.YIELD_S` is a good value; None: no yields, as
        models trained without them expect)."""
        self.stops = stops
        self.yields = YieldTimer(yield_s)
        self.segment_params = dict(segment_params or {})
        self.presence = Presence(robot_id=robot_id, now_of=now_of)
        self.formation = ShopFormation(self.presence, products, formation_config, stops=stops)
        self.interactions: dict[int, Interaction] = {}
        self.started = 0
        """Interactions begun so far."""
        self.ended: list[Interaction] = []
        """Interactions that are over, oldest first (offline pairing reads their spans)."""
        self._walkers: dict[int, _Walker] = {}
        self._ends: dict[str, int] = {}
        self.formation_changes: list[tuple[int, Formation]] = []
        """(stamp ns, held formation) at every change, for offline lookups of what followed."""
        self._pending_gestures: dict[int, Gesture] = {}
        self._pointed: dict[int, tuple[int, str]] = {}
        """Per customer track: (stamp ns, product) of their latest pointing at a product."""

    def use_stops(self, stops: StopLocations | None) -> None:
        """Name places with another stop model from now on (a swapped-in model's)."""
        self.stops = self.formation.stops = stops

    # -- inputs ------------------------------------------------------------------------------
    def see_association(self, assoc: SpeakerAssociation) -> None:
        self.presence.roles.see_association(assoc)

    def see_track(self, track: PersonTrack) -> list[CustomerTurn]:
        """A track sample: who left, a motion start if this sample shows one, the
        formation stepped (after the rows, which take the state before it). A tentative
        track is not yet believed to be anyone (most are a sensor's false positive)."""
        if track.state == "tentative":
            return []
        presence = self.presence
        for tid in presence.see(track):
            self._leave(tid, track.stamp_ns)
        turns: list[CustomerTurn] = self._due_gestures(presence.now_ns)
        if track.state != "lost":
            tid = track.track_id
            if presence.is_customer(tid):
                self._interaction(tid, track.stamp_ns)
            turns += self._walk(track)
        turns += [self._turn(tid, presence.now_ns, "yield")
                  for tid in self.yields.due(presence.now_ns) if tid in self.interactions]
        before = self.formation.state
        self.formation.step()
        if self.formation.state != before:
            self.formation_changes.append((presence.now_ns, self.formation.state))
        return turns

    def see_utterance(self, utt: AsrUtterance) -> CustomerTurn | None:
        """A customer's utterance (its speaker's role, else its track's), as a turn of the
        customer it is from: its track, else the one nearest the shopkeeper side. Anyone's
        utterance starts every still customer's quiet spell over (the speaker's waits for an
        answer)."""
        role = utt.speaker_role
        if role == "unknown" and utt.track_id is not None:
            role = self.presence.roles.of(utt.track_id)
        if role != "customer":
            self.yields.heard(utt.stamp_ns)
            return None
        tid = utt.track_id if utt.track_id in self.interactions else self._anonymous_speaker()
        self.yields.heard(utt.stamp_ns, speaker=tid)
        if tid is None:
            return None
        gesture = self._pending_gestures.pop(tid, None)
        text = utt.text.strip() or NONE
        pointed = self._pointed.get(tid)
        at = NONE
        if (pointed is not None and _s(utt.stamp_ns - pointed[0]) <= POINTED_S
                and DEICTIC.search(text.lower())):
            at = self._product_label(pointed[1])
        return self._turn(tid, utt.stamp_ns, "speech", text=text,
                          gesture=NONE if gesture is None else gesture.gesture.upper(),
                          pointed=at)

    def see_gesture(self, gesture: Gesture) -> list[CustomerTurn]:
        """A recognised gesture: a customer's nod or shake waits for speech to join it (see
        the module docstring); a pointing at a product is remembered. Returns the gesture
        turns now due."""
        tid = gesture.track_id
        if tid in self.interactions and self.presence.is_customer(tid):
            if gesture.gesture in ("nod", "shake"):
                self._pending_gestures.setdefault(tid, gesture)
            elif gesture.gesture == "point" and gesture.target is not None:
                self._pointed[tid] = (gesture.stamp_ns, gesture.target.name)
        return self._due_gestures(max(self.presence.now_ns, gesture.stamp_ns))

    def _due_gestures(self, now_ns: int) -> list[CustomerTurn]:
        due = [g for g in self._pending_gestures.values()
               if _s(now_ns - g.stamp_ns) >= GESTURE_MERGE_S]
        turns = []
        for g in due:
            del self._pending_gestures[g.track_id]
            if g.track_id in self.interactions:
                turns.append(self._turn(g.track_id, now_ns, "gesture",
                                        gesture=g.gesture.upper()))
        return turns

    def _product_label(self, product: str) -> str:
        """The customer stop location a product is seen from (NONE when unknown)."""
        xy = self.formation.classifier.products.get(product.upper())
        if xy is None:
            return NONE
        return self._label("customer", *xy)

    def hear_shop_side(self, stamp_ns: int) -> None:
        """The shop side is speaking (the robot's own speech, which reaches no phone), said
        by a sample stamped ``stamp_ns`` by another clock: no customer is quiet now, at the
        newest track time if that is later."""
        self.yields.heard(max(stamp_ns, self.presence.now_ns))

    def finish(self, end_ns: int) -> None:
        """End every open interaction (the end of a recording)."""
        for tid in list(self.interactions):
            self._leave(tid, end_ns)

    # -- state -------------------------------------------------------------------------------
    def _label(self, role: str, x: float, y: float) -> str:
        if self.stops is None:
            return NONE
        return self.stops.label(x, y, "shopkeeper" if role in SHOP_SIDE else role)

    def _interaction(self, tid: int, stamp_ns: int) -> Interaction:
        inter = self.interactions.get(tid)
        if inter is None:
            inter = self.interactions[tid] = Interaction(
                f"C{tid}-{stamp_ns // 1_000_000}", tid, stamp_ns)
            self.started += 1
        return inter

    def _leave(self, tid: int, stamp_ns: int) -> None:
        self._walkers.pop(tid, None)
        self.yields.forget(tid)
        self._pending_gestures.pop(tid, None)
        self._pointed.pop(tid, None)
        self.presence.forget(tid)
        inter = self.interactions.pop(tid, None)
        if inter is not None:
            self.ended.append(inter)
            self._ends[inter.interaction_id] = max(stamp_ns, inter.start_ns)

    def end_ns(self, interaction_id: str) -> int | None:
        """When an ended interaction's customer left (None while it goes on)."""
        return self._ends.get(interaction_id)

    def _walk(self, track: PersonTrack) -> list[CustomerTurn]:
        tid = track.track_id
        walker = self._walkers.get(tid)
        if walker is None:
            walker = self._walkers[tid] = _Walker(Segmenter(**self.segment_params))
        if track.stamp_ns <= walker.last_ns:
            return []  # out of order or repeated: segmentation needs time to move on
        walker.last_ns = track.stamp_ns
        role = "shopkeeper" if self.presence.shop_side(tid) else self.presence.roles.of(tid)
        events = walker.segmenter.step(_s(track.stamp_ns), track.x, track.y)
        turns = self._born_walking(walker, track, role)
        customer = self.presence.is_customer(tid)
        for event in events:
            closed = event.closed
            if not customer:  # the shop side acts: the floor is theirs
                if event.kind == "motion_start":
                    self.yields.shop_walks()
            elif event.kind == "stop" and closed is not None:
                self.yields.still(tid, min(int(closed.end_s * 1e9), track.stamp_ns))
            else:
                self.yields.moved(tid)
            if event.kind != "motion_start" or closed is None:
                continue
            walker.last_stop = self._label(role, closed.x, closed.y)
            if customer:
                dx, dy = walk_direction(track, closed.x, closed.y)
                to = destination(self.stops, "customer", track.x, track.y, dx, dy,
                                 leaving=walker.last_stop)
                turns.append(self._turn(tid, track.stamp_ns, "motion_start",
                                        from_=walker.last_stop, to=to))
        return turns

    def _born_walking(self, walker: _Walker, track: PersonTrack, role: str
                      ) -> list[CustomerTurn]:
        """A track first seen walking (the tracker sees people come in through the door,
        where its sensors see least, often only once they walk) left from where it was first
        seen: its first walk is a motion start from there, as if it had stood there. Call
        after the track's sample went to its segmenter."""
        if walker.born:
            return []
        if walker.first is None:
            walker.first = (track.x, track.y)
        motion = walker.segmenter.motion
        if motion is None:
            return []
        fx, fy = walker.first
        if motion == "walking" and math.hypot(track.x - fx, track.y - fy) < BORN_WALKED_M:
            return []  # a few steps first: which way a walk goes shows only after them
        walker.born = True
        if motion != "walking":
            return []
        walker.last_stop = self._label(role, fx, fy)
        if not self.presence.is_customer(track.track_id):
            return []
        dx, dy = walk_direction(track, fx, fy)
        to = destination(self.stops, "customer", track.x, track.y, dx, dy,
                         leaving=walker.last_stop)
        return [self._turn(track.track_id, track.stamp_ns, "motion_start",
                           from_=walker.last_stop, to=to)]

    def _anonymous_speaker(self) -> int | None:
        """The customer an utterance without a track is from: the one nearest the shop side."""
        if not self.interactions:
            return None
        presence = self.presence
        shop = presence.shopkeeper()
        customers = [presence.seen[t] for t in self.interactions if t in presence.seen]
        best = nearest(customers, shop)
        return best.track_id if best is not None else next(reversed(self.interactions))

    def _turn(self, tid: int, stamp_ns: int, trigger: Trigger, *, from_: str = NONE,
              to: str = NONE, text: str = NONE, gesture: str = NONE,
              pointed: str = NONE) -> CustomerTurn:
        presence = self.presence
        inter = self._interaction(tid, stamp_ns)
        customer = presence.seen.get(tid)
        shop = presence.shopkeeper(customer)
        sk_from = sk_to = NONE
        if shop is not None:
            walker = self._walkers.get(shop.track_id)
            if walker is not None and walker.walking:
                sk_from = walker.last_stop
                sk_to = destination(self.stops, "shopkeeper", shop.x, shop.y, shop.vx, shop.vy,
                                    leaving=sk_from)
        held = self.formation.state
        formation = Formation(WAITING, NONE) if held.kind == NONE else held
        here = presence.fresh(customer)
        there = presence.fresh(shop)
        customer_location = (from_ if trigger == "motion_start" else
                             NONE if here is None else self._label("customer", here.x, here.y))
        if pointed != NONE:  # "how much is that one", pointing at it
            customer_location = pointed
        shop_location = NONE if there is None else self._label("shopkeeper", there.x, there.y)
        row = ActionPair(
            trial=inter.interaction_id.upper(), index=inter.turns,
            timestamp_s=round(_s(stamp_ns - inter.start_ns), 3),
            formation=formation.kind, formation_target=formation.target,
            customer_from=from_, customer_to=to, customer_location=customer_location,
            shopkeeper_from=sk_from, shopkeeper_to=sk_to, shopkeeper_location=shop_location,
            customer_speech=text, customer_yield=trigger == "yield",
            customer_gesture=gesture)
        inter.turns += 1
        return CustomerTurn(trigger, stamp_ns, inter, row, customer, shop)


__all__ = [
    "EXPIRE_S",
    "GESTURE_MERGE_S",
    "NO_FORMATION",
    "STALE_S",
    "YIELD_S",
    "CustomerTurn",
    "Interaction",
    "OnlineRows",
    "Presence",
    "Roles",
    "Seen",
    "ShopFormation",
    "destination",
    "nearest",
]
