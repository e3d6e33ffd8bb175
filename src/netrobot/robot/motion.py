"""Robot locomotion as pure step functions: a global planner on the floor grid and a local
dynamic-window controller that keeps clear of tracked people.

* **Global planner**: A* plus string-pulling on the shop's :class:`FloorGrid` (grown by the
  robot's radius), via :func:`netrobot.shop.navigation.plan_path`. People standing on the
  way are cut out of the grid (discs of :attr:`Navigator.person_block_m`) when the path
  passes near them, so the robot plans around a customer rather than pushing at them.
* **Local controller**: a dynamic window approach (Fox, Burgard & Thrun 1997) for a unicycle.
  Every step samples ``(v, w)`` inside the window reachable within one step under the
  acceleration limits, rolls each out for ``horizon_s`` (people moving at constant velocity),
  drops rollouts that leave the free grid or come within contact distance of a person, or
  that could not brake before that contact, and scores the rest::

      score = heading * (1 - |angle to carrot at rollout end| / pi)
            + clearance * min(distance beyond contact, 1 m)
            + velocity * (1 - |v - v_pref| / v_max)

  The carrot is a pure-pursuit lookahead point on the planned path; ``v_pref`` is the speed
  from which the robot can still brake into the goal. The last ``final_m``, when nobody is on
  the straight line to the goal, are driven turn-then-go, then the robot turns on the spot
  to the goal's heading and stops.
* **Replanning**: when the goal moves (a customer walks on), when the robot has had no
  admissible rollout for ``blocked_replan_s``, when it veered so far that the carrot is behind
  furniture, or when a standing person is on the path.

Everything is deterministic and free of I/O: ``Navigator.step(dt, people)`` returns the new
state, so tests drive it with simulated time.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from netrobot.geometry import XY, Pose, wrap_angle
from netrobot.shop.navigation import FloorGrid, plan_path


@dataclass(frozen=True)
class MotionLimits:
    v_max: float = 0.7
    """Forward speed limit (m/s); the robot never drives backwards."""
    w_max: float = 1.8
    """Turn rate limit (rad/s)."""
    a_max: float = 0.6
    """Linear acceleration / braking limit (m/s^2)."""
    alpha_max: float = 4.0
    """Angular acceleration limit (rad/s^2)."""


@dataclass(frozen=True)
class DwaConfig:
    horizon_s: float = 1.5
    rollout_dt: float = 0.1
    v_samples: int = 7
    w_samples: int = 15
    heading: float = 1.0
    clearance: float = 0.3
    velocity: float = 0.5
    lookahead_m: float = 0.8


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A tracked person as the robot sees them: position, velocity, body radius."""

    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    radius: float = 0.25


@dataclass
class MotionState:
    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0
    arrived: bool = False
    blocked: bool = False

    @property
    def pose(self) -> Pose:
        return Pose(self.x, self.y, self.theta)

    @property
    def moving(self) -> bool:
        return abs(self.v) > 0.01 or abs(self.w) > 0.05


def inflate(grid: FloorGrid, margin_m: float) -> FloorGrid:
    """``grid`` with obstacles grown by ``margin_m`` (square structuring element)."""
    from scipy.ndimage import binary_erosion

    cells = round(margin_m / grid.resolution)
    if cells <= 0:
        return grid
    size = 2 * cells + 1
    free = binary_erosion(grid.free, structure=np.ones((size, size), bool), border_value=0)
    return FloorGrid(free, grid.resolution)


