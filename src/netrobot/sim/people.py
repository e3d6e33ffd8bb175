"""Simulated people: bodies drawn from distributions, smooth walking, standing sway, facing.

Walking follows planned waypoints with a preferred speed (0.8-1.4 m/s by default), an
acceleration limit and deceleration into the goal; standing people sway a little
(an Ornstein-Uhlenbeck offset) and turn towards what they attend to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from netrobot.messages import Role
from netrobot.sim.navigation import FloorGrid, plan_path
from netrobot.sim.scenario import Behaviour, Distribution

WAYPOINT_REACHED_M = 0.15
ARRIVED_M = 0.03
TURN_RATE_RAD_S = 3.0
SWAY_TAU_S = 1.5


def draw(dist: Distribution, rng: np.random.Generator) -> float:
    """One value of a clipped normal distribution."""
    return float(np.clip(rng.normal(dist.mean, dist.sd), dist.low, dist.high))


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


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

    def step(self, dt: float, behaviour: Behaviour, rng: np.random.Generator) -> None:
        """Advance by ``dt`` seconds: accelerate along the path, or stand, sway and turn."""
        self._move(dt, behaviour.max_accel)
        self._turn(dt)
        self._sway(dt, behaviour.standing_jitter_m, rng)

    def _move(self, dt: float, max_accel: float) -> None:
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
        dvx, dvy = want_vx - self.vx, want_vy - self.vy
        dv = math.hypot(dvx, dvy)
        limit = max_accel * dt
        if dv > limit:
            dvx, dvy = dvx / dv * limit, dvy / dv * limit
        self.vx += dvx
        self.vy += dvy
        self.x += self.vx * dt
        self.y += self.vy * dt

    def _turn(self, dt: float) -> None:
        if self.speed > 0.25:
            target = math.atan2(self.vy, self.vx)
        elif self.facing_goal is not None:
            target = self.facing_goal
        else:
            return
        delta = wrap(target - self.heading)
        limit = TURN_RATE_RAD_S * dt
        self.heading = wrap(self.heading + max(-limit, min(limit, delta)))

    def _sway(self, dt: float, sigma: float, rng: np.random.Generator) -> None:
        # Ornstein-Uhlenbeck: stationary std = sigma, correlation time SWAY_TAU_S; fades
        # while walking so the walking trajectory stays smooth.
        decay = math.exp(-dt / SWAY_TAU_S)
        noise = sigma * math.sqrt(1 - decay**2) if not self.walking else 0.0
        fade = decay if not self.walking else math.exp(-dt / 0.3)
        self.sway_x = self.sway_x * fade + noise * rng.normal()
        self.sway_y = self.sway_y * fade + noise * rng.normal()
