"""Gesture models for simulated shops: trained on labelled clips of simulated users, as a
site would train them from its lessons (``netrobot teach``), for the demo, the closed-loop
tests and ``bench/gestures.py``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from netrobot.perception.body import skeleton_frame
from netrobot.perception.gestures import GestureRecognizer, labelled_windows
from netrobot.shop.site import Site
from netrobot.sim.body import BodyStyle
from netrobot.sim.body_clips import Clip, clip, users
from netrobot.sim.scenario import Scenario

GESTURES = ("nod", "shake", "point")
NOT_GESTURES = ("glance", "look_down", "touch_face", "look_shift", None)
"""Motion that is no gesture (None: standing still)."""


def clips_of(site: Site, styles: Sequence[BodyStyle], rng: np.random.Generator, *,
             per: int = 3, kinds: Sequence[str | None] = (*GESTURES, *NOT_GESTURES),
             rates_hz: Sequence[float] = (10.0, 15.0, 30.0)) -> list[Clip]:
    """``per`` clips of every kind for every user (style), user ``i`` numbered ``i``, each
    at one of ``rates_hz`` in turn (body trackers run at 30 Hz, the simulated shop at 10)."""
    return [clip(site, style, kind, rng, user=u,  # type: ignore[arg-type]
                 rate_hz=rates_hz[n % len(rates_hz)],
                 turning=kind in NOT_GESTURES and n % 2 == 1)
            for u, style in enumerate(styles) for kind in kinds for n in range(per)]


def training_set(clips: Sequence[Clip]
                 ) -> tuple[list[np.ndarray], list[str], dict[str, list[np.ndarray]]]:
    """Gesture windows with labels, and windows of motion that is none, by kind."""
    windows: list[np.ndarray] = []
    labels: list[str] = []
    negatives: dict[str, list[np.ndarray]] = {}
    for c in clips:
        frames = [skeleton_frame(s) for s in c.skeletons]
        if c.kind in GESTURES:
            got = labelled_windows(frames, c.start_ns, c.end_ns)
            windows += got
            labels += [str(c.kind)] * len(got)
        else:
            negatives.setdefault(str(c.kind or "still"), []).extend(labelled_windows(
                frames, frames[0].stamp_ns, frames[-1].stamp_ns, hop_s=0.4))
    return windows, labels, negatives


def simulated_recognizer(site: Site, *, n_users: int = 6, per: int = 3, seed: int = 0,
                         rates_hz: Sequence[float] = (10.0, 15.0, 30.0),
                         **params: float) -> GestureRecognizer:
    """A recogniser trained on ``n_users`` simulated users' clips."""
    rng = np.random.default_rng(seed)
    windows, labels, negatives = training_set(clips_of(site, users(n_users, rng), rng, per=per,
                                                       rates_hz=rates_hz))
    return GestureRecognizer(**params).fit(windows, labels, negatives)  # type: ignore[arg-type]


def gesture_teaching_shop(shop: Scenario) -> Scenario:
    """``shop`` whose customers often decline by a head shake alone, and often ignore an
    offer (the shopkeeper then offers again at the next product): human-human data where a
    model sees both what a silent shake means and what a shopkeeper does when none comes."""
    import msgspec

    return msgspec.structs.replace(shop, behaviour=msgspec.structs.replace(
        shop.behaviour, p_ignore_offer=0.5, p_decline_help=0.5, proactive_share=0.8,
        p_silent_decline=0.4))
