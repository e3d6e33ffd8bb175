"""People from the network: tracks stitched into persons, roles from phone registrations,
behaviour and the track source, never from ground truth."""

from dataclasses import dataclass

import numpy as np

from netrobot.learning.people import People
from netrobot.messages import AsrUtterance, SpeakerAssociation

HOME = (5.2, 1.65)
DOOR = (0.7, 0.4)


@dataclass
class Frag:
    track_id: int
    role: str
    t: np.ndarray
    xy: np.ndarray


def walk(tid, t0, t1, a, b, role="unknown", hz=10.0):
    t = np.arange(t0, t1, 1 / hz)
    s = (t - t0) / max(t1 - t0, 1e-9)
    xy = np.outer(1 - s, a) + np.outer(s, b)
    return Frag(tid, role, t, xy)


def stay(tid, t0, t1, at, role="unknown"):
    return walk(tid, t0, t1, at, at, role)


def join(tid, *parts):
    return Frag(tid, parts[0].role, np.concatenate([p.t for p in parts]),
                np.concatenate([p.xy for p in parts]))


def association(tid, role, device="phone-1"):
    return SpeakerAssociation(stamp_ns=1, frame_id="world", source="phones", seq=0,
                              device_id=device, speaker_role=role, track_id=tid,
                              method="kept")


def utterance(tid, role, device="phone-2"):
    return AsrUtterance(stamp_ns=1, frame_id="world", source=device, seq=0, utterance_id="u1",
                        device_id=device, speaker_role=role, tap_start_ns=0, tap_end_ns=1,
                        text="how much is it", confidence=0.9, language="en-US",
                        track_id=tid)


def fit(tracks, *args, **kwargs):
    return People().fit({t.track_id: t for t in tracks}, *args, home=HOME, door=DOOR,
                        **kwargs)


def test_a_track_reborn_near_where_it_was_lost_is_the_same_person():
    a = walk(1, 0.0, 10.0, (1.0, 1.0), (3.0, 1.0))
    b = walk(7, 11.2, 20.0, (3.8, 1.0), (4.0, 3.0))  # 1.2 s later, 0.8 m on: walked there
    far = walk(9, 10.5, 15.0, (1.0, 4.0), (2.0, 4.0))  # someone else, elsewhere
    people = fit([a, b, far])
    assert people.person_of_ == {1: 1, 7: 1, 9: 9}


def test_too_late_or_too_far_is_someone_else():
    a = walk(1, 0.0, 10.0, (1.0, 1.0), (3.0, 1.0))
    late = walk(2, 14.0, 20.0, (3.0, 1.0), (3.0, 2.0))
    far = walk(3, 10.5, 20.0, (5.5, 4.0), (5.0, 4.0))
    assert set(fit([a, late, far]).person_of_.values()) == {1, 2, 3}


def test_one_leaving_by_the_door_and_the_next_coming_in_are_two_people():
    leaves = walk(1, 0.0, 10.0, (3.0, 2.0), DOOR)
    comes = walk(2, 12.0, 20.0, DOOR, (3.0, 2.0))
    flicker = walk(3, 20.4, 25.0, (3.0, 2.1), (3.5, 2.0))  # the same one, lost 0.4 s
    assert fit([leaves, comes, flicker]).person_of_ == {1: 1, 2: 2, 3: 2}


def test_roles_from_the_phone_registration_through_the_association():
    sk = stay(1, 0.0, 60.0, (3.0, 1.0))
    cu = stay(2, 0.0, 60.0, (2.0, 2.0))
    other = stay(3, 0.0, 60.0, (1.0, 3.0))
    people = fit([sk, cu, other], [association(1, "shopkeeper")], [utterance(2, "customer")])
    got = {p.person_id: (p.role, p.source) for p in people.persons_}
    assert got == {1: ("shopkeeper", "registration"), 2: ("customer", "registration"),
                   3: ("customer", "default")}


def test_who_keeps_returning_behind_the_counter_is_the_shopkeeper():
    sk = join(1, stay(1, 0, 20, HOME), walk(1, 20, 25, HOME, (3, 2)), stay(1, 25, 40, (3, 2)),
              walk(1, 40, 45, (3, 2), HOME), stay(1, 45, 60, HOME))
    once = join(2, walk(2, 0, 10, DOOR, HOME), stay(2, 10, 13, HOME),
                walk(2, 13, 20, HOME, DOOR))
    got = {p.person_id: (p.role, p.source) for p in fit([sk, once]).persons_}
    assert got == {1: ("shopkeeper", "behaviour"), 2: ("customer", "default")}


def test_the_track_sources_role_wins_and_keeps_its_identities():
    robot = stay(1, 0.0, 30.0, HOME, role="robot")
    truth_a = walk(2, 0.0, 10.0, (1, 1), (2, 1), role="customer")
    truth_b = walk(3, 10.5, 20.0, (2.2, 1), (3, 1), role="customer")
    people = fit([robot, truth_a, truth_b], [association(1, "shopkeeper")])
    got = {p.person_id: (p.role, p.source) for p in people.persons_}
    assert got == {1: ("robot", "track"), 2: ("customer", "track"), 3: ("customer", "track")}
