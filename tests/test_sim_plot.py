"""The simulation plots render to real, non-blank PNGs (fast: two simulated interactions)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import imread

from netrobot.shop.plot import plot_stop_locations
from netrobot.sim.behaviour import shop_day
from netrobot.sim.plot import plot_trajectories, stop_segments
from netrobot.sim.scenario import load_scenario
from netrobot.sim.world import Frame, Simulation

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def day() -> tuple:
    scenario = load_scenario("camera-shop")
    sim = Simulation(scenario, seed=1, dt=0.1)
    sim.run_script(shop_day(sim, 2))
    frames: list[Frame] = list(sim.frames(max_s=600))
    return scenario, frames


def _check_png(path) -> np.ndarray:
    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_MAGIC
    image = imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 300
    return image


def test_stop_segments_find_both_roles(day):
    _, frames = day
    stops = stop_segments(frames)
    assert {s.role for s in stops} == {"customer", "shopkeeper"}
    assert all(s.duration_s > 1.0 for s in stops)


def test_plot_trajectories_writes_non_blank_png(day, tmp_path):
    scenario, frames = day
    out = plot_trajectories(scenario.site, frames, tmp_path / "traj.png", title="two visits",
                            max_interactions=2)
    image = _check_png(out)
    assert float(image[..., :3].std()) > 0.05


def test_plot_trajectories_limits_interactions(day, tmp_path):
    scenario, frames = day
    _check_png(plot_trajectories(scenario.site, frames, tmp_path / "one.png", max_interactions=1))


def test_plot_stop_locations_writes_png(day, tmp_path):
    scenario, frames = day
    stops = stop_segments(frames)
    places = scenario.site.places
    xy, labels, centres, names = {}, {}, {}, {}
    for role in ("customer", "shopkeeper"):
        pts = np.array([[s.x, s.y] for s in stops if s.role == role]).reshape(-1, 2)
        spots = np.array([[p.x, p.y] for p in places.values()])
        near = np.linalg.norm(pts[:, None] - spots[None], axis=2).argmin(axis=1)
        used = sorted(set(near.tolist()))
        xy[role] = pts
        labels[role] = np.array([used.index(k) for k in near])
        centres[role] = np.array([pts[near == k].mean(axis=0) for k in used])
        names[role] = [list(places)[k] for k in used]
    out = plot_stop_locations(scenario.site, xy, labels, centres, names, tmp_path / "stops.png")
    image = _check_png(out)
    assert float(image[..., :3].std()) > 0.05
    # Labels and centres are optional: plain stops still plot.
    _check_png(plot_stop_locations(scenario.site, xy, None, None, None, tmp_path / "plain.png"))
