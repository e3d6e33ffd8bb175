"""Multi-sensor person tracker: ceiling detections in, one fused track per person out.

:meth:`Tracker.update` takes the detections seen around one stamp, from any number of
sensors, and returns every track at that stamp. Batching the sensors' frames of one 33 ms
tick into one call is cheapest; one call per sensor frame (what a bus service receives,
unsynchronised sensors) gives the same tracks: hits, misses and ages are counted in time,
not in calls. Per call:

1. **Fuse overlaps.** Detections from *different* sensors closer than ``merge_radius_m``
   (complete linkage, at most one detection per sensor in a group) are one person, merged
   by information-weighted mean, so an overlap never births two tracks. Two detections of
   the *same* sensor are never merged: that is how people 40 cm apart stay two people.
2. **Predict** with a constant-velocity Kalman model (state x, y, vx, vy) and continuous
   white-acceleration noise of density ``sigma_accel**2`` (m^2/s^3; the default 0.15 is,
   per 30 fps frame, a white acceleration of 0.8 m/s^2, what simulated people reach; tuned
   on the simulated shop, it also gave the lowest velocity error). The density is raised
   while a track's normalised innovations run above the expected 2 (up to
   ``max_noise_boost`` times: a sudden stop or turn), and set to ``coast_sigma_accel**2`` for
   a track unseen for ``coast_after_s``: unseen, people move as they like. A lost track's
   velocity decays (``coast_tau_s``): people who vanish usually stop soon.
3. **Gate and assign.** A pair is allowed when its squared Mahalanobis distance is below
   ``gate_chi2`` (chi-square, 2 dof, 99 %) or its distance is below ``min_gate_m`` (at 99 %
   one true detection in a hundred falls outside: the floor keeps a slightly lagging track
   from losing its person), and in any case within a Euclidean gate growing with the time
   since the last hit. The assignment is the Hungarian optimum
   (``scipy.optimize.linear_sum_assignment``) of the Gaussian negative log-likelihood
   ``d^2 + ln det S``, first for tentative and confirmed tracks, then for lost tracks on
   the detections left: a lost track's wide gate must not take a detection from the track
   that is following that person (measured: one identity switch in 17 person-minutes
   without this cascade, none with it).
4. **Update, birth, death.** Kalman update of the assigned tracks. An unassigned detection
   starts a *tentative* track unless it is within ``min_separation_m`` of a track that is
   not lost (two heads are never that close; a second blob there is a split or mis-fused
   view of the same person). Tentative -> *confirmed* after ``confirm_hits`` hits at
   distinct times (``hit_interval_s`` apart: several sensors seeing one instant are one
   hit) with no gap over ``tentative_timeout_s`` (at 30 fps: 3 frames; two missed frames
   kill it, so a single false positive is never confirmed). Confirmed -> *lost* after
   ``lost_after_s`` without a hit, or at once when a seen track comes within
   ``min_separation_m`` of it while it coasts; a lost track is still predicted, with a growing
   covariance, and re-acquired by the gate with its old id (occlusions, gaps between
   sensor footprints); it is deleted ``delete_after_s`` later, or at once when it was lost
   within ``exit_radius_m`` of one of the site's ``exits`` (the door): that person left, and
   the next one through the door is someone else.
5. **Outputs** (:class:`TrackedPerson`, a :class:`~netrobot.perception.types.TrackEstimate`
   with speed and motion angle): the motion angle is ``atan2(vy, vx)`` while walking;
   between ``moving_speed_mps`` and ``motion_full_speed_mps`` it only moves part way towards
   it, below it is held (the direction of a small velocity estimate is noise). Facing: the
   detection's body axis is ambiguous by pi; while walking the candidate nearer the motion
   direction is taken, standing the one nearer the previous facing; ``None`` until first
   resolved by walking. Height: running mean of head heights. ``label``: the name of a
   self-published pose (``known_poses``, e.g. the robot's) within ``label_radius_m``;
   it sticks to the track id. A labelled track follows its pose (a self-localised robot
   knows where it is better than a detection does, and moves in steps that could outrun
   the gate), and no track is born within ``agent_clear_m`` of it (its own body, seen
   where it was a moment before its last pose).

Smoothing: Kalman (default) or gtsam
------------------------------------
``smoother="gtsam"`` also feeds the same model into a gtsam fixed-lag smoother
(``BatchFixedLagSmoother`` or ``IncrementalFixedLagSmoother``): per track and step a
state vector, a constant-velocity factor with the same process noise, the assigned
position measurement and the same birth prior; the outputs are then the smoother's, and
``smoothed_`` holds each track's smoothed position and velocity ``lag_s`` ago (its other
fields, such as state and facing, are the track's current ones). The model is linear-Gaussian,
so the smoother's estimate of the *newest* state is the Kalman filter's (the same
posterior): smoothing only improves estimates it may revise afterwards, i.e. with latency.
Measured by ``python bench/smoother.py`` (30 s of the simulated 10-person default shop,
twelve Kinect v2, real detectors; one update per 30 fps time step, all sensors batched):

==============================  ==========  ======================  ======================
estimate                         RMSE (m)    ms per update p50 (p99) usable
==============================  ==========  ======================  ======================
Kalman (numpy), the default      0.0165      0.48 (0.68)             real time
gtsam iSAM2, newest state        0.0165      1.54 (2.28)             batched updates only
gtsam batch, newest state        0.0165      5.0 (19)                no
gtsam, state 0.3 s ago           0.0125      as above                offline, 0.3 s late
==============================  ==========  ======================  ======================

gtsam times include the Kalman filter, which still gates. The gtsam newest-state estimates
equal the Kalman ones to 3e-9 m (``max_newest_difference_m``), so for real time gtsam adds
only cost: 3.2x the filter's for iSAM2 (``ratio_isam2_vs_kalman_p50``). The lagged
estimates are 25 % more accurate but 0.3 s late. So the real-time default
is the Kalman filter; the gtsam smoother serves offline exports that can afford the lag.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from netrobot.geometry import wrap_angle
from netrobot.perception.types import Detection, TrackEstimate, TrackState

F64 = NDArray[np.float64]
SmootherKind = Literal["kalman", "gtsam"]
GtsamSolver = Literal["batch", "isam2"]

TENTATIVE, CONFIRMED, LOST = 0, 1, 2
_STATE_NAMES: tuple[TrackState, ...] = ("tentative", "confirmed", "lost")
_NO_GATE = 1e9


@dataclass(frozen=True, slots=True)
class TrackedPerson(TrackEstimate):
    """A :class:`TrackEstimate` plus the derived motion fields the ATC layout needs."""

    speed_mps: float = 0.0
    motion_angle_rad: float = 0.0
    """``atan2(vy, vx)`` while moving; the last such value (or the facing) when standing."""


def _inv2(m: F64) -> tuple[F64, F64]:
    """Inverse and determinant of a stack of 2x2 matrices (closed form: no LAPACK calls)."""
    a, b, c, d = m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1]
    det = a * d - b * c
    inv = np.empty_like(m)
    inv[..., 0, 0] = d / det
    inv[..., 0, 1] = -b / det
    inv[..., 1, 0] = -c / det
    inv[..., 1, 1] = a / det
    return inv, det


def _transition(dt: float, q: float) -> tuple[F64, F64]:
    """Constant-velocity transition and continuous white-acceleration noise for ``dt``."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    a, b, c = q * dt**3 / 3, q * dt**2 / 2, q * dt
    qm = np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
    return f, qm


