"""Per-sensor person detection in ceiling depth frames (a pure core: no bus, no files).

Pipeline for one frame (uint16 millimetres, 0 = no reading, as the simulator's depth renderer
renders and a Kinect delivers), all on a ``stride``-subsampled image for speed (about 2 ms a
512 x 424 frame on one core):

1. **Background.** The first ``warmup_frames`` frames are the empty shop: the per-pixel median
   of the readings (zeros ignored). Afterwards the model follows the scene slowly
   (``background_tau_s``) where nothing is in front of it, and a pixel that keeps reading the
   same *different* depth is absorbed: after ``uncover_s`` when it reads deeper (what was there
   has gone: nothing stands behind the background), after ``absorb_s`` when nearer (furniture
   moved in). Inside a detected body that moves, even a little (people sway while they stand),
   absorption waits ``absorb_people_s``: a customer standing at a display, or the shopkeeper at
   the counter, must not fade into the background. A body that has not moved by more than
   ``still_tolerance_m`` for ``absorb_s`` is an object (a box the size of a person, or a parked
   robot) and is absorbed like furniture.
2. **Foreground and height.** ``background - depth > foreground_m``; the height image is
   ``camera.height_m - depth`` there: the camera looks straight down and the Kinect depth is
   measured along the optical axis, so depth is height everywhere in the image.
3. **Heads.** Local maxima of height (a max filter of ``peak_radius_m``) between
   ``min_height_m`` and ``max_height_m``, examined tallest first; a maximum closer than
   ``head_separation_m`` (in the world) to an accepted head is the same person.
4. **Head cap.** The pixels connected to the maximum and at most ``cap_depth_m`` below it; it
   is no head when it is too small (noise), wider than a body (a table top) or when it
   reaches higher ground (a shoulder against its own head). Two people 40 cm apart give two
   caps: between the heads, the shoulders are 20-40 cm lower. The cap's *image* centroid
   projected at the cap's lower rim depth is the head centre: the rim is a horizontal section
   of the head, whose perspective image is a scaled copy, so this stays unbiased off the
   optical axis, where the visible surface leans towards the camera (the centroid of the 3-D
   cap points is off by 3 % of the distance from the axis). The head height is the
   95th percentile of the cap heights (the single maximum is biased up by the noise).
5. **Orientation** from the second moments of the shoulder band (``shoulder_band_m`` below the
   head top, within ``body_radius_m``, nearer this head than any other) about the head centre:
   the major axis is the shoulder line and the body faces perpendicular to it, ambiguous by pi,
   in [-pi/2, pi/2). Moments about the head centre rather than the band's mean, because a torso
   is point-symmetric and off the optical axis the head hides the band's far side (an ordinary
   PCA tilts by up to 10 degrees). None when too few pixels, too round (the robot's cylinder),
   lopsided, or cut by the image border.
6. **Score** in [0, 1] from the cap's and the shoulder band's areas against a typical head and
   torso; halved, with ``border_sigma_m`` added to the position standard deviation across the
   border, when the image border cuts the head (the visible part's centre is pulled inwards and
   its top may be a shoulder). The covariance is the cap's spread over its pixel count plus a
   floor of ``position_sigma_m`` squared.

Input contract: a ``(camera.height, camera.width)`` array, ``uint16`` millimetres or ``float32``
/ ``float64`` metres (what the simulator's clean renderer returns).
Anything else (another dtype or shape, NaN or infinity, negative depths, or mostly readings
beyond the sensor's range: wrong units or garbage) raises :class:`~netrobot.errors.SampleError`
with reason ``"schema"``, for the service to count. A frame without a single reading (a covered
or blinded sensor) is valid: it gives no detections and leaves the background untouched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from netrobot.errors import SampleError
from netrobot.perception.types import Detection
from netrobot.shop.camera import CameraModel

U16 = NDArray[np.uint16]
F32 = NDArray[np.float32]
Window = tuple[slice, slice]

_MAX_PEAKS = 64  # maxima examined per frame, tallest first: bounds the worst-case cost
_EXPECTED_CAP_M2 = 0.018  # a head's top 8 cm seen from above (about 0.19 x 0.15 m)
_EXPECTED_BAND_M2 = 0.05  # a torso's shoulder band seen around the head
_MIN_BAND_PIXELS = 20
_MAX_BAND_OFFSET_M = 0.12  # band centroid further from the head centre: lopsided
_MIN_AXIS_RATIO = 1.8  # major / minor second moment of a shoulder band (people: 3-8)
_MATCH_M = 0.15  # a head within this of last frame's is the same body (for stillness)
_FORGET_S = 1.0  # a body unseen this long loses its stillness clock


@dataclass(slots=True)
class _Head:
    """A head cap in the subsampled height image (internal)."""

    x: float
    y: float
    top_m: float
    rim_mm: float
    area_m2: float
    n: int
    cut: tuple[bool, bool]  # the image border cuts the cap across u, across v
    spread: tuple[float, float, float]  # cap variance along e_u, e_v and covariance (m^2)


@dataclass(slots=True)
class _Body:
    """A body followed from frame to frame (internal): where it was when it last moved more
    than still_tolerance_m, since when, and where it was last seen."""

    ref_x: float
    ref_y: float
    since_s: float
    head: _Head
    seen_s: float
    moving: bool = True


class PersonDetector:
    """Finds people (and the robot) in one ceiling sensor's depth frames.

    Stateful (the background model); not thread-safe. State attributes end with ``_``.
    """

    def __init__(
        self,
        *,
        camera: CameraModel,
        sensor_id: str,
        min_height_m: float = 1.0,
        max_height_m: float = 2.2,
        foreground_m: float = 0.15,
        head_separation_m: float = 0.25,
        peak_radius_m: float = 0.12,
        cap_depth_m: float = 0.08,
        shoulder_band_m: tuple[float, float] = (0.15, 0.35),
        body_radius_m: float = 0.35,
        min_cap_area_m2: float = 0.004,
        max_cap_area_m2: float = 0.3,
        stride: int = 2,
        warmup_frames: int = 30,
        background_tau_s: float = 10.0,
        update_every: int = 3,
        static_tolerance_m: float = 0.03,
        still_tolerance_m: float = 0.01,
        uncover_s: float = 1.0,
        absorb_s: float = 30.0,
        absorb_people_s: float = 600.0,
        position_sigma_m: float = 0.02,
        border_sigma_m: float = 0.15,
        max_range_margin_m: float = 1.0,
        max_invalid_share: float = 0.05,
    ) -> None:
        """Lengths in metres, times in seconds, areas in m^2 of world surface.

        ``head_separation_m``: the closest two heads may be and still count as two people;
        ``peak_radius_m``: the radius a head top must be the highest point of (smaller than
        the gap to a neighbour's head, larger than the head). ``body_radius_m``: how far from
        the head shoulders are searched; also the window a head cap must fit in.
        ``update_every``: background maintenance runs on every n-th frame (its cost spread out).
        ``static_tolerance_m``: how much a pixel may vary and still count as unchanged for
        absorption; ``still_tolerance_m`` the same for a body's position.
        ``max_range_margin_m``, ``max_invalid_share``: a frame with more than that share of
        readings beyond the sensor's range plus the margin is not a depth image in mm; fewer
        such readings are treated as no reading.
        """
        if not 0 < min_height_m < max_height_m < camera.height_m:
            raise ValueError("need 0 < min_height_m < max_height_m < camera.height_m")
        if stride < 1 or warmup_frames < 1 or update_every < 1:
            raise ValueError("stride, warmup_frames and update_every must be at least 1")
        lo, hi = shoulder_band_m
        if not 0 <= lo < hi:
            raise ValueError("shoulder_band_m must be (upper, lower) depths below the head top")
        self.camera = camera
        self.sensor_id = sensor_id
        self.min_height_m = min_height_m
        self.max_height_m = max_height_m
        self.foreground_m = foreground_m
        self.head_separation_m = head_separation_m
        self.peak_radius_m = peak_radius_m
        self.cap_depth_m = cap_depth_m
        self.shoulder_band_m = (lo, hi)
        self.body_radius_m = body_radius_m
        self.min_cap_area_m2 = min_cap_area_m2
        self.max_cap_area_m2 = max_cap_area_m2
        self.stride = stride
        self.warmup_frames = warmup_frames
        self.background_tau_s = background_tau_s
        self.update_every = update_every
        self.static_tolerance_m = static_tolerance_m
        self.still_tolerance_m = still_tolerance_m
        self.uncover_s = uncover_s
        self.absorb_s = absorb_s
        self.absorb_people_s = absorb_people_s
        self.position_sigma_m = position_sigma_m
        self.border_sigma_m = border_sigma_m
        self.max_range_margin_m = max_range_margin_m
        self.max_invalid_share = max_invalid_share

        self._shape = (len(range(0, camera.height, stride)), len(range(0, camera.width, stride)))
        self._h_mm = camera.height_m * 1000.0
        self._max_mm = int(min(65535, round((camera.max_m + max_range_margin_m) * 1000)))
        self._mpp_u = stride / camera.fx  # world metres per subsampled pixel at 1 m depth
        self._mpp_v = stride / camera.fy
        c, s = math.cos(camera.yaw_rad), math.sin(camera.yaw_rad)
        self._yaw_cs = (c, s)
        head_depth = max(camera.height_m - 0.5 * (min_height_m + max_height_m) - 0.1, 0.3)
        radius = max(1, round(peak_radius_m / (head_depth * self._mpp_u)))
        self._peak_kernel = cv2.getStructuringElement(cv2.MORPH_RECT,
                                                      (2 * radius + 1, 2 * radius + 1))
        self.reset()

    # --- state ----------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything learned: the next ``warmup_frames`` frames learn the background."""
        self.background_: F32 | None = None  # subsampled depth in mm; 0 = never read
        self.warmup_: list[U16] = []
        self.reference_: F32 | None = None  # mm: the depth each pixel has kept ...
        self.since_: NDArray[np.float64] | None = None  # ... since this time (s)
        self.bodies_: list[_Body] = []  # heads followed over frames, for stillness
        self.frames_ = 0
        self.last_update_s_: float | None = None
        self.last_stamp_s_: float | None = None
        self.foreground_: NDArray[np.bool_] | None = None  # last frame's mask (subsampled)
        self.height_: U16 | None = None  # last frame's height image in mm, 0 = background

    @property
    def ready(self) -> bool:
        """Whether the background is learned; until then :meth:`detect` returns []."""
        return self.background_ is not None

    def learn_background(self, frame: np.ndarray) -> None:
        """Feed one frame of the empty shop to the warm-up (after it, start a new one)."""
        d = self._validate(frame)
        if self.background_ is not None:
            self.reset()
        if np.count_nonzero(d):
            self._add_warmup(d)

    def _add_warmup(self, d: U16) -> None:
        self.warmup_.append(d)
        if len(self.warmup_) >= self.warmup_frames:
            self._finish_warmup()

    def _finish_warmup(self) -> None:
        """Per-pixel median of the non-zero readings; pixels never read stay 0 (unknown: any
        later reading is 'deeper' and uncovers them)."""
        stack = np.stack(self.warmup_).astype(np.float32)
        stack[stack == 0] = np.inf
        stack.sort(axis=0)
        count = np.isfinite(stack).sum(axis=0)
        idx = np.maximum(count - 1, 0) // 2
        bg = np.take_along_axis(stack, idx[None], axis=0)[0]
        bg[count == 0] = 0.0
        self.background_ = np.ascontiguousarray(bg, dtype=np.float32)
        self.reference_ = self.background_.copy()
        self.since_ = np.zeros(self._shape)
        self.warmup_ = []

    # --- input ----------------------------------------------------------------------------

    def _reject(self, message: str) -> SampleError:
        return SampleError("schema", f"sensor {self.sensor_id!r}: {message}")

    def _validate(self, frame: object) -> U16:
        """The subsampled frame as uint16 mm with 0 = no reading, or SampleError("schema")."""
        if not isinstance(frame, np.ndarray):
            raise self._reject(f"a depth frame must be a numpy array, not {type(frame).__name__}")
        if frame.shape != self.camera.shape:
            raise self._reject(f"depth frame shape {frame.shape}, expected {self.camera.shape} "
                               "(rows, columns)")
        s = self.stride
        if frame.dtype == np.uint16:
            d = frame[::s, ::s].copy()  # a copy: out-of-range readings are zeroed below
        elif frame.dtype in (np.float32, np.float64):
            if not np.isfinite(frame).all():
                raise self._reject("float depth frame contains NaN or infinity (use 0 for no "
                                   "reading)")
            sub = frame[::s, ::s]
            if (sub < 0).any():
                raise self._reject("float depth frame contains negative depths")
            d = np.rint(np.minimum(sub, 65.535) * 1000.0).astype(np.uint16)
        else:
            raise self._reject(f"depth frame dtype {frame.dtype}, expected uint16 millimetres "
                               "(or float32/float64 metres)")
        beyond = d > self._max_mm
        n_beyond = int(np.count_nonzero(beyond))
        if n_beyond:
            if n_beyond > self.max_invalid_share * d.size:
                raise self._reject(
                    f"{100 * n_beyond / d.size:.0f} % of the readings lie beyond "
                    f"{self._max_mm} mm, past the sensor's range: not depth in millimetres "
                    "(another unit, or garbage)")
            d[beyond] = 0
        return d

    # --- detection ------------------------------------------------------------------------

    def detect(self, frame: np.ndarray, stamp_ns: int) -> list[Detection]:
        """People (and robots) in one frame, tallest first; [] during the warm-up and for a
        frame without any reading. Raises SampleError("schema") for a malformed frame."""
        d = self._validate(frame)
        if not np.count_nonzero(d):
            return []
        if self.background_ is None:
            self._add_warmup(d)
            return []
        t = stamp_ns * 1e-9
        if self.last_stamp_s_ is not None and t < self.last_stamp_s_ - 1.0:
            self._restart_clocks(t)  # time went backwards (a replay restarted)
        self.last_stamp_s_ = t
        self.frames_ += 1

        depth = d.astype(np.float32)
        valid = d > 0
        fg = valid & (self.background_ - depth > self.foreground_m * 1000.0)
        height = np.where(fg, np.maximum(self._h_mm - depth, 0.0), 0.0).astype(np.uint16)
        self.foreground_, self.height_ = fg, height

        heads = self._heads(height, d)
        self._track_stillness(heads, t)
        detections = [self._detection(head, heads, height, d, stamp_ns) for head in heads]
        if self.frames_ % self.update_every == 0:
            self._update_background(depth, valid, t)
        return detections

    def _heads(self, height: U16, d: U16) -> list[_Head]:
        """Head caps at the local height maxima, tallest first, head_separation_m apart."""
        lo, hi = round(self.min_height_m * 1000), round(self.max_height_m * 1000)
        peaks = (height == cv2.dilate(height, self._peak_kernel)) & (height >= lo)
        peaks &= height <= hi
        rows, cols = np.nonzero(peaks)
        if rows.size == 0:
            return []
        order = np.argsort(-height[rows, cols].astype(np.int32), kind="stable")[:_MAX_PEAKS]
        heads: list[_Head] = []
        examined = np.zeros(self._shape, dtype=bool)  # caps already grown
        sep2 = self.head_separation_m**2
        for r, c in zip(rows[order].tolist(), cols[order].tolist(), strict=True):
            if examined[r, c]:
                continue
            peak_depth = float(d[r, c])
            px, py = self._world(c, r, peak_depth)
            if any((px - h.x) ** 2 + (py - h.y) ** 2 < sep2 for h in heads):
                continue
            head, win, cap = self._cap(height, d, r, c, peak_depth)
            examined[win][cap] = True
            if head is not None and all((head.x - h.x) ** 2 + (head.y - h.y) ** 2 >= sep2
                                        for h in heads):
                heads.append(head)
        return heads

    def _world(self, c: float, r: float, depth_mm: float) -> tuple[float, float]:
        """World (x, y) in metres of subsampled pixel (column c, row r) at a depth in mm."""
        x, y, _ = self.camera.pixel_to_world(c * self.stride, r * self.stride, depth_mm / 1000)
        return float(x), float(y)

    def _pixel(self, head: _Head) -> tuple[int, int]:
        """Subsampled (row, column) of a head centre."""
        u, v, _ = self.camera.world_to_pixel(head.x, head.y, head.top_m)
        rows, cols = self._shape
        return (min(max(round(float(v) / self.stride), 0), rows - 1),
                min(max(round(float(u) / self.stride), 0), cols - 1))

    def _window(self, r: int, c: int, depth_mm: float) -> Window:
        """Subsampled pixels within body_radius_m (a square) of (r, c) at a depth in mm."""
        dm = max(depth_mm / 1000.0, 0.1)
        rr = math.ceil(self.body_radius_m / (dm * self._mpp_v))
        rc = math.ceil(self.body_radius_m / (dm * self._mpp_u))
        rows, cols = self._shape
        return (slice(max(r - rr, 0), min(r + rr + 1, rows)),
                slice(max(c - rc, 0), min(c + rc + 1, cols)))

    def _cap(self, height: U16, d: U16, r: int, c: int, peak_depth: float
             ) -> tuple[_Head | None, Window, NDArray[np.bool_]]:
        """The cap grown from a maximum; returns the head (None when the cap is no head), the
        window and the cap's mask in it."""
        peak = int(height[r, c])
        rows, cols = self._shape
        centre = (r, c)
        for attempt in range(2):
            win = self._window(*centre, peak_depth)
            r0, c0 = win[0].start, win[1].start
            hw = height[win]
            _, labels = cv2.connectedComponents(
                (hw >= peak - self.cap_depth_m * 1000.0).astype(np.uint8), connectivity=8)
            cap = labels == labels[r - r0, c - c0]
            vs, us = np.nonzero(cap)
            overflows = bool((vs[0] == 0 and r0 > 0) or (us.min() == 0 and c0 > 0)
                             or (vs[-1] == hw.shape[0] - 1 and win[0].stop < rows)
                             or (us.max() == hw.shape[1] - 1 and win[1].stop < cols))
            if not overflows:
                break
            # the maximum of a flat top (the robot's) is anywhere on it: look again around
            # the part seen, as long as the maximum stays in the window
            centre = (round(float(vs.mean())) + r0, round(float(us.mean())) + c0)
            again = self._window(*centre, peak_depth)
            if attempt or not (again[0].start <= r < again[0].stop
                               and again[1].start <= c < again[1].stop):
                return None, win, cap  # wider than a body: a table top, a box
        if int(hw[cap].max()) > peak:
            return None, win, cap  # reaches higher ground: a shoulder, not a head
        n = vs.size
        area = n * (peak_depth / 1000.0) ** 2 * self._mpp_u * self._mpp_v
        if not self.min_cap_area_m2 <= area <= self.max_cap_area_m2:
            return None, win, cap
        cap_depths = d[win][cap]
        lo_d, rim = np.percentile(cap_depths, (5, 95))
        top_m = (self._h_mm - float(lo_d)) / 1000.0
        if top_m < self.min_height_m:
            return None, win, cap
        mu, mv = float(us.mean()), float(vs.mean())
        x, y = self._world(mu + c0, mv + r0, float(rim))
        ku = float(rim) / 1000.0 * self._mpp_u
        kv = float(rim) / 1000.0 * self._mpp_v
        spread = (float(np.var(us)) * ku * ku, float(np.var(vs)) * kv * kv,
                  float(np.mean((us - mu) * (vs - mv))) * ku * kv)
        cut = (bool(us.min() + c0 == 0 or us.max() + c0 == cols - 1),
               bool(vs[0] + r0 == 0 or vs[-1] + r0 == rows - 1))
        head = _Head(x=x, y=y, top_m=top_m, rim_mm=float(rim), area_m2=area, n=n, cut=cut,
                     spread=spread)
        return head, win, cap

    def _detection(self, head: _Head, heads: list[_Head], height: U16, d: U16,
                   stamp_ns: int) -> Detection:
        """Orientation, score and covariance of one head."""
        band_area, orientation = self._shoulders(head, heads, height, d)
        score = (0.6 * min(1.0, head.area_m2 / _EXPECTED_CAP_M2)
                 + 0.4 * min(1.0, band_area / _EXPECTED_BAND_M2))
        su, sv, suv = head.spread
        k = 4.0 / head.n  # neighbouring pixels' noise is correlated: fewer independent samples
        cuu, cvv, cuv = k * su, k * sv, k * suv
        cut_u, cut_v = head.cut
        if cut_u or cut_v:
            score *= 0.5
            orientation = None
            cuu += self.border_sigma_m**2 if cut_u else 0.0
            cvv += self.border_sigma_m**2 if cut_v else 0.0
        # image axes e_u = (c, s), e_v = (s, -c) in the world: C = R C_image R^T, R = [e_u e_v]
        c, s = self._yaw_cs
        floor = self.position_sigma_m**2
        cxx = cuu * c * c + 2 * cuv * c * s + cvv * s * s + floor
        cyy = cuu * s * s - 2 * cuv * c * s + cvv * c * c + floor
        cxy = cuu * c * s + cuv * (s * s - c * c) - cvv * s * c
        return Detection(sensor_id=self.sensor_id, stamp_ns=stamp_ns, x=head.x, y=head.y,
                         head_height_m=head.top_m, covariance=(cxx, cxy, cxy, cyy),
                         score=round(score, 3), orientation_rad=orientation)

    def _shoulders(self, head: _Head, heads: list[_Head], height: U16, d: U16
                   ) -> tuple[float, float | None]:
        """Area (m^2) of the head's shoulder band and the facing it implies (or None)."""
        upper, lower = self.shoulder_band_m
        top = head.top_m * 1000.0
        win = self._window(*self._pixel(head), head.rim_mm)
        hw = height[win]
        vs, us = np.nonzero((hw <= top - upper * 1000.0) & (hw >= top - lower * 1000.0))
        if vs.size == 0:
            return 0.0, None
        vs += win[0].start
        us += win[1].start
        depth_m = d[vs, us] / 1000.0
        bx, by, _ = self.camera.pixel_to_world(us * self.stride, vs * self.stride, depth_m)
        dx, dy = bx - head.x, by - head.y
        own = dx * dx + dy * dy
        keep = own <= self.body_radius_m**2
        for other in heads:
            if other is not head:
                keep &= own < (bx - other.x) ** 2 + (by - other.y) ** 2
        dx, dy, depth_m = dx[keep], dy[keep], depth_m[keep]
        area = float(np.sum(depth_m * depth_m)) * self._mpp_u * self._mpp_v
        return area, self._facing(dx, dy)

    @staticmethod
    def _facing(dx: np.ndarray, dy: np.ndarray) -> float | None:
        """Facing (mod pi, in [-pi/2, pi/2)) perpendicular to the shoulder line: the major
        axis of the band's second moments about the head centre."""
        if dx.size < _MIN_BAND_PIXELS:
            return None
        if math.hypot(float(dx.mean()), float(dy.mean())) > _MAX_BAND_OFFSET_M:
            return None  # lopsided: cut by a neighbour, or a cylinder's side
        cxx, cyy, cxy = float(np.mean(dx * dx)), float(np.mean(dy * dy)), float(np.mean(dx * dy))
        spread = math.hypot(cxx - cyy, 2 * cxy)
        major, minor = (cxx + cyy + spread) / 2, (cxx + cyy - spread) / 2
        if major < _MIN_AXIS_RATIO * max(minor, 1e-12):
            return None  # round: no shoulder line
        axis = 0.5 * math.atan2(2 * cxy, cxx - cyy)
        return (axis + math.pi) % math.pi - math.pi / 2

    # --- background maintenance -----------------------------------------------------------

    def _restart_clocks(self, t: float) -> None:
        if self.since_ is not None:
            self.since_[:] = t
        self.bodies_ = []
        self.last_update_s_ = None

    def _track_stillness(self, heads: list[_Head], t: float) -> None:
        """Follow the heads from frame to frame and mark those that have not moved for
        absorb_s: objects, not people."""
        old = [b for b in self.bodies_ if t - b.seen_s <= _FORGET_S]
        seen: list[_Body] = []
        for head in heads:
            body = min(old, key=lambda b: (b.head.x - head.x) ** 2 + (b.head.y - head.y) ** 2,
                       default=None)
            if body is not None and math.hypot(body.head.x - head.x,
                                                body.head.y - head.y) <= _MATCH_M:
                old = [b for b in old if b is not body]
            else:
                body = None
            if body is None or math.hypot(body.ref_x - head.x,
                                          body.ref_y - head.y) > self.still_tolerance_m:
                body = _Body(head.x, head.y, t, head, t)
            body.head, body.seen_s = head, t
            body.moving = t - body.since_s < self.absorb_s
            seen.append(body)
        # bodies missed for a moment (a frame drop, a merge with a neighbour) keep their clock
        # and their protection from absorption
        self.bodies_ = seen + old

    def _update_background(self, depth: F32, valid: NDArray[np.bool_], t: float) -> None:
        """Slow update where nothing stands; absorb pixels that stay changed and still."""
        bg, ref, since = self.background_, self.reference_, self.since_
        assert bg is not None and ref is not None and since is not None
        dt = 0.0 if self.last_update_s_ is None else max(t - self.last_update_s_, 0.0)
        self.last_update_s_ = t
        diff = depth - bg
        changed = valid & (np.abs(diff) > self.foreground_m * 1000.0)
        moved = valid & (~changed | (np.abs(depth - ref) > self.static_tolerance_m * 1000.0))
        np.copyto(ref, depth, where=moved)
        np.copyto(since, t, where=moved)
        still = changed & ~moved
        if still.any():
            age = t - since
            person = np.zeros(self._shape, dtype=bool)
            for body in self.bodies_:
                if body.moving:
                    person[self._window(*self._pixel(body.head), body.head.rim_mm)] = True
            absorb = still & (((diff > 0) & (age >= self.uncover_s))
                              | ((diff < 0) & ~person & (age >= self.absorb_s))
                              | (age >= self.absorb_people_s))
            np.copyto(bg, depth, where=absorb)
            np.copyto(since, t, where=absorb)
        if dt > 0:
            alpha = np.float32(min(dt / self.background_tau_s, 1.0))
            np.add(bg, alpha * diff, out=bg, where=valid & ~changed)
