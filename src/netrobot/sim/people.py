"""Simulated people: bodies drawn from distributions, smooth walking, standing sway, facing.

Walking follows planned waypoints with a preferred speed (0.8-1.4 m/s by default), an
acceleration limit and deceleration into the goal; standing people sway a little
(an Ornstein-Uhlenbeck offset) and turn towards what they attend to.

Walkers avoid each other as people do: someone ahead on a collision course makes them veer
to the side with more room (to the right when dead ahead, so two walkers facing each
other pass), and slow down; bodies never overlap (centres stay ``PERSONAL_SPACE_M`` apart)
unless someone has been blocked for ``BLOCKED_GIVE_UP_S``, when they squeeze past rather
than deadlock the shop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from netrobot.geometry import wrap_angle
from netrobot.messages import Role
from netrobot.shop.navigation import FloorGrid, plan_path
from netrobot.sim.body import Body
from netrobot.sim.scenario import Behaviour, Distribution

WAYPOINT_REACHED_M = 0.15
ARRIVED_M = 0.03
TURN_RATE_RAD_S = 3.0
SWAY_TAU_S = 1.5
PERSONAL_SPACE_M = 0.5
"""Closest two body centres come while walking (two shoulder half-widths and a gap)."""
AVOID_HORIZON_S = 3.0
"""How far ahead in time a walker looks for someone on a collision course."""
BLOCKED_GIVE_UP_S = 3.0


@dataclass(frozen=True, slots=True)
class Neighbour:
    """Someone else on the floor, as a walker sees them."""

    x: float
    y: float
    vx: float
    vy: float


def draw(dist: Distribution, rng: np.random.Generator) -> float:
    """One value of a clipped normal distribution."""
    return float(np.clip(rng.normal(dist.mean, dist.sd), dist.low, dist.high))


@dataclass
class Person:
    """One simulated person (or the robot); ``x, y`` is the body centre without sway."""

    id: int
    role: Role
    height_m: float
    shoulder_width_m: float
    walk_speed: float
    x: float
    y: float
    heading: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    path: list[tuple[float, float]] = field(default_factory=list)
    facing_goal: float | None = None
    place: str | None = None
    destination: str | None = None
    speaking_until: float = -1.0
    present: bool = True
    sway_x: float = 0.0
    sway_y: float = 0.0
    blocked_s: float = 0.0
    body: Body = field(default_factory=Body)
    """Head and arms (:mod:`netrobot.sim.body`): where the person looks, their gestures."""

    @classmethod
    def draw(
        cls,
        pid: int,
        role: Role,
        x: float,
        y: float,
        behaviour: Behaviour,
        rng: np.random.Generator,
    ) -> Person:
        return cls(
            pid,
            role,
            draw(behaviour.body_height, rng),
            draw(behaviour.shoulder_width, rng),
            draw(behaviour.walk_speed, rng),
            x,
            y,
        )

    @property
    def speed(self) -> float:
        return math.hypot(self.vx, self.vy)

    @property
    def walking(self) -> bool:
        return bool(self.path) or self.speed > 0.05

    @property
    def observed_xy(self) -> tuple[float, float]:
        """Where a sensor sees the body: the centre plus standing sway."""
        return self.x + self.sway_x, self.y + self.sway_y

    def walk_to(
        self,
        grid: FloorGrid,
        goal: tuple[float, float],
        *,
        place: str | None = None,
        facing: float | None = None,
    ) -> None:
        """Plan a path to ``goal``; on arrival the person turns to ``facing`` (radians)."""
        self.facing_goal = facing
        self.destination = place
        if math.dist((self.x, self.y), goal) < ARRIVED_M and not self.path:
            self.place = place  # already there: turning on the spot is no walk
            return
        self.path = plan_path(grid, (self.x, self.y), goal)[1:]
        self.place = None

    def face(self, angle: float) -> None:
        self.facing_goal = angle

    def face_point(self, x: float, y: float) -> None:
        self.facing_goal = math.atan2(y - self.y, x - self.x)

    def step(
        self,
        dt: float,
        behaviour: Behaviour,
        rng: np.random.Generator,
        neighbours: list[Neighbour] | None = None,
        grid: FloorGrid | None = None,
    ) -> None:
        """Advance by ``dt`` seconds: accelerate along the path (around ``neighbours``), or
        stand, sway and turn."""
        self._move(dt, behaviour.max_accel, neighbours or [], grid)
        self._turn(dt)
        self._sway(dt, behaviour.standing_jitter_m, rng)

    def _move(
        self, dt: float, max_accel: float, neighbours: list[Neighbour], grid: FloorGrid | None
    ) -> None:
        if not self.path:
            want_vx = want_vy = 0.0
        else:
            tx, ty = self.path[0]
            dist = math.hypot(tx - self.x, ty - self.y)
            final = len(self.path) == 1
            if final and dist < ARRIVED_M and self.speed <= max_accel * dt:
                self.x, self.y, self.vx, self.vy = tx, ty, 0.0, 0.0
                self.path.clear()
                self.place = self.destination
                return
            if not final and dist < max(WAYPOINT_REACHED_M, self.speed * dt):
                self.path.pop(0)
                tx, ty = self.path[0]
                dist = math.hypot(tx - self.x, ty - self.y)
            remaining = dist + sum(
                math.dist(a, b) for a, b in zip(self.path, self.path[1:], strict=False)
            )
            speed = min(self.walk_speed, 0.9 * math.sqrt(2 * max_accel * remaining), remaining / dt)
            want_vx, want_vy = (
                (tx - self.x) / max(dist, 1e-9) * speed,
                (ty - self.y) / max(dist, 1e-9) * speed,
            )
            if neighbours:
                want_vx, want_vy = self._avoid(
                    want_vx, want_vy, neighbours, remaining, dt, max_accel, grid
                )
                if grid is not None:
                    self._replan_if_needed(grid, neighbours, (tx, ty))
        dvx, dvy = want_vx - self.vx, want_vy - self.vy
        dv = math.hypot(dvx, dvy)
        limit = max_accel * dt
        if dv > limit:
            dvx, dvy = dvx / dv * limit, dvy / dv * limit
        self.vx += dvx
        self.vy += dvy
        self.x += self.vx * dt
        self.y += self.vy * dt

    def _avoid(
        self,
        vx: float,
        vy: float,
        neighbours: list[Neighbour],
        remaining: float,
        dt: float,
        max_accel: float,
        grid: FloorGrid | None,
    ) -> tuple[float, float]:
        """The wanted velocity bent around people ahead, then cut so no body overlaps."""
        speed = math.hypot(vx, vy)
        if speed < 1e-6:
            return vx, vy
        ux, uy = vx / speed, vy / speed
        side_x, side_y, slow = 0.0, 0.0, 1.0
        clear = PERSONAL_SPACE_M + 0.15
        for n in neighbours:
            rx, ry = n.x - self.x, n.y - self.y
            if math.hypot(rx, ry) >= remaining + PERSONAL_SPACE_M:
                continue  # beyond the goal: no concern
            wx, wy = n.vx - vx, n.vy - vy  # how they move relative to the walker
            w2 = wx * wx + wy * wy
            t_close = -(rx * wx + ry * wy) / w2 if w2 > 1e-6 else -1.0
            if not 0.0 < t_close < AVOID_HORIZON_S:
                continue  # drifting apart, or too far in the future to matter
            mx, my = rx + wx * t_close, ry + wy * t_close  # where they pass, seen from here
            miss = math.hypot(mx, my)
            if miss >= clear:
                continue
            if miss < 0.05:  # dead ahead: both keep to their right
                mx, my = uy, -ux
                miss = 1.0
            urgency = (1.0 - t_close / AVOID_HORIZON_S) * (clear - miss) / clear
            side_x -= mx / miss * urgency  # veer from the side where they will pass
            side_y -= my / miss * urgency
            if t_close < 1.0:
                slow = min(slow, 0.5 + 0.5 * t_close)
        bx, by = ux + 1.2 * side_x, uy + 1.2 * side_y
        norm = max(math.hypot(bx, by), 1e-9)
        for cx, cy in ((bx / norm, by / norm), (ux, uy)):  # veer, or keep to the path
            vx, vy = self._keep_apart(cx * speed * slow, cy * speed * slow, neighbours, dt,
                                      max_accel)
            if grid is None or all(
                grid.is_free(self.x + vx * ahead_s, self.y + vy * ahead_s) for ahead_s in (dt, 0.5)
            ):
                break
        return vx, vy

    def _keep_apart(
        self, vx: float, vy: float, neighbours: list[Neighbour], dt: float, max_accel: float
    ) -> tuple[float, float]:
        """Cut the speed towards anyone nearby to what still lets the walker stop
        ``PERSONAL_SPACE_M`` from them (braking at ``max_accel``): bodies never overlap."""
        gx, gy = self.path[-1]
        close = False
        for n in neighbours:
            rx, ry = n.x - self.x, n.y - self.y
            d = math.hypot(rx, ry)
            # someone standing beside the goal may be closer than personal space there
            space = PERSONAL_SPACE_M
            if math.hypot(n.vx, n.vy) < 0.1:
                space = min(space, math.hypot(n.x - gx, n.y - gy) - 0.02)
            if d < 1e-6 or d > space + 3.0:
                continue
            toward = (vx * rx + vy * ry) / d
            allowed = 0.8 * math.sqrt(2 * max_accel * max(0.0, d - space))
            if math.hypot(n.vx, n.vy) >= 0.1:  # both brake (reciprocal): half the closing each
                their = (n.vx * rx + n.vy * ry) / d  # > 0: they move away from the walker
                allowed = 0.8 * math.sqrt(max_accel * max(0.0, d - space)) + max(0.0, their)
            if d < space + 0.05:
                close = True
            if toward > allowed and self.blocked_s < BLOCKED_GIVE_UP_S:
                vx -= (toward - allowed) * rx / d
                vy -= (toward - allowed) * ry / d
        if not close:
            self.blocked_s = 0.0
        elif math.hypot(vx, vy) < 0.2 or self.blocked_s >= BLOCKED_GIVE_UP_S:
            self.blocked_s += dt
        return vx, vy

    def _replan_if_needed(
        self, grid: FloorGrid, neighbours: list[Neighbour], target: tuple[float, float]
    ) -> None:
        """A new path when the walker veered so far that the next corner is behind furniture,
        or when someone standing blocks the way: around them, as people step around."""
        if self.blocked_s > 0.5:
            goal = self.path[-1]
            standing = [
                (n.x, n.y)
                for n in neighbours
                if math.hypot(n.vx, n.vy) < 0.1
                and math.dist((n.x, n.y), goal) > PERSONAL_SPACE_M
            ]
            around = grid.without(standing, PERSONAL_SPACE_M)
            detour = plan_path(around, (self.x, self.y), goal)
            if len(detour) > 2 or around.line_free(around.nearest_free(self.x, self.y), goal):
                self.path = detour[1:]
                self.blocked_s = 0.0
        elif not grid.line_free((self.x, self.y), target):
            self.path = plan_path(grid, (self.x, self.y), self.path[-1])[1:]

    def _turn(self, dt: float) -> None:
        if self.speed > 0.25:
            target = math.atan2(self.vy, self.vx)
        elif self.facing_goal is not None:
            target = self.facing_goal
        else:
            return
        delta = wrap_angle(target - self.heading)
        limit = TURN_RATE_RAD_S * dt
        self.heading = wrap_angle(self.heading + max(-limit, min(limit, delta)))

    def _sway(self, dt: float, sigma: float, rng: np.random.Generator) -> None:
        # Ornstein-Uhlenbeck: stationary std = sigma, correlation time SWAY_TAU_S; fades
        # while walking so the walking trajectory stays smooth.
        decay = math.exp(-dt / SWAY_TAU_S)
        noise = sigma * math.sqrt(1 - decay**2) if not self.walking else 0.0
        fade = decay if not self.walking else math.exp(-dt / 0.3)
        self.sway_x = self.sway_x * fade + noise * rng.normal()
        self.sway_y = self.sway_y * fade + noise * rng.normal()
