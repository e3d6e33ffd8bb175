"""Where the robot stands for a formation: pure geometry, no bus, no simulation objects.

The three formations of the reference study (Yamaoka et al.'s presentation formation, Hall's
personal distance, the shopkeeper's waiting spot) as functions of positions:

* ``present_object`` at product P: beside P's display, a little forward of the customer's
  viewpoint, on the free side nearer the robot, facing the customer's *projected* position
  (where the customer will be ``horizon`` seconds from now; snapped to P's viewpoint when the
  customer is heading there, so the robot does not aim at a point mid-walk).
* ``face_to_face``: :data:`FACE_TO_FACE_M` (Hall's personal distance, about 1 m) from the
  customer's projected position, on the robot's side of them (the customer turns to the robot
  as it comes), facing them.
* ``waiting``: the learned waiting spot: a named place (service counter) or learned stop
  centre, facing the way a person there faces.

:func:`present_spot_at` and :func:`face_to_face_spot_at` are the position-only forms of the
simulator's ``present_spot`` / ``face_to_face_spot`` (in its behaviour module), which could
call them with ``sim.grid.is_free`` and the positions of the people on the floor.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from netrobot.geometry import XY, Pose, bearing, wrap_angle
from netrobot.messages import Location, PersonTrack, RobotAction
from netrobot.shop.site import Site

PRESENT_SIDE_M = 0.75
"""How far beside the customer's viewpoint the presenter stands (as the simulator)."""
PRESENT_FORWARD_M = 0.25
"""How far towards the product from the viewpoint the presenter stands."""
FACE_TO_FACE_M = 1.0
"""Hall's personal distance: how far from the customer the robot talks face to face."""
HORIZON_S = 1.5
"""How far ahead the customer's position is projected."""
SNAP_M = 0.8
"""A projected position this close to a viewpoint is the viewpoint."""
HEADING_CONE_RAD = math.radians(30)
"""A walking customer whose velocity points within this angle of a viewpoint heads there."""
WALKING_MPS = 0.2
CROWDED_M = 0.6


@dataclass(frozen=True)
class DisplaySpot:
    """A product display: where the customer looks from and where the product is."""

    product: str
    viewpoint: XY
    table: XY


@dataclass(frozen=True)
class ShopGeometry:
    """What proxemics needs of a shop: displays, named places, the waiting spot.

    Names are matched case-insensitively and without a ``_<n>`` suffix, so the learned names
    (``SONY``, ``SERVICE_COUNTER``, ``SONY_2``) resolve to the site's (``sony``, ...).
    """

    displays: dict[str, DisplaySpot]
    places: dict[str, Pose]
    """name -> (x, y, facing): door, counter, viewpoints, learned stop centres."""
    waiting: str
    """Name of the robot's waiting spot (the service counter)."""
    room_centre: XY = (0.0, 0.0)
    learned: dict[str, XY] = field(default_factory=dict)

    @classmethod
    def from_site(cls, site: Site, stop_centres: Mapping[str, XY] | None = None
                  ) -> ShopGeometry:
        """From the site description; ``stop_centres`` are the learned shopkeeper stop
        locations (``StopLocations.centres_['shopkeeper']`` by name)."""
        displays = {d.product.lower(): DisplaySpot(d.product, (d.viewpoint.x, d.viewpoint.y),
                                                   (d.table.x, d.table.y))
                    for d in site.displays}
        places = {name.lower(): Pose(p.x, p.y, math.radians(p.facing_deg))
                  for name, p in site.places.items()}
        room = site.room
        return cls(displays, places, site.robot_home.name.lower(),
                   (room.width / 2, room.depth / 2),
                   {k.lower(): (float(v[0]), float(v[1]))
                    for k, v in (stop_centres or {}).items()})

    def _key(self, name: str) -> str:
        name = name.strip().lower()
        if name in self.displays or name in self.places or name in self.learned:
            return name
        return re.sub(r"_\d+$", "", name)

    def display(self, name: str | None) -> DisplaySpot | None:
        return None if not name else self.displays.get(self._key(name))

    def nearest_display(self, xy: XY) -> DisplaySpot:
        return min(self.displays.values(), key=lambda d: math.dist(d.viewpoint, xy))

    def place(self, name: str | None) -> Pose | None:
        """A named place's pose: a learned stop centre (facing as the site's place of that
        name, else towards the room centre), else the site's place."""
        if not name:
            return None
        raw, key = name.strip().lower(), self._key(name)
        for n in (raw, key):
            if n in self.learned:
                x, y = self.learned[n]
                facing = self.places[key][2] if key in self.places else bearing(
                    (x, y), self.room_centre)
                return Pose(x, y, facing)
        return self.places.get(key)


