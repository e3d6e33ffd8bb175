"""The closed loop with body cues: a customer who declines by a head shake alone, and one
who points at another product and asks "how much is that one?".

The simulated shop publishes skeletons; the gesture service (a recogniser trained on
simulated users' clips) turns them into gestures; the behaviour service hears them through
the same online row builder its model was trained with (training recordings' skeletons
through the same gesture core, ``netrobot train --gestures``).
"""

import pytest

from netrobot.bus.local import local_peers
from netrobot.cli.body import recording_cues
from netrobot.demo.body import gesture_teaching_shop, simulated_recognizer
from netrobot.demo.closed_loop import closed_loop
from netrobot.learning.model import ShopkeeperModel, read_inputs
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.robot_customer import CustomerPlan, Visit
from netrobot.sim.scenario import load_scenario

SHOP = load_scenario("camera-shop").narrowed(("ask_price", "ask_zoom"))
SPEED = 8.0


@pytest.fixture(scope="module")
def recognizer():
    return simulated_recognizer(SHOP.site, n_users=5, seed=1, n_iter=10)


@pytest.fixture(scope="module")
def model(recognizer, tmp_path_factory):
    path = tmp_path_factory.mktemp("gesture-loop") / "train.mcap"
    [recording] = simulate_to_mcap(gesture_teaching_shop(SHOP), path, interactions=30, seed=11,
                                   progress=False, skeletons=True).paths
    # ablation on truth tracks: the simulated skeletons carry the people's true ids, and
    # joining skeletons to the tracker's tracks is not built yet (issue 21's note)
    data = read_inputs([str(recording)], SHOP.site, tracks="truth", cues=lambda files:
                       recording_cues(files, recognizer, SHOP.site, track_kind="truth"))
    assert any(r.customer_gesture == "SHAKE" for r in data.rows), "no shake in training"
    return ShopkeeperModel(kind="improved", site=SHOP.site.name, stops=data.stops).fit(data.rows)


def _run(model, recognizer, plans, seed=0):
    with local_peers(3, site=SHOP.site.name) as sessions, closed_loop(
            sessions, SHOP, model, plans, speed=SPEED, seed=seed, gestures=recognizer,
            track_kind="truth") as loop:
        assert loop.world.wait_finished(240), "the customers did not finish"
    return loop


def _is_offer(text):
    return any(o.lower() in text.lower() for o in SHOP.dialogue.offers_help)


@pytest.mark.xfail(strict=False, reason=(
    "open (issue 21): in 1 of 3 runs on the merged main the robot offered help again after a "
    "silent head shake; it passed alone and on the branch (cause not found)"))
def test_a_head_shake_alone_declines_and_the_robot_does_not_offer_again(model, recognizer):
    plans = [CustomerPlan((Visit("sony", decline=True, decline_by="silent_shake", browse_s=3.0),
                           Visit("panasonic", decline=True, decline_by="silent_shake",
                                 browse_s=6.0),
                           Visit("canon", decline=True, decline_by="silent_shake",
                                 browse_s=6.0)), farewell=False)]
    loop = _run(model, recognizer, plans, seed=3)
    world = loop.world
    declines = [e for e in world.exchanges if e.intent == "decline"]
    assert declines and not declines[0].customer_text, "the customer should decline silently"
    shakes = [s for s in loop.transcript.scenes if s.customer_motion == "shakes their head"]
    assert shakes, f"the behaviour service heard no shake; scenes {loop.transcript.scenes}"
    assert any(_is_offer(text) and t <= declines[0].t_s for t, _, text in world.hearing.said)
    repeated = [text for t, _, text in world.hearing.said
                if _is_offer(text) and t > declines[0].t_s + 1.0]
    assert not repeated, repeated
    gestures = next(s for s in loop.services if s.name == "gestures")
    assert gestures.counters["gestures.shake"] >= 1


def test_a_pointed_product_is_the_one_that_one_means(model, recognizer):
    plans = [CustomerPlan((Visit("sony", ("ask_price",), point_at="canon", browse_s=2.0),),
                          farewell=False)]
    loop = _run(model, recognizer, plans, seed=4)
    [asked] = [e for e in loop.world.exchanges if e.intent == "ask_price"]
    assert "that one" in asked.customer_text and asked.product == "canon"
    assert asked.robot_replies, "no reply"
    assert SHOP.answers_right("canon", "ask_price", asked.robot_replies[0]), (
        asked.robot_replies)
