"""Simulated ceiling depth frames: Kinect-like uint16 millimetre images of the shop.

The scene is a floor at z = 0, the scenario's static boxes (counter, display tables, pillar),
optionally the room's walls, and people (head, torso and legs ellipsoids) or robots (upright
cylinders). Depth is the Kinect depth, the distance along the optical axis; ``0`` means "no
reading". Images are what a real downward camera records (at yaw 0, columns along world +x and
rows along world -y): :mod:`netrobot.shop.camera` states the convention and its formulas.

Speed is the design constraint (4 sensors x 30 fps on one core), so the static scene and its
noise are rendered once at construction into a bank of noisy frames; each :meth:`render`
picks one and only re-renders (and re-noises) the pixel boxes around people, with numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netrobot.shop.camera import CameraModel
from netrobot.shop.site import Sensor, Site

F32 = NDArray[np.float32]

ROBOT_RADIUS_M = 0.25
ROBOT_HEIGHT_M = 1.2
HEAD_SEMI_AXES_M = (0.10, 0.08, 0.12)  # forward, lateral, vertical
TORSO_FRONT_BACK_M = 0.12  # semi-axis along the heading
TORSO_HALF_HEIGHT_M = 0.35
TORSO_TOP_BELOW_HEAD_M = 0.20
LEGS_TOP_FRACTION = 0.55  # the legs ellipsoid reaches from the floor to this share of height
WALL_THICKNESS_M = 0.3

Region = tuple[slice, slice]  # (rows, columns) of the image


@dataclass(frozen=True)
class PersonPose:
    """Where a body stands (metres, world frame) and which way it faces (radians from +x).

    A ``"person"`` is a head, shoulders/torso and legs whose shoulders lie perpendicular to
    ``heading_rad``; a ``"robot"`` is an upright cylinder of :data:`ROBOT_RADIUS_M` and
    :data:`ROBOT_HEIGHT_M` (height and shoulder width are then ignored).
    """

    x: float
    y: float
    heading_rad: float = 0.0
    height_m: float = 1.68
    shoulder_width_m: float = 0.44
    kind: Literal["person", "robot"] = "person"

    def __post_init__(self) -> None:
        if self.kind not in ("person", "robot"):
            raise ValueError(f"PersonPose.kind must be 'person' or 'robot', not {self.kind!r}")


@dataclass(frozen=True)
class DepthNoise:
    """Kinect-v2-like sensor imperfections; every length in metres, every rate a probability.

    * ``sigma_m + sigma_per_m2 * z**2``: standard deviation of Gaussian depth noise at depth z
      (defaults: 1.5 mm + 0.3 mm/m^2, i.e. 4.2 mm at 3 m).
    * ``quant_k`` (1/m): depth is quantised uniformly in inverse depth with step ``quant_k``,
      so the depth step is about ``quant_k * z**2`` (2.7 mm at 3 m), then rounded to mm.
      Quantised depths are ``1 / (n * quant_k)`` for integers n. 0 turns it off.
    * ``edge_threshold_m``: a pixel is on a depth discontinuity when its 4-neighbourhood
      spans more than this. Of edge pixels, ``edge_dropout`` read 0 and ``flying_fraction``
      read a "flying pixel" depth uniformly between the near and the far side.
    * ``dropout``: share of any pixels randomly reading 0.
    * ``frame_drop``: probability that a whole frame is lost (:meth:`DepthRenderer.render`
      returns None).
    * ``bank_size``: precomputed noisy static backgrounds cycled at random; more means less
      visible repetition of background noise, at construction time and memory cost.
    """

    sigma_m: float = 0.0015
    sigma_per_m2: float = 0.0003
    quant_k: float = 0.0003
    edge_threshold_m: float = 0.08
    edge_dropout: float = 0.5
    flying_fraction: float = 0.25
    dropout: float = 0.002
    frame_drop: float = 0.01
    bank_size: int = 16

    def __post_init__(self) -> None:
        for name in ("edge_dropout", "flying_fraction", "dropout", "frame_drop"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"DepthNoise.{name} must be a probability in [0, 1]")
        if self.edge_dropout + self.flying_fraction > 1.0:
            raise ValueError("DepthNoise.edge_dropout + flying_fraction must not exceed 1")
        if min(self.sigma_m, self.sigma_per_m2, self.quant_k, self.edge_threshold_m) < 0:
            raise ValueError("DepthNoise lengths must not be negative")
        if self.bank_size < 1:
            raise ValueError("DepthNoise.bank_size must be at least 1")

    @classmethod
    def off(cls) -> DepthNoise:
        """A perfect sensor (still rounded to mm and range-limited): for ground truth."""
        return cls(sigma_m=0.0, sigma_per_m2=0.0, quant_k=0.0, edge_dropout=0.0,
                   flying_fraction=0.0, dropout=0.0, frame_drop=0.0, bank_size=1)

    def sigma(self, depth_m: ArrayLike) -> NDArray[np.floating]:
        """Gaussian noise standard deviation (metres) at a depth (metres)."""
        z = np.asarray(depth_m)
        return self.sigma_m + self.sigma_per_m2 * z * z

    def quantise(self, depth_m: ArrayLike) -> NDArray[np.floating]:
        """Snap depths (metres) to the inverse-depth lattice ``1 / (n * quant_k)``."""
        z = np.asarray(depth_m)
        if self.quant_k <= 0:
            return z
        with np.errstate(divide="ignore"):
            n = np.maximum(np.rint(1.0 / (z * self.quant_k)), 1.0)
        return 1.0 / (n * self.quant_k)

    def expected_std(self, depth_m: float) -> float:
        """Std (metres) of readings of a flat surface at ``depth_m``: Gaussian noise plus the
        uniform error of the quantisation step and of the 1 mm rounding."""
        step = self.quant_k * depth_m**2
        return math.sqrt(float(self.sigma(depth_m)) ** 2 + step**2 / 12 + 1e-6 / 12)


# --- geometry ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Ellipsoid:
    """A body part: centre (metres), heading (cos, sin) and semi-axes front, side, vertical."""

    x: float
    y: float
    z: float
    cos: float
    sin: float
    front: float
    side: float
    up: float

    def bounds(self) -> tuple[float, float, float, float, float, float]:
        ex = math.hypot(self.front * self.cos, self.side * self.sin)
        ey = math.hypot(self.front * self.sin, self.side * self.cos)
        return (self.x - ex, self.x + ex, self.y - ey, self.y + ey,
                self.z - self.up, self.z + self.up)

    def depth(self, cam: CameraModel, rx: F32, ry: F32) -> F32:
        """Nearest depth where each pixel ray (slopes rx, ry) enters the ellipsoid; inf if it
        misses. Solves the ray-ellipsoid quadratic in depth, in the part's scaled frame."""
        ox, oy, oz = cam.x - self.x, cam.y - self.y, cam.height_m - self.z
        pf = (ox * self.cos + oy * self.sin) / self.front
        ps = (-ox * self.sin + oy * self.cos) / self.side
        pz = oz / self.up
        qf = rx * (self.cos / self.front) + ry * (self.sin / self.front)
        qs = ry * (self.cos / self.side) - rx * (self.sin / self.side)
        a = qf * qf + qs * qs + 1.0 / self.up**2
        b = pf * qf + ps * qs - pz / self.up
        disc = b * b - a * (pf * pf + ps * ps + pz * pz - 1.0)
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        return np.where(disc >= 0.0, t, np.float32(np.inf))