def project_customer(track: PersonTrack | None, horizon_s: float = HORIZON_S,
                     viewpoints: Iterable[XY] = ()) -> XY | None:
    """Where the customer will be ``horizon_s`` from now (constant velocity), snapped to a
    viewpoint when the customer is heading there (walking towards it within
    :data:`HEADING_CONE_RAD`, and not past it within the horizon), or the projection lands
    within :data:`SNAP_M` of it."""
    if track is None:
        return None
    here = (track.x, track.y)
    ahead = (track.x + track.vx * horizon_s, track.y + track.vy * horizon_s)
    speed = math.hypot(track.vx, track.vy)
    best: tuple[float, XY] | None = None
    for vp in viewpoints:
        d_proj = math.dist(ahead, vp)
        heading_there = False
        if speed >= WALKING_MPS:
            off = abs(wrap_angle(bearing(here, vp) - math.atan2(track.vy, track.vx)))
            heading_there = off <= HEADING_CONE_RAD
        if d_proj <= SNAP_M or heading_there:
            score = d_proj if not heading_there else min(d_proj, math.dist(here, vp))
            if best is None or score < best[0]:
                best = (score, vp)
    if best is not None and (speed >= WALKING_MPS or math.dist(here, best[1]) <= SNAP_M):
        return best[1]
    return ahead


def present_spot_at(
    viewpoint: XY, table: XY, near: XY, *,
    is_free: Callable[[float, float], bool] | None = None,
    occupied: Sequence[XY] = (),
    side_m: float = PRESENT_SIDE_M, forward_m: float = PRESENT_FORWARD_M,
) -> tuple[XY, float]:
    """Beside the product, half-facing the viewpoint (the simulator's ``present_spot`` rule on
    positions): of both sides, 0 / 0.35 / 0.7 m further out, the free, uncrowded one nearest
    ``near``. Returns the spot and the heading to the middle of viewpoint and table."""
    fx, fy = table[0] - viewpoint[0], table[1] - viewpoint[1]
    norm = math.hypot(fx, fy) or 1.0
    fx, fy = fx / norm, fy / norm
    candidates = []
    for extra, side in itertools.product((0.0, 0.35, 0.7), (1.0, -1.0)):
        x = viewpoint[0] - side * fy * (side_m + extra) + fx * forward_m
        y = viewpoint[1] + side * fx * (side_m + extra) + fy * forward_m
        crowded = any(math.dist(o, (x, y)) < CROWDED_M for o in occupied)
        blocked = (is_free is not None and not is_free(x, y)) + crowded
        candidates.append((blocked, extra, math.dist(near, (x, y)), (x, y)))
    *_, (x, y) = min(candidates)
    mid = ((viewpoint[0] + table[0]) / 2, (viewpoint[1] + table[1]) / 2)
    return (x, y), bearing((x, y), mid)


def face_to_face_spot_at(
    anchor: XY, toward_rad: float, *, distance_m: float = FACE_TO_FACE_M,
    nearest_free: Callable[[float, float], XY] | None = None,
) -> tuple[XY, float]:
    """``distance_m`` from ``anchor`` in direction ``toward_rad``, moved to the nearest free
    spot, and the heading that faces ``anchor`` from there (the simulator's
    ``face_to_face_spot`` with anchor = the shopkeeper's home and its facing)."""
    x = anchor[0] + distance_m * math.cos(toward_rad)
    y = anchor[1] + distance_m * math.sin(toward_rad)
    if nearest_free is not None:
        x, y = nearest_free(x, y)
    return (x, y), bearing((x, y), anchor)