def _group(
    dist: F64, sid: NDArray[np.int64], radius: float
) -> tuple[NDArray[np.intp], int]:
    """Label detections of one person alike: groups of detections from different sensors,
    every pair in a group closer than ``radius``. Returns the labels (0..k-1) and k.

    Fast path: the connected components of the "close, other sensor" graph. A component
    that holds two detections of one sensor, or two far apart, is split again greedily,
    closest pairs first (complete linkage, at most one detection per sensor)."""
    m = len(sid)
    close = (dist < radius) & (sid[:, None] != sid[None, :])
    if not close.any():
        return np.arange(m), m
    lab = np.arange(m)
    while True:  # connected components by min-label propagation (tiny graphs)
        new = np.minimum(lab, np.where(close, lab[None, :], m).min(axis=1))
        if np.array_equal(new, lab):
            break
        lab = new
    _, lab = np.unique(lab, return_inverse=True)
    n_comp = int(lab.max()) + 1
    same = lab[:, None] == lab[None, :]
    width = len(np.unique(sid))
    codes = np.unique(lab * width + np.searchsorted(np.unique(sid), sid), return_counts=True)
    bad = set((codes[0][codes[1] > 1] // width).tolist())
    bad.update(lab[np.nonzero(same & (dist >= radius))[0]].tolist())
    if not bad:
        return lab.astype(np.intp), n_comp
    label = lab.tolist()
    next_label = n_comp
    d = dist.tolist()
    for comp in bad:
        idx = np.nonzero(lab == comp)[0].tolist()
        members: dict[int, list[int]] = {}
        sensors: dict[int, set[int]] = {}
        for i in idx:
            label[i] = next_label
            members[next_label], sensors[next_label] = [i], {int(sid[i])}
            next_label += 1
        pairs = sorted(((d[i][j], i, j) for n, i in enumerate(idx) for j in idx[n + 1:]
                        if close[i, j]))
        for _, i, j in pairs:
            a, b = label[i], label[j]
            if a == b or sensors[a] & sensors[b]:
                continue
            if any(d[u][v] >= radius for u in members[a] for v in members[b]):
                continue
            for u in members[b]:
                label[u] = a
            members[a] += members.pop(b)
            sensors[a] |= sensors.pop(b)
    _, dense = np.unique(np.array(label), return_inverse=True)
    return dense.astype(np.intp), int(dense.max()) + 1


def _hungarian(
    cost: F64, ok: NDArray[np.bool_], rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The optimal assignment of ``rows`` to ``cols`` among the gated pairs."""
    if len(rows) == 0 or len(cols) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    sub_ok = ok[np.ix_(rows, cols)]
    if not sub_ok.any():
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    if (sub_ok.sum(axis=0) <= 1).all() and (sub_ok.sum(axis=1) <= 1).all():
        r, c = np.nonzero(sub_ok)  # no competition: the common case, no optimisation needed
        return rows[r], cols[c]
    r, c = linear_sum_assignment(cost[np.ix_(rows, cols)])
    keep = sub_ok[r, c]
    return rows[r[keep]], cols[c[keep]]


@dataclass(frozen=True, slots=True)
class _Fused:
    """Detections of one step after merging overlaps (k rows)."""

    z: F64  # (k, 2)
    r: F64  # (k, 2, 2)
    lag_s: F64  # (k,) seconds the detection is older than the update stamp
    height: F64  # (k,)
    axis: F64  # (k,) body axis mod pi, NaN when unknown


class Tracker:
    """Streaming multi-target tracker (see the module docstring for the algorithm).

    Parameters (SI units; the defaults are tuned on the simulated shop at 30 fps):

    - fusion: ``merge_radius_m``; every detection's variances are floored at
      ``min_sigma_m**2``, and its capture-time lag behind the update stamp clipped to
      ``max_lag_s``; calls less than ``same_instant_s`` after the last are at its stamp.
    - motion model: ``sigma_accel`` (white-acceleration density, m/s^1.5), raised by up to
      ``max_noise_boost`` x while the normalised innovations (running mean, weight
      ``adapt_alpha``) exceed 2; ``coast_sigma_accel`` once unseen for ``coast_after_s``;
      ``coast_tau_s`` velocity decay of lost tracks; ``init_speed_sigma`` for new tracks.
    - gating: ``gate_chi2``, ``min_gate_m``; Euclidean ``gate_m`` growing at
      ``max_speed_mps`` with the time unseen, up to ``max_gate_m``.
    - life cycle: ``confirm_hits``, ``hit_interval_s``, ``tentative_timeout_s``,
      ``lost_after_s``, ``delete_after_s``, ``min_separation_m``.
    - outputs: ``moving_speed_mps``, ``motion_full_speed_mps`` (motion angle),
      ``facing_walk_speed_mps``, ``facing_alpha`` (facing), ``height_alpha``,
      ``label_radius_m``, ``agent_clear_m``.
    - ``exits`` (x, y of the doors, m) and ``exit_radius_m``: where a lost track is gone.
    - ``smoother``: ``"kalman"`` or ``"gtsam"`` (with ``lag_s`` and ``gtsam_solver``
      ``"isam2"`` or ``"batch"``).

    State lives in the attributes ending in ``_``: one row per track, in id order, in ``x_``
    (x, y, vx, vy), ``p_`` (4x4 covariance) and parallel arrays for the bookkeeping;
    ``labels_`` maps a known pose's name to its track id. Not thread-safe.
    """

    def __init__(
        self,
        *,
        merge_radius_m: float = 0.25,
        min_sigma_m: float = 0.005,
        max_lag_s: float = 0.2,
        same_instant_s: float = 0.005,
        sigma_accel: float = 0.15,
        coast_sigma_accel: float = 1.0,
        coast_after_s: float = 0.07,
        adapt_alpha: float = 0.2,
        max_noise_boost: float = 25.0,
        gate_chi2: float = 9.21,
        gate_m: float = 0.5,
        min_gate_m: float = 0.15,
        max_gate_m: float = 1.5,
        max_speed_mps: float = 2.0,
        init_speed_sigma: float = 1.0,
        confirm_hits: int = 3,
        tentative_timeout_s: float = 0.05,
        hit_interval_s: float = 0.02,
        lost_after_s: float = 0.2,
        delete_after_s: float = 2.0,
        coast_tau_s: float = 1.0,
        min_separation_m: float = 0.3,
        moving_speed_mps: float = 0.1,
        motion_full_speed_mps: float = 0.5,
        facing_walk_speed_mps: float = 0.3,
        facing_alpha: float = 0.5,
        height_alpha: float = 0.1,
        label_radius_m: float = 0.5,
        agent_clear_m: float = 1.0,
        smoother: SmootherKind = "kalman",
        lag_s: float = 0.3,
        gtsam_solver: GtsamSolver = "isam2",
        exits: Sequence[tuple[float, float]] = (),
        exit_radius_m: float = 0.6,
    ) -> None:
        if smoother not in ("kalman", "gtsam"):
            raise ValueError(f"smoother must be 'kalman' or 'gtsam', not {smoother!r}")
        self.merge_radius_m = merge_radius_m
        self.min_sigma_m = min_sigma_m
        self.max_lag_s = max_lag_s
        self.same_instant_s = same_instant_s
        self.sigma_accel = sigma_accel
        self.coast_sigma_accel = coast_sigma_accel
        self.coast_after_s = coast_after_s
        self.adapt_alpha = adapt_alpha
        self.max_noise_boost = max_noise_boost
        self.gate_chi2 = gate_chi2
        self.gate_m = gate_m
        self.min_gate_m = min_gate_m
        self.max_gate_m = max_gate_m
        self.max_speed_mps = max_speed_mps
        self.init_speed_sigma = init_speed_sigma
        self.confirm_hits = confirm_hits
        self.tentative_timeout_s = tentative_timeout_s
        self.hit_interval_s = hit_interval_s
        self.lost_after_s = lost_after_s
        self.delete_after_s = delete_after_s
        self.coast_tau_s = coast_tau_s
        self.min_separation_m = min_separation_m
        self.moving_speed_mps = moving_speed_mps
        self.motion_full_speed_mps = motion_full_speed_mps
        self.facing_walk_speed_mps = facing_walk_speed_mps
        self.facing_alpha = facing_alpha
        self.height_alpha = height_alpha
        self.label_radius_m = label_radius_m
        self.agent_clear_m = agent_clear_m
        self.smoother = smoother
        self.lag_s = lag_s
        self.gtsam_solver = gtsam_solver
        self.exits = np.asarray(exits, dtype=float).reshape(-1, 2)
        self.exit_radius_m = exit_radius_m
        self.reset()

    TUNED_HZ = 30.0
    """The sensor frame rate the timing defaults are tuned for."""

    @classmethod
    def for_frame_rate(cls, rate_hz: float, **params: Any) -> Tracker:
        """A tracker for sensors at ``rate_hz`` (below :data:`TUNED_HZ`): the time-outs that
        count missed frames (tentative, coasting, lost) stretched to the same frame counts."""
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, not {rate_hz!r}")
        k = max(1.0, cls.TUNED_HZ / rate_hz)
        for name, default in (("tentative_timeout_s", 0.05), ("coast_after_s", 0.07),
                              ("lost_after_s", 0.2)):
            params.setdefault(name, default * k)
        return cls(**params)

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every track (ids restart at 1)."""
        self.x_: F64 = np.zeros((0, 4))
        self.p_: F64 = np.zeros((0, 4, 4))
        self.ids_: NDArray[np.int64] = np.zeros(0, np.int64)
        self.status_: NDArray[np.int8] = np.zeros(0, np.int8)
        self.hits_: NDArray[np.int64] = np.zeros(0, np.int64)
        self.last_hit_ns_: NDArray[np.int64] = np.zeros(0, np.int64)
        self.last_count_ns_: NDArray[np.int64] = np.zeros(0, np.int64)  # last hit counted
        self.height_: F64 = np.zeros(0)
        self.nis_: F64 = np.zeros(0)  # running mean of the normalised innovations squared
        self.motion_angle_: F64 = np.zeros(0)  # NaN until the track first moves
        self.facing_: F64 = np.zeros(0)  # NaN until resolved
        self.labels_: dict[str, int] = {}
        self.sensor_codes_: dict[str, int] = {}
        self.stamp_ns_: int | None = None
        self.next_id_ = 1
        self.smoothed_: list[TrackedPerson] = []
        self._window = (
            _GtsamWindow(self.lag_s, self.gtsam_solver) if self.smoother == "gtsam" else None
        )

    @property
    def n_tracks(self) -> int:
        return len(self.ids_)

    def _keep(self, mask: NDArray[np.bool_]) -> None:
        for name in ("x_", "p_", "ids_", "status_", "hits_", "last_hit_ns_", "last_count_ns_",
                     "height_", "nis_", "motion_angle_", "facing_"):
            setattr(self, name, getattr(self, name)[mask])

    # -- the step --------------------------------------------------------------------------
    def update(
        self,
        detections: Sequence[Detection],
        stamp_ns: int,
        *,
        known_poses: Mapping[str, tuple[float, float]] | None = None,
    ) -> list[TrackedPerson]:
        """Advance to ``stamp_ns`` with the detections seen around it; every track out.

        A stamp older than the last one, or newer by less than ``same_instant_s``, is
        processed at the last stamp (its detections moved along their track's velocity by
        the difference): late frames do no harm, and the frames of unsynchronised sensors a
        few ms apart do not each advance the model by a sliver of time.
        """
        if self.stamp_ns_ is None:
            self.stamp_ns_ = stamp_ns
        if stamp_ns < self.stamp_ns_ + self.same_instant_s * 1e9:
            stamp_ns = self.stamp_ns_
        dt = (stamp_ns - self.stamp_ns_) * 1e-9
        self.stamp_ns_ = stamp_ns

        decay, q = self._predict(dt, stamp_ns)
        fused = self._fuse(detections, stamp_ns)
        rows, cols, zmeas, innov, s, d2 = self._associate(fused, stamp_ns)
        old = self.n_tracks
        self._correct(rows, cols, innov, s, d2, fused, stamp_ns)
        self._birth(fused, cols, stamp_ns, known_poses or {})
        self._follow_known(known_poses or {}, stamp_ns)
        alive = self._age(stamp_ns)
        if self._window is not None:
            self._smooth(dt, decay, q, old, rows, cols, zmeas, fused, alive, stamp_ns)
        self._keep(alive)
        if known_poses:
            self._label(known_poses)
        live = set(self.ids_.tolist())
        self.labels_ = {k: v for k, v in self.labels_.items() if v in live}
        return self._estimates(stamp_ns)

    def _predict(self, dt: float, stamp_ns: int) -> tuple[F64, F64]:
        """Kalman predict of every track; returns each track's velocity decay factor and
        process noise density (larger for tracks not seen for a while: unseen, people
        change their motion as they like)."""
        n = self.n_tracks
        decay = np.ones(n)
        # innovations larger than the model expects (E[d^2] = 2) mean a manoeuvre: follow it
        boost = np.clip(self.nis_ / 2.0, 1.0, self.max_noise_boost)
        q = self.sigma_accel**2 * boost
        if n == 0 or dt <= 0:
            return decay, q
        q[(stamp_ns - self.last_hit_ns_) * 1e-9 > self.coast_after_s] = self.coast_sigma_accel**2
        f, unit = _transition(dt, 1.0)
        self.x_ = self.x_ @ f.T
        self.p_ = f @ self.p_ @ f.T + q[:, None, None] * unit
        lost = self.status_ == LOST
        if lost.any():
            d = math.exp(-dt / self.coast_tau_s)
            decay[lost] = d
            self.x_[lost, 2:] *= d
            self.p_[lost, 2:, :] *= d
            self.p_[lost, :, 2:] *= d
        return decay, q

    def _fuse(self, detections: Sequence[Detection], stamp_ns: int) -> _Fused:
        """Merge what different sensors saw of the same person (see step 1)."""
        m = len(detections)
        if m == 0:
            e = np.zeros(0)
            return _Fused(np.zeros((0, 2)), np.zeros((0, 2, 2)), e, e, e)
        nan = math.nan
        table = np.array(
            [
                (d.x, d.y, *d.covariance, (stamp_ns - d.stamp_ns) * 1e-9, d.head_height_m,
                 nan if d.orientation_rad is None else d.orientation_rad)
                for d in detections
            ],
            dtype=np.float64,
        )
        good = np.isfinite(table[:, :7]).all(axis=1)
        if not good.all():  # no position, covariance or time: ignored
            detections = [d for d, ok in zip(detections, good.tolist(), strict=True) if ok]
            table, m = table[good], int(good.sum())
            if m == 0:
                return self._fuse([], stamp_ns)
        # a valid covariance: variances at least min_sigma_m^2 (a detector's over-confidence
        # must not freeze a track), symmetric, positive definite
        floor = self.min_sigma_m**2
        table[:, 2] = np.maximum(table[:, 2], floor)
        table[:, 5] = np.maximum(table[:, 5], floor)
        bound = 0.99 * np.sqrt(table[:, 2] * table[:, 5])
        table[:, 3] = table[:, 4] = np.clip(0.5 * (table[:, 3] + table[:, 4]), -bound, bound)
        table[:, 6] = np.clip(table[:, 6], -self.max_lag_s, self.max_lag_s)
        z, r = table[:, 0:2], table[:, 2:6].reshape(m, 2, 2)
        lag, height, axis = table[:, 6], table[:, 7], table[:, 8]
        if m == 1:
            return _Fused(z, r, lag, height, axis)
        diff = z[:, None, :] - z[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        codes = self.sensor_codes_
        sid = np.array([codes.setdefault(d.sensor_id, len(codes)) for d in detections])
        lab, k = _group(dist, sid, self.merge_radius_m)
        if k == m:
            return _Fused(z, r, lag, height, axis)
        rinv, _ = _inv2(r)
        info = np.empty((k, 2, 2))
        for a, b in ((0, 0), (0, 1), (1, 0), (1, 1)):
            info[:, a, b] = np.bincount(lab, weights=rinv[:, a, b], minlength=k)
        rz = np.einsum("nij,nj->ni", rinv, z)
        iz = np.stack([np.bincount(lab, weights=rz[:, a], minlength=k) for a in (0, 1)], axis=1)
        cov, _ = _inv2(info)
        fz = np.einsum("nij,nj->ni", cov, iz)
        count = np.bincount(lab, minlength=k).astype(np.float64)
        flag = np.bincount(lab, weights=lag, minlength=k) / count
        fh = np.bincount(lab, weights=height, minlength=k) / count
        known = ~np.isnan(axis)
        c = np.bincount(lab[known], weights=np.cos(2 * axis[known]), minlength=k)
        s = np.bincount(lab[known], weights=np.sin(2 * axis[known]), minlength=k)
        n_ax = np.bincount(lab[known], minlength=k)
        fax = np.where(n_ax > 0, 0.5 * np.arctan2(s, c), np.nan)
        return _Fused(fz, cov, flag, fh, fax)

    def _associate(
        self, fused: _Fused, stamp_ns: int
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], F64, F64, F64, F64]:
        """Gated Hungarian assignment, seen tracks first and lost ones on what is left (a
        lost track's wide gate must not take a detection from a track that follows it);
        returns track rows, detection columns, the assigned measurements (each moved forward
        by its lag along the track's velocity), their innovations, innovation covariances
        and squared Mahalanobis distances."""
        n, k = self.n_tracks, len(fused.z)
        empty = np.zeros(0, np.intp)
        none = empty, empty, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0)
        if n == 0 or k == 0:
            return none
        # z + v * lag: a detection captured before the stamp, carried forward to it
        zz = fused.z[None, :, :] + self.x_[:, None, 2:] * fused.lag_s[None, :, None]
        innov = zz - self.x_[:, None, :2]
        s = self.p_[:, None, :2, :2] + fused.r[None, :, :, :]
        sinv, det = _inv2(s)
        dx, dy = innov[..., 0], innov[..., 1]
        d2 = (sinv[..., 0, 0] * dx * dx + (sinv[..., 0, 1] + sinv[..., 1, 0]) * dx * dy
              + sinv[..., 1, 1] * dy * dy)
        since = (stamp_ns - self.last_hit_ns_) * 1e-9
        gate_m = np.minimum(self.gate_m + self.max_speed_mps * since, self.max_gate_m)
        e2 = dx * dx + dy * dy
        ok = ((d2 < self.gate_chi2) | (e2 < self.min_gate_m**2)) & (e2 < gate_m[:, None] ** 2)
        if not ok.any():
            return none
        cost = np.where(ok, d2 + np.log(det), _NO_GATE)
        lost = self.status_ == LOST
        rows, cols = _hungarian(cost, ok, np.nonzero(~lost)[0], np.arange(k))
        if lost.any():
            free = np.setdiff1d(np.arange(k), cols)
            # a blob on top of a seen track is a split view of that person, not a lost one
            free = free[~self._near_seen(fused.z[free])]
            more_rows, more_cols = _hungarian(cost, ok, np.nonzero(lost)[0], free)
            rows, cols = np.concatenate([rows, more_rows]), np.concatenate([cols, more_cols])
        return rows, cols, zz[rows, cols], innov[rows, cols], s[rows, cols], d2[rows, cols]

    def _correct(
        self,
        rows: NDArray[np.intp],
        cols: NDArray[np.intp],
        innov: F64,
        s: F64,
        d2: F64,
        fused: _Fused,
        stamp_ns: int,
    ) -> None:
        """Kalman update of the assigned tracks and their bookkeeping."""
        if len(rows) == 0:
            return
        self.nis_[rows] += self.adapt_alpha * (d2 - self.nis_[rows])
        p = self.p_[rows]
        sinv, _ = _inv2(s)
        gain = p[:, :, :2] @ sinv  # (a, 4, 2)
        self.x_[rows] += np.einsum("aij,aj->ai", gain, innov)
        p = p - gain @ s @ gain.transpose(0, 2, 1)
        self.p_[rows] = 0.5 * (p + p.transpose(0, 2, 1))
        # frames of several sensors at one instant (one call each) are one hit, not several
        fresh = rows[(stamp_ns - self.last_count_ns_[rows]) * 1e-9 >= self.hit_interval_s]
        self.hits_[fresh] += 1
        self.last_count_ns_[fresh] = stamp_ns
        self.last_hit_ns_[rows] = stamp_ns
        status = self.status_[rows]
        ready = self.hits_[rows] >= self.confirm_hits
        promote = (status == LOST) | ((status == TENTATIVE) & ready)
        self.status_[rows[promote]] = CONFIRMED
        h, cur = fused.height[cols], self.height_[rows]
        self.height_[rows] = np.where(
            np.isnan(cur), h, np.where(np.isnan(h), cur, cur + self.height_alpha * (h - cur)))
        axis = fused.axis[cols]
        for row, ax in zip(rows[~np.isnan(axis)].tolist(), axis[~np.isnan(axis)].tolist(),
                           strict=True):
            self._face(row, ax)

    def _face(self, row: int, axis: float) -> None:
        """Resolve the body axis' pi ambiguity and smooth the facing (step 5)."""
        vx, vy = self.x_[row, 2], self.x_[row, 3]
        previous = self.facing_[row]
        sigma_v = math.sqrt(0.5 * (self.p_[row, 2, 2] + self.p_[row, 3, 3]))
        if math.hypot(vx, vy) > max(self.facing_walk_speed_mps, 3 * sigma_v):
            ref = math.atan2(vy, vx)
        elif not math.isnan(previous):
            ref = previous
        else:
            return  # standing and never resolved: front and back look the same
        cand = axis if abs(wrap_angle(axis - ref)) <= math.pi / 2 else wrap_angle(axis + math.pi)
        if math.isnan(previous):
            self.facing_[row] = cand
        else:
            turn = wrap_angle(cand - previous)
            self.facing_[row] = wrap_angle(previous + self.facing_alpha * turn)

    def _near_seen(self, points: F64) -> NDArray[np.bool_]:
        """Which points lie within ``min_separation_m`` of a seen (not lost) track."""
        seen = self.x_[self.status_ != LOST, :2]
        if len(seen) == 0 or len(points) == 0:
            return np.zeros(len(points), bool)
        d = points[:, None, :] - seen[None, :, :]
        return (d[..., 0] ** 2 + d[..., 1] ** 2 < self.min_separation_m**2).any(axis=1)

    def _labelled_rows(self, poses: Mapping[str, tuple[float, float]]
                       ) -> list[tuple[int, float, float]]:
        """(row, x, y) of every known pose whose name labels a track within ``max_gate_m``
        of it (a pose farther away is a relocalised robot: its old track is left to die)."""
        out = []
        for name, (px, py) in poses.items():
            tid = self.labels_.get(name)
            row = np.nonzero(self.ids_ == tid)[0] if tid is not None else []
            if len(row) and math.hypot(self.x_[row[0], 0] - px,
                                       self.x_[row[0], 1] - py) <= self.max_gate_m:
                out.append((int(row[0]), px, py))
        return out

    def _follow_known(self, poses: Mapping[str, tuple[float, float]], stamp_ns: int) -> None:
        """A self-localised agent's track is where it says it is: its pose is a measurement
        better than any detection (a robot moving in steps would otherwise outrun the gate,
        leave its track coasting and be born again under new ids)."""
        for row, px, py in self._labelled_rows(poses):
            self.x_[row, :2] = (px, py)
            self.last_hit_ns_[row] = stamp_ns
            if self.status_[row] == LOST:
                self.status_[row] = CONFIRMED

    def _birth(self, fused: _Fused, cols: NDArray[np.intp], stamp_ns: int,
               poses: Mapping[str, tuple[float, float]]) -> int:
        """Tentative tracks for unassigned detections not on top of a seen (not lost) track,
        nor within ``agent_clear_m`` of an agent that has its track."""
        k = len(fused.z)
        free = np.ones(k, bool)
        free[cols] = False
        new = np.nonzero(free)[0]
        if len(new) == 0:
            return 0
        new = new[~self._near_seen(fused.z[new])]
        for _, px, py in self._labelled_rows(poses):
            new = new[np.hypot(fused.z[new, 0] - px, fused.z[new, 1] - py) > self.agent_clear_m]
        # two new detections closer than min_separation_m: only the first is born
        taken: list[int] = []
        for j in new.tolist():
            if all(np.hypot(*(fused.z[j] - fused.z[t])) >= self.min_separation_m for t in taken):
                taken.append(j)
        b = len(taken)
        if b == 0:
            return 0
        idx = np.array(taken)
        x = np.zeros((b, 4))
        x[:, :2] = fused.z[idx]
        p = np.zeros((b, 4, 4))
        p[:, :2, :2] = fused.r[idx]
        p[:, 2, 2] = p[:, 3, 3] = self.init_speed_sigma**2
        self.x_ = np.concatenate([self.x_, x])
        self.p_ = np.concatenate([self.p_, p])
        self.ids_ = np.concatenate([self.ids_, np.arange(self.next_id_, self.next_id_ + b)])
        self.next_id_ += b
        self.status_ = np.concatenate([self.status_, np.full(b, TENTATIVE, np.int8)])
        self.hits_ = np.concatenate([self.hits_, np.ones(b, np.int64)])
        stamps = np.full(b, stamp_ns, np.int64)
        self.last_hit_ns_ = np.concatenate([self.last_hit_ns_, stamps])
        self.last_count_ns_ = np.concatenate([self.last_count_ns_, stamps])
        self.height_ = np.concatenate([self.height_, fused.height[idx]])
        self.nis_ = np.concatenate([self.nis_, np.full(b, 2.0)])
        self.motion_angle_ = np.concatenate([self.motion_angle_, np.full(b, np.nan)])
        self.facing_ = np.concatenate([self.facing_, np.full(b, np.nan)])
        return b

    def _age(self, stamp_ns: int) -> NDArray[np.bool_]:
        """Confirmed -> lost -> deleted, tentative -> deleted; returns the rows to keep."""
        since = (stamp_ns - self.last_hit_ns_) * 1e-9
        status = self.status_
        self.status_[(status == CONFIRMED) & (since > self.lost_after_s)] = LOST
        # a coasting track that a seen track walks over has lost its person: two heads are
        # never that close (in the simulator: someone left by the door where the next goes)
        coasting = np.nonzero((status == CONFIRMED) & (since > self.coast_after_s))[0]
        seen = np.nonzero(since <= 0)[0]
        if len(coasting) and len(seen):
            d = self.x_[coasting, None, :2] - self.x_[None, seen, :2]
            near = (d[..., 0] ** 2 + d[..., 1] ** 2 < self.min_separation_m**2).any(axis=1)
            self.status_[coasting[near]] = LOST
        dead = ((status == TENTATIVE) & (since > self.tentative_timeout_s)) | (
            (status == LOST) & (since > self.lost_after_s + self.delete_after_s)
        )
        if len(self.exits):
            d = self.x_[:, None, :2] - self.exits[None, :, :]
            gone = (d[..., 0] ** 2 + d[..., 1] ** 2 <= self.exit_radius_m**2).any(axis=1)
            dead |= (status == LOST) & gone
        return ~dead

    def _label(self, poses: Mapping[str, tuple[float, float]]) -> None:
        """Give each self-published pose's name to the nearest track (sticky, step 5)."""
        if self.n_tracks == 0:
            return
        for name, (px, py) in poses.items():
            dist = np.hypot(self.x_[:, 0] - px, self.x_[:, 1] - py)
            current = self.labels_.get(name)
            if current is not None:
                row = np.nonzero(self.ids_ == current)[0]
                if len(row) and dist[row[0]] <= self.label_radius_m:
                    continue
            others = {v for k, v in self.labels_.items() if k != name}
            order = np.argsort(dist)
            for row in order.tolist():
                if dist[row] > self.label_radius_m:
                    break
                if int(self.ids_[row]) not in others:
                    self.labels_[name] = int(self.ids_[row])
                    break

    def _estimates(self, stamp_ns: int) -> list[TrackedPerson]:
        x = self.x_ if self._window is None else self._window.current(self.ids_, self.x_)
        speed = np.hypot(x[:, 2], x[:, 3])
        sigma_v = np.sqrt(0.5 * (self.p_[:, 2, 2] + self.p_[:, 3, 3]))
        moving = speed > np.maximum(self.moving_speed_mps, 2 * sigma_v)  # not a new track's guess
        if moving.any():
            # walking: the velocity's direction; slower, only a step towards it, as the
            # direction of a small velocity estimate is mostly noise (a stop keeps the walk's)
            new = np.arctan2(x[moving, 3], x[moving, 2])
            old = self.motion_angle_[moving]
            w = np.minimum(1.0, speed[moving] / self.motion_full_speed_mps) ** 2
            step = np.where(np.isnan(old), new, old + w * (np.mod(new - old + np.pi, 2 * np.pi)
                                                           - np.pi))
            self.motion_angle_[moving] = np.mod(step + np.pi, 2 * np.pi) - np.pi
        by_id = {v: k for k, v in self.labels_.items()}
        # rows are in id order: births are appended with increasing ids
        out = self._rows(list(range(self.n_tracks)), x, speed, [stamp_ns] * self.n_tracks, by_id)
        if self._window is not None:
            lagged = self._window.lagged(self.ids_, stamp_ns)
            xs = np.array([s for _, _, s in lagged]).reshape(-1, 4)
            self.smoothed_ = self._rows([r for r, _, _ in lagged], xs, np.hypot(xs[:, 2], xs[:, 3]),
                                        [t for _, t, _ in lagged], by_id)
        return out

    def _rows(self, rows: list[int], x: F64, speed: F64, stamps: list[int],
              by_id: dict[int, str]) -> list[TrackedPerson]:
        """Output records of ``rows`` (states ``x`` and speeds in the same order)."""
        ids = self.ids_[rows].tolist()
        state = self.status_[rows].tolist()
        height = self.height_[rows].tolist()
        facing = self.facing_[rows].tolist()
        motion = self.motion_angle_[rows].tolist()
        out = []
        for n, (px, py, vx, vy) in enumerate(x.tolist()):
            f, m = facing[n], motion[n]
            if m != m:  # never moved: the facing if known, else 0
                m = 0.0 if f != f else f
            out.append(TrackedPerson(ids[n], stamps[n], px, py, vx, vy, height[n],
                                     _STATE_NAMES[state[n]], None if f != f else f,
                                     by_id.get(ids[n]), float(speed[n]), m))
        return out

    # -- gtsam -----------------------------------------------------------------------------
    def _smooth(
        self,
        dt: float,
        decay: F64,
        q: F64,
        old: int,
        rows: NDArray[np.intp],
        cols: NDArray[np.intp],
        zmeas: F64,
        fused: _Fused,
        alive: NDArray[np.bool_],
        stamp_ns: int,
    ) -> None:
        """Feed this step's factors for the surviving tracks to the gtsam window."""
        assert self._window is not None
        f, unit = _transition(dt, 1.0)
        z_of = {r: (zmeas[n], fused.r[c])
                for n, (r, c) in enumerate(zip(rows.tolist(), cols.tolist(), strict=True))}
        steps: list[_Step] = []
        for row in range(self.n_tracks):
            if not alive[row]:
                continue
            tid = int(self.ids_[row])
            if row >= old:
                prior_p = self.p_[row].copy()
                steps.append(_Step(tid, self.x_[row].copy(), None, None, (self.x_[row], prior_p),
                                   None))
                continue
            dmat = np.diag([1.0, 1.0, decay[row], decay[row]])
            steps.append(_Step(tid, self.x_[row].copy(), dmat @ f, dmat @ (q[row] * unit) @ dmat,
                               None, z_of.get(row)))
        self._window.step(steps, stamp_ns, dt)


@dataclass(slots=True)
class _Step:
    """One track's new factors for the gtsam window in one update."""

    track_id: int
    guess: F64
    f: F64 | None
    q: F64 | None
    prior: tuple[F64, F64] | None
    measurement: tuple[F64, F64] | None


class _GtsamWindow:
    """The tracks' states in one gtsam fixed-lag smoother (state vector x, y, vx, vy).

    The model is linear, so each factor is a whitened :class:`gtsam.JacobianFactor` on the
    state vectors wrapped in a :class:`gtsam.LinearContainerFactor` linearised at zero:
    exact, and evaluated in C++ (a Python ``CustomFactor`` would call back into Python for
    every factor at every iteration).
    """

    def __init__(self, lag_s: float, solver: GtsamSolver) -> None:
        import gtsam  # optional dependency: only the gtsam smoother needs it

        self._g: Any = gtsam
        self.lag_s = lag_s
        if solver == "batch":
            # a margin so the state exactly lag_s old is still in the window
            self._smoother: Any = gtsam.BatchFixedLagSmoother(lag_s + 0.1)
        elif solver == "isam2":
            self._smoother = gtsam.IncrementalFixedLagSmoother(lag_s + 0.1, gtsam.ISAM2Params())
        else:
            raise ValueError(f"gtsam_solver must be 'batch' or 'isam2', not {solver!r}")
        self._unit = {n: gtsam.noiseModel.Unit.Create(n) for n in (2, 4)}
        self._keys: dict[int, deque[tuple[int, int]]] = {}
        self._next_key = 0
        self._t0: int | None = None
        self._estimate: Any = None

    def _linear(self, keys: list[int], blocks: list[F64], b: F64, cov: F64) -> Any:
        """A whitened linear factor sum(A_i x_i) = b + N(0, cov), as a nonlinear factor."""
        g = self._g
        w = np.linalg.inv(np.linalg.cholesky(cov))
        wb = w @ b
        unit = self._unit[len(b)]
        if len(keys) == 1:
            jf = g.JacobianFactor(keys[0], w @ blocks[0], wb, unit)
        else:
            jf = g.JacobianFactor(keys[0], w @ blocks[0], keys[1], w @ blocks[1], wb, unit)
        zero = g.Values()
        for key in keys:
            zero.insert(key, np.zeros(4))
        return g.LinearContainerFactor(jf, zero)

    def step(self, steps: list[_Step], stamp_ns: int, dt: float) -> None:
        g = self._g
        if self._t0 is None:
            self._t0 = stamp_ns
        t = (stamp_ns - self._t0) * 1e-9
        graph, values, stamps = g.NonlinearFactorGraph(), g.Values(), {}
        h = np.hstack([np.eye(2), np.zeros((2, 2))])
        live = set()
        for st in steps:
            live.add(st.track_id)
            history = self._keys.setdefault(st.track_id, deque())
            if st.prior is None and history and dt <= 1e-6:
                key = history[-1][1]  # same instant: another measurement of the same state
            else:
                key = self._next_key
                self._next_key += 1
                values.insert(key, st.guess)
                if st.prior is not None:
                    graph.add(self._linear([key], [np.eye(4)], st.prior[0], st.prior[1]))
                else:
                    assert st.f is not None and st.q is not None
                    prev = history[-1][1]
                    graph.add(self._linear([prev, key], [-st.f, np.eye(4)], np.zeros(4), st.q))
                history.append((stamp_ns, key))
            stamps[key] = t
            if st.measurement is not None:
                graph.add(self._linear([key], [h], st.measurement[0], st.measurement[1]))
        for tid in list(self._keys):
            if tid not in live:
                del self._keys[tid]
        horizon = stamp_ns - int(self.lag_s * 1e9)
        for history in self._keys.values():
            while len(history) > 1 and history[1][0] <= horizon:
                history.popleft()  # keep the newest key at or before the lag horizon
        self._smoother.update(graph, values, stamps)
        self._estimate = self._smoother.calculateEstimate()

    def current(self, ids: NDArray[np.int64], fallback: F64) -> F64:
        """The smoother's estimate of each track's newest state (rows as ``ids``)."""
        out = fallback.copy()
        for row, tid in enumerate(ids.tolist()):
            history = self._keys.get(tid)
            if history:
                out[row] = self._estimate.atVector(history[-1][1])
        return out

    def lagged(self, ids: NDArray[np.int64], stamp_ns: int) -> list[tuple[int, int, F64]]:
        """(row, stamp, state) of each track ``lag_s`` ago, for tracks that old."""
        horizon = stamp_ns - int(self.lag_s * 1e9)
        out = []
        for row, tid in enumerate(ids.tolist()):
            history = self._keys.get(tid)
            if history and history[0][0] <= horizon and self._estimate.exists(history[0][1]):
                out.append((row, history[0][0], self._estimate.atVector(history[0][1])))
        return out
