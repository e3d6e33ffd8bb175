"""Pictures of the simulated shop: floor plan, trajectories and clustered stopping locations.

These exist so a person can check by eye that the simulation (and later the learned stopping
locations) make sense. Everything uses matplotlib's object-oriented :class:`Figure` with the
Agg canvas, so no pyplot global state and no display is needed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Colormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon, Rectangle

from netrobot.sim.scenario import Box, Scenario, Sensor
from netrobot.sim.world import Frame

FOOTPRINT_Z_M = 1.0
MIN_STOP_S = 1.0
DPI = 120
ROLE_ORDER = ("customer", "shopkeeper")
ROLE_COLORMAP = {"customer": "viridis", "shopkeeper": "autumn"}
ROLE_LINESTYLE = {"customer": "-", "shopkeeper": "--"}
_BOX_COLOR = {"counter": "#c8a27a", "table": "#9fb8d6", "other": "#b0b0b0"}


@dataclass(frozen=True)
class Stop:
    """A stretch where one person stood still: where (mean position), when and how long."""

    person_id: int
    role: str
    x: float
    y: float
    start_s: float
    duration_s: float


def stop_segments(frames: Iterable[Frame], min_s: float = MIN_STOP_S) -> list[Stop]:
    """Runs of consecutive frames with ``walking`` False lasting more than ``min_s`` seconds."""
    runs: dict[int, tuple[str, list[float], list[float], float, float]] = {}
    out: list[Stop] = []

    def close(pid: int) -> None:
        role, xs, ys, t0, t1 = runs.pop(pid)
        if t1 - t0 > min_s:
            out.append(Stop(pid, role, float(np.mean(xs)), float(np.mean(ys)), t0, t1 - t0))

    for frame in frames:
        present = set()
        for p in frame.people:
            present.add(p.id)
            if p.walking:
                if p.id in runs:
                    close(p.id)
                continue
            if p.id in runs:
                role, xs, ys, t0, _ = runs[p.id]
                xs.append(p.x)
                ys.append(p.y)
                runs[p.id] = (role, xs, ys, t0, frame.t_s)
            else:
                runs[p.id] = (p.role, [p.x], [p.y], frame.t_s, frame.t_s)
        for pid in [pid for pid in runs if pid not in present]:
            close(pid)
    for pid in list(runs):
        close(pid)
    return sorted(out, key=lambda s: (s.start_s, s.person_id))


def _box_kind(scenario: Scenario, box: Box) -> str:
    if box is scenario.room.counter:
        return "counter"
    if any(box is d.table for d in scenario.displays):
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


def _door_segment(scenario: Scenario, opening_m: float = 0.9) -> np.ndarray:
    """The door drawn as an opening on the wall nearest the door place."""
    room, door = scenario.room, scenario.room.door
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


def draw_floor_plan(ax: Axes, scenario: Scenario, *, sensors: bool = True,
                    places: bool = True, place_labels: bool = True) -> None:
    """Draw the shop (walls, solids, door, named stop places and optionally sensor footprints)
    as the common background for every floor-level plot."""
    room = scenario.room
    outline = Rectangle((0, 0), room.width, room.depth, fill=False, lw=2.0, ec="black",
                        zorder=2)
    ax.add_patch(outline)
    door = _door_segment(scenario)
    ax.plot(door[:, 0], door[:, 1], color="white", lw=4.5, solid_capstyle="butt", zorder=2.1)
    ax.plot(door[:, 0], door[:, 1], color="tab:green", lw=2.0, ls=":", zorder=2.2)

    if sensors:
        for sensor in scenario.sensors:
            poly = Polygon(_sensor_footprint(sensor, FOOTPRINT_Z_M), closed=True, fill=False,
                           ec="tab:purple", lw=0.8, ls="--", alpha=0.35, zorder=1)
            ax.add_patch(poly)
            poly.set_clip_path(outline)
            ax.plot(sensor.x, sensor.y, marker="+", color="tab:purple", ms=6, alpha=0.6,
                    zorder=1)
            ax.annotate(sensor.id, (sensor.x, sensor.y), xytext=(3, 3),
                        textcoords="offset points", fontsize=6, color="tab:purple", alpha=0.7)

    for box in scenario.obstacles:
        kind = _box_kind(scenario, box)
        ax.add_patch(Rectangle((box.x - box.width / 2, box.y - box.depth / 2), box.width,
                               box.depth, fc=_BOX_COLOR[kind], ec="dimgray", lw=0.8, zorder=3))
        small = max(box.width, box.depth) < 0.6
        # Small solids (pillars) get their label just below them instead of inside.
        ax.annotate(box.name, (box.x, box.y - box.depth / 2 if small else box.y),
                    xytext=(0, -2 if small else 0), textcoords="offset points",
                    ha="center", va="top" if small else "center", fontsize=6.5,
                    rotation=90 if box.depth > box.width and not small else 0, zorder=4)

    if places:
        for name, place in scenario.places.items():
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


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path


def _first_interactions(frames: Iterable[Frame], n: int | None) -> list[Frame]:
    """Frames up to (not including) the start of interaction ``n + 1``."""
    if n is None:
        return list(frames)
    seen: list[str] = []
    out = []
    for frame in frames:
        iid = frame.interaction_id
        if iid is not None and iid not in seen:
            if len(seen) >= n:
                break
            seen.append(iid)
        out.append(frame)
    return out


def _role_colors(role: str, count: int) -> list[tuple[float, ...]]:
    from matplotlib import colormaps

    cmap: Colormap = colormaps[ROLE_COLORMAP.get(role, "gray")]
    hi = 0.6 if role == "shopkeeper" else 0.85  # the bright ends are unreadable on white
    if count <= 1:
        return [cmap(hi / 2)]
    return [cmap(v) for v in np.linspace(0.0, hi, count)]


def _stop_size(duration_s: np.ndarray | float) -> np.ndarray:
    """Marker area grows with the square root of the stop's duration, capped for long waits."""
    return 12 + 18 * np.sqrt(np.minimum(np.asarray(duration_s, dtype=float), 120.0))


