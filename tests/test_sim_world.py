"""Simulated people and interactions: statistics, formation geometry, speech, determinism."""

import itertools
import math
from collections import Counter

import numpy as np
import pytest

from netrobot.sim.behaviour import browser, shop_day
from netrobot.sim.depth import DepthRenderer, PersonPose
from netrobot.sim.scenario import load_scenario
from netrobot.sim.world import Simulation

SCENARIO = load_scenario("camera-shop")


@pytest.fixture(scope="module")
def day():
    sim = Simulation(SCENARIO, seed=11, dt=0.1)
    sim.run_script(shop_day(sim, 40))
    frames = list(sim.frames(max_s=4 * 3600))
    assert sim.idle, "every visit ends"
    return sim, frames


def _events(frames, kind=None):
    return [e for f in frames for e in f.events if kind is None or e.kind == kind]


def test_every_customer_enters_and_leaves_by_the_door(day):
    _, frames = day
    enters, leaves = _events(frames, "enter"), _events(frames, "leave")
    assert len(enters) == len(leaves) == 40
    assert {e.place_to for e in enters} == {"door"}
    assert {e.place_from for e in leaves} == {"door"}


def test_walking_speeds_are_human(day):
    _, frames = day
    cruise = []
    for prev, cur in itertools.pairwise(frames):
        before = {p.id: p for p in prev.people}
        for p in cur.people:
            q = before.get(p.id)
            if q is None or not p.walking:
                continue
            accel = math.hypot(p.vx - q.vx, p.vy - q.vy) / 0.1
            speed = math.hypot(p.vx, p.vy)
            if accel < 0.05 and speed > 0.5:  # at cruising speed
                cruise.append(speed)
    cruise = np.array(cruise)
    assert len(cruise) > 500
    assert cruise.max() <= 1.4 + 1e-6  # nobody walks faster than they like to
    # ... nor slower, but for the moments they make way for someone
    assert np.percentile(cruise, 1) >= 0.8 - 1e-6
    assert 1.0 <= np.median(cruise) <= 1.2
    accels = [math.hypot(p.vx - q.vx, p.vy - q.vy) / 0.1
              for prev, cur in itertools.pairwise(frames)
              for p in cur.people for q in prev.people if p.id == q.id]
    assert max(accels) <= SCENARIO.behaviour.max_accel + 1e-6


def test_people_keep_off_furniture(day):
    _, frames = day
    for f in frames[::5]:
        for p in f.people:
            for box in SCENARIO.site.obstacles:
                assert not box.contains(p.x, p.y, margin=0.1), (p, box.name)


def test_stops_last_as_configured(day):
    _, frames = day
    stops = _events(frames, "stop")
    starts = _events(frames, "motion_start")
    assert len(stops) == len(starts)
    durations = []
    by_person: dict[int, float] = {}
    for e in sorted(stops + starts, key=lambda e: e.t_s):
        if e.kind == "stop":
            by_person[e.person_id] = e.t_s
        elif e.person_id in by_person:
            durations.append(e.t_s - by_person.pop(e.person_id))
    customer_stops = [d for d in durations if d > 0]
    assert np.median(customer_stops) > SCENARIO.behaviour.browse_s.low


def test_present_object_geometry(day):
    """Both near the product, within each other's view, the product in view of both."""
    _, frames = day
    checked = 0
    for f in frames[::10]:
        if f.formation.kind != "present_object":
            continue
        people = {p.id: p for p in f.people}
        customer, shopkeeper = (people[i] for i in f.formation.participants)
        if customer.walking or shopkeeper.walking:
            continue
        display = next(d for d in SCENARIO.site.displays if d.product == f.formation.target)
        table = display.table
        assert math.dist((customer.x, customer.y), (table.x, table.y)) < 1.3
        assert math.dist((shopkeeper.x, shopkeeper.y), (table.x, table.y)) < 1.3
        assert 0.5 < math.dist((customer.x, customer.y), (shopkeeper.x, shopkeeper.y)) < 1.3
        for p in (customer, shopkeeper):
            to_table = math.atan2(table.y - p.y, table.x - p.x)
            assert abs((to_table - p.heading + math.pi) % (2 * math.pi) - math.pi) < math.radians(
                70)
        checked += 1
    assert checked > 100


def test_formations_cover_the_three_states(day):
    _, frames = day
    kinds = Counter(f.formation.kind for f in frames)
    assert kinds["present_object"] > 0 and kinds["waiting"] > 0 and kinds["face_to_face"] > 0
    for f in frames[::10]:
        if f.formation.kind == "face_to_face":
            people = {p.id: p for p in f.people}
            a, b = (people[i] for i in f.formation.participants)
            if not (a.walking or b.walking):
                assert 0.7 < math.dist((a.x, a.y), (b.x, b.y)) < 1.3  # Hall: personal distance


