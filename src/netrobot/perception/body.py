"""What a skeleton says about a body: head direction, torso facing, arms; pure, no I/O.

:func:`body_frame` reads one :class:`~netrobot.messages.Skeleton`'s joints (shop frame, z up)
into a :class:`BodyFrame`: the torso's facing from the shoulder line, the head's yaw and pitch
from the head-to-nose vector (Azure Kinect / Orbbec report a nose; OpenNI's 15 joints do
not, so its bodies have no head direction), and the more raised arm's reach. The gesture
recogniser, the pointing cone, attention and pose teaching all start here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from netrobot.errors import SampleError
from netrobot.geometry import wrap_angle
from netrobot.messages import Skeleton

XYZ = tuple[float, float, float]
REQUIRED = ("head", "nose", "neck", "shoulder_left", "shoulder_right", "hand_left", "hand_right")
"""Joints a body needs for head direction and arms; a skeleton without them is refused."""
POSE_JOINTS = ("head", "neck", "shoulder_left", "elbow_left", "hand_left", "shoulder_right",
               "elbow_right", "hand_right")
"""Joints whose positions relative to the neck describe a held pose (pose teaching)."""
MIN_CONFIDENCE = 0.1


class SkeletonError(SampleError):
    """A skeleton that cannot be read as a body (a joint missing, not finite): counted
    ``invalid.joints``."""

    def __init__(self, message: str) -> None:
        super().__init__("joints", message)


@dataclass(frozen=True, slots=True)
class BodyFrame:
    """One body at one time: where it faces and what its head and arms do."""

    stamp_ns: int
    torso_yaw: float
    """Radians, world frame: the normal of the shoulder line, forwards."""
    head_yaw: float
    """Radians, world frame."""
    head_pitch: float
    """Radians, up positive."""
    head: XYZ
    hand: XYZ
    """The more raised hand."""
    shoulder: XYZ
    """Its shoulder."""
    elbow: XYZ
    reach: float
    """Horizontal hand distance from its shoulder, in arm lengths."""
    lift: float
    """Hand height above its shoulder, in arm lengths (-1 hanging)."""
    pose: tuple[float, ...]
    """:data:`POSE_JOINTS` relative to the neck, in body heights, in the torso's frame."""

    @property
    def head_yaw_rel(self) -> float:
        """The head's yaw relative to the torso (turning the head, not the body)."""
        return wrap_angle(self.head_yaw - self.torso_yaw)

    def features(self) -> np.ndarray:
        """Per-frame input of the gesture models: head relative yaw, pitch, arm reach, lift."""
        return np.array([self.head_yaw_rel, self.head_pitch, self.reach, self.lift])


def joints_of(skeleton: Skeleton) -> dict[str, XYZ]:
    return {j.name: (j.x, j.y, j.z) for j in skeleton.joints if j.confidence >= MIN_CONFIDENCE}


def body_frame(joints: Mapping[str, XYZ], stamp_ns: int = 0) -> BodyFrame:
    """Read joints into a :class:`BodyFrame`; :class:`SkeletonError` names what is missing."""
    missing = [name for name in REQUIRED if name not in joints]
    if missing:
        raise SkeletonError(f"skeleton lacks joints {', '.join(missing)}")
    p = {k: np.asarray(v, dtype=float) for k, v in joints.items()}
    if not all(np.isfinite(v).all() for v in p.values()):
        raise SkeletonError("skeleton has a non-finite joint")
    across = p["shoulder_left"] - p["shoulder_right"]
    torso_yaw = math.atan2(-across[0], across[1])
    nose = p["nose"] - p["head"]
    head_yaw = math.atan2(nose[1], nose[0])
    head_pitch = math.atan2(nose[2], math.hypot(nose[0], nose[1]))
    height = max(float(p["head"][2]) / 0.93, 0.5)
    arm = 0.44 * height
    best = None
    for side in ("left", "right"):
        d = p[f"hand_{side}"] - p[f"shoulder_{side}"]
        reach, lift = math.hypot(d[0], d[1]) / arm, float(d[2]) / arm
        score = reach + lift
        if best is None or score > best[0]:
            best = (score, side, reach, lift)
    assert best is not None
    _, side, reach, lift = best
    elbow = p.get(f"elbow_{side}", (p[f"hand_{side}"] + p[f"shoulder_{side}"]) / 2)
    c, s = math.cos(-torso_yaw), math.sin(-torso_yaw)
    pose: list[float] = []
    for name in POSE_JOINTS:
        v = p.get(name, p["neck"]) - p["neck"]
        pose += [(c * v[0] - s * v[1]) / height, (s * v[0] + c * v[1]) / height, v[2] / height]
    return BodyFrame(stamp_ns, torso_yaw, head_yaw, head_pitch, _xyz(p["head"]),
                     _xyz(p[f"hand_{side}"]), _xyz(p[f"shoulder_{side}"]), _xyz(elbow),
                     reach, lift, tuple(pose))


def _xyz(v: np.ndarray) -> XYZ:
    return (float(v[0]), float(v[1]), float(v[2]))


def skeleton_frame(skeleton: Skeleton) -> BodyFrame:
    return body_frame(joints_of(skeleton), skeleton.stamp_ns)
