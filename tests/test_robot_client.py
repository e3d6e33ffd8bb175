"""The robot client: the pure controller, and the service on a real bus."""

import math
import time

import msgspec
from helpers import wait_until

from netrobot import keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.messages import Location, PersonTrack, RobotAction, RobotState
from netrobot.robot.client import RobotClient, RobotController
from netrobot.shop.site import load_site

SHOP = load_site("camera-shop")
SITE = "test"
SONY_SPOT = (1.95, 3.45)


def track(x, y, vx=0.0, vy=0.0, tid=7, **kw):
    return PersonTrack(stamp_ns=0, frame_id="world", source="t", seq=0, track_id=tid, x=x, y=y,
                       vx=vx, vy=vy, speed=math.hypot(vx, vy), motion_angle_rad=0.0,
                       height_m=1.7, state="confirmed", role="customer", **kw)


def present(product="SONY", action_id="a1", text="This is the Sony RX100, a pocket camera.",
            stamp_ns=0):
    return RobotAction(stamp_ns=stamp_ns, frame_id="world", source="t", seq=0,
                       action_id=action_id, robot_id="robot", target_formation="present_object",
                       target_location=Location(name=product, x=1.9, y=3.4), model_version="v",
                       speech_text=text)


def facing(pose, xy):
    return abs(math.remainder(math.atan2(xy[1] - pose[1], xy[0] - pose[0]) - pose[2], math.tau))


def test_controller_speaks_while_moving_then_presents_beside_the_product():
    ctl = RobotController.from_site(SHOP)
    customer = track(1.2, 3.2)
    statuses = [ctl.step(0.1, present(), [customer]) for _ in range(200)]
    assert statuses[5].moving and statuses[5].speaking  # speaks while moving
    last = statuses[-1]
    assert not last.moving and last.arrived and not last.speaking
    assert math.dist(last.pose[:2], SONY_SPOT) < 0.06
    assert facing(last.pose, (1.2, 3.2)) < 0.1
    assert last.customer_id == 7 and last.action_id == "a1"


def test_controller_follows_a_customer_who_walks_to_another_product():
    ctl = RobotController.from_site(SHOP)
    action = present()
    for _ in range(150):
        status = ctl.step(0.1, action, [track(1.2, 3.2)])
    assert math.dist(status.pose[:2], SONY_SPOT) < 0.06
    # the customer walks to the Panasonic viewpoint at 1 m/s, then stands there
    x = 1.2
    for _ in range(250):
        x = min(3.2, x + 0.1)
        walking = x < 3.2
        status = ctl.step(0.1, action, [track(x, 3.2, vx=1.0 if walking else 0.0)])
    assert status.arrived
    assert math.dist(status.pose[:2], (2.45, 3.45)) < 0.06 or \
        math.dist(status.pose[:2], (3.95, 3.45)) < 0.06
    assert facing(status.pose, (3.2, 3.2)) < 0.1


def test_controller_ignores_its_own_track_and_avoids_others():
    ctl = RobotController.from_site(SHOP, start=(1.0, 1.5, 0.0))
    own = track(1.0, 1.5, tid=1, agent_id="robot")
    other = track(2.8, 1.5, tid=2)
    action = RobotAction(stamp_ns=0, frame_id="world", source="t", seq=0, action_id="w",
                         robot_id="robot", target_formation="waiting", target_location=None,
                         model_version="v")
    closest = math.inf
    for _ in range(400):
        own = track(*ctl.pose[:2], tid=1, agent_id="robot")
        status = ctl.step(0.1, action, [own, other])
        closest = min(closest, math.dist(status.pose[:2], (2.8, 1.5)))
        if status.arrived:
            break
    assert status.arrived and math.dist(status.pose[:2], (5.2, 1.65)) < 0.06
    assert closest > 0.5


