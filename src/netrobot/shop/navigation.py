"""Paths around the shop's furniture: an occupancy grid, A*, and string-pulling smoothing.

Shared by simulated people and the robot's planner: the free floor is a fact of the shop.
Pure: no randomness, no I/O.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from netrobot.shop.site import Site

_MOVES = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, math.sqrt(2)),
    (1, -1, math.sqrt(2)),
    (-1, 1, math.sqrt(2)),
    (-1, -1, math.sqrt(2)),
]


@dataclass(frozen=True)
class FloorGrid:
    """Free (True) / blocked cells of the floor, ``resolution`` metres per cell, row = y."""

    free: np.ndarray
    resolution: float

    @classmethod
    def from_site(
        cls, site: Site, *, clearance: float = 0.25, resolution: float = 0.05
    ) -> FloorGrid:
        """Obstacles and walls grown by ``clearance`` (a body radius) so paths keep off them."""
        room = site.room
        ny, nx = round(room.depth / resolution), round(room.width / resolution)
        xs = (np.arange(nx) + 0.5) * resolution
        ys = (np.arange(ny) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys)
        free = (
            (gx > clearance)
            & (gx < room.width - clearance)
            & (gy > clearance)
            & (gy < room.depth - clearance)
        )
        for box in site.obstacles:
            free &= ~(
                (np.abs(gx - box.x) <= box.width / 2 + clearance)
                & (np.abs(gy - box.y) <= box.depth / 2 + clearance)
            )
        return cls(free, resolution)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        ny, nx = self.free.shape
        return (
            min(max(int(y / self.resolution), 0), ny - 1),
            min(max(int(x / self.resolution), 0), nx - 1),
        )

    def centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        return (cell[1] + 0.5) * self.resolution, (cell[0] + 0.5) * self.resolution

    def is_free(self, x: float, y: float) -> bool:
        return bool(self.free[self.cell(x, y)])

    def nearest_free(self, x: float, y: float) -> tuple[float, float]:
        """The free cell centre nearest to (x, y): goals inside clearance still get a path."""
        if self.is_free(x, y):
            return x, y
        rows, cols = np.nonzero(self.free)
        r, c = self.cell(x, y)
        i = int(np.argmin((rows - r) ** 2 + (cols - c) ** 2))
        return self.centre((int(rows[i]), int(cols[i])))

    def without(self, discs: list[tuple[float, float]], radius: float) -> FloorGrid:
        """A copy with discs of ``radius`` around ``discs`` blocked: a walker's own map that
        routes around people standing in the way."""
        if not discs:
            return self
        ny, nx = self.free.shape
        xs = (np.arange(nx) + 0.5) * self.resolution
        ys = (np.arange(ny) + 0.5) * self.resolution
        free = self.free.copy()
        for x, y in discs:
            free &= (xs[None, :] - x) ** 2 + (ys[:, None] - y) ** 2 > radius**2
        return FloorGrid(free, self.resolution)

    def line_free(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """True when the straight segment a-b crosses only free cells."""
        steps = max(2, int(math.dist(a, b) / (self.resolution / 2)))
        t = np.linspace(0.0, 1.0, steps)
        xs, ys = a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t
        ny, nx = self.free.shape
        rows = np.clip((ys / self.resolution).astype(int), 0, ny - 1)
        cols = np.clip((xs / self.resolution).astype(int), 0, nx - 1)
        return bool(self.free[rows, cols].all())


def _astar(grid: FloorGrid, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    ny, nx = grid.free.shape
    came: dict[tuple[int, int], tuple[int, int]] = {}
    cost = {start: 0.0}
    frontier = [(0.0, start)]
    while frontier:
        _, current = heapq.heappop(frontier)
        if current == goal:
            path = [current]
            while current in came:
                current = came[current]
                path.append(current)
            return path[::-1]
        for dr, dc, step in _MOVES:
            nxt = (current[0] + dr, current[1] + dc)
            if not (0 <= nxt[0] < ny and 0 <= nxt[1] < nx) or not grid.free[nxt]:
                continue
            new_cost = cost[current] + step
            if new_cost < cost.get(nxt, math.inf):
                cost[nxt] = new_cost
                came[nxt] = current
                heapq.heappush(frontier, (new_cost + math.dist(nxt, goal), nxt))
    return []


def plan_path(
    grid: FloorGrid, start: tuple[float, float], goal: tuple[float, float]
) -> list[tuple[float, float]]:
    """Waypoints from start to goal (both included), smoothed to as few corners as possible."""
    s, g = grid.nearest_free(*start), grid.nearest_free(*goal)
    if grid.line_free(s, g):
        return [start, goal]
    cells = _astar(grid, grid.cell(*s), grid.cell(*g))
    if not cells:
        return [start, goal]
    points = [s, *(grid.centre(c) for c in cells[1:-1]), g]
    smoothed = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not grid.line_free(points[i], points[j]):
            j -= 1
        smoothed.append(points[j])
        i = j
    return [start, *smoothed[1:-1], goal]
