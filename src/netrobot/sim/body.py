"""Articulated simulated bodies: head pitch and yaw, arms, and the cues people make with them.

A :class:`Body` rides on a :class:`~netrobot.sim.people.Person`: its :class:`BodyStyle`
(drawn per person: gesture amplitude, tempo, handedness, resting head tilt) shapes every
:class:`Cue` it performs (a head nod or shake, pointing at a point in the shop, or motion
that is no gesture: glances, looking down, a hand raised to the face). :meth:`Body.pose`
gives the head direction and arm raise at a time; :func:`joints` turns a pose into the
:data:`~netrobot.messages.JointName` positions a body-tracking sensor reports, in the shop
frame (z up), and :func:`tracked` adds Kinect-like joint noise and confidence.

People look at what they attend to (:meth:`Body.look_at`): the head turns towards it within
the neck's range, with a little natural head motion on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from netrobot.geometry import wrap_angle

CueKind = Literal["nod", "shake", "point", "glance", "look_down", "touch_face", "pose"]
GESTURES = ("nod", "shake", "point")
"""The cues a recogniser should report; the others are motion that is no gesture."""
NECK_RANGE_RAD = math.radians(80)
HEAD_TURN_RAD_S = 4.0
NOSE_M = 0.1
"""How far in front of the head centre the nose joint is."""


@dataclass(frozen=True, slots=True)
class BodyStyle:
    """How one person moves: the per-person variation a recogniser must generalise over."""

    amplitude: float = 1.0
    """Scale of head and arm movements (0.6 small, 1.4 large)."""
    tempo: float = 1.0
    """Speed of movements (0.7 slow, 1.4 quick)."""
    right_handed: bool = True
    head_tilt_rad: float = 0.0
    """Resting head pitch (positive up)."""
    pose_bias_rad: float = 0.0
    """How this person's held poses differ from everyone's (arm elevation and spread)."""

    @classmethod
    def draw(cls, rng: np.random.Generator) -> BodyStyle:
        return cls(amplitude=float(rng.uniform(0.6, 1.4)), tempo=float(rng.uniform(0.7, 1.4)),
                   right_handed=bool(rng.random() < 0.85),
                   head_tilt_rad=float(rng.normal(0.0, math.radians(4))),
                   pose_bias_rad=float(rng.normal(0.0, math.radians(12))))


@dataclass(frozen=True, slots=True)
class Cue:
    """One movement from ``start_s`` for ``duration_s``."""

    kind: CueKind
    start_s: float
    duration_s: float
    cycles: float = 2.0
    target: tuple[float, float, float] | None = None
    """Where a pointing hand points (shop frame, metres)."""
    side: float = 1.0
    """A glance's direction (+1 left, -1 right); a pose's number for ``pose``."""
    hand: Literal["left", "right"] = "right"

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class ArmPose:
    """An arm's raise: 0 hanging, 1 fully extended towards ``yaw``/``elevation`` (world)."""

    raise_: float = 0.0
    yaw: float = 0.0
    elevation: float = 0.0


@dataclass(frozen=True, slots=True)
class BodyPose:
    """Where the head faces (world yaw, pitch up positive) and what the arms do."""

    head_yaw: float
    head_pitch: float
    left: ArmPose = ArmPose()
    right: ArmPose = ArmPose()


def _window(tau: float, duration: float, ramp: float) -> float:
    """0 -> 1 -> 0 envelope over ``duration`` with ``ramp`` seconds at each end."""
    if tau <= 0 or tau >= duration:
        return 0.0
    r = min(ramp, duration / 2)
    return min(1.0, tau / r, (duration - tau) / r)


def _smooth(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x)