def _clamp(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def carrot(path: Sequence[XY], pos: XY, lookahead: float, start: int = 0) -> tuple[XY, int]:
    """Pure-pursuit target: the point ``lookahead`` metres along ``path`` past the point of
    the path nearest ``pos`` (searching segments from ``start`` on); and that segment."""
    if len(path) == 1:
        return path[0], 0
    best, best_i, best_t = math.inf, start, 0.0
    for i in range(start, len(path) - 1):
        (ax, ay), (bx, by) = path[i], path[i + 1]
        dx, dy = bx - ax, by - ay
        ll = dx * dx + dy * dy
        t = 0.0 if ll < 1e-12 else _clamp(((pos[0] - ax) * dx + (pos[1] - ay) * dy) / ll, 0, 1)
        d = math.dist(pos, (ax + t * dx, ay + t * dy))
        if d < best - 1e-9:
            best, best_i, best_t = d, i, t
    i, t, left = best_i, best_t, lookahead
    while i < len(path) - 1:
        (ax, ay), (bx, by) = path[i], path[i + 1]
        seg = math.dist((ax, ay), (bx, by))
        rest = seg * (1 - t)
        if rest >= left:
            f = t + left / max(seg, 1e-9)
            return (ax + f * (bx - ax), ay + f * (by - ay)), best_i
        left -= rest
        i, t = i + 1, 0.0
    return path[-1], best_i


def dwa_command(
    state: MotionState, target: XY, dt: float, grid: FloorGrid, people: Sequence[Obstacle],
    limits: MotionLimits, config: DwaConfig, *, robot_radius: float, v_pref: float,
) -> tuple[float, float, bool]:
    """One dynamic-window choice: ``(v, w, found)``; ``found`` is False when no sampled
    rollout is admissible (the robot then brakes)."""
    window = max(dt, 0.05)
    v_lo = max(0.0, state.v - limits.a_max * window)
    v_hi = min(limits.v_max, state.v + limits.a_max * window)
    w_lo = max(-limits.w_max, state.w - limits.alpha_max * window)
    w_hi = min(limits.w_max, state.w + limits.alpha_max * window)
    vs = np.unique(np.r_[np.linspace(v_lo, v_hi, config.v_samples), _clamp(0, v_lo, v_hi)])
    ws = np.unique(np.r_[np.linspace(w_lo, w_hi, config.w_samples), _clamp(0, w_lo, w_hi)])
    V, W = (a.ravel() for a in np.meshgrid(vs, ws))
    steps = max(1, round(config.horizon_s / config.rollout_dt))
    sdt = config.horizon_s / steps
    k = np.arange(1, steps + 1)
    th = state.theta + np.outer(W, k * sdt)                       # (N, T)
    xs = state.x + np.cumsum(V[:, None] * np.cos(th - W[:, None] * sdt / 2) * sdt, axis=1)
    ys = state.y + np.cumsum(V[:, None] * np.sin(th - W[:, None] * sdt / 2) * sdt, axis=1)
    ny, nx = grid.free.shape
    rows = np.clip((ys / grid.resolution).astype(int), 0, ny - 1)
    cols = np.clip((xs / grid.resolution).astype(int), 0, nx - 1)
    ok = grid.free[rows, cols].all(axis=1)
    if not grid.is_free(state.x, state.y):
        ok = np.ones_like(ok)  # inside the margin already: let it drive out
    margin = np.full(V.shape, 1.0)
    if people:
        t = k * sdt
        ox = np.array([p.x for p in people])[None, None, :] + np.outer(
            t, [p.vx for p in people])[None]
        oy = np.array([p.y for p in people])[None, None, :] + np.outer(
            t, [p.vy for p in people])[None]
        contact = robot_radius + np.array([p.radius for p in people])[None, None, :]
        d = np.hypot(xs[:, :, None] - ox, ys[:, :, None] - oy) - contact   # (N, T, M)
        margin = d.min(axis=(1, 2))
        now = np.hypot(state.x - np.array([p.x for p in people]),
                       state.y - np.array([p.y for p in people])) - contact[0, 0]
        getting_closer = margin < now.min() - 1e-6
        # a rollout must not touch anyone, and must be able to brake short of them
        ok &= (margin > 0) | ~getting_closer
        ok &= (np.sqrt(2 * limits.a_max * np.maximum(margin, 0.0)) + 1e-9 >= V) | ~getting_closer
    if not ok.any():
        return 0.0, 0.0, False
    err = np.abs((np.arctan2(target[1] - ys[:, -1], target[0] - xs[:, -1]) - th[:, -1]
                  + math.pi) % (2 * math.pi) - math.pi)
    # ending next to the carrot is as good as pointing at it (else overshooting scores 0)
    near_target = np.hypot(target[0] - xs[:, -1], target[1] - ys[:, -1]) < 0.3
    heading = np.where(near_target, 1.0, 1 - err / math.pi)
    clearance = np.clip(margin, 0.0, 1.0)
    velocity = 1 - np.abs(V - v_pref) / max(limits.v_max, 1e-9)
    score = (config.heading * heading + config.clearance * clearance
             + config.velocity * velocity)
    score[~ok] = -np.inf
    best = int(np.argmax(score))
    return float(V[best]), float(W[best]), True


@dataclass
class Navigator:
    """Drives a unicycle robot on ``grid`` (grown by the robot's radius) to a goal pose.

    ``set_goal`` then ``step(dt, people)`` repeatedly; the state says when it arrived.
    """

    grid: FloorGrid
    state: MotionState
    limits: MotionLimits = field(default_factory=MotionLimits)
    config: DwaConfig = field(default_factory=DwaConfig)
    robot_radius: float = 0.25
    goal_tolerance_m: float = 0.05
    angle_tolerance_rad: float = 0.08
    final_m: float = 0.35
    person_block_m: float = 0.6
    blocked_replan_s: float = 0.5
    stuck_s: float = 1.5
    """Blocked this long (replanning gave the same path): drive corner to corner instead."""
    replan_moved_m: float = 0.15
    goal: Pose | None = None
    path: list[XY] = field(default_factory=list)
    replans: int = 0
    _segment: int = 0
    _blocked_s: float = 0.0
    _stuck_s: float = 0.0
    _since_plan_s: float = math.inf
    _planned_for: XY | None = None
    _around: tuple[XY, ...] = ()
    plan_margin_m: float = 0.1
    """Paths keep this much further from furniture than collision checks demand, so a
    rollout cutting a corner towards the carrot stays admissible."""
    _plan_grid: FloorGrid | None = None

    def __post_init__(self) -> None:
        self._plan_grid = inflate(self.grid, self.plan_margin_m)

    # -- goal and plan -------------------------------------------------------------------------
    def set_goal(self, goal: Pose | None) -> None:
        """A new goal pose (or None: stop here). Replans when it moved by more than
        ``replan_moved_m`` since the last plan (a customer's projected position wanders)."""
        if goal is None:
            self.goal, self.path = None, []
            return
        gx, gy = self.grid.nearest_free(goal[0], goal[1])
        self.goal = (gx, gy, goal[2])
        if self._planned_for is None or math.dist(self._planned_for, (gx, gy)) > \
                self.replan_moved_m:
            self._plan(())
        self.state.arrived = self.state.arrived and math.dist(
            (self.state.x, self.state.y), (gx, gy)) < self.goal_tolerance_m

    def _plan(self, people: Sequence[Obstacle]) -> None:
        assert self.goal is not None
        goal = self.goal[:2]
        standing = [(p.x, p.y) for p in people if math.hypot(p.vx, p.vy) < 0.2
                    and math.dist((p.x, p.y), goal) > self.person_block_m + 0.05
                    and math.dist((p.x, p.y), (self.state.x, self.state.y))
                    > self.robot_radius + p.radius - 0.05]
        assert self._plan_grid is not None
        grid = self._plan_grid.without(standing, self.person_block_m)
        self.path = plan_path(grid, (self.state.x, self.state.y), goal)
        self._around = tuple(standing)
        self._segment = 0
        self._since_plan_s = 0.0
        self._planned_for = goal
        self.replans += 1

    def _path_blocked_by(self, people: Sequence[Obstacle]) -> bool:
        """A standing person (not the goal's neighbour) within reach of the rest of the path."""
        if self.goal is None or len(self.path) < 2:
            return False
        pos = (self.state.x, self.state.y)
        rest = [pos, *self.path[self._segment + 1:]]
        for p in people:
            if math.hypot(p.vx, p.vy) >= 0.2 or math.dist((p.x, p.y), self.goal[:2]) <= \
                    self.person_block_m + 0.05:
                continue
            if any(math.dist((p.x, p.y), a) < 0.3 for a in self._around):
                continue  # already planned around them
            for a, b in itertools.pairwise(rest):
                if _segment_distance((p.x, p.y), a, b) < self.robot_radius + p.radius + 0.1:
                    return True
        return False

    # -- control -----------------------------------------------------------------------------
    def step(self, dt: float, people: Sequence[Obstacle] = ()) -> MotionState:
        """Advance ``dt`` seconds: choose (v, w) within the limits, integrate the pose."""
        s = self.state
        self._since_plan_s += dt
        if self.goal is None:
            v, w = self._brake(dt)
            return self._integrate(dt, v, w, arrived=False, blocked=False)
        gx, gy, gth = self.goal
        dist = math.hypot(gx - s.x, gy - s.y)
        if dist < self.goal_tolerance_m or (s.arrived and dist < 2 * self.goal_tolerance_m):
            err = wrap_angle(gth - s.theta)
            if abs(err) < self.angle_tolerance_rad and abs(s.w) < 0.3:
                return self._integrate(dt, *self._brake(dt, w_to=0.0), arrived=True,
                                       blocked=False)
            return self._integrate(dt, *self._turn_towards(dt, err, v_cap=0.0),
                                   arrived=False, blocked=False)
        if self._since_plan_s > 0.3 and (
                self._blocked_s > self.blocked_replan_s or self._path_blocked_by(people)):
            self._plan(people)
            self._blocked_s = 0.0
        target, self._segment = carrot(self.path, (s.x, s.y), self.config.lookahead_m,
                                       self._segment)
        if self._since_plan_s > 1.0 and not self.grid.line_free((s.x, s.y), target) \
                and self.grid.is_free(s.x, s.y):
            self._plan(people)
            target, self._segment = carrot(self.path, (s.x, s.y), self.config.lookahead_m)
        v_pref = min(self.limits.v_max, 0.9 * math.sqrt(2 * self.limits.a_max * dist))
        in_the_way = any(_segment_distance((p.x, p.y), (s.x, s.y), (gx, gy))
                         < self.robot_radius + p.radius + 0.1 for p in people)
        if dist < self.final_m and not in_the_way:  # turn, then go straight in
            err = wrap_angle(math.atan2(gy - s.y, gx - s.x) - s.theta)
            v_cap = min(v_pref, dist / max(dt, 1e-3)) if abs(err) < 0.35 else 0.0
            v, w = self._turn_towards(dt, err, v_cap=v_cap)
            return self._integrate(dt, v, w, arrived=False, blocked=False)
        if self._stuck_s > self.stuck_s:
            # the window found no way to the carrot (round a corner it cannot see past):
            # turn, then go straight to the next corner of the path, when nobody is on it
            corner = self.path[min(self._segment + 1, len(self.path) - 1)]
            clear = all(_segment_distance((p.x, p.y), (s.x, s.y), corner)
                        >= self.robot_radius + p.radius + 0.1 for p in people)
            if clear and self.grid.line_free((s.x, s.y), corner):
                err = wrap_angle(math.atan2(corner[1] - s.y, corner[0] - s.x) - s.theta)
                v_cap = min(v_pref, 0.3) if abs(err) < 0.35 else 0.0
                v, w = self._turn_towards(dt, err, v_cap=v_cap)
                if math.hypot(corner[0] - s.x, corner[1] - s.y) < 0.1:
                    self._stuck_s = 0.0  # at the corner: the window takes over again
                return self._integrate(dt, v, w, arrived=False, blocked=False)
        v, w, found = dwa_command(s, target, dt, self.grid, people, self.limits, self.config,
                                  robot_radius=self.robot_radius, v_pref=v_pref)
        if not found:
            self._blocked_s += dt
            v, w = self._brake(dt)
        else:
            self._blocked_s = self._blocked_s + dt if v < 0.02 else 0.0
        # unlike _blocked_s, replanning does not reset this: the same plan may stick again
        self._stuck_s = self._stuck_s + dt if (not found or v < 0.02) else 0.0
        return self._integrate(dt, v, w, arrived=False, blocked=not found)

    def _brake(self, dt: float, w_to: float = 0.0) -> tuple[float, float]:
        s, lim = self.state, self.limits
        v = max(0.0, s.v - lim.a_max * dt)
        w = s.w + _clamp(w_to - s.w, -lim.alpha_max * dt, lim.alpha_max * dt)
        return v, w

    def _turn_towards(self, dt: float, err: float, *, v_cap: float) -> tuple[float, float]:
        s, lim = self.state, self.limits
        # turn rate that can still stop on the heading: w^2 <= 2 alpha |err|
        w_want = math.copysign(min(lim.w_max, 0.8 * math.sqrt(2 * lim.alpha_max * abs(err)),
                                   abs(err) / max(dt, 1e-3)), err)
        w = s.w + _clamp(w_want - s.w, -lim.alpha_max * dt, lim.alpha_max * dt)
        v = s.v + _clamp(v_cap - s.v, -lim.a_max * dt, lim.a_max * dt)
        return max(0.0, min(v, lim.v_max)), _clamp(w, -lim.w_max, lim.w_max)

    def _integrate(self, dt: float, v: float, w: float, *, arrived: bool,
                   blocked: bool) -> MotionState:
        s, lim = self.state, self.limits
        v = _clamp(v, 0.0, lim.v_max)
        w = _clamp(w, -lim.w_max, lim.w_max)
        mid = s.theta + w * dt / 2
        s.x += v * math.cos(mid) * dt
        s.y += v * math.sin(mid) * dt
        s.theta = wrap_angle(s.theta + w * dt)
        s.v, s.w, s.arrived, s.blocked = v, w, arrived, blocked
        return s


def _segment_distance(p: XY, a: XY, b: XY) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    ll = dx * dx + dy * dy
    t = 0.0 if ll < 1e-12 else _clamp(((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / ll, 0, 1)
    return math.dist(p, (a[0] + t * dx, a[1] + t * dy))
