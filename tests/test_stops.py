"""Stop locations: k from the data, unique names, JSON round trip, and agreement with the
simulator's true stop places."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from netrobot.learning.episodes import read_episode, segment_tracks, stops_by_role
from netrobot.learning.evaluation import read_truth_events
from netrobot.learning.stops import MIDDLE, StopLocations, name_clusters
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import load_scenario

OBJECTS = {"DOOR": (0.0, 0.0), "SONY": (4.0, 0.0), "CANON": (0.0, 4.0)}


def _blobs(centres, n=30, sd=0.08, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.vstack([rng.normal(c, sd, (n, 2)) for c in centres])


def test_k_is_chosen_by_silhouette_and_clusters_are_named_after_objects():
    xy = _blobs([(0.1, 0.1), (3.9, 0.1), (0.1, 3.8)])
    model = StopLocations(OBJECTS).fit({"customer": xy})
    assert model.k_["customer"] == 3
    assert model.silhouette_["customer"] > 0.8
    assert sorted(model.names_["customer"]) == ["CANON", "DOOR", "SONY"]
    assert model.label(3.7, 0.3, "customer") == "SONY"
    assert model.label(0.0, 3.0, "customer") == "CANON"
    assert model.label(1.0, 1.0, "robot") == "NONE"


def test_fixed_k_overrides_silhouette_per_role():
    xy = _blobs([(0.1, 0.1), (3.9, 0.1), (0.1, 3.8)])
    model = StopLocations(OBJECTS, n_clusters={"shopkeeper": 2}).fit(
        {"customer": xy, "shopkeeper": xy})
    assert model.k_ == {"customer": 3, "shopkeeper": 2}
    assert model.silhouette_["shopkeeper"] is None


def test_second_cluster_at_an_object_gets_a_suffix_and_far_ones_are_middle():
    centres = np.array([[0.1, 0.0], [0.0, 0.7], [2.0, 2.0], [2.1, 2.6]])
    names = name_clusters(centres, OBJECTS, max_name_m=1.0)
    assert names[:2] == ["DOOR", "DOOR_2"]
    assert sorted(names[2:]) == [MIDDLE, f"{MIDDLE}_2"]
    # the busier of two clusters near one object gets the plain name
    assert name_clusters(centres[:2], OBJECTS, 1.0, sizes=[2, 20]) == ["DOOR_2", "DOOR"]


def test_assignment_prefers_one_object_per_cluster_over_nearest():
    # B is a little nearer DOOR than SONY, but A is at DOOR: B is SONY, not DOOR_2
    objects = {"DOOR": (0.0, 0.0), "SONY": (1.6, 0.0)}
    names = name_clusters(np.array([[0.0, 0.0], [0.78, 0.0]]), objects, max_name_m=1.2)
    assert names == ["DOOR", "SONY"]


def test_config_is_json_and_round_trips():
    xy = _blobs([(0.1, 0.1), (3.9, 0.1)])
    model = StopLocations(OBJECTS, k_range=(2, 5)).fit({"customer": xy})
    config = json.loads(json.dumps(model.to_config()))
    again = StopLocations.from_config(config)
    assert again.names_ == model.names_
    np.testing.assert_allclose(again.centres_["customer"], model.centres_["customer"], atol=1e-6)
    probe = np.random.default_rng(1).uniform(-1, 5, (50, 2))
    assert again.labels("customer", probe) == model.labels("customer", probe)
    with pytest.raises(ValueError):
        StopLocations.from_config({**config, "version": 99})


def test_too_few_stops_still_fit():
    model = StopLocations(OBJECTS).fit({"customer": [[0.0, 0.1]], "shopkeeper": [[4, 0], [0, 4]]})
    assert model.names_["customer"] == ["DOOR"]
    assert model.k_["shopkeeper"] == 2


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    scenario = load_scenario("camera-shop")
    path = tmp_path_factory.mktemp("stops") / "day.mcap"
    result = simulate_to_mcap(scenario, path, interactions=20, seed=1, progress=False)
    episode = read_episode(result.paths, tracks="truth")
    episode.events = read_truth_events(result.paths)  # the simulator's places score the names
    segment_tracks(episode)
    return scenario, episode


def _true_places(episode) -> dict[str, tuple[list, list]]:
    """Per role: stop positions and the simulator's place for each (the place of the last
    enter/stop truth event of that person before the middle of the stop)."""
    marks: dict[int, list[tuple[float, str]]] = {}
    for e in episode.events:
        if e.event in ("enter", "stop") and e.place_to:
            marks.setdefault(e.track_id, []).append((episode.s(e.stamp_ns), e.place_to))
    out: dict[str, tuple[list, list]] = {}
    for track in episode.tracks.values():
        for s in track.segments:
            if s.motion != "stopped":
                continue
            mid = (s.start_s + s.end_s) / 2
            prior = [p for t, p in marks.get(track.track_id, []) if t <= mid + 0.5]
            if prior:
                xy, places = out.setdefault(track.role, ([], []))
                xy.append((s.x, s.y))
                places.append(prior[-1].upper())
    return out


def test_stop_clusters_match_true_stop_places(simulated, tmp_path):
    scenario, episode = simulated
    model = StopLocations(scenario.site.place_positions()).fit(stops_by_role(episode))
    truth = _true_places(episode)
    pooled_true, pooled_pred = [], []
    for role, (xy, places) in truth.items():
        labels = model.labels(role, xy)
        pooled_true += [f"{role}:{p}" for p in places]
        pooled_pred += [f"{role}:{n}" for n in labels]
        base = [n.split("_")[0] if n.rsplit("_", 1)[-1].isdigit() else n for n in labels]
        # names are right up to the suffix of a second spot at the same object
        assert np.mean([b == p for b, p in zip(base, places, strict=True)]) >= 0.9, role
    customer_xy, customer_places = truth["customer"]
    assert adjusted_rand_score(customer_places, model.labels("customer", customer_xy)) >= 0.9
    assert adjusted_rand_score(pooled_true, pooled_pred) >= 0.9
    assert {"DOOR", "SONY", "PANASONIC", "CANON"} <= set(model.names_["customer"])
    assert "SERVICE_COUNTER" in model.names_["shopkeeper"]


def test_figure_2_plot(simulated, tmp_path):
    pytest.importorskip("matplotlib")
    from netrobot.learning.plots import plot_stop_clusters

    scenario, episode = simulated
    stops = stops_by_role(episode)
    model = StopLocations(scenario.site.place_positions()).fit(stops)
    out = plot_stop_clusters(model, scenario.site, stops, tmp_path / "fig2.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