@dataclass
class Body:
    """A person's head and arms over time (module docstring)."""

    style: BodyStyle = field(default_factory=BodyStyle)
    cues: list[Cue] = field(default_factory=list)
    look: tuple[float, float, float] | None = None
    """What the person looks at (shop frame), or None: ahead."""
    head_yaw_offset: float = 0.0
    """The head's yaw relative to the body heading, turned smoothly towards the look."""
    head_pitch_base: float = 0.0
    noise_yaw: float = 0.0
    noise_pitch: float = 0.0

    def look_at(self, target: tuple[float, float, float] | None) -> None:
        self.look = target

    def start(self, kind: CueKind, t_s: float, *, target: tuple[float, float, float] | None = None,
              rng: np.random.Generator | None = None, side: float = 1.0) -> Cue:
        """Begin a cue now, in this person's style; returns it (its end is when it is over)."""
        rng = rng or np.random.default_rng(0)
        tempo = self.style.tempo
        cycles = float(rng.integers(2, 4))
        if kind == "nod":
            duration = cycles / (1.8 * tempo)
        elif kind == "shake":
            duration = cycles / (1.5 * tempo)
        elif kind == "point":
            duration = (0.7 + float(rng.uniform(0.8, 1.4))) / tempo
        elif kind == "pose":
            duration = float(rng.uniform(2.0, 3.0))
        else:
            duration = float(rng.uniform(1.2, 2.2)) / tempo
        hand: Literal["left", "right"] = "right" if self.style.right_handed else "left"
        cue = Cue(kind, t_s, duration, cycles, target, side, hand)
        self.cues = [c for c in self.cues if c.end_s > t_s] + [cue]
        return cue

    def busy(self, t_s: float) -> bool:
        return any(c.start_s <= t_s < c.end_s for c in self.cues)

    def step(self, dt: float, t_s: float, x: float, y: float, heading: float, height: float,
             rng: np.random.Generator) -> None:
        """Turn the head towards the look target and let it drift a little."""
        want = 0.0
        pitch = self.style.head_tilt_rad
        if self.look is not None:
            tx, ty, tz = self.look
            want = max(-NECK_RANGE_RAD, min(NECK_RANGE_RAD,
                       wrap_angle(math.atan2(ty - y, tx - x) - heading)))
            dist = max(math.hypot(tx - x, ty - y), 0.3)
            pitch += math.atan2(tz - 0.93 * height, dist)
        limit = HEAD_TURN_RAD_S * dt
        self.head_yaw_offset += max(-limit, min(limit, want - self.head_yaw_offset))
        self.head_pitch_base += max(-limit, min(limit, pitch - self.head_pitch_base))
        decay = math.exp(-dt / 0.8)
        sigma = math.radians(1.5) * math.sqrt(1 - decay**2)
        self.noise_yaw = self.noise_yaw * decay + sigma * float(rng.normal())
        self.noise_pitch = self.noise_pitch * decay + sigma * float(rng.normal())
        self.cues = [c for c in self.cues if c.end_s > t_s - 1.0]

    def pose(self, t_s: float, x: float, y: float, heading: float, height: float) -> BodyPose:
        """The head direction and arm raises at ``t_s`` (the cues on top of the look)."""
        yaw = heading + self.head_yaw_offset + self.noise_yaw
        pitch = self.head_pitch_base + self.noise_pitch
        arms = {"left": ArmPose(), "right": ArmPose()}
        amp = self.style.amplitude
        for cue in self.cues:
            tau = t_s - cue.start_s
            if not 0 <= tau < cue.duration_s:
                continue
            phase = tau / cue.duration_s * cue.cycles
            env = _window(tau, cue.duration_s, 0.15)
            if cue.kind == "nod":
                pitch -= math.radians(16) * amp * env * (1 - math.cos(2 * math.pi * phase)) / 2
            elif cue.kind == "shake":
                yaw += math.radians(24) * amp * env * math.sin(2 * math.pi * phase)
            elif cue.kind == "glance":  # a look aside, held, and back: no gesture
                turn = 0.35 / self.style.tempo
                yaw += cue.side * math.radians(50) * amp * _smooth(
                    _window(tau, cue.duration_s, turn))
            elif cue.kind == "look_down":
                pitch -= math.radians(30) * _smooth(_window(tau, cue.duration_s, 0.5))
            elif cue.kind in ("point", "touch_face", "pose"):
                ramp = 0.35 / self.style.tempo
                raise_ = _smooth(_window(tau, cue.duration_s, ramp))
                arms[cue.hand] = self._arm(cue, raise_, x, y, heading, height)
                if cue.kind == "point" and cue.target is not None:  # the eyes follow the hand
                    tx, ty, _ = cue.target
                    want = wrap_angle(math.atan2(ty - y, tx - x) - heading)
                    want = max(-NECK_RANGE_RAD, min(NECK_RANGE_RAD, want))
                    yaw += raise_ * wrap_angle(heading + want - yaw)
            if cue.kind == "pose":
                other = "left" if cue.hand == "right" else "right"
                arms[other] = self._arm(cue, _smooth(_window(tau, cue.duration_s, 0.4)), x, y,
                                        heading, height, other=True)
        return BodyPose(wrap_angle(yaw), pitch, arms["left"], arms["right"])

    def _arm(self, cue: Cue, raise_: float, x: float, y: float, heading: float, height: float,
             *, other: bool = False) -> ArmPose:
        if cue.kind == "point" and cue.target is not None:
            sx, sy, sz = shoulder_xy(x, y, heading, height, cue.hand)
            tx, ty, tz = cue.target
            return ArmPose(raise_, math.atan2(ty - sy, tx - sx),
                           math.atan2(tz - sz, math.hypot(tx - sx, ty - sy)))
        if cue.kind == "touch_face":  # hand up to the chin: a raised arm pointing at nothing
            return ArmPose(0.45 * raise_, heading, math.radians(60))
        yaw, elevation = POSES[int(cue.side) % len(POSES)][1 if other else 0]
        bias = self.style.pose_bias_rad
        arm = "right" if (cue.hand == "right") != other else "left"
        outwards = 1.0 if arm == "left" else -1.0
        return ArmPose(raise_, heading + outwards * (yaw + 0.5 * bias), elevation + bias)


