"""What a pointing hand (or a gaze) points at: the target inside a cone from it.

As in the social-cues paper's appendix, the pointing direction is a cone with its vertex at
the hand (the gaze: at the head) and a half-angle for the imprecision of pointing; of the
targets the cone contains (here the site's products, each above its display table), the
one nearest the cone's axis is pointed at. The ray is the arm's direction (shoulder to
hand) averaged over the frames where the arm is raised, so one noisy frame does not move it.
Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from netrobot.perception.body import BodyFrame
from netrobot.shop.site import Site

POINT_HALF_ANGLE_RAD = math.radians(20)
GAZE_HALF_ANGLE_RAD = math.radians(15)
RAISED_LIFT = -0.6
"""Arm lift (arm lengths above the shoulder) above which an arm counts as raised."""


@dataclass(frozen=True, slots=True)
class Target:
    """Something people point or look at, in the shop frame."""

    name: str
    x: float
    y: float
    z: float


def display_targets(site: Site) -> list[Target]:
    """The site's products, each where it stands on its display."""
    return [Target(d.product, *d.product_point) for d in site.displays]


@dataclass(frozen=True, slots=True)
class Ray:
    origin: tuple[float, float, float]
    direction: tuple[float, float, float]
    """Unit vector."""


def in_cone(ray: Ray, targets: Sequence[Target], half_angle: float
            ) -> tuple[Target | None, float]:
    """The target nearest the cone's axis if inside the cone, with its angle (radians);
    ``(None, smallest angle)`` when none is inside."""
    o, d = np.asarray(ray.origin), np.asarray(ray.direction)
    best: tuple[Target | None, float] = (None, math.inf)
    for target in targets:
        v = np.array([target.x, target.y, target.z]) - o
        norm = float(np.linalg.norm(v))
        if norm < 1e-6:
            continue
        angle = math.acos(max(-1.0, min(1.0, float(v @ d) / norm)))
        if angle < best[1]:
            best = (target, angle)
    target, angle = best
    return (target, angle) if angle <= half_angle else (None, angle)


def arm_ray(frames: Sequence[BodyFrame]) -> Ray | None:
    """The pointing arm's ray over ``frames`` (its raised ones); None if it never rose."""
    raised = [f for f in frames if f.lift > RAISED_LIFT]
    if not raised:
        return None
    top = max(f.reach + f.lift for f in raised)
    held = [f for f in raised if f.reach + f.lift >= top - 0.3]  # the held part, not the rise
    dirs = np.array([np.subtract(f.hand, f.shoulder) for f in held])
    d = dirs.mean(axis=0)
    norm = float(np.linalg.norm(d))
    if norm < 1e-6:
        return None
    hand = np.mean([f.hand for f in held], axis=0)
    return Ray(tuple(hand.tolist()), tuple((d / norm).tolist()))  # type: ignore[arg-type]


def gaze_ray(frame: BodyFrame) -> Ray:
    """The head's direction from the head."""
    cp = math.cos(frame.head_pitch)
    return Ray(frame.head, (cp * math.cos(frame.head_yaw), cp * math.sin(frame.head_yaw),
                            math.sin(frame.head_pitch)))


def pointed_target(frames: Sequence[BodyFrame], targets: Sequence[Target], *,
                   half_angle: float = POINT_HALF_ANGLE_RAD,
                   gaze_half_angle: float = GAZE_HALF_ANGLE_RAD) -> Target | None:
    """What a pointing gesture over ``frames`` points at: the arm's cone, else (no target
    in it) the gaze's cone at the most raised frame; None when neither meets a target."""
    ray = arm_ray(frames)
    if ray is not None:
        target, _ = in_cone(ray, targets, half_angle)
        if target is not None:
            return target
    if not frames:
        return None
    peak = max(frames, key=lambda f: f.reach + f.lift)
    return in_cone(gaze_ray(peak), targets, gaze_half_angle)[0]
