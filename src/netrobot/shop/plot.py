"""Pictures of a site: its floor plan, and stop locations over it (matplotlib, Agg canvas).

The floor plan is the common background of every floor-level plot (simulated days, tracked
people, learned stop locations), so it is drawn from the site description alone. Everything
uses matplotlib's object-oriented :class:`Figure` with the Agg canvas: no pyplot global
state, no display.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle

from netrobot.shop.site import Box, Sensor, Site

FOOTPRINT_Z_M = 1.0
"""Sensor footprints are drawn at this height (about a person's chest)."""
DPI = 120
ROLE_ORDER = ("customer", "shopkeeper")
_BOX_COLOR = {"counter": "#c8a27a", "table": "#9fb8d6", "other": "#b0b0b0"}


def _box_kind(site: Site, box: Box) -> str:
    if box is site.room.counter:
        return "counter"
    if any(box is d.table for d in site.displays):
        return "table"
    return "other"


def _sensor_footprint(sensor: Sensor, z: float) -> np.ndarray:
    """Corners (4, 2) of what a downward camera sees on the plane at height ``z``."""
    fx, fy = sensor.focal
    drop = max(sensor.height_m - z, 0.0)
    hx, hy = sensor.width / 2 * drop / fx, sensor.height / 2 * drop / fy
    c, s = math.cos(math.radians(sensor.yaw_deg)), math.sin(math.radians(sensor.yaw_deg))
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([sensor.x, sensor.y])


def _door_segment(site: Site, opening_m: float = 0.9) -> np.ndarray:
    """The door drawn as an opening on the wall nearest the door place."""
    room, door = site.room, site.room.door
    walls = {
        "x0": door.x,
        "x1": room.width - door.x,
        "y0": door.y,
        "y1": room.depth - door.y,
    }
    wall = min(walls, key=walls.__getitem__)
    h = opening_m / 2
    if wall in ("y0", "y1"):
        y = 0.0 if wall == "y0" else room.depth
        return np.array([[door.x - h, y], [door.x + h, y]])
    x = 0.0 if wall == "x0" else room.width
    return np.array([[x, door.y - h], [x, door.y + h]])


def draw_floor_plan(ax: Axes, site: Site, *, sensors: bool = True,
                    places: bool = True, place_labels: bool = True) -> None:
    """Draw the shop (walls, solids, door, named stop places and optionally sensor footprints)
    as the common background for every floor-level plot."""
    room = site.room
    outline = Rectangle((0, 0), room.width, room.depth, fill=False, lw=2.0, ec="black",
                        zorder=2)
    ax.add_patch(outline)
    door = _door_segment(site)
    ax.plot(door[:, 0], door[:, 1], color="white", lw=4.5, solid_capstyle="butt", zorder=2.1)
    ax.plot(door[:, 0], door[:, 1], color="tab:green", lw=2.0, ls=":", zorder=2.2)

    if sensors:
        for sensor in site.sensors:
            poly = Polygon(_sensor_footprint(sensor, FOOTPRINT_Z_M), closed=True, fill=False,
                           ec="tab:purple", lw=0.8, ls="--", alpha=0.35, zorder=1)
            ax.add_patch(poly)
            poly.set_clip_path(outline)
            ax.plot(sensor.x, sensor.y, marker="+", color="tab:purple", ms=6, alpha=0.6,
                    zorder=1)
            ax.annotate(sensor.id, (sensor.x, sensor.y), xytext=(3, 3),
                        textcoords="offset points", fontsize=6, color="tab:purple", alpha=0.7)

    for box in site.obstacles:
        kind = _box_kind(site, box)
        ax.add_patch(Rectangle((box.x - box.width / 2, box.y - box.depth / 2), box.width,
                               box.depth, fc=_BOX_COLOR[kind], ec="dimgray", lw=0.8, zorder=3))
        small = max(box.width, box.depth) < 0.6
        # Small solids (pillars) get their label just below them instead of inside.
        ax.annotate(box.name, (box.x, box.y - box.depth / 2 if small else box.y),
                    xytext=(0, -2 if small else 0), textcoords="offset points",
                    ha="center", va="top" if small else "center", fontsize=6.5,
                    rotation=90 if box.depth > box.width and not small else 0, zorder=4)

    if places:
        for name, place in site.places.items():
            color = "tab:green" if place is room.door else "black"
            ax.plot(place.x, place.y, marker="o", ms=7, mfc="white", mec=color, mew=1.5,
                    zorder=5)
            a = math.radians(place.facing_deg)
            ax.annotate("", xy=(place.x + 0.3 * math.cos(a), place.y + 0.3 * math.sin(a)),
                        xytext=(place.x, place.y),
                        arrowprops={"arrowstyle": "->", "color": color, "lw": 1.0}, zorder=5)
            if place_labels:
                ax.annotate(name, (place.x, place.y), xytext=(6, -10),
                            textcoords="offset points", fontsize=7.5, fontweight="bold",
                            color=color, zorder=6,
                            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                                  "alpha": 0.7})

    margin = 0.25
    ax.set_xlim(-margin, room.width + margin)
    ax.set_ylim(-margin, room.depth + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.tick_params(labelsize=8)


def save_figure(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path


def _label_colors(labels: np.ndarray) -> list[tuple[float, ...]]:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if labels.max(initial=-1) < 10 else "tab20"]
    return [(0.6, 0.6, 0.6, 1.0) if lab < 0 else cmap(int(lab) % cmap.N) for lab in labels]


def plot_stop_locations(
    site: Site,
    stops_xy_by_role: Mapping[str, np.ndarray],
    labels_by_role: Mapping[str, np.ndarray] | None,
    centres_by_role: Mapping[str, np.ndarray] | None,
    names_by_role: Mapping[str, Sequence[str]] | None,
    path: str | Path,
) -> Path:
    """One panel per role of stop positions coloured by cluster (label -1 = noise, grey), with
    cluster centres as big X and their names: how typical stopping locations are checked
    (reference paper, Figure 2)."""
    roles = [r for r in ROLE_ORDER] + [r for r in stops_xy_by_role if r not in ROLE_ORDER]
    fig = Figure(figsize=(6.2 * len(roles), 5.2), layout="constrained")
    axes = fig.subplots(1, len(roles), squeeze=False)[0]
    for ax, role in zip(axes, roles, strict=True):
        draw_floor_plan(ax, site, sensors=False, place_labels=False)
        xy = np.asarray(stops_xy_by_role.get(role, np.empty((0, 2))), dtype=float).reshape(-1, 2)
        labels = None if labels_by_role is None else labels_by_role.get(role)
        if labels is None:
            colors: list | str = "tab:blue"
        else:
            labels = np.asarray(labels).reshape(-1)
            if len(labels) != len(xy):
                raise ValueError(f"{role}: {len(labels)} labels for {len(xy)} stops")
            colors = _label_colors(labels)
        if len(xy):
            ax.scatter(xy[:, 0], xy[:, 1], s=14, c=colors, alpha=0.65, edgecolors="none",
                       zorder=7)
        centres = None if centres_by_role is None else centres_by_role.get(role)
        n_clusters = 0
        if centres is not None and len(centres):
            centres = np.asarray(centres, dtype=float).reshape(-1, 2)
            n_clusters = len(centres)
            ccolors = _label_colors(np.arange(len(centres)))
            ax.scatter(centres[:, 0], centres[:, 1], marker="X", s=200, c=ccolors, alpha=0.8,
                       edgecolors="black", linewidths=1.2, zorder=9)
            names = None if names_by_role is None else names_by_role.get(role)
            for k, (cx, cy) in enumerate(centres):
                name = names[k] if names is not None and k < len(names) else f"#{k}"
                ax.annotate(name, (cx, cy), xytext=(9, 7), textcoords="offset points",
                            fontsize=8.5, fontweight="bold", zorder=10,
                            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": ccolors[k],
                                  "alpha": 0.85})
        ax.set_title(f"{role}: {len(xy)} stops, {n_clusters} locations", fontsize=10)
    return save_figure(fig, path)
