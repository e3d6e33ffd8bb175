"""Labelled skeleton clips of simulated people: the data gesture and pose learning is
trained and measured on (a real site records them with ``netrobot teach``).

A clip is one person standing in the shop, looking at something, who makes one cue (a nod,
shake, pointing at a product, a glance, looking down, a hand to the face, a held pose)
between quiet spells, seen by a body tracker at ``rate_hz`` with Kinect-like joint noise.
Users are :class:`~netrobot.sim.body.BodyStyle` draws: clips of one user share a style, so
leaving users out of training measures what a new customer gets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from netrobot.messages import Joint, Skeleton
from netrobot.shop.site import Site
from netrobot.sim.body import Body, BodyStyle, CueKind, joints, tracked

EPOCH_NS = 1_767_225_600 * 10**9


@dataclass(frozen=True)
class Clip:
    """Skeleton samples of one cue, with what it was."""

    user: int
    kind: CueKind | Literal["look_shift"] | None
    """None: standing still; ``look_shift``: the head turns once to look elsewhere."""
    skeletons: list[Skeleton]
    start_ns: int
    end_ns: int
    target: str | None = None
    """The product pointed at."""
    pose: int | None = None
    repetitions: int = 0
    """Movements made: nod or shake cycles, or cues of another kind."""


def clip(site: Site, style: BodyStyle, kind: CueKind | Literal["look_shift"] | None,
         rng: np.random.Generator, *,
         user: int = 0, rate_hz: float = 15.0, quiet_s: tuple[float, float] = (0.8, 1.5),
         track_id: int = 1, product: str | None = None, pose: int = 0,
         repeat: int = 1, turning: bool = False) -> Clip:
    """One clip (module docstring); ``kind=None``: standing still. ``repeat`` cues of the
    same kind back to back (repetition counting). ``turning``: the body also turns and the
    head looks elsewhere as the cue starts (as someone arriving at a display does)."""
    display = site.displays[int(rng.integers(len(site.displays)))]
    view = display.viewpoint
    x, y = view.x + float(rng.normal(0, 0.2)), view.y + float(rng.normal(0, 0.2))
    height = float(np.clip(rng.normal(1.68, 0.09), 1.45, 1.95))
    width = float(np.clip(rng.normal(0.44, 0.04), 0.34, 0.54))
    heading = math.radians(view.facing_deg) + float(rng.normal(0, 0.3))
    body = Body(style)
    look = (x + 1.2 * math.cos(heading + rng.normal(0, 0.5)),
            y + 1.2 * math.sin(heading + rng.normal(0, 0.5)), float(rng.uniform(0.9, 1.6)))
    body.look_at(look)
    target_name = None
    target = None
    if kind == "point":
        pointed = site.display(product) if product else site.displays[
            int(rng.integers(len(site.displays)))]
        target_name = pointed.product
        target = pointed.product_point
    dt = 1.0 / rate_hz
    t = 0.0
    lead = float(rng.uniform(*quiet_s))
    skeletons: list[Skeleton] = []
    start_s = end_s = lead
    started = cycles = 0
    noise = np.random.default_rng(int(rng.integers(2**31)))
    away = heading + float(rng.choice([-1.0, 1.0])) * float(rng.uniform(0.6, 1.3))
    shift = (x + 1.2 * math.cos(away), y + 1.2 * math.sin(away), float(rng.uniform(0.8, 1.7)))
    turn_to = heading + float(rng.normal(0, 0.8)) if turning else heading
    if kind == "look_shift":  # one head turn to something else: no gesture either
        end_s = lead + 0.8
    while True:
        if (turning or kind == "look_shift") and t >= lead:
            body.look_at(shift)
            step = 3.0 / rate_hz  # the body turns as the simulated people do (3 rad/s)
            heading += max(-step, min(step, turn_to - heading))
        if kind == "look_shift":
            if t >= lead:
                started = cycles = 1
        elif kind is not None and started < repeat and t >= end_s:
            cue = body.start(kind, t, target=target, rng=rng, side=float(pose))
            if started == 0:
                start_s = t
            end_s = cue.end_s
            started += 1
            cycles += round(cue.cycles) if kind in ("nod", "shake") else 1
        if t > end_s + float(quiet_s[0]) and started >= (repeat if kind else 0):
            break
        body.step(dt, t, x, y, heading, height, noise)
        true = joints(x, y, heading, height, width, body.pose(t, x, y, heading, height))
        stamp = EPOCH_NS + round(t * 1e9)
        skeletons.append(Skeleton(
            stamp_ns=stamp, frame_id="world", source="sim-body", seq=len(skeletons),
            sensor_id="kinect-1", body_id=track_id, track_id=track_id,
            joints=[Joint(name=n, x=jx, y=jy, z=jz, confidence=c)  # type: ignore[arg-type]
                    for n, jx, jy, jz, c in tracked(true, noise)]))
        t += dt
    return Clip(user, kind, skeletons, EPOCH_NS + round(start_s * 1e9),
                EPOCH_NS + round(end_s * 1e9), target_name, pose if kind == "pose" else None,
                cycles)


def users(n: int, rng: np.random.Generator) -> list[BodyStyle]:
    """``n`` simulated users, each with their own style."""
    return [BodyStyle.draw(rng) for _ in range(n)]
