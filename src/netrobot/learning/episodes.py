"""Recordings -> :class:`~netrobot.learning.rows.ActionPair` rows (paper, Sec. III and V.A).

The predictor learns from pairs of (customer action, the shopkeeper's next action), so a
recording is turned into exactly the rows of the real camera-shop dataset:

1. Tracks (the tracker's ``perception/track`` by default; the simulator's ground truth
   only when asked, for ablations), speaker associations and phone utterances
   (``speech/*``) are read in recorded order; the rest of the pipeline is pure
   (:func:`rows_from_episode`).
2. Every track is segmented into walking and stopped
   (:mod:`~netrobot.learning.segmentation`); stops are clustered and named per role
   (:class:`~netrobot.learning.stops.StopLocations`, fitted on the same recordings unless a
   model is given).
3. **The inputs of every row come from the online builder**
   (:class:`~netrobot.learning.online.OnlineRows`), fed the recorded samples in order, as the
   behaviour service is fed the bus: customer actions (motion starts and utterances), their
   interactions (trials: a customer's visit, from presence), formations, locations. Training
   and serving share that code, so a model is trained on the rows it will be asked about.
4. The response of each customer action (the outputs) is what the shopkeeper did next, which
   only a recording knows:

   * A customer action's response is the first shopkeeper action after it, provided it comes
     before the customer's next action and inside the same trial. If the customer acts again
     first (or the trial ends), the row's output is **no response**: no shopkeeper motion,
     speech ``NONE``, and the formation the shopkeeper keeps - "keep doing what you do" is
     something the robot must learn too, and the real dataset has such rows.
   * A walk and an utterance of the shopkeeper where the second begins within ``merge_s``
     of the first being over (arrival; text received) and before the customer acts again
     are one response: a robot action is locomotion to a target state plus speech (Sec.
     IV), e.g. walking over to present the Sony and saying "may I help you". Shopkeeper
     actions that answer no customer action (the rest of a long monologue, a greeting before
     the customer did anything) make no row.
   * A shopkeeper action detected less than ``together_s`` before a customer action (the
     same frame or the next: they set off together, the customer a step slower in making
     way) counts as after it: that is the shopkeeper going along with the customer, not
     answering the customer's previous action.

``timestamp_s`` is seconds since the trial's start (the customer's first sample).
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import msgspec
import numpy as np
from tqdm import tqdm

from netrobot import codec
from netrobot.geometry import Pose
from netrobot.keys import ROOT, TRACK_SOURCES
from netrobot.learning.formations import (
    NO_FORMATION,
    WAITING,
    Formation,
    FormationConfig,
)
from netrobot.learning.online import SHOP_SIDE, CustomerTurn, OnlineRows, Roles, nearest
from netrobot.learning.people import People, Person
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.segmentation import MotionEvent, Segment, Segmenter
from netrobot.learning.stops import StopLocations
from netrobot.messages import AsrUtterance, Gesture, PersonTrack, SpeakerAssociation
from netrobot.recording.reader import FileDamageHandler, read_messages
from netrobot.shop.site import Site, load_site

ROLES = ("customer", "shopkeeper")
Observed = PersonTrack | AsrUtterance | SpeakerAssociation | Gesture
"""What the online builder reads, as recorded (gestures: of a shop where the gesture service
ran, or added by :func:`add_samples` from the recording's skeletons)."""
STALE_S = 0.5
"""A track's last sample is its position for this long; after that the person is absent."""


@dataclass
class Track:
    """One person's track in seconds since the recording start."""

    track_id: int
    role: str
    t: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    segments: list[Segment] = field(default_factory=list)
    events: list[MotionEvent] = field(default_factory=list)

    def pose_at(self, t: float) -> Pose | None:
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        if i < 0 or t - self.t[i] > STALE_S:
            return None
        return Pose(float(self.xy[i, 0]), float(self.xy[i, 1]), float(self.heading[i]))

    def segment_at(self, t: float) -> int | None:
        """Index of the segment containing ``t`` (the later one at a shared boundary)."""
        starts = [s.start_s for s in self.segments]
        i = bisect.bisect_right(starts, t) - 1
        if i < 0 or t > self.segments[i].end_s + STALE_S:
            return None
        return i


@dataclass
class Episode:
    """What a recording holds for learning: tracks, utterances and every sample the online
    builder reads, in recorded order; times in seconds since ``t0_ns``."""

    t0_ns: int
    tracks: dict[int, Track]
    utterances: list[AsrUtterance]
    samples: list[Observed] = field(default_factory=list)
    name: str = "recording"
    people: list[Person] = field(default_factory=list)
    """Who the tracks are (:func:`identify`): fragments, role and where the role came from."""

    def s(self, ns: int) -> float:
        return (ns - self.t0_ns) / 1e9


@dataclass(frozen=True)
class Action:
    """One discretised action: a motion start (``from_`` -> ``to``) or an utterance."""

    t_s: float
    role: str
    kind: Literal["motion", "speech"]
    track_id: int | None
    from_: str = NONE
    to: str = NONE
    text: str = NONE
    arrive_s: float | None = None
    """For a motion: when the walk ended (the formation it achieved is looked up there)."""
    start_s: float | None = None
    """For speech: when the speaker started (tapped); ``t_s`` is when the text arrived."""
    turn: CustomerTurn | None = None
    """For a customer action: its interaction and input row, from the online builder."""

    @property
    def done_s(self) -> float:
        """When the action was over: a walk's arrival, an utterance's arrival as text."""
        return self.arrive_s if self.arrive_s is not None else self.t_s


@dataclass(frozen=True)
class Trial:
    trial_id: str
    start_s: float
    end_s: float
    customer_tracks: frozenset[int] = frozenset()

    def contains(self, t: float) -> bool:
        return self.start_s <= t <= self.end_s


# -- reading ---------------------------------------------------------------------------------
def read_episode(
    paths: Iterable[str | Path], *, tracks: str = "perception", site: Site | None = None,
    people: People | None = None, progress: bool = False,
    on_damage: FileDamageHandler | None = None,
) -> Episode:
    """Tracks, speaker associations and utterances of one or more recordings, in recorded
    order (the only I/O here), with people and roles assigned (:func:`identify`).
    ``tracks`` is the track source (:data:`keys.TRACK_SOURCES`): the network's tracker, or
    the simulator's ground truth for an ablation; ``site`` gives the places behaviour roles
    are judged by (the shopkeeper home, the door); ``on_damage``: skip damaged chunks and
    report them to it."""
    paths = [Path(p) for p in paths]
    if tracks not in TRACK_SOURCES:
        raise ValueError(f"tracks must be one of {TRACK_SOURCES}, not {tracks!r}")
    topics = [f"{ROOT}/*/{tracks}/track/*", f"{ROOT}/*/speech/utterance/*",
              f"{ROOT}/*/speech/association/*", f"{ROOT}/*/behaviour/gesture/*"]
    raw: dict[int, list[tuple[int, float, float, float, str]]] = {}
    utterances: list[AsrUtterance] = []
    samples: list[Observed] = []
    t0: int | None = None
    messages = read_messages(paths, topics=topics, include_invalid=False, on_damage=on_damage)
    for msg in tqdm(messages, disable=not progress, unit="msg", desc="reading"):
        sample = codec.decode_json(msg.data, msg.schema_name, key=msg.topic)
        if not isinstance(sample, PersonTrack | AsrUtterance | SpeakerAssociation | Gesture):
            continue
        samples.append(sample)
        if isinstance(sample, PersonTrack):
            t0 = sample.stamp_ns if t0 is None else min(t0, sample.stamp_ns)
            if sample.state != "confirmed":
                continue  # tentative: not yet anyone; lost: no longer seen
            heading = (sample.facing_angle_rad if sample.facing_angle_rad is not None
                       else sample.motion_angle_rad)
            raw.setdefault(sample.track_id, []).append(
                (sample.stamp_ns, sample.x, sample.y, heading, sample.role))
        elif isinstance(sample, AsrUtterance):
            utterances.append(sample)
    t0 = t0 or 0
    tracks: dict[int, Track] = {}
    for tid, rows in raw.items():
        rows.sort(key=lambda r: r[0])
        dedup = [r for i, r in enumerate(rows) if i == 0 or r[0] > rows[i - 1][0]]
        roles = [r[4] for r in dedup if r[4] != "unknown"]
        role = max(set(roles), key=roles.count) if roles else "unknown"
        tracks[tid] = Track(
            tid, role,
            np.array([(r[0] - t0) / 1e9 for r in dedup]),
            np.array([(r[1], r[2]) for r in dedup], dtype=float),
            np.array([r[3] for r in dedup], dtype=float),
        )
    utterances.sort(key=lambda u: u.stamp_ns)
    episode = Episode(t0, tracks, utterances, samples,
                      name=paths[0].stem if paths else "recording")
    return identify(episode, site, people)


def identify(episode: Episode, site: Site | None = None, people: People | None = None
             ) -> Episode:
    """Stitch the episode's track fragments into people and give each a role
    (:class:`~netrobot.learning.people.People`, fitted here), in place."""
    people = people or People()
    home = door = None
    if site is not None:
        home = (site.room.shopkeeper_home.x, site.room.shopkeeper_home.y)
        door = (site.room.door.x, site.room.door.y)
    associations = [s for s in episode.samples if isinstance(s, SpeakerAssociation)]
    people.fit(episode.tracks, associations, episode.utterances, home=home, door=door)
    episode.people = people.persons_
    return assign_roles(episode, people)


def assign_roles(episode: Episode, people: People) -> Episode:
    """Give every sample and track of ``episode`` its person's id and role (in place): the
    fragments of a person become one track; a fragment's ``lost`` sample is dropped when the
    person goes on under a later fragment (they did not leave)."""
    person_of, role_of = people.person_of_, people.role_of_
    last_seen: dict[int, int] = {}  # person -> stamp of their last not-lost sample
    for s in episode.samples:
        if isinstance(s, PersonTrack) and s.state != "lost" and s.track_id in person_of:
            pid = person_of[s.track_id]
            last_seen[pid] = max(last_seen.get(pid, s.stamp_ns), s.stamp_ns)
    samples = []
    for s in episode.samples:
        if isinstance(s, PersonTrack) and s.track_id in person_of:
            pid = person_of[s.track_id]
            if s.state == "lost" and s.stamp_ns < last_seen.get(pid, 0):
                continue
            s = msgspec.structs.replace(s, track_id=pid, role=role_of[pid])
        elif isinstance(s, SpeakerAssociation | AsrUtterance) and s.track_id in person_of:
            s = msgspec.structs.replace(s, track_id=person_of[s.track_id])
        samples.append(s)
    episode.samples = samples
    episode.utterances = [
        msgspec.structs.replace(u, track_id=person_of[u.track_id])
        if u.track_id in person_of else u for u in episode.utterances]
    tracks: dict[int, Track] = {}
    for person in people.persons_:
        parts = [episode.tracks[t] for t in person.track_ids]
        t = np.concatenate([p.t for p in parts])
        order = np.argsort(t, kind="stable")
        keep = np.concatenate([[True], np.diff(t[order]) > 0])
        idx = order[keep]
        tracks[person.person_id] = Track(
            person.person_id, person.role, t[idx],
            np.concatenate([p.xy for p in parts]).reshape(-1, 2)[idx],
            np.concatenate([p.heading for p in parts])[idx])
    episode.tracks = tracks
    return episode



def add_samples(episode: Episode, samples: Iterable[Observed]) -> None:
    """Merge more samples into an episode's recorded order, by stamp (body cues computed
    from its skeletons, as the gesture service would have published them)."""
    extra = sorted(samples, key=lambda s: s.stamp_ns)
    if not extra:
        return
    merged: list[Observed] = []
    i = 0
    for sample in episode.samples:
        while i < len(extra) and extra[i].stamp_ns <= sample.stamp_ns:
            merged.append(extra[i])
            i += 1
        merged.append(sample)
    episode.samples = merged + extra[i:]


# -- the pure pipeline -----------------------------------------------------------------------
def segment_tracks(episode: Episode, **segment_params: float) -> None:
    """Segment every track in place (``segments`` and ``events``)."""
    for track in episode.tracks.values():
        seg = Segmenter(**segment_params)
        events: list[MotionEvent] = []
        for t, (x, y) in zip(track.t.tolist(), track.xy.tolist(), strict=True):
            events += seg.step(t, x, y)
        track.segments, track.events = seg.finish(), events


def stops_by_role(episode: Episode) -> dict[str, np.ndarray]:
    """Mean positions of every stop, per role (what :class:`StopLocations` is fitted on)."""
    out: dict[str, list[tuple[float, float]]] = {}
    for track in episode.tracks.values():
        if track.role in ROLES:
            out.setdefault(track.role, []).extend(
                (s.x, s.y) for s in track.segments if s.motion == "stopped")
    return {role: np.array(xy, dtype=float).reshape(-1, 2) for role, xy in out.items()}


def _active(tracks: Sequence[Track], t: float, near: Pose | None = None) -> Pose | None:
    """The pose of the role's person present at ``t``; with several, the one nearest
    ``near`` (the other party), since that is who the interaction is with."""
    return nearest([p for p in (tr.pose_at(t) for tr in tracks) if p is not None], near)


class FormationTimeline:
    """The held formation at any time, from the changes the online builder saw."""

    def __init__(self, changes: Sequence[tuple[float, Formation]]) -> None:
        self.times = [c[0] for c in changes]
        self.states = [c[1] for c in changes]

    def at(self, t: float) -> Formation:
        i = bisect.bisect_right(self.times, t) - 1
        return self.states[i] if i >= 0 else NO_FORMATION


def _label(stops: StopLocations, role: str, x: float, y: float) -> str:
    return stops.label(x, y, role)


def motion_actions(track: Track, stops: StopLocations) -> list[Action]:
    """One action per motion start of a track: from the stop it left to the stop it ends at
    (or, if the track ends walking, to the location nearest where it ends)."""
    out = []
    for event in track.events:
        if event.kind != "motion_start" or event.closed is None:
            continue
        i = track.segment_at(event.t_s)
        walk = track.segments[i] if i is not None else None
        to, arrive = NONE, None
        if walk is not None and walk.motion == "walking":
            arrive = walk.end_s
            nxt = track.segments[i + 1] if i + 1 < len(track.segments) else None
            x, y = (nxt.x, nxt.y) if nxt is not None else walk.end_xy
            to = _label(stops, track.role, x, y)
        out.append(Action(event.t_s, track.role, "motion", track.track_id,
                          from_=_label(stops, track.role, event.closed.x, event.closed.y),
                          to=to, arrive_s=arrive))
    return out


def shopkeeper_speech(episode: Episode, roles: Roles) -> list[Action]:
    """The shopkeeper's utterances (by the speaker's role, else their track's) as actions."""
    out = []
    for u in episode.utterances:
        role = u.speaker_role
        if role == "unknown" and u.track_id is not None:
            role = roles.of(u.track_id)
        if role in SHOP_SIDE:
            out.append(Action(episode.s(u.stamp_ns), "shopkeeper", "speech", u.track_id,
                              text=u.text.strip() or NONE, start_s=episode.s(u.tap_start_ns)))
    return out


def observe(episode: Episode, builder: OnlineRows) -> list[Action]:
    """Feed the recorded samples to the online builder in recorded order; the customer
    actions it saw, with their turns."""
    actions = []
    for sample in episode.samples:
        if isinstance(sample, PersonTrack):
            turns = builder.see_track(sample)
        elif isinstance(sample, SpeakerAssociation):
            builder.see_association(sample)
            continue
        elif isinstance(sample, Gesture):
            turns = builder.see_gesture(sample)
        else:
            turn = builder.see_utterance(sample)
            turns = [] if turn is None else [turn]
        for turn in turns:
            row = turn.row
            actions.append(Action(
                episode.s(turn.stamp_ns), "customer",
                "speech" if turn.trigger == "speech" else "motion",
                turn.interaction.customer_track_id, from_=row.customer_from, to=row.customer_to,
                text=row.customer_speech, turn=turn))
    builder.finish(builder.presence.now_ns)
    return actions


def trials_of(episode: Episode, builder: OnlineRows) -> list[Trial]:
    """The interactions the builder saw: a customer's visit, from presence."""
    out = []
    for inter in builder.ended:
        end = builder.end_ns(inter.interaction_id)
        out.append(Trial(inter.interaction_id.upper(), episode.s(inter.start_ns),
                         episode.s(end if end is not None else inter.start_ns),
                         frozenset({inter.customer_track_id})))
    return sorted(out, key=lambda tr: tr.start_s)


def _trial_for(action: Action, trials: Sequence[Trial]) -> Trial | None:
    if action.role == "customer" and action.track_id is not None:
        for tr in trials:
            if action.track_id in tr.customer_tracks and tr.contains(action.t_s):
                return tr
    return next((tr for tr in trials if tr.contains(action.t_s)), None)


def _is_yield(action: Action) -> bool:
    return action.turn is not None and action.turn.trigger == "yield"


def pair_actions(
    actions: Sequence[Action],
    trials: Sequence[Trial],
    *,
    merge_s: float = 5.0,
    together_s: float = 0.25,
) -> list[tuple[Trial, Action, list[Action], float | None]]:
    """(trial, customer action, its response, when the next action after them happens) for
    every customer action in a trial; the response is empty (no response) or one or two
    shopkeeper actions (see module docs); the time (past any yields: standing still moves
    no one, so the formation a response reached is read before the next real action) is
    None at the end of the trial."""
    order = sorted(actions, key=lambda a: (a.t_s + (together_s if a.role == "shopkeeper"
                                                    else 0.0), a.role != "customer"))
    out = []
    for i, act in enumerate(order):
        if act.role != "customer":
            continue
        trial = _trial_for(act, trials)
        if trial is None:
            continue
        response: list[Action] = []
        j = i + 1
        while j < len(order):
            nxt = order[j]
            if nxt.role == "customer" or not trial.contains(nxt.t_s) or len(response) == 2:
                break
            if response:
                first = response[0]
                begins = nxt.start_s if nxt.start_s is not None else nxt.t_s
                if nxt.kind == first.kind or begins - first.done_s > merge_s:
                    break
            response.append(nxt)
            j += 1
        while j < len(order) and _is_yield(order[j]):
            j += 1  # standing still changes no formation: look past it
        next_t = order[j].t_s if j < len(order) and trial.contains(order[j].t_s) else None
        out.append((trial, act, response, next_t))
    return out


@dataclass
class EpisodeContext:
    """What filling a row's response looks things up in."""

    episode: Episode
    stops: StopLocations
    formations: FormationTimeline
    settle_s: float

    def tracks(self, role: str) -> list[Track]:
        return [t for t in self.episode.tracks.values() if t.role == role]

    def location(self, role: str, t: float) -> str:
        other = "shopkeeper" if role == "customer" else "customer"
        near = _active(self.tracks(other), t)
        pose = _active(self.tracks(role), t, near=near)
        return NONE if pose is None else self.stops.label(pose.x, pose.y, role)


def _held(f: Formation) -> Formation:
    """Rows always have a formation: with one of the two out of sight, they are waiting."""
    return Formation(WAITING, NONE) if f.kind == NONE else f


def _row(ctx: EpisodeContext, act: Action, response: list[Action],
         next_t: float | None) -> ActionPair:
    """One row: the builder's inputs and the response. The output formation is the one
    reached by the response: the state just before the next action (nothing changes
    formation without someone moving, and moving is an action), at least when the response
    was over; with no next action in the trial, ``settle_s`` after it."""
    assert act.turn is not None
    t = act.t_s
    motion = next((a for a in response if a.kind == "motion"), None)
    speech = next((a for a in response if a.kind == "speech"), None)
    done = max((a.done_s for a in response), default=t)
    out_t = done + ctx.settle_s if next_t is None else max(next_t - 1e-6, done)
    if motion is not None:
        out_location = motion.to
    else:
        out_location = ctx.location("shopkeeper", speech.t_s if speech is not None else t)
    after = _held(ctx.formations.at(out_t))
    return msgspec.structs.replace(
        act.turn.row,
        out_formation=after.kind,
        out_formation_target=after.target,
        out_shopkeeper_location=out_location,
        out_shopkeeper_from=motion.from_ if motion is not None else NONE,
        out_shopkeeper_to=motion.to if motion is not None else NONE,
        shopkeeper_speech=speech.text if speech is not None else NONE,
    )


def rows_from_episode(
    episode: Episode,
    site: Site,
    *,
    stops: StopLocations | None = None,
    formation_config: FormationConfig | None = None,
    segment_params: dict[str, float] | None = None,
    merge_s: float = 5.0,
    settle_s: float = 1.5,
    yield_s: float | None = None,
) -> tuple[list[ActionPair], StopLocations]:
    """The action-pair rows of an episode, and the stop model used (fitted here if None);
    ``yield_s``: the builder's yield duration (None: rows without yields)."""
    segment_tracks(episode, **(segment_params or {}))
    if stops is None:
        stops = StopLocations(site.place_positions()).fit(stops_by_role(episode))
    builder = OnlineRows(site.product_positions(), stops=stops,
                         formation_config=formation_config, segment_params=segment_params,
                         yield_s=yield_s)
    actions = observe(episode, builder)
    actions += shopkeeper_speech(episode, builder.presence.roles)
    for track in episode.tracks.values():
        if track.role in SHOP_SIDE:
            actions += motion_actions(track, stops)
    timeline = FormationTimeline([(episode.s(ns), f) for ns, f in builder.formation_changes])
    ctx = EpisodeContext(episode, stops, timeline,
                         settle_s=(formation_config or FormationConfig()).min_hold_s + settle_s)
    pairs = pair_actions(actions, trials_of(episode, builder), merge_s=merge_s)
    return [_row(ctx, act, response, next_t) for _, act, response, next_t in pairs], stops


def rows_from_recording(
    paths: str | Path | Iterable[str | Path],
    site: Site | str | None = None,
    *,
    stops: StopLocations | None = None,
    tracks: str = "perception",
    formation_config: FormationConfig | None = None,
    segment_params: dict[str, float] | None = None,
    progress: bool = False,
) -> list[ActionPair]:
    """Read recordings and turn them into :class:`ActionPair` rows.

    ``site`` (a :class:`~netrobot.shop.site.Site`, a shipped site's name or a site file;
    default ``camera-shop``) gives the places stop locations are named after and where the
    products are; ``stops`` is a fitted stop model to use instead of fitting one on these
    recordings (fit on training recordings, reuse for test ones, so labels mean the same).
    """
    if isinstance(paths, str | Path):
        paths = [paths]
    if not isinstance(site, Site):
        site = load_site(site or "camera-shop")
    episode = read_episode(paths, tracks=tracks, site=site, progress=progress)
    rows, _ = rows_from_episode(episode, site, stops=stops, formation_config=formation_config,
                                segment_params=segment_params)
    return rows
