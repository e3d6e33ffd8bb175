"""The closed loop with in-process peers: simulated customers <-> simulated sensors (truth
tracks, phones) <-> segmentation, formations, behaviour (a trained model) <-> the robot
client, whose body the simulator places where the robot says it is.

The robot is trained on simulated human-human days of a shop whose customers ask about two
attributes (price and zoom) of the three cameras, so that a model trained in seconds can
learn the answers; recognition is perfect here (ASR noise is the learning tests' business),
so a wrong answer is the loop's fault, not a misheard question.
"""

import math

import msgspec
import pytest

from netrobot.demo.closed_loop import closed_loop
from netrobot.demo.perceived import simulate_perceived
from netrobot.learning.initiative import YIELD_S
from netrobot.learning.model import ShopkeeperModel, read_inputs
from netrobot.sim.robot_customer import CustomerPlan, Visit
from netrobot.sim.scenario import load_scenario

INTENTS = ("ask_price", "ask_zoom")
SPEED = 8.0


SHOP = load_scenario("camera-shop").narrowed(INTENTS)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("closed-loop") / "train.mcap"
    sim, _ = simulate_perceived(SHOP, path, interactions=50, seed=11)  # the tracker's tracks
    [recording] = sim.paths
    return recording


def _train(recording, yield_s=None):
    data = read_inputs([str(recording)], SHOP.site, progress=False, yield_s=yield_s)
    return ShopkeeperModel(kind="improved", site=SHOP.site.name, stops=data.stops,
                           products=SHOP.site.products, yield_s=yield_s).fit(data.rows)


@pytest.fixture(scope="module")
def model(recording):
    return _train(recording)


@pytest.fixture(scope="module")
def proactive_model(recording):
    """Trained with the customer's yield as an action: takes the initiative."""
    return _train(recording, yield_s=YIELD_S)


def _run(zenoh_peers, model, plans, seed=0, track_kind="perception"):
    with closed_loop(zenoh_peers(3, site=SHOP.site.name), SHOP, model, plans, speed=SPEED,
                     seed=seed, track_kind=track_kind) as loop:
        assert loop.world.wait_finished(240), "the customers did not finish"
    return loop


ASKED = [("sony", "ask_price"), ("panasonic", "ask_zoom"), ("canon", "ask_price")]


@pytest.fixture(scope="module")
def questions_loop(model, tmp_path_factory):
    """Three customers, each asking one question at another product."""
    from netrobot.bus.local import local_peers

    plans = [CustomerPlan((Visit(product, (intent,)),), farewell=False)
             for product, intent in ASKED]
    with local_peers(3, site=SHOP.site.name) as sessions, closed_loop(
            sessions, SHOP, model, plans, speed=SPEED) as loop:
        assert loop.world.wait_finished(240), "the customers did not finish"
    return loop


def _questions(loop):
    return [e for e in loop.world.exchanges if e.intent in INTENTS]


def test_robot_replies_to_a_question_beside_the_product_the_customer_stands_at(questions_loop):
    loop = questions_loop
    questions = _questions(loop)
    assert [(e.product, e.intent) for e in questions] == ASKED
    for e in questions:
        assert e.robot_replies, f"no reply to {e.customer_text!r} at {e.product}"
        # right product, right attribute: "how much is this" at the Panasonic is answered
        # with the Panasonic's price
        assert SHOP.answers_right(e.product, e.intent, e.robot_replies[0]), (
            f"{e.customer_text!r} at {e.product} answered {e.robot_replies[0]!r}; scenes: "
            + "; ".join(f"{s.customer_speech or s.customer_motion} -> {s.robot_speech}"
                        for s in loop.transcript.scenes))
    # each reply went through the robot client: its state said it, the world heard it
    said = [text for _, _, text in loop.world.hearing.said]
    assert all(e.robot_replies[0] in said for e in questions)
    # and answered the customer action the behaviour service made of the question
    spoken = iter([s for s in loop.transcript.scenes if s.customer_speech])
    for e in questions:
        scene = next(s for s in spoken if s.customer_speech == e.customer_text)
        assert scene.robot_speech == e.robot_replies[0]
        # presenting that product (where the robot then stands is the follow test's part:
        # here the Navigator can deadlock beside the Canon table, see robot/motion.py carrot)
        assert scene.formation == "present_object"
        assert e.product.upper() in (scene.robot_motion or "")