def test_robot_client_on_the_bus(zenoh_peers):
    robot_peer, other_peer = zenoh_peers(2, site=SITE)
    states: list[RobotState] = []
    subscribe_samples(other_peer, keys.kind_expr("robot", "state", site=SITE),
                      lambda key, s: states.append(s))
    ctl = RobotController.from_site(SHOP)
    with RobotClient(robot_peer, ctl, site=SITE) as client:
        tracks = SamplePublisher(other_peer, keys.key("perception", "track", 7, site=SITE),
                                 PersonTrack.schema_name, source="tracker")
        actions = SamplePublisher(other_peer, keys.key("behaviour", "action", "robot",
                                                       site=SITE),
                                  RobotAction.schema_name, source="behaviour")
        assert actions.wait_for_subscribers() and tracks.wait_for_subscribers()
        wait_until(lambda: len(states) >= 3, what="robot state at 10 Hz")
        assert not states[-1].moving and states[-1].current_action_id is None
        tracks.put(track(1.2, 3.2))
        # garbage on the action key is counted, the robot goes on
        other_peer.put(keys.key("behaviour", "action", "robot", site=SITE), b"{not json")
        text = "This is the Sony RX100, a pocket camera."
        actions.put(present(text=text))
        wait_until(lambda: states and states[-1].moving and states[-1].speaking,
                   what="moving while speaking")
        assert states[-1].current_action_id == "a1" and states[-1].speech_text == text

        def arrived():
            tracks.put(track(1.2, 3.2))  # the tracker keeps publishing the customer
            s = states[-1]
            return not s.moving and math.dist((s.x, s.y), SONY_SPOT) < 0.06
        wait_until(arrived, timeout=30, what="robot stopped beside the Sony display")
        s = states[-1]
        assert facing((s.x, s.y, s.theta_rad), (1.2, 3.2)) < 0.1
        assert any(st.speaking and st.speech_text == text for st in states)
        assert any(k.startswith("invalid.") for k in client.counters.snapshot())
        # another robot's action is ignored
        actions.put(RobotAction(stamp_ns=0, frame_id="world", source="t", seq=0,
                                action_id="x", robot_id="robot-2",
                                target_formation="waiting", target_location=None,
                                model_version="v"))
        wait_until(lambda: client.counters["ignored.other_robot"] == 1, what="ignored action")
        assert states[-1].current_action_id == "a1"
    rates = [b.stamp_ns - a.stamp_ns for a, b in zip(states[-20:], states[-19:], strict=False)]
    assert 0.05e9 < sorted(rates)[len(rates) // 2] < 0.2e9  # about 10 Hz


YEAR_2065_NS = 3_000_000_000 * 10**9


def test_a_future_stamped_action_does_not_make_the_robot_ignore_the_next(zenoh_peers):
    """Before, the robot dropped every action older than the newest stamp it had seen: one
    action stamped in 2065 made it deaf. Now its own clock judges: 2065 is refused, a stamp
    within the clock's tolerance ahead counts as now, and the next real action wins."""
    robot_peer, other_peer = zenoh_peers(2, site=SITE)
    ctl = RobotController.from_site(SHOP)
    with RobotClient(robot_peer, ctl, site=SITE) as client:
        key = keys.key("behaviour", "action", "robot", site=SITE)
        actions = SamplePublisher(other_peer, key, RobotAction.schema_name, source="behaviour")
        assert actions.wait_for_subscribers()
        actions.put(present(action_id="future", stamp_ns=YEAR_2065_NS))
        raw = msgspec.json.encode({**msgspec.to_builtins(present(action_id="overflow")),
                                   "stamp_ns": 2**63 - 1})
        other_peer.put(key, raw, encoding=f"application/json;{RobotAction.schema_name}")
        wait_until(lambda: client.counters["invalid.clock"] == 1
                   and client.counters["invalid.schema"] == 1, what="both refused")
        ahead = time.time_ns() + 1_500_000_000  # inside the 2 s tolerance
        actions.put(present(action_id="ahead", stamp_ns=ahead))
        wait_until(lambda: client.counters["actions"] == 1, what="the slightly-ahead action")
        time.sleep(0.05)
        actions.put(present(action_id="real"))  # stamped now: before "ahead" claims to be
        wait_until(lambda: client.counters["actions"] == 2, what="the real action taken")
        wait_until(lambda: client.last_status is not None
                   and client.last_status.action_id == "real", what="the robot acting on it")
        assert client.counters["ignored.stale_action"] == 0