@dataclass(frozen=True)
class _Cylinder:
    """An upright cylinder standing on the floor (the robot)."""

    x: float
    y: float
    radius: float
    top: float

    def bounds(self) -> tuple[float, float, float, float, float, float]:
        r = self.radius
        return self.x - r, self.x + r, self.y - r, self.y + r, 0.0, self.top

    def depth(self, cam: CameraModel, rx: F32, ry: F32) -> F32:
        """Depth of the top disc where the ray crosses it, else of the side wall, else inf."""
        ox, oy = cam.x - self.x, cam.y - self.y
        t_top = cam.height_m - self.top
        hx, hy = ox + t_top * rx, oy + t_top * ry
        on_top = hx * hx + hy * hy <= self.radius**2
        a = np.maximum(rx * rx + ry * ry, np.float32(1e-12))
        b = ox * rx + oy * ry
        disc = b * b - a * (ox * ox + oy * oy - self.radius**2)
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        side = (disc >= 0) & (t_side >= t_top) & (t_side <= cam.height_m)
        return np.where(on_top, np.float32(t_top), np.where(side, t_side, np.float32(np.inf)))


_Part = _Ellipsoid | _Cylinder


def body_parts(pose: PersonPose) -> list[_Part]:
    """The solids a pose is made of, largest first."""
    if pose.kind == "robot":
        return [_Cylinder(pose.x, pose.y, ROBOT_RADIUS_M, ROBOT_HEIGHT_M)]
    c, s = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
    h, half_shoulders = pose.height_m, pose.shoulder_width_m / 2
    head_f, head_s, head_u = HEAD_SEMI_AXES_M
    torso_z = h - TORSO_TOP_BELOW_HEAD_M - TORSO_HALF_HEIGHT_M
    legs_half = LEGS_TOP_FRACTION * h / 2
    return [
        _Ellipsoid(pose.x, pose.y, torso_z, c, s, TORSO_FRONT_BACK_M, half_shoulders,
                   TORSO_HALF_HEIGHT_M),
        _Ellipsoid(pose.x, pose.y, legs_half, c, s, TORSO_FRONT_BACK_M, 0.8 * half_shoulders,
                   legs_half),
        _Ellipsoid(pose.x, pose.y, h - head_u, c, s, head_f, head_s, head_u),
    ]


