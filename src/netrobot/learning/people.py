"""Who is who, from what the sensor network itself saw: tracks stitched into people, and each
person's role (customer, shopkeeper, robot), with no ground truth.

A tracker fragments a person now and then: the track is lost (an occlusion, a missed
detection at a sensor's edge) and a new one is born under a new id near where and when the
old one ended. For learning, those fragments are one person: :class:`People` chains a track
to the one that ended just before it started, close enough to have been walked in the gap
(never a track that ended at the door with one that started there: one person left and
another came in).

A person's role comes, in order of precedence, from

1. ``track``: the role the track source itself gave (the tracker labels the robot's track
   from the robot's own published pose; simulator ground truth, for ablations, has every
   role);
2. ``registration``: the phone each person registered with (shopkeeper or customer), through
   the speaker-track association (``speech/association``) and the tracks utterances carry;
3. ``behaviour``: who keeps returning behind the counter, to the site's shopkeeper home, is
   the shopkeeper;
4. ``default``: anyone else in a shop is a customer.

:func:`netrobot.learning.episodes.assign_roles` is the one place a track's person and role
are set for learning: it rewrites an episode's samples and tracks with what this found.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from netrobot.messages import AsrUtterance, SpeakerAssociation

RoleSource = Literal["track", "registration", "behaviour", "default"]
ROLES = ("customer", "shopkeeper", "robot")
KNOWN = ("customer", "shopkeeper")
"""Roles only a source that knows identities gives a track (ground truth)."""


class Fragment(Protocol):
    """One track as recorded: its id, the role its source gave (``unknown`` if none), and its
    samples' times (s, shape (n,)) and positions (m, shape (n, 2))."""

    track_id: int
    role: str
    t: np.ndarray
    xy: np.ndarray


@dataclass(frozen=True)
class Person:
    """One person: their track fragments (oldest first) and role, with where it came from."""

    person_id: int
    track_ids: tuple[int, ...]
    role: str
    source: RoleSource


@dataclass
class People:
    """Stitch track fragments into people and give each a role (module docstring).

    Parameters (SI units): a track starting at most ``rejoin_s`` after another one's last
    sample (or overlapping it by at most ``overlap_s``), within ``rejoin_m`` plus
    ``walk_mps`` per second of gap of where it ended, continues it; within ``door_m`` of the
    door, a track ending and another starting more than ``door_gap_s`` later are two people
    (one left, one came in; a shorter gap is a flicker at the sensors' edge). Behind the
    counter means within ``home_m`` of the shopkeeper home; ``home_returns`` separate stays
    there (of at least ``home_stay_s``) make a shopkeeper.
    """

    rejoin_s: float = 2.5
    overlap_s: float = 0.3
    rejoin_m: float = 0.6
    walk_mps: float = 1.4
    door_m: float = 0.8
    door_gap_s: float = 1.0
    home_m: float = 0.8
    home_returns: int = 2
    home_stay_s: float = 2.0
    persons_: list[Person] = field(default_factory=list)
    person_of_: dict[int, int] = field(default_factory=dict)
    """Track id -> person id (the id of the person's first fragment)."""

    def fit(self, tracks: Mapping[int, Fragment], associations: Sequence[SpeakerAssociation] = (),
            utterances: Sequence[AsrUtterance] = (), *,
            home: tuple[float, float] | None = None,
            door: tuple[float, float] | None = None) -> People:
        chains = self._stitch(tracks, door)
        votes = self._registrations(associations, utterances)
        self.persons_, self.person_of_ = [], {}
        for chain in chains:
            role, source = self._role([tracks[t] for t in chain], votes, home)
            person = Person(chain[0], tuple(chain), role, source)
            self.persons_.append(person)
            self.person_of_.update({t: person.person_id for t in chain})
        return self

    @property
    def role_of_(self) -> dict[int, str]:
        """Person id -> role."""
        return {p.person_id: p.role for p in self.persons_}

    # -- identities --------------------------------------------------------------------------
    def _stitch(self, tracks: Mapping[int, Fragment],
                door: tuple[float, float] | None) -> list[list[int]]:
        order = sorted((t for t in tracks.values() if len(t.t)), key=lambda t: t.t[0])
        chains: list[list[int]] = []
        open_ends: dict[int, int] = {}  # last fragment id -> chain index
        for track in order:
            best, best_d = None, math.inf
            for last in open_ends:
                prev = tracks[last]
                gap = track.t[0] - prev.t[-1]
                if not -self.overlap_s <= gap <= self.rejoin_s:
                    continue
                if (prev.role == "robot") != (track.role == "robot") or (
                        {prev.role, track.role} & set(KNOWN)):
                    continue  # a source that knows who people are keeps their identities
                d = float(np.hypot(*(track.xy[0] - prev.xy[-1])))
                if d > self.rejoin_m + self.walk_mps * max(gap, 0.0):
                    continue
                if gap > self.door_gap_s and door is not None and _near(
                        prev.xy[-1], door, self.door_m) and _near(track.xy[0], door, self.door_m):
                    continue
                if d < best_d:
                    best, best_d = last, d
            if best is None:
                chains.append([track.track_id])
                open_ends[track.track_id] = len(chains) - 1
            else:
                c = open_ends.pop(best)
                chains[c].append(track.track_id)
                open_ends[track.track_id] = c
        return chains

    # -- roles -------------------------------------------------------------------------------
    @staticmethod
    def _registrations(associations: Sequence[SpeakerAssociation],
                       utterances: Sequence[AsrUtterance]) -> dict[int, Counter[str]]:
        """Track id -> the registered roles of the phones linked to it, counted."""
        votes: dict[int, Counter[str]] = {}
        linked = [(a.track_id, a.speaker_role) for a in associations]
        linked += [(u.track_id, u.speaker_role) for u in utterances]
        for tid, role in linked:
            if tid is not None and role in ("customer", "shopkeeper"):
                votes.setdefault(tid, Counter())[role] += 1
        return votes

    def _role(self, fragments: list[Fragment], votes: dict[int, Counter[str]],
              home: tuple[float, float] | None) -> tuple[str, RoleSource]:
        own = Counter(t.role for t in fragments if t.role in ROLES)
        if own:
            return own.most_common(1)[0][0], "track"
        counted: Counter[str] = Counter()
        for t in fragments:
            counted.update(votes.get(t.track_id, Counter()))
        if counted:
            return counted.most_common(1)[0][0], "registration"
        if home is not None and self._returns(fragments, home) >= self.home_returns:
            return "shopkeeper", "behaviour"
        return "customer", "default"

    def _returns(self, fragments: list[Fragment], home: tuple[float, float]) -> int:
        """Separate stays of at least ``home_stay_s`` within ``home_m`` of the home."""
        t = np.concatenate([f.t for f in fragments])
        xy = np.concatenate([f.xy for f in fragments]).reshape(-1, 2)
        order = np.argsort(t, kind="stable")
        t, xy = t[order], xy[order]
        inside = np.hypot(xy[:, 0] - home[0], xy[:, 1] - home[1]) <= self.home_m
        stays, start = 0, None
        for i, now in enumerate(inside.tolist()):
            if now and start is None:
                start = t[i]
            elif not now and start is not None:
                stays += (t[i - 1] - start) >= self.home_stay_s
                start = None
        if start is not None:
            stays += (t[-1] - start) >= self.home_stay_s
        return stays


def _near(xy: np.ndarray, place: tuple[float, float], r: float) -> bool:
    return math.hypot(float(xy[0]) - place[0], float(xy[1]) - place[1]) <= r


__all__ = ["Fragment", "People", "Person"]
