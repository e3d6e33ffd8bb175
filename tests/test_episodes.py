"""Recordings -> action-pair rows: pairing rules on constructed actions, and a simulated day."""

from __future__ import annotations

import dataclasses
import re

import pytest

from netrobot.learning.episodes import (
    Action,
    Trial,
    pair_actions,
    read_episode,
    rows_from_episode,
    rows_from_recording,
)
from netrobot.learning.evaluation import read_truth_events
from netrobot.learning.rows import FORMATIONS, NONE, read_interactions_csv, write_interactions_csv
from netrobot.learning.stops import StopLocations
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import load_scenario

TRIAL = Trial("t1", 0.0, 100.0)


def _c(t, kind="speech", **kw):
    return Action(t, "customer", kind, 1, **kw)


def _s(t, kind="speech", **kw):
    return Action(t, "shopkeeper", kind, 2, **kw)


def test_each_customer_action_pairs_with_the_next_shopkeeper_action():
    acts = [_c(1, text="how much"), _s(3, text="650 dollars"), _c(5, text="thanks"),
            _s(6, text="bye"), _s(7, text="more talk")]
    pairs = pair_actions(acts, [TRIAL])
    assert [(a.text, [r.text for r in resp]) for _, a, resp, _ in pairs] == [
        ("how much", ["650 dollars"]), ("thanks", ["bye"])]
    assert pairs[0][3] == 5  # the next action after the response


def test_customer_acting_again_first_means_no_response():
    acts = [_c(1, "motion", from_="DOOR", to="SONY"), _c(8, text="excuse me"),
            _s(10, "motion", from_="SERVICE_COUNTER", to="SONY", arrive_s=14)]
    pairs = pair_actions(acts, [TRIAL])
    assert [len(resp) for _, _, resp, _ in pairs] == [0, 1]


def test_walk_and_speech_close_together_are_one_response():
    walk = _s(10, "motion", from_="SERVICE_COUNTER", to="SONY", arrive_s=14)
    acts = [_c(8, text="excuse me"), walk, _s(17, text="may I help you", start_s=15),
            _s(30, text="anything else", start_s=28)]
    (_, _, resp, nxt), = pair_actions(acts, [TRIAL])
    assert resp == [walk, acts[2]]
    assert nxt == 30
    # too long after the arrival: only the walk
    late = dataclasses.replace(acts[2], start_s=25)
    (_, _, resp, _), = pair_actions([acts[0], walk, late], [TRIAL])
    assert resp == [walk]


def test_setting_off_together_is_following_not_answering():
    acts = [_c(1, text="how much"), _s(5.0, "motion"), _c(5.1, "motion")]
    pairs = pair_actions(acts, [TRIAL])
    assert [len(r) for _, _, r, _ in pairs] == [0, 1]


def test_responses_stay_inside_the_trial():
    acts = [_c(99, text="bye"), _s(101, text="see you")]
    (_, _, resp, nxt), = pair_actions(acts, [TRIAL])
    assert resp == [] and nxt is None


@pytest.fixture(scope="module")
def day(tmp_path_factory):
    scenario = load_scenario("camera-shop")
    path = tmp_path_factory.mktemp("episodes") / "day.mcap"
    result = simulate_to_mcap(scenario, path, interactions=8, seed=2, progress=False)
    return scenario, result.paths


def test_rows_from_a_simulated_day(day, tmp_path):
    scenario, paths = day
    rows = rows_from_recording(paths, scenario.site, tracks="truth")
    # a trial is a customer's visit, found from presence: one per simulated interaction
    truth = read_truth_events(paths)
    interactions = {e.interaction_id for e in truth if e.interaction_id}
    customers = {e.track_id for e in truth if e.role == "customer" and e.event == "enter"}
    trials = {r.trial for r in rows}
    assert len(trials) == len(interactions) == len(customers)
    assert len(rows) >= 5 * len(interactions)
    label = re.compile(r"^[A-Z_0-9]+$")
    for r in rows:
        assert r.formation in FORMATIONS and r.out_formation in FORMATIONS
        for field in ("formation_target", "customer_from", "customer_to", "customer_location",
                      "shopkeeper_from", "shopkeeper_to", "shopkeeper_location",
                      "out_shopkeeper_location", "out_shopkeeper_from", "out_shopkeeper_to"):
            assert label.match(getattr(r, field)), (field, r)
        # a row is one customer action: a motion, an utterance or a yield (still, silent)
        assert [r.customer_from != NONE, r.customer_speech != NONE,
                r.customer_yield].count(True) == 1, r
    for trial in trials:
        mine = [r for r in rows if r.trial == trial]
        assert [r.index for r in mine] == list(range(len(mine)))
        assert [r.timestamp_s for r in mine] == sorted(r.timestamp_s for r in mine)
        assert mine[0].customer_from == "DOOR"  # every visit starts by walking in
    assert any(r.shopkeeper_speech == NONE for r in rows)  # no-response / walk-only rows
    assert any(r.shopkeeper_speech != NONE for r in rows)
    assert any(r.formation == "PRESENT_X" and r.formation_target != NONE for r in rows)
    presented = [r for r in rows if r.out_formation == "PRESENT_X"]
    assert presented and all(r.out_formation_target in ("SONY", "PANASONIC", "CANON")
                             for r in presented)
    # the dataset layout round-trips
    write_interactions_csv(rows, tmp_path / "rows.csv")
    again = read_interactions_csv(tmp_path / "rows.csv")
    assert [(r.trial, r.customer_speech, r.shopkeeper_speech) for r in again] == [
        (r.trial, r.customer_speech, r.shopkeeper_speech) for r in rows]


def test_a_given_stop_model_is_used(day):
    scenario, paths = day
    rows, model = rows_from_episode(read_episode(paths, tracks="truth"), scenario.site)
    reloaded = StopLocations.from_config(model.to_config())
    assert rows_from_recording(paths, scenario.site, stops=reloaded, tracks="truth") == rows