def _pixel_region(cam: CameraModel, bounds: Sequence[float], pad: int = 0) -> Region | None:
    """Pixel box covering a world axis-aligned box (convex, so its 8 corners suffice)."""
    x0, x1, y0, y1, z0, z1 = bounds
    z1 = min(z1, cam.height_m - 1e-3)
    if z0 >= z1:
        return None
    xs, ys, zs = np.meshgrid([x0, x1], [y0, y1], [z0, z1], indexing="ij")
    us, vs, _ = cam.world_to_pixel(xs.ravel(), ys.ravel(), zs.ravel())
    c0 = max(math.floor(us.min()) - pad, 0)
    c1 = min(math.ceil(us.max()) + 1 + pad, cam.width)
    r0 = max(math.floor(vs.min()) - pad, 0)
    r1 = min(math.ceil(vs.max()) + 1 + pad, cam.height)
    if r0 >= r1 or c0 >= c1:
        return None
    return slice(r0, r1), slice(c0, c1)


def _union(regions: Sequence[Region], cam: CameraModel, pad: int) -> Region:
    r0 = max(min(r.start for r, _ in regions) - pad, 0)
    r1 = min(max(r.stop for r, _ in regions) + pad, cam.height)
    c0 = max(min(c.start for _, c in regions) - pad, 0)
    c1 = min(max(c.stop for _, c in regions) + pad, cam.width)
    return slice(r0, r1), slice(c0, c1)


def _static_boxes(site: Site, walls: bool) -> list[tuple[float, ...]]:
    """(x0, x1, y0, y1, z0, z1) of every static solid: obstacles and, optionally, walls."""
    boxes = [(b.x - b.width / 2, b.x + b.width / 2, b.y - b.depth / 2, b.y + b.depth / 2,
              0.0, b.height) for b in site.obstacles]
    if walls:
        room = site.room
        w, d, h, t = room.width, room.depth, room.wall_height, WALL_THICKNESS_M
        boxes += [(-t, 0.0, -t, d + t, 0.0, h), (w, w + t, -t, d + t, 0.0, h),
                  (-t, w + t, -t, 0.0, 0.0, h), (-t, w + t, d, d + t, 0.0, h)]
    return boxes


