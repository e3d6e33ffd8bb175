"""Spatial formations of a customer and a shopkeeper, frame by frame (paper, Sec. III.B).

The interaction state is what the robot's locomotion aims for, so it is recognised from
geometry alone, with the three models the paper builds on:

* ``PRESENT_X`` (Yamaoka et al.): both people are within ``present_radius_m`` of the same
  product, both are oriented towards it (within ``view_cone_deg`` either side), and each has
  the other within their field of view (``fov_deg`` either side) - a shared focus with the
  presenter beside the listener, not behind them. The target is the product.
* ``FACE_TO_FACE`` (Hall): the two are within ``face_max_m`` (Hall's personal distance and the
  close phase of social distance) and each faces the other within ``face_tolerance_deg``.
  The target is where they are (a stop location name, when a ``locate`` function is given).
* ``WAITING`` (Kitade et al.): both are in the shop but in neither formation.
* ``NONE``: one of the two is absent - there is no interaction to be in.

Headings are the track's facing angle when it has one, else its motion angle. The decision
is held back until the new state has lasted ``min_hold_s`` (hysteresis), so a shopkeeper
turning on the spot or a customer shifting weight does not flip the state; the cost is that
real changes are reported ``min_hold_s`` late, which matters less than flicker for a state
meant to last several dialogue turns.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

from netrobot.geometry import Pose
from netrobot.learning.rows import NONE

PRESENT = "PRESENT_X"
FACE_TO_FACE = "FACE_TO_FACE"
WAITING = "WAITING"
KIND_OF_TRUTH = {
    "present_object": PRESENT,
    "face_to_face": FACE_TO_FACE,
    "waiting": WAITING,
    "none": NONE,
}
"""Simulator / bus :data:`~netrobot.messages.FormationKind` -> dataset label."""


@dataclass(frozen=True)
class FormationConfig:
    """Geometry thresholds (metres, degrees as half-angles) and the hold time (seconds)."""

    present_radius_m: float = 1.6
    view_cone_deg: float = 60.0
    fov_deg: float = 100.0
    face_max_m: float = 2.0
    face_tolerance_deg: float = 45.0
    min_hold_s: float = 0.5

    def to_config(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True, slots=True)
class Formation:
    """A formation label and its target (product or location name, NONE if none)."""

    kind: str
    target: str = NONE


NO_FORMATION = Formation(NONE, NONE)


def _off_axis(pose: Pose, x: float, y: float) -> float:
    """How far (rad, 0..pi) the direction from ``pose`` to ``(x, y)`` is off its heading."""
    bearing = math.atan2(y - pose.y, x - pose.x)
    return abs((bearing - pose.heading + math.pi) % (2 * math.pi) - math.pi)


class FormationClassifier:
    """Recognise formations from two poses per time step; :meth:`step` is the online form.

    ``products`` maps product names to where the product is (e.g. its display table);
    ``locate(x, y)`` names a location for face-to-face targets (optional).
    """

    def __init__(
        self,
        products: Mapping[str, tuple[float, float]],
        config: FormationConfig | None = None,
        *,
        locate: Callable[[float, float], str] | None = None,
    ) -> None:
        self.products = {str(k): (float(v[0]), float(v[1])) for k, v in products.items()}
        self.config = config or FormationConfig()
        self.locate = locate
        self.reset()

    def reset(self) -> None:
        """Forget the held state (a new recording or interaction)."""
        self.state = NO_FORMATION
        self._candidate: Formation | None = None
        self._candidate_since = 0.0

    # -- one frame, no memory ----------------------------------------------------------------
    def classify(self, customer: Pose | None, shopkeeper: Pose | None) -> Formation:
        """The formation these two poses are in, ignoring history."""
        if customer is None or shopkeeper is None:
            return NO_FORMATION
        c = self.config
        cone, fov = math.radians(c.view_cone_deg), math.radians(c.fov_deg)
        best: tuple[float, str] | None = None
        for name, (px, py) in self.products.items():
            dc = math.hypot(customer.x - px, customer.y - py)
            ds = math.hypot(shopkeeper.x - px, shopkeeper.y - py)
            if dc > c.present_radius_m or ds > c.present_radius_m:
                continue
            if _off_axis(customer, px, py) > cone or _off_axis(shopkeeper, px, py) > cone:
                continue
            if (_off_axis(customer, shopkeeper.x, shopkeeper.y) > fov
                    or _off_axis(shopkeeper, customer.x, customer.y) > fov):
                continue
            if best is None or dc + ds < best[0]:
                best = (dc + ds, name)
        if best is not None:
            return Formation(PRESENT, best[1])
        distance = math.hypot(customer.x - shopkeeper.x, customer.y - shopkeeper.y)
        tol = math.radians(c.face_tolerance_deg)
        if (distance <= c.face_max_m
                and _off_axis(customer, shopkeeper.x, shopkeeper.y) <= tol
                and _off_axis(shopkeeper, customer.x, customer.y) <= tol):
            target = NONE
            if self.locate is not None:
                target = self.locate((customer.x + shopkeeper.x) / 2,
                                     (customer.y + shopkeeper.y) / 2)
            return Formation(FACE_TO_FACE, target)
        return Formation(WAITING, NONE)

    # -- with hysteresis ---------------------------------------------------------------------
    def step(self, t: float, customer: Pose | None, shopkeeper: Pose | None) -> Formation:
        """The held formation at time ``t`` (seconds) after seeing these poses.

        A change is adopted once the new formation has been seen continuously for
        ``min_hold_s``; someone leaving (NONE) and the first formation of an interaction are
        adopted at once, since there is nothing to hold on to.
        """
        raw = self.classify(customer, shopkeeper)
        if raw == self.state:
            self._candidate = None
            return self.state
        if raw.kind == NONE or self.state.kind == NONE:
            self.state, self._candidate = raw, None
            return self.state
        if raw != self._candidate:
            self._candidate, self._candidate_since = raw, t
        if t - self._candidate_since >= self.config.min_hold_s:
            self.state, self._candidate = raw, None
        return self.state

    def predict(
        self,
        times_s: Sequence[float],
        customers: Sequence[Pose | None],
        shopkeepers: Sequence[Pose | None],
    ) -> list[Formation]:
        """:meth:`step` over a whole sequence, from a fresh state."""
        self.reset()
        return [self.step(t, c, s) for t, c, s in zip(times_s, customers, shopkeepers,
                                                      strict=True)]
