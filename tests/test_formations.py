"""Formation recognition: constructed geometry and per-frame agreement with the simulator."""

from __future__ import annotations

import math

import pytest

from netrobot import codec
from netrobot.geometry import Pose
from netrobot.learning.episodes import read_episode
from netrobot.learning.formations import (
    FACE_TO_FACE,
    KIND_OF_TRUTH,
    PRESENT,
    WAITING,
    Formation,
    FormationClassifier,
    FormationConfig,
)
from netrobot.messages import FormationState, PersonTrack
from netrobot.recording.reader import read_messages
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import load_scenario

PRODUCTS = {"SONY": (0.0, 1.0)}
UP, DOWN, LEFT, RIGHT = math.pi / 2, -math.pi / 2, math.pi, 0.0


def test_present_object_needs_both_near_oriented_and_in_view():
    fc = FormationClassifier(PRODUCTS)
    customer = Pose(0.0, 0.0, UP)  # in front of the product, looking at it
    presenter = Pose(0.75, 0.25, math.atan2(0.5, -0.75))  # beside, half-turned to it
    assert fc.classify(customer, presenter) == Formation(PRESENT, "SONY")
    assert fc.classify(customer, Pose(0.75, 0.25, RIGHT)).kind == WAITING  # looks away
    assert fc.classify(customer, Pose(3.0, 0.25, LEFT)).kind == WAITING  # too far
    # behind the customer: oriented to the product, but out of the customer's view
    assert fc.classify(customer, Pose(0.0, -1.2, UP)).kind == WAITING


def test_face_to_face_within_hall_distance_and_facing_each_other():
    fc = FormationClassifier(PRODUCTS, locate=lambda x, y: "SERVICE_COUNTER")
    a, b = Pose(3.0, 0.0, RIGHT), Pose(4.0, 0.0, LEFT)
    assert fc.classify(a, b) == Formation(FACE_TO_FACE, "SERVICE_COUNTER")
    assert fc.classify(a, Pose(4.0, 0.0, RIGHT)).kind == WAITING  # one turned away
    assert fc.classify(a, Pose(6.0, 0.0, LEFT)).kind == WAITING  # beyond social-close range
    assert fc.classify(a, None) == Formation("NONE")


def test_hysteresis_holds_a_state_until_the_new_one_lasted():
    fc = FormationClassifier(PRODUCTS, FormationConfig(min_hold_s=1.0))
    a, b, away = Pose(3.0, 0.0, RIGHT), Pose(4.0, 0.0, LEFT), Pose(4.0, 0.0, RIGHT)
    assert fc.step(0.0, a, away).kind == WAITING  # the first state is taken at once
    assert fc.step(0.5, a, b).kind == WAITING
    assert fc.step(1.0, a, away).kind == WAITING  # a flicker resets the candidate
    assert fc.step(1.2, a, b).kind == WAITING
    assert fc.step(2.1, a, b).kind == WAITING
    assert fc.step(2.2, a, b).kind == FACE_TO_FACE
    assert fc.step(2.3, None, b).kind == "NONE"  # someone leaving ends it at once
    out = fc.predict([0, 0.5, 1.6], [a, a, a], [b, away, away])
    assert [f.kind for f in out] == [FACE_TO_FACE, FACE_TO_FACE, WAITING]


@pytest.mark.parametrize("seed", [1, 4])
def test_per_frame_accuracy_against_simulator_truth(tmp_path, seed):
    scenario = load_scenario("camera-shop")
    result = simulate_to_mcap(scenario, tmp_path / "day.mcap", interactions=6, seed=seed,
                              progress=False)
    poses: dict[int, dict[str, Pose]] = {}
    truth: dict[int, Formation] = {}
    for msg in read_messages(result.paths, topics=["netrobot/*/truth/track/*",
                                                   "netrobot/*/truth/formation/*"]):
        s = codec.decode_json(msg.data, msg.schema_name)
        if isinstance(s, PersonTrack):
            poses.setdefault(s.stamp_ns, {})[s.role] = Pose(s.x, s.y, s.facing_angle_rad)
        elif isinstance(s, FormationState):
            target = s.target.name.upper() if s.target and s.kind == "present_object" else "NONE"
            truth[s.stamp_ns] = Formation(KIND_OF_TRUTH[s.kind], target)
    fc = FormationClassifier(scenario.site.product_positions())
    scored = correct = 0
    for ns in sorted(truth):
        frame = poses.get(ns, {})
        got = fc.step(ns / 1e9, frame.get("customer"), frame.get("shopkeeper"))
        want = truth[ns]
        if want.kind == "NONE":
            continue
        scored += 1
        correct += got.kind == want.kind and (want.kind != PRESENT or got.target == want.target)
    assert scored > 1000
    assert correct / scored >= 0.9
    # the reading path used by episodes sees the same tracks
    assert len(read_episode(result.paths, tracks="truth").tracks) == 7