def plot_trajectories(scenario: Scenario, frames: Iterable[Frame], path: str | Path, *,
                      title: str | None = None, max_interactions: int | None = None) -> Path:
    """Draw every person's path over the floor plan with their stops, so a human can check a
    simulated (or tracked) day at a glance; writes a PNG and returns its path."""
    frames = _first_interactions(frames, max_interactions)
    tracks: dict[int, tuple[str, list[float], list[float]]] = {}
    for frame in frames:
        for p in frame.people:
            role, xs, ys = tracks.setdefault(p.id, (p.role, [], []))
            xs.append(p.x)
            ys.append(p.y)
    stops = stop_segments(frames)

    fig = Figure(figsize=(8, 6), layout="constrained")
    ax = fig.add_subplot()
    draw_floor_plan(ax, scenario)

    by_role: dict[str, list[int]] = {}
    for pid, (role, _, _) in sorted(tracks.items()):
        by_role.setdefault(role, []).append(pid)
    color_of: dict[int, tuple[float, ...]] = {}
    for role, pids in by_role.items():
        color_of.update(zip(pids, _role_colors(role, len(pids)), strict=True))

    per_person_legend = len(tracks) <= 10
    handles: list[Line2D] = []
    for pid, (role, xs, ys) in sorted(tracks.items()):
        ls = ROLE_LINESTYLE.get(role, ":")
        (line,) = ax.plot(xs, ys, color=color_of[pid], ls=ls, lw=1.3, alpha=0.85, zorder=7,
                          label=f"{role} {pid}")
        ax.plot(xs[0], ys[0], marker="^", color=color_of[pid], ms=5, zorder=8)
        if per_person_legend:
            handles.append(line)
    if not per_person_legend:
        for role, pids in by_role.items():
            handles.append(Line2D([], [], color=_role_colors(role, 1)[0],
                                  ls=ROLE_LINESTYLE.get(role, ":"), label=f"{role} ({len(pids)})"))

    if stops:
        ax.scatter([s.x for s in stops], [s.y for s in stops],
                   s=_stop_size(np.array([s.duration_s for s in stops])),
                   c=[color_of[s.person_id] for s in stops], edgecolors="black",
                   linewidths=0.5, alpha=0.6, zorder=9)
    for seconds in (2, 10, 60):
        handles.append(Line2D([], [], ls="", marker="o", mfc="lightgray", mec="black", mew=0.5,
                              ms=math.sqrt(float(_stop_size(seconds))),
                              label=f"stop {seconds} s"))
    handles.append(Line2D([], [], ls="", marker="^", color="gray", ms=5, label="start"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7.5,
              frameon=False, labelspacing=0.9, borderaxespad=0.0)

    n_inter = len({f.interaction_id for f in frames if f.interaction_id})
    span = frames[-1].t_s - frames[0].t_s if frames else 0.0
    ax.set_title(title or f"{scenario.name}: {n_inter} interactions, {span:.0f} s, "
                 f"{len(stops)} stops > {MIN_STOP_S:g} s", fontsize=10)
    return _save(fig, path)


def _label_colors(labels: np.ndarray) -> list[tuple[float, ...]]:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if labels.max(initial=-1) < 10 else "tab20"]
    return [(0.6, 0.6, 0.6, 1.0) if lab < 0 else cmap(int(lab) % cmap.N) for lab in labels]


def plot_stop_locations(
    scenario: Scenario,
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
        draw_floor_plan(ax, scenario, sensors=False, place_labels=False)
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
    return _save(fig, path)