def present_object_pose(display: DisplaySpot, customer: XY | None, robot: XY, *,
                        is_free: Callable[[float, float], bool] | None = None,
                        occupied: Sequence[XY] = ()) -> Pose:
    """Beside ``display``, facing the customer (their projected position; the viewpoint when
    no customer is known)."""
    (x, y), heading = present_spot_at(display.viewpoint, display.table, robot,
                                      is_free=is_free, occupied=occupied)
    if customer is not None and math.dist(customer, (x, y)) > 0.2:
        heading = bearing((x, y), customer)
    elif customer is None:
        heading = bearing((x, y), display.viewpoint)
    return Pose(x, y, heading)


def face_to_face_pose(customer: XY, robot: XY, *, customer_facing: float | None = None,
                      distance_m: float = FACE_TO_FACE_M,
                      is_free: Callable[[float, float], bool] | None = None) -> Pose:
    """Personal distance from the customer, in front of them (or on the robot's side when
    their facing is unknown), facing them; the first free of a fan of directions around that
    one."""
    base = customer_facing if customer_facing is not None else bearing(customer, robot)
    for k in (0, 1, -1, 2, -2, 3, -3, 4, -4, 6):
        toward = base + k * math.radians(20)
        (x, y), heading = face_to_face_spot_at(customer, toward, distance_m=distance_m)
        if is_free is None or is_free(x, y):
            return Pose(x, y, heading)
    (x, y), heading = face_to_face_spot_at(customer, base, distance_m=distance_m)
    return Pose(x, y, heading)


def waiting_pose(geometry: ShopGeometry, location: Location | None) -> Pose:
    """The waiting spot: the action's named location when it resolves (learned centre or
    site's place), its coordinates when it does not, else the shop's waiting spot."""
    if location is not None:
        known = geometry.place(location.name)
        if known is not None:
            return known
        return Pose(location.x, location.y,
                    bearing((location.x, location.y), geometry.room_centre))
    spot = geometry.place(geometry.waiting)
    assert spot is not None, f"waiting spot {geometry.waiting!r} is not a place"
    return spot


def action_display(geometry: ShopGeometry, action: RobotAction,
                   customer: XY | None = None) -> DisplaySpot:
    """The product an action presents: its location's name, else the display nearest its
    coordinates, else the display nearest the customer."""
    loc = action.target_location
    if loc is not None:
        found = geometry.display(loc.name)
        if found is not None:
            return found
        return geometry.nearest_display((loc.x, loc.y))
    return geometry.nearest_display(customer if customer is not None else geometry.room_centre)


def target_pose(
    action: RobotAction, geometry: ShopGeometry, robot: Pose, *,
    customer: PersonTrack | None = None, horizon_s: float = HORIZON_S,
    is_free: Callable[[float, float], bool] | None = None,
    occupied: Sequence[XY] = (), follow: bool = True,
) -> Pose | None:
    """The pose that achieves ``action``'s formation, or None (``none``: stay where you are).

    With ``follow``, a present_object follows the customer to another product: when their
    projected position snaps to a different display's viewpoint, that display is presented.
    """
    kind = action.target_formation
    viewpoints = [d.viewpoint for d in geometry.displays.values()]
    projected = project_customer(customer, horizon_s, viewpoints)
    if kind == "present_object":
        display = action_display(geometry, action, projected)
        if follow and projected is not None:
            there = [d for d in geometry.displays.values() if d.viewpoint == projected]
            if there:
                display = there[0]
        return present_object_pose(display, projected, robot[:2], is_free=is_free,
                                   occupied=occupied)
    if kind == "face_to_face":
        if customer is None or projected is None:
            return waiting_pose(geometry, action.target_location)
        # from the robot's side: the customer turns to the robot as it comes
        return face_to_face_pose(projected, robot[:2], is_free=is_free)
    if kind == "waiting":
        return waiting_pose(geometry, action.target_location)
    return None