def test_both_shopkeeper_styles_and_declined_offers_are_not_repeated(day):
    _, frames = day
    styles = Counter(e.style for e in _events(frames, "enter"))
    assert styles["proactive"] > 5 and styles["passive"] > 5
    speech = [e.utterance for e in _events(frames, "speech")]
    for interaction in {u.interaction_id for u in speech}:
        said = [u.intent for u in speech if u.interaction_id == interaction]
        if "decline" in said:
            after = said[said.index("decline") + 1:]
            if "offer_help" in after:
                assert "call" in after[: after.index("offer_help")], said


def test_asr_outcomes_match_the_configured_shares():
    sim = Simulation(SCENARIO, seed=2, dt=0.5)  # coarse steps: only speech matters here
    sim.run_script(shop_day(sim, 250))
    outcomes = Counter(e.utterance.recognition.outcome
                       for f in sim.frames() for e in f.events if e.kind == "speech")
    total = sum(outcomes.values())
    assert total > 2500
    for outcome, share in (("correct", 0.53), ("minor", 0.30), ("nonsense", 0.17)):
        assert abs(outcomes[outcome] / total - share) <= 0.03, outcomes


def test_same_seed_same_world_other_seed_other_world():
    def run(seed):
        sim = Simulation(SCENARIO, seed=seed, dt=0.1)
        sim.run_script(shop_day(sim, 2))
        return [(f.t_s, [(p.id, round(p.x, 9), round(p.y, 9)) for p in f.people],
                 [(e.kind, e.utterance.recognition.text if e.utterance else None)
                  for e in f.events]) for f in sim.frames()]

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_person_blobs_in_depth_frames_sit_at_ground_truth():
    sim = Simulation(SCENARIO, seed=3, dt=1 / 30)
    for _ in range(3):
        sim.run_script(browser(sim))
    renderers = [DepthRenderer(SCENARIO.site, s, seed=i)
                 for i, s in enumerate(SCENARIO.site.sensors)]
    checked = 0
    for n, frame in enumerate(sim.frames(max_s=20)):
        if n % 15:
            continue
        poses = [PersonPose(p.x, p.y, p.heading, p.height_m, p.shoulder_width_m)
                 for p in frame.people]
        for person, pose in zip(frame.people, poses, strict=True):
            if any(q is not pose and math.dist((q.x, q.y), (pose.x, pose.y)) < 0.6
                   for q in poses):
                continue
            for r in renderers:
                u, v, _ = r.camera.world_to_pixel(np.array([pose.x]), np.array([pose.y]),
                                                  np.array([pose.height_m - 0.05]))
                u, v = round(float(u[0])), round(float(v[0]))
                h, w = r.camera.shape
                if not (8 <= u < w - 8 and 8 <= v < h - 8):
                    continue
                clean = r.render_clean(poses)
                patch = clean[v - 3: v + 4, u - 3: u + 4]
                head_depth = r.sensor.height_m - person.height_m
                assert abs(float(np.median(patch)) - head_depth) < 0.08
                checked += 1
    assert checked > 10


def _closest_walking_approach(frames) -> list[float]:
    """Per frame, the smallest centre distance between two people of whom one walks."""
    out = []
    for f in frames:
        ds = [math.dist((a.x, a.y), (b.x, b.y)) for a, b in itertools.combinations(f.people, 2)
              if a.walking or b.walking]
        if ds:
            out.append(min(ds))
    return out


def test_walkers_facing_each_other_pass_without_touching():
    sim = Simulation(SCENARIO, seed=3, dt=1 / 30)
    west, east = (0.8, 1.8), (5.2, 1.8)  # the two ends of the open aisle along y = 1.8
    assert sim.grid.line_free(west, east)
    a, b = sim.spawn("customer", "door"), sim.spawn("customer", "door")
    (a.x, a.y), (b.x, b.y) = west, east

    def walk(person, goal):
        sim.walk(person, "door", xy=goal)
        yield lambda: not person.walking

    sim.run_script(walk(a, east))
    sim.run_script(walk(b, west))
    frames = list(sim.frames(max_s=30))
    assert sim.idle, "both arrive: nobody deadlocks"
    assert math.dist((a.x, a.y), east) < 0.05 and math.dist((b.x, b.y), west) < 0.05
    assert min(_closest_walking_approach(frames)) >= 0.45  # each stepped aside
    assert len(frames) * sim.dt < 1.2 * 4.4 / min(a.walk_speed, b.walk_speed) + 2.0


def test_a_crowd_keeps_personal_space():
    sim = Simulation(SCENARIO, seed=5, dt=1 / 30)
    sim.run_script(shop_day(sim, 2))
    for _ in range(6):
        sim.run_script(browser(sim, visits=2))
    frames = list(sim.frames(max_s=90))
    approach = np.array(_closest_walking_approach(frames))
    assert len(approach) > 1000
    assert np.mean(approach < 0.4) < 0.02  # bodies (about 0.45 m wide) seldom overlap
    enters = [e for f in frames for e in f.events if e.kind == "enter"]
    assert all(b.t_s - a.t_s > 0.5 for a, b in itertools.pairwise(enters)), "one at a time"
