"""Whom or what a person attends to: the robot, the shopkeeper, a product, or nothing.

The head's direction is a cone (as the pointing cone, from the head); of the candidates
inside it (the robot's and the shopkeeper's heads, the site's products) the one nearest its
axis is attended to. The exercise-coach paper checks the same before it speaks: a person
who looks away is not listening. :class:`AttentionTracker` holds the answer until another
has held for ``hold`` frames, so a saccade or one noisy frame does not flip it. Pure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from netrobot.perception.body import BodyFrame
from netrobot.perception.pointing import Target, gaze_ray, in_cone

ATTENTION_HALF_ANGLE_RAD = math.radians(25)
NOBODY = "none"


@dataclass(frozen=True, slots=True)
class Candidate:
    """Something attention may rest on: ``kind`` robot, shopkeeper or product."""

    kind: str
    target: Target
    track_id: int | None = None


@dataclass(frozen=True, slots=True)
class Attending:
    kind: str
    """robot, shopkeeper, product or none."""
    candidate: Candidate | None
    angle: float | None
    since_ns: int


def attended(frame: BodyFrame, candidates: Sequence[Candidate], *,
             half_angle: float = ATTENTION_HALF_ANGLE_RAD) -> tuple[Candidate | None, float]:
    """The candidate inside the head's cone nearest its axis (None: none is), and the angle."""
    targets = [c.target for c in candidates]
    target, angle = in_cone(gaze_ray(frame), targets, half_angle)
    if target is None:
        return None, angle
    return candidates[targets.index(target)], angle


class AttentionTracker:
    """One person's attention over time, with a little hysteresis (module docstring)."""

    def __init__(self, *, hold: int = 3, half_angle: float = ATTENTION_HALF_ANGLE_RAD) -> None:
        self.hold = hold
        self.half_angle = half_angle
        self.state_ = Attending(NOBODY, None, None, 0)
        self._pending: tuple[str, int] | None = None
        self._count = 0

    def update(self, frame: BodyFrame, candidates: Sequence[Candidate]) -> Attending | None:
        """Take one body frame; returns the new state when attention moved, else None."""
        candidate, angle = attended(frame, candidates, half_angle=self.half_angle)
        kind = candidate.kind if candidate else NOBODY
        name = candidate.target.name if candidate else NOBODY
        if (kind, name) == (self.state_.kind, self.state_.candidate.target.name
                            if self.state_.candidate else NOBODY):
            self._pending, self._count = None, 0
            self.state_ = Attending(kind, candidate, angle, self.state_.since_ns)
            return None
        key = (f"{kind}:{name}", 0)
        if self._pending is not None and self._pending[0] == key[0]:
            self._count += 1
        else:
            self._pending, self._count = (key[0], frame.stamp_ns), 1
        if self._count < self.hold and self.state_.since_ns:
            return None
        since = self._pending[1] if self._pending else frame.stamp_ns
        self.state_ = Attending(kind, candidate, angle if candidate else None, since)
        self._pending, self._count = None, 0
        return self.state_