def static_depth(cam: CameraModel, boxes: Sequence[Sequence[float]]) -> NDArray[np.float64]:
    """Noise-free depth (metres) of floor and boxes for every pixel, by the slab method."""
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    rx, ry = cam.ray_slopes(u, v)
    rx = np.where(np.abs(rx) < 1e-12, 1e-12, rx)  # a ray parallel to a slab: huge, signed t
    ry = np.where(np.abs(ry) < 1e-12, 1e-12, ry)
    depth = np.full(cam.shape, cam.height_m)  # the floor
    for x0, x1, y0, y1, z0, z1 in boxes:
        tx0, tx1 = (x0 - cam.x) / rx, (x1 - cam.x) / rx
        ty0, ty1 = (y0 - cam.y) / ry, (y1 - cam.y) / ry
        near = np.maximum(np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1)),
                          cam.height_m - z1)
        far = np.minimum(np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1)),
                         cam.height_m - z0)
        hit = (near <= far) & (near >= 0.0)
        depth = np.where(hit, np.minimum(depth, near), depth)
    return depth


# --- noise ------------------------------------------------------------------------------------


def _neighbour_extrema(d: F32) -> tuple[F32, F32]:
    """Min and max over each pixel's 4-neighbourhood and itself (borders replicated)."""
    p = np.pad(d, 1, mode="edge")
    centre, up, down, left, right = (p[1:-1, 1:-1], p[:-2, 1:-1], p[2:, 1:-1],
                                     p[1:-1, :-2], p[1:-1, 2:])
    lo = np.minimum(np.minimum(np.minimum(up, down), np.minimum(left, right)), centre)
    hi = np.maximum(np.maximum(np.maximum(up, down), np.maximum(left, right)), centre)
    return lo, hi