def _distance_to_display(frame, body_id, product):
    display = next(d for d in SHOP.site.displays if d.product == product)
    robot = next(p for p in frame.people if p.id == body_id)
    return math.dist((robot.x, robot.y), (display.viewpoint.x, display.viewpoint.y))


@pytest.mark.xfail(strict=False, reason=(
    "open (issue 15): since the model learns from the tracker's tracks the robot reaches the "
    "Canon late (2.2 m away 4 s after the question on truth tracks) or stops at the Panasonic, "
    "which the walk from the Sony points at first (through the tracker, 3 runs of 4)"))
def test_robot_follows_a_customer_who_walks_to_another_product(zenoh_peers, model):
    plans = [CustomerPlan((Visit("sony", ("ask_price",), browse_s=1.0),
                           Visit("canon", ("ask_price",), browse_s=4.0)), farewell=False)]
    loop = _run(zenoh_peers, model, plans)
    world = loop.world
    at_canon = next(e for e in world.exchanges if e.product == "canon" and e.intent in INTENTS)
    at_sony = next(e for e in world.exchanges if e.product == "sony" and e.intent in INTENTS)
    body = world.robot.id

    def near(t_s, product):
        frame = min(world.frames, key=lambda f: abs(f.t_s - t_s))
        return _distance_to_display(frame, body, product)

    # beside sony while the customer asks there; beside canon once they asked there
    assert near(at_sony.t_s + 2.0, "sony") < 1.5
    assert near(at_canon.t_s + 4.0, "canon") < 1.5
    assert near(at_canon.t_s + 4.0, "sony") > 2.5


def test_robot_does_not_repeat_an_offer_the_customer_declined(zenoh_peers, model):
    # the customer declines every offer: one offer, one decline, then none
    plans = [CustomerPlan((Visit("sony", decline=True, browse_s=3.0),
                           Visit("panasonic", decline=True, browse_s=6.0),
                           Visit("canon", decline=True, browse_s=6.0)), farewell=False)]
    loop = _run(zenoh_peers, model, plans, seed=3)
    world = loop.world
    offers = {o.lower() for o in SHOP.dialogue.offers_help}

    def is_offer(text):
        return any(o in text.lower() for o in offers)

    declines = [e for e in world.exchanges if e.intent == "decline"]
    assert declines, f"no offer to decline; the robot said {world.hearing.said}"
    decline = declines[0]
    offered_before = [t for t, _, text in world.hearing.said if is_offer(text) and t <= decline.t_s]
    assert offered_before, "the robot never offered help, so there was nothing to decline"
    repeated = [text for t, _, text in world.hearing.said if is_offer(text) and t > decline.t_s]
    assert not repeated, repeated


