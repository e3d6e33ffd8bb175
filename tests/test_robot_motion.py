"""Robot motion: planner + dynamic window controller on the camera-shop floor."""

import math

import pytest

from netrobot.robot.motion import MotionLimits, MotionState, Navigator, Obstacle, carrot
from netrobot.shop.navigation import FloorGrid
from netrobot.shop.site import load_site

SHOP = load_site("camera-shop")
GRID = FloorGrid.from_site(SHOP, clearance=0.25)
DT = 0.1


def drive(nav, people=(), seconds=60.0, check=None):
    for _ in range(round(seconds / DT)):
        state = nav.step(DT, list(people))
        if check:
            check(state)
        if state.arrived:
            return state
    raise AssertionError(f"did not arrive: {nav.state}")


def test_reaches_the_goal_around_furniture_and_turns_to_its_heading():
    # from the counter past the pillar to beside the Sony display
    nav = Navigator(GRID, MotionState(5.2, 1.65, math.pi))
    nav.set_goal((1.95, 3.45, math.pi / 2))
    box = SHOP.room.obstacles[0]
    seen = []
    state = drive(nav, check=lambda s: seen.append((s.x, s.y)))
    assert math.dist((state.x, state.y), (1.95, 3.45)) < 0.06
    assert abs(math.remainder(state.theta - math.pi / 2, math.tau)) < 0.1
    assert not state.moving
    assert all(GRID.is_free(x, y) for x, y in seen)
    assert not any(box.contains(x, y, margin=0.2) for x, y in seen)


def test_goes_around_the_pillar_when_it_is_straight_ahead():
    nav = Navigator(GRID, MotionState(1.5, 2.4, 0.0))
    nav.set_goal((4.5, 2.4, 0.0))
    box = SHOP.room.obstacles[0]
    state = drive(nav, check=lambda s: None if not box.contains(s.x, s.y, 0.2)
                  else pytest.fail(f"hit the pillar at {s}"))
    assert math.dist((state.x, state.y), (4.5, 2.4)) < 0.06


def test_avoids_a_person_standing_in_the_way():
    person = Obstacle(2.8, 1.5)
    nav = Navigator(GRID, MotionState(1.0, 1.5, 0.0))
    nav.set_goal((4.5, 1.5, 0.0))
    closest = []
    state = drive(nav, [person], check=lambda s: closest.append(math.dist((s.x, s.y),
                                                                            (2.8, 1.5))))
    assert math.dist((state.x, state.y), (4.5, 1.5)) < 0.06
    assert min(closest) > 0.5  # never touched (robot radius + body radius)


def test_gives_way_to_a_person_walking_across():
    nav = Navigator(GRID, MotionState(1.0, 1.5, 0.0))
    nav.set_goal((4.5, 1.5, 0.0))
    t, closest = 0.0, math.inf
    for _ in range(600):
        t += DT
        walker = Obstacle(2.6, 0.4 + 0.6 * t, 0.0, 0.6) if t < 6 else Obstacle(2.6, 4.0)
        s = nav.step(DT, [walker])
        closest = min(closest, math.dist((s.x, s.y), (walker.x, walker.y)))
        if s.arrived:
            break
    assert s.arrived and closest > 0.45


def test_respects_speed_and_acceleration_limits():
    limits = MotionLimits(v_max=0.5, w_max=1.0, a_max=0.4, alpha_max=2.0)
    nav = Navigator(GRID, MotionState(1.0, 1.0, -math.pi / 2), limits=limits)
    nav.set_goal((4.0, 3.0, 0.0))
    prev = [0.0, 0.0]

    def check(s):
        assert 0.0 <= s.v <= 0.5 + 1e-9 and abs(s.w) <= 1.0 + 1e-9
        assert abs(s.v - prev[0]) <= 0.4 * DT + 1e-9
        assert abs(s.w - prev[1]) <= 2.0 * DT + 1e-9
        prev[:] = [s.v, s.w]

    drive(nav, check=check)
    assert max(0.0, prev[0]) == 0.0


def test_stops_and_stays_at_the_goal_and_follows_a_moved_goal():
    nav = Navigator(GRID, MotionState(1.0, 1.0, 0.0))
    nav.set_goal((2.0, 1.0, 0.0))
    drive(nav)
    for _ in range(20):
        s = nav.step(DT)
        assert s.arrived and s.v == 0.0
    nav.set_goal((2.0, 2.0, math.pi))
    s = drive(nav)
    assert math.dist((s.x, s.y), (2.0, 2.0)) < 0.06


def test_carrot_is_lookahead_along_the_path():
    path = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]
    assert carrot(path, (0.5, 0.1), 0.8)[0] == pytest.approx((1.0, 0.3))
    assert carrot(path, (1.0, 0.9), 0.8)[0] == (1.0, 1.0)


def test_a_corner_the_window_cannot_see_round_does_not_strand_the_robot():
    """Found in the closed loop: from beside the Canon table towards Panasonic the path bends
    at once, the window's carrot lies past the bend and no rollout reaches it; replanning gives
    the same path. The robot then drives corner to corner and arrives."""
    nav = Navigator(GRID, MotionState(5.21, 2.33, 0.0))
    nav.set_goal((3.95, 3.45, math.atan2(3.2 - 3.45, 3.2 - 3.95)))
    customer = [Obstacle(3.2, 3.2)]
    for _ in range(300):
        if nav.step(0.1, customer).arrived:
            break
    assert nav.state.arrived
    assert math.dist((nav.state.x, nav.state.y), (3.95, 3.45)) < 0.1
    stuck = Navigator(GRID, MotionState(5.21, 2.33, 0.0), stuck_s=math.inf)  # without it
    stuck.set_goal((3.95, 3.45, 0.0))
    for _ in range(100):
        stuck.step(0.1, customer)
    assert math.dist((stuck.state.x, stuck.state.y), (5.21, 2.33)) < 0.2