def _dilate(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Grow a mask by one pixel in the 4-neighbourhood."""
    p = np.pad(mask, 1)
    return p[1:-1, 1:-1] | p[:-2, 1:-1] | p[2:, 1:-1] | p[1:-1, :-2] | p[1:-1, 2:]


def _noisy_mm(depth: F32, lo: F32, hi: F32, edge: NDArray[np.bool_], noise: DepthNoise,
              cam: CameraModel, rng: np.random.Generator) -> NDArray[np.uint16]:
    """Sensor readings (uint16 mm, 0 = none) for 1-D arrays of true pixel depths (metres)."""
    z = depth.copy()
    dropped = np.zeros(z.shape, dtype=bool)
    edge_idx = np.flatnonzero(edge)
    if edge_idx.size and (noise.edge_dropout > 0 or noise.flying_fraction > 0):
        roll = rng.random(edge_idx.size, dtype=np.float32)
        dropped[edge_idx[roll < noise.edge_dropout]] = True
        fly = (roll >= noise.edge_dropout) & (roll < noise.edge_dropout + noise.flying_fraction)
        share = (roll[fly] - noise.edge_dropout) / max(noise.flying_fraction, 1e-9)
        i = edge_idx[fly]
        z[i] = lo[i] + share * (hi[i] - lo[i])
    if noise.sigma_m > 0 or noise.sigma_per_m2 > 0:
        z += noise.sigma(z) * rng.standard_normal(z.shape, dtype=np.float32)
    z = noise.quantise(z)
    mm = np.rint(z * 1000.0)
    dropped |= (z < cam.min_m) | (z > cam.max_m)
    if noise.dropout > 0:
        dropped[rng.integers(0, z.size, rng.binomial(z.size, noise.dropout))] = True
    mm[dropped] = 0
    return mm.astype(np.uint16)


# --- renderer ---------------------------------------------------------------------------------


class DepthRenderer:
    """Renders one sensor's depth frames of the shop with people in it.

    Deterministic for a seed: the same sequence of :meth:`render` calls gives the same frames.
    Not thread-safe (it draws into one work buffer): use one renderer per thread.
    """

    def __init__(self, site: Site, sensor: Sensor | str, *, seed: int,
                 noise: DepthNoise = DepthNoise(), walls: bool = True) -> None:
        if isinstance(sensor, str):
            sensor = site.sensor(sensor)
        self.sensor = sensor
        self.camera = CameraModel.from_sensor(sensor)
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        v, u = np.mgrid[0:self.camera.height, 0:self.camera.width]
        rx, ry = self.camera.ray_slopes(u, v)
        self._rx, self._ry = rx.astype(np.float32), ry.astype(np.float32)
        self._background = static_depth(self.camera, _static_boxes(site, walls)
                                        ).astype(np.float32)
        self._background.flags.writeable = False
        self._work = self._background.copy()  # background + people; restored after a frame
        self._bank = np.stack([self._noisy_region(self._background, None)
                               for _ in range(noise.bank_size)])

    @property
    def background(self) -> F32:
        """Noise-free static depth (metres, read-only): floor, boxes and walls."""
        return self._background

    def render(self, people: Sequence[PersonPose]) -> NDArray[np.uint16] | None:
        """One noisy frame, (height, width) uint16 mm with 0 = no reading, or None when the
        frame-drop model loses it."""
        if self.noise.frame_drop > 0 and self._rng.random() < self.noise.frame_drop:
            return None
        out = self._bank[self._rng.integers(self.noise.bank_size)].copy()
        regions = self._draw(people)
        try:
            for region in regions:
                self._compose(out, region)
        finally:
            self._restore(regions)
        return out

    def render_clean(self, people: Sequence[PersonPose]) -> F32:
        """Noise-free depth (metres, float32, 0 outside the sensor's range): ground truth."""
        regions = self._draw(people)
        try:
            depth = self._work.copy()
        finally:
            self._restore(regions)
        depth[(depth < self.camera.min_m) | (depth > self.camera.max_m)] = 0.0
        return depth

    def _draw(self, people: Sequence[PersonPose]) -> list[Region]:
        """Z-buffer people into the work buffer; returns each person's padded pixel box."""
        regions = []
        for pose in people:
            drawn = []
            for part in body_parts(pose):
                region = _pixel_region(self.camera, part.bounds())
                if region is None:
                    continue
                t = part.depth(self.camera, self._rx[region], self._ry[region])
                work = self._work[region]
                np.minimum(work, t, out=work)
                drawn.append(region)
            if drawn:
                regions.append(_union(drawn, self.camera, pad=2))
        return regions

    def _restore(self, regions: Sequence[Region]) -> None:
        for region in regions:
            self._work[region] = self._background[region]

    def _compose(self, out: NDArray[np.uint16], region: Region) -> None:
        """Re-noise the pixels a person changed, and the discontinuity pixels around them."""
        depth = self._work[region]
        changed = depth < self._background[region]
        if not changed.any():
            return
        redo = changed | _dilate(changed)
        out[region][redo] = self._noisy_region(depth, redo)

    def _noisy_region(self, depth: F32, mask: NDArray[np.bool_] | None) -> NDArray[np.uint16]:
        """Noisy readings of a 2-D depth patch: the whole patch (mask None) or its masked
        pixels as a 1-D array."""
        lo, hi = _neighbour_extrema(depth)
        edge = (hi - lo) > self.noise.edge_threshold_m
        if mask is None:
            return _noisy_mm(depth.ravel(), lo.ravel(), hi.ravel(), edge.ravel(), self.noise,
                             self.camera, self._rng).reshape(depth.shape)
        return _noisy_mm(depth[mask], lo[mask], hi[mask], edge[mask], self.noise,
                         self.camera, self._rng)