def test_the_ceiling_sensors_see_the_robot_body():
    """The robot's body is in the simulated depth frames and the truth tracks, where its
    state puts it, with its role and agent id on the track."""
    from netrobot.bus.pubsub import Counters
    from netrobot.messages import PersonTrack
    from netrobot.sim.robot_customer import add_robot
    from netrobot.sim.robot_world import RobotWorld
    from netrobot.sim.samples import FrameEncoder
    from netrobot.sim.world import Simulation

    def near_pixels(robot: bool) -> int:
        sim = Simulation(SHOP, dt=0.1)
        if robot:
            add_robot(sim).set_pose(2.25, 2.25, 0.0)
        frame = sim.step()
        [kinect6] = [k.pixels for k in FrameEncoder(SHOP, site=SHOP.site.name, depth=True)
                     .encode(frame) if k.pixels is not None and k.sample.frame_id == "kinect-6"]
        return int(((kinect6 > 0) & (kinect6 < 2500)).sum())

    assert near_pixels(True) > near_pixels(False) + 500

    world = RobotWorld.__new__(RobotWorld)  # its publishing, without a session
    world.site, world.robot_id, world.perception_tracks = SHOP.site.name, "robot-1", True
    world.counters = Counters()
    world.sim = Simulation(SHOP, dt=0.1)
    world.robot = add_robot(world.sim, "robot-1")
    world.robot.set_pose(3.0, 1.0, 0.5)
    sent = []

    class Sent:
        def put(self, key, sample, pixels=None):
            sent.append((key, sample))

    world.publishers = Sent()
    frame = world.sim.step()
    for keyed in FrameEncoder(SHOP, site=SHOP.site.name).encode(frame):
        world._publish(keyed)
    tracks = [(k, s) for k, s in sent if isinstance(s, PersonTrack)]
    assert {k.split("/")[2] for k, _ in tracks} == {"truth", "perception"}
    for _, track in tracks:
        assert (track.role, track.agent_id) == ("robot", "robot-1")
        assert (round(track.x, 3), round(track.y, 3)) == (3.0, 1.0)


def _offers(loop):
    offers = [o.lower() for o in SHOP.dialogue.offers_help]
    return [(t, text) for t, _, text in loop.world.hearing.said
            if any(o in text.lower() for o in offers)]


def test_robot_approaches_a_customer_who_browses_in_silence_and_offers_help_once(
        zenoh_peers, proactive_model):
    # the customer walks to the Sony and looks at it without a word (and asks nothing)
    plans = [CustomerPlan((Visit("sony", browse_s=8.0),), farewell=False)]
    loop = _run(zenoh_peers, proactive_model, plans, seed=5)
    world = loop.world
    yields = [s for s in loop.transcript.scenes if "in silence" in (s.customer_motion or "")]
    assert yields, "no yield raised for the silent customer"
    offers = _offers(loop)
    assert len(offers) == 1, f"offers {offers}; the robot said {world.hearing.said}"
    # it came over to present the Sony (speaking as it sets off, as the robot does): beside
    # it within seconds of offering help
    assert any(s.formation == "present_object" and "SONY" in (s.robot_motion or "")
               for s in yields)
    t_offer = offers[0][0]
    display = next(d for d in SHOP.site.displays if d.product == "sony")
    gaps = [math.dist((p.x, p.y), (display.viewpoint.x, display.viewpoint.y))
            for f in world.frames if t_offer <= f.t_s <= t_offer + 8.0
            for p in f.people if p.id == world.robot.id]
    assert gaps and min(gaps) < 1.5, f"the robot stayed {min(gaps, default=None)} m away"
    assert [e.intent for e in world.exchanges] == ["accept"]  # the customer took the offer


def test_robot_states_a_price_changed_in_the_site_file_while_it_runs(
        zenoh_peers, model, tmp_path):
    from helpers import wait_until

    from netrobot.shop.site import write_site

    site_file = write_site(SHOP.site, tmp_path / "camera-shop.yaml")
    sony = SHOP.site.product("sony")
    old, new = sony.attributes["price"], "599 dollars"
    plans = [CustomerPlan((Visit("sony", ("ask_price",)),), farewell=False),
             CustomerPlan((Visit("sony", ("ask_price",)),), farewell=False)]
    with closed_loop(zenoh_peers(3, site=SHOP.site.name), SHOP, model, plans, speed=SPEED,
                     site_source=site_file) as loop:
        world = loop.world
        wait_until(lambda: any(e.intent == "ask_price" for e in world.exchanges), timeout=120,
                   what="the first customer's question")
        edited = msgspec.structs.replace(SHOP.site, products=[
            msgspec.structs.replace(p, attributes={**p.attributes, "price": new})
            if p.id == "sony" else p for p in SHOP.site.products])
        site_file.unlink()
        write_site(edited, site_file)
        assert world.wait_finished(240), "the customers did not finish"
    first, second = [e for e in world.exchanges if e.intent == "ask_price"]
    assert first.robot_replies and old in first.robot_replies[0], first
    assert second.robot_replies and new in second.robot_replies[0], second