POSES: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = (
    ((math.radians(90), 0.0), (math.radians(90), 0.0)),                 # arms out: a T
    ((math.radians(10), math.radians(80)), (math.radians(10), math.radians(80))),  # both up
    ((math.radians(0), 0.0), (math.radians(90), math.radians(-60))),      # one forward
    ((math.radians(45), math.radians(45)), (math.radians(20), math.radians(-80))),  # one up
)
"""Arm directions (yaw from the body heading towards the arm's side, elevation) of the
poses a teacher holds: the taught-pose cue's ``side`` picks one."""
POSE_NAMES = ("t pose", "arms up", "point forward", "wave")


def shoulder_xy(x: float, y: float, heading: float, height: float,
                hand: str, width: float = 0.44) -> tuple[float, float, float]:
    s = 1.0 if hand == "left" else -1.0
    return (x - s * math.sin(heading) * width / 2, y + s * math.cos(heading) * width / 2,
            0.81 * height)


def joints(x: float, y: float, heading: float, height: float, shoulder_width: float,
           pose: BodyPose) -> dict[str, tuple[float, float, float]]:
    """The body's joints in the shop frame for a pose (proportions of body height)."""
    h = height
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    side = (-sin_h, cos_h)  # to the person's left
    out: dict[str, tuple[float, float, float]] = {
        "pelvis": (x, y, 0.53 * h),
        "chest": (x, y, 0.72 * h),
        "neck": (x, y, 0.83 * h),
        "head": (x + 0.02 * cos_h, y + 0.02 * sin_h, 0.93 * h),
    }
    hx, hy, hz = out["head"]
    cp = math.cos(pose.head_pitch)
    out["nose"] = (hx + NOSE_M * cp * math.cos(pose.head_yaw),
                   hy + NOSE_M * cp * math.sin(pose.head_yaw),
                   hz + NOSE_M * math.sin(pose.head_pitch))
    upper, lower = 0.19 * h, 0.25 * h
    for name, s, arm in (("left", 1.0, pose.left), ("right", -1.0, pose.right)):
        sx, sy = x + s * side[0] * shoulder_width / 2, y + s * side[1] * shoulder_width / 2
        sz = 0.81 * h
        out[f"shoulder_{name}"] = (sx, sy, sz)
        # hanging: straight down, a little forward; raised: along the arm's direction
        hang = np.array([0.05 * cos_h, 0.05 * sin_h, -1.0])
        hang /= np.linalg.norm(hang)
        ce = math.cos(arm.elevation)
        reach = np.array([ce * math.cos(arm.yaw), ce * math.sin(arm.yaw), math.sin(arm.elevation)])
        d = (1 - arm.raise_) * hang + arm.raise_ * reach
        d /= max(float(np.linalg.norm(d)), 1e-9)
        elbow = np.array([sx, sy, sz]) + upper * d
        hand = elbow + lower * d
        out[f"elbow_{name}"] = (float(elbow[0]), float(elbow[1]), float(elbow[2]))
        out[f"hand_{name}"] = (float(hand[0]), float(hand[1]), float(hand[2]))
        hipx, hipy = x + s * side[0] * 0.09, y + s * side[1] * 0.09
        out[f"hip_{name}"] = (hipx, hipy, 0.51 * h)
        out[f"knee_{name}"] = (hipx, hipy, 0.28 * h)
        out[f"foot_{name}"] = (hipx + 0.05 * cos_h, hipy + 0.05 * sin_h, 0.04 * h)
    return out


JOINT_NOISE_M = 0.012
"""Standard deviation of a clearly seen joint (Kinect v2 / Azure Kinect: about 1-2 cm)."""
HAND_NOISE_M = 0.025
HEAD_NOISE_M = 0.003
"""The head and nose joints (face tracking): a degree or two of head direction."""


def tracked(true: dict[str, tuple[float, float, float]], rng: np.random.Generator,
            *, occlusion: float = 0.03) -> list[tuple[str, float, float, float, float]]:
    """Joints as a body tracker reports them: noisy, hands noisier, sometimes occluded
    (low confidence, a larger error). Returns ``(name, x, y, z, confidence)``."""
    out = []
    for name, (x, y, z) in true.items():
        sigma = (HAND_NOISE_M if name.startswith(("hand", "elbow")) else
                 HEAD_NOISE_M if name in ("head", "nose") else JOINT_NOISE_M)
        confidence = 1.0
        if rng.random() < occlusion:
            sigma, confidence = sigma * 3, 0.33
        dx, dy, dz = rng.normal(0.0, sigma, 3)
        out.append((name, float(x + dx), float(y + dy), float(z + dz), confidence))
    return out
