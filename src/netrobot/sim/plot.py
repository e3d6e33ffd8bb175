"""Pictures of the simulated shop: floor plan, trajectories and clustered stopping locations.

These exist so a person can check by eye that the simulation (and later the learned stopping
locations) make sense. Everything uses matplotlib's object-oriented :class:`Figure` with the
Agg canvas, so no pyplot global state and no display is needed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.colors import Colormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from netrobot.shop.plot import draw_floor_plan, save_figure
from netrobot.shop.site import Site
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


def plot_trajectories(site: Site, frames: Iterable[Frame], path: str | Path, *,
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
    draw_floor_plan(ax, site)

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
    ax.set_title(title or f"{site.name}: {n_inter} interactions, {span:.0f} s, "
                 f"{len(stops)} stops > {MIN_STOP_S:g} s", fontsize=10)
    return save_figure(fig, path)


