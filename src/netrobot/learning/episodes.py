"""Recordings -> :class:`~netrobot.learning.rows.ActionPair` rows (paper, Sec. III and V.A).

The predictor learns from pairs of (customer action, the shopkeeper's next action), so a
recording is turned into exactly the rows of the real camera-shop dataset:

1. Tracks (ground-truth ``truth/track`` or tracker ``perception/track``) and phone
   utterances (``speech/utterance``) are read; the rest of the pipeline is pure
   (:func:`rows_from_episode`).
2. Every customer and shopkeeper track is segmented into walking and stopped
   (:mod:`~netrobot.learning.segmentation`); stops are clustered and named per role
   (:class:`~netrobot.learning.stops.StopLocations`, fitted on the same recordings unless a
   model is given).
3. The formation of customer and shopkeeper is classified at every track time step
   (:class:`~netrobot.learning.formations.FormationClassifier`).
4. Actions are discretised: someone starts moving, or an utterance arrives from the speech
   recogniser (its ``stamp_ns``, when the system learns of it).
5. Pairing (the paper's Figure 4), decided as follows:

   * A customer action's response is the first shopkeeper action after it, provided it comes
     before the customer's next action and inside the same trial. If the customer acts again
     first (or the trial ends), the row's output is **no response**: no shopkeeper motion,
     speech ``NONE``, and the formation the shopkeeper keeps - "keep doing what you do" is
     something the robot must learn too, and the real dataset has such rows.
   * A walk and an utterance of the shopkeeper where the second begins within ``merge_s``
     of the first being over (arrival; text received) and before the customer acts again
     are one response: a robot action is locomotion to
     a target state plus speech (Sec. IV), e.g. walking over to present the Sony and saying
     "may I help you". Shopkeeper actions that answer no customer action (the rest of a
     long monologue, a greeting before the customer did anything) make no row.
   * A shopkeeper action detected less than ``together_s`` before a customer action (the
     same frame or the next: they set off together, the customer a step slower in making
     way) counts as after it: that is the shopkeeper going along with the customer, not
     answering the customer's previous action.

Trials are the simulator's interaction ids when ``truth/event`` samples are present,
otherwise spans of customer presence separated by more than ``trial_gap_s`` (named
``<recording>-<n>``); upper-case like every label, as the dataset reader reads them.
``timestamp_s`` is seconds since the trial's first event (or first customer sample).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm import tqdm

from netrobot import codec
from netrobot.keys import ROOT
from netrobot.learning.formations import (
    NO_FORMATION,
    WAITING,
    Formation,
    FormationClassifier,
    FormationConfig,
    Pose,
)
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.segmentation import MotionEvent, Segment, Segmenter
from netrobot.learning.stops import StopLocations
from netrobot.messages import AsrUtterance, InteractionEvent, PersonTrack
from netrobot.recording.reader import read_messages
from netrobot.shop.site import Site, load_site

ROLES = ("customer", "shopkeeper")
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
    """What a recording holds for learning: tracks, utterances and (simulated) truth events;
    times in seconds since ``t0_ns``."""

    t0_ns: int
    tracks: dict[int, Track]
    utterances: list[AsrUtterance]
    events: list[InteractionEvent]
    name: str = "recording"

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

    @property
    def done_s(self) -> float:
        """When the action was over: a walk's arrival, an utterance's arrival as text."""
        return self.arrive_s if self.arrive_s is not None else self.t_s


@dataclass(frozen=True)
class Trial:
    trial_id: str
    start_s: float
    end_s: float
    style: str = NONE
    customer_tracks: frozenset[int] = frozenset()

    def contains(self, t: float) -> bool:
        return self.start_s <= t <= self.end_s


# -- reading ---------------------------------------------------------------------------------
def read_episode(
    paths: Iterable[str | Path], *, use_truth_tracks: bool = True, progress: bool = False
) -> Episode:
    """Tracks, utterances and truth events of one or more recordings (the only I/O here)."""
    paths = [Path(p) for p in paths]
    track_kind = "truth/track" if use_truth_tracks else "perception/track"
    topics = [f"{ROOT}/*/{track_kind}/*", f"{ROOT}/*/speech/utterance/*",
              f"{ROOT}/*/truth/event/*"]
    raw: dict[int, list[tuple[int, float, float, float, str]]] = {}
    utterances: list[AsrUtterance] = []
    events: list[InteractionEvent] = []
    t0: int | None = None
    messages = read_messages(paths, topics=topics, include_invalid=False)
    for msg in tqdm(messages, disable=not progress, unit="msg", desc="reading"):
        sample = codec.decode_json(msg.data, msg.schema_name, key=msg.topic)
        if isinstance(sample, PersonTrack):
            if sample.state == "lost":
                continue
            heading = (sample.facing_angle_rad if sample.facing_angle_rad is not None
                       else sample.motion_angle_rad)
            raw.setdefault(sample.track_id, []).append(
                (sample.stamp_ns, sample.x, sample.y, heading, sample.role))
            t0 = sample.stamp_ns if t0 is None else min(t0, sample.stamp_ns)
        elif isinstance(sample, AsrUtterance):
            utterances.append(sample)
        elif isinstance(sample, InteractionEvent):
            events.append(sample)
            t0 = sample.stamp_ns if t0 is None else min(t0, sample.stamp_ns)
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
    events.sort(key=lambda e: e.stamp_ns)
    return Episode(t0, tracks, utterances, events,
                   name=paths[0].stem if paths else "recording")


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
    poses = [p for p in (tr.pose_at(t) for tr in tracks) if p is not None]
    if not poses:
        return None
    if near is None or len(poses) == 1:
        return poses[0]
    return min(poses, key=lambda p: math.hypot(p.x - near.x, p.y - near.y))


class FormationTimeline:
    """The held formation at every track time step, looked up by time."""

    def __init__(self, times: list[float], states: list[Formation]) -> None:
        self.times, self.states = times, states

    @classmethod
    def classify(cls, episode: Episode, classifier: FormationClassifier) -> FormationTimeline:
        by_role = {r: [t for t in episode.tracks.values() if t.role == r] for r in ROLES}
        grid = sorted({float(t) for tr in episode.tracks.values() if tr.role in ROLES
                       for t in tr.t})
        classifier.reset()
        states = []
        for t in grid:
            shopkeeper = _active(by_role["shopkeeper"], t)
            customer = _active(by_role["customer"], t, near=shopkeeper)
            states.append(classifier.step(t, customer, shopkeeper))
        return cls(grid, states)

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


def speech_actions(episode: Episode) -> list[Action]:
    return [
        Action(episode.s(u.stamp_ns), u.speaker_role, "speech", u.track_id,
               text=u.text.strip() or NONE, start_s=episode.s(u.tap_start_ns))
        for u in episode.utterances if u.speaker_role in ROLES
    ]


def trials_of(episode: Episode, *, trial_gap_s: float = 1.5) -> list[Trial]:
    """Interactions: from truth events when there are any, else customer-presence spans."""
    if episode.events:
        spans: dict[str, list[float]] = {}
        style: dict[str, str] = {}
        customers: dict[str, set[int]] = {}
        for e in episode.events:
            if not e.interaction_id:
                continue
            t = episode.s(e.stamp_ns)
            span = spans.setdefault(e.interaction_id, [t, t])
            span[0], span[1] = min(span[0], t), max(span[1], t)
            if e.shopkeeper_style:
                style[e.interaction_id] = e.shopkeeper_style.upper()
            if e.role == "customer":
                customers.setdefault(e.interaction_id, set()).add(e.track_id)
        return sorted(
            (Trial(i.upper(), a, b, style.get(i, NONE), frozenset(customers.get(i, ())))
             for i, (a, b) in spans.items()),
            key=lambda tr: tr.start_s,
        )
    spans_c = sorted((float(tr.t[0]), float(tr.t[-1]), tr.track_id)
                     for tr in episode.tracks.values() if tr.role == "customer" and len(tr.t))
    merged: list[list] = []
    for a, b, tid in spans_c:
        if merged and a - merged[-1][1] <= trial_gap_s:
            merged[-1][1] = max(merged[-1][1], b)
            merged[-1][2].add(tid)
        else:
            merged.append([a, b, {tid}])
    return [Trial(f"{episode.name}-{k}".upper(), a, b, NONE, frozenset(ids))
            for k, (a, b, ids) in enumerate(merged)]


def _trial_for(action: Action, trials: Sequence[Trial]) -> Trial | None:
    if action.role == "customer" and action.track_id is not None:
        for tr in trials:
            if action.track_id in tr.customer_tracks and tr.contains(action.t_s):
                return tr
    return next((tr for tr in trials if tr.contains(action.t_s)), None)


def pair_actions(
    actions: Sequence[Action],
    trials: Sequence[Trial],
    *,
    merge_s: float = 5.0,
    together_s: float = 0.25,
) -> list[tuple[Trial, Action, list[Action], float | None]]:
    """(trial, customer action, its response, when the next action after them happens) for
    every customer action in a trial; the response is empty (no response) or one or two
    shopkeeper actions (see module docs); the time is None at the end of the trial."""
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
        next_t = order[j].t_s if j < len(order) and trial.contains(order[j].t_s) else None
        out.append((trial, act, response, next_t))
    return out


@dataclass
class EpisodeContext:
    """What row filling looks things up in."""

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

    def walking(self, role: str, t: float) -> tuple[str, str]:
        """(from, to) of the walk ``role`` is on at ``t``, else (NONE, NONE)."""
        for track in self.tracks(role):
            i = track.segment_at(t)
            if i is None or track.segments[i].motion != "walking" or t < track.t[0]:
                continue
            segs = track.segments
            prev = segs[i - 1] if i > 0 else None
            nxt = segs[i + 1] if i + 1 < len(segs) else None
            start = (prev.x, prev.y) if prev is not None else segs[i].start_xy
            end = (nxt.x, nxt.y) if nxt is not None else segs[i].end_xy
            return (self.stops.label(*start, role), self.stops.label(*end, role))
        return NONE, NONE


def _held(f: Formation) -> Formation:
    """Rows always have a formation: with one of the two out of sight, they are waiting."""
    return Formation(WAITING, NONE) if f.kind == NONE else f


def _row(ctx: EpisodeContext, trial: Trial, index: int, act: Action,
         response: list[Action], next_t: float | None) -> ActionPair:
    """One row. The output formation is the one reached by the response: the state just
    before the next action (nothing changes formation without someone moving, and moving is
    an action), at least when the response was over; with no next action in the trial,
    ``settle_s`` after it."""
    t = act.t_s
    before = _held(ctx.formations.at(t - 1e-6))
    sk_from, sk_to = ctx.walking("shopkeeper", t)
    motion = next((a for a in response if a.kind == "motion"), None)
    speech = next((a for a in response if a.kind == "speech"), None)
    done = max((a.done_s for a in response), default=t)
    out_t = done + ctx.settle_s if next_t is None else max(next_t - 1e-6, done)
    if motion is not None:
        out_location = motion.to
    else:
        out_location = ctx.location("shopkeeper", speech.t_s if speech is not None else t)
    after = _held(ctx.formations.at(out_t))
    return ActionPair(
        trial=trial.trial_id,
        index=index,
        timestamp_s=round(t - trial.start_s, 3),
        shopkeeper_style=trial.style,
        formation=before.kind,
        formation_target=before.target,
        customer_from=act.from_ if act.kind == "motion" else NONE,
        customer_to=act.to if act.kind == "motion" else NONE,
        customer_location=(act.from_ if act.kind == "motion"
                           else ctx.location("customer", t)),
        shopkeeper_from=sk_from,
        shopkeeper_to=sk_to,
        shopkeeper_location=ctx.location("shopkeeper", t),
        customer_speech=act.text if act.kind == "speech" else NONE,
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
    trial_gap_s: float = 1.5,
) -> tuple[list[ActionPair], StopLocations]:
    """The action-pair rows of an episode, and the stop model used (fitted here if None)."""
    segment_tracks(episode, **(segment_params or {}))
    if stops is None:
        stops = StopLocations(site.place_positions()).fit(stops_by_role(episode))
    classifier = FormationClassifier(
        site.product_positions(), formation_config,
        locate=lambda x, y: stops.label(x, y, "shopkeeper"),
    )
    ctx = EpisodeContext(episode, stops, FormationTimeline.classify(episode, classifier),
                         settle_s=(formation_config or FormationConfig()).min_hold_s + settle_s)
    actions = speech_actions(episode)
    for track in episode.tracks.values():
        if track.role in ROLES:
            actions += motion_actions(track, stops)
    trials = trials_of(episode, trial_gap_s=trial_gap_s)
    rows: list[ActionPair] = []
    counters: dict[str, int] = {}
    for trial, act, response, next_t in pair_actions(actions, trials, merge_s=merge_s):
        index = counters.get(trial.trial_id, 0)
        counters[trial.trial_id] = index + 1
        rows.append(_row(ctx, trial, index, act, response, next_t))
    return rows, stops


def rows_from_recording(
    paths: str | Path | Iterable[str | Path],
    site: Site | str | None = None,
    *,
    stops: StopLocations | None = None,
    use_truth_tracks: bool = True,
    formation_config: FormationConfig | None = None,
    segment_params: dict[str, float] | None = None,
    progress: bool = False,
) -> list[ActionPair]:
    """Read recordings and turn them into :class:`ActionPair` rows.

    ``site`` (a :class:`~netrobot.shop.site.Site`, a shipped site's name or a site file;
    default ``camera-shop``) gives the places stop locations are named after and where the
    products are; ``stops`` is a fitted stop model to use instead of fitting one on these recordings
    (fit on training recordings, reuse for test ones, so labels mean the same).
    """
    if isinstance(paths, str | Path):
        paths = [paths]
    if not isinstance(site, Site):
        site = load_site(site or "camera-shop")
    episode = read_episode(paths, use_truth_tracks=use_truth_tracks, progress=progress)
    rows, _ = rows_from_episode(episode, site, stops=stops,
                                formation_config=formation_config,
                                segment_params=segment_params)
    return rows
