"""The customer's yield: a customer standing still in silence is a customer action, raised by
the one online row builder (the same code for training rows and the behaviour service)."""

import pytest

from netrobot.learning.initiative import YieldTimer
from netrobot.learning.online import OnlineRows
from netrobot.learning.rows import NONE
from netrobot.messages import AsrUtterance, PersonTrack

S = 1_000_000_000
T0 = 1_700_000_000 * S
PRODUCTS = {"SONY": (3.0, 3.0)}


def at(t: float) -> int:
    return T0 + int(t * S)


def track(tid: int, x: float, y: float, t: float, role: str = "customer") -> PersonTrack:
    return PersonTrack(stamp_ns=at(t), frame_id="world", source="tracker", seq=0, track_id=tid,
                       x=x, y=y, vx=0.0, vy=0.0, speed=0.0, motion_angle_rad=0.0, height_m=1.7,
                       state="confirmed", role=role)  # type: ignore[arg-type]


def said(text: str, t: float, role: str, tid: int | None = None) -> AsrUtterance:
    return AsrUtterance(stamp_ns=at(t), frame_id="world", source="phone", seq=0,
                        utterance_id=f"u{t}", device_id="p1", text=text, confidence=0.9,
                        language="en", tap_start_ns=at(t - 1.0), tap_end_ns=at(t),
                        speaker_role=role, track_id=tid)  # type: ignore[arg-type]


def walk_in_and_stand(rows: OnlineRows, until_s: float, *, speak: list | None = None):
    """A customer walks 2 m in 2 s (10 Hz), then stands at (3, 1) until ``until_s``; the
    shopkeeper stands at the counter. Returns every turn, in order."""
    turns = []
    events = [(t / 10, "track") for t in range(int(until_s * 10) + 1)]
    events += [(u.stamp_ns / S - T0 / S, u) for u in speak or []]
    for t, what in sorted(events, key=lambda e: e[0]):
        if what == "track":
            x = 1.0 + min(t, 3.0) if t >= 1.0 else 1.0  # still 1 s, walks 2 s, stands
            turns += rows.see_track(track(1, x, 1.0, t))
            turns += rows.see_track(track(2, 0.5, 0.5, t, role="shopkeeper"))
        else:
            turn = rows.see_utterance(what)
            turns += [] if turn is None else [turn]
    return turns


def test_timer_yields_once_per_quiet_spell():
    timer = YieldTimer(1.0)
    timer.still(1, at(0))
    assert timer.due(at(0.9)) == []
    assert timer.due(at(1.0)) == [1]
    assert timer.due(at(5.0)) == []  # once per spell
    timer.heard(at(6.0))  # the shopkeeper spoke: a new spell
    assert timer.due(at(6.5)) == [] and timer.due(at(7.0)) == [1]
    timer.heard(at(8.0), speaker=1)  # the customer spoke: waits for an answer
    assert timer.due(at(20.0)) == []
    timer.heard(at(21.0))  # answered
    assert timer.due(at(22.0)) == [1]
    timer.heard(at(23.0))
    timer.shop_walks()  # the shopkeeper sets off walking over
    assert timer.due(at(30.0)) == []
    assert timer.due(at(35.0)) == []  # arrived: about to say something
    timer.heard(at(36.0))  # said it: the customer's silence after it counts
    assert timer.due(at(36.9)) == [] and timer.due(at(37.0)) == [1]
    timer.shop_walks()  # the shopkeeper follows the customer to the next product
    timer.still(1, at(40.0))  # who stops there, arrived: silent, a cue to introduce it
    assert timer.due(at(41.0)) == [1]
    timer.moved(1)
    timer.heard(at(31.0))
    assert timer.due(at(40.0)) == []  # walking customers do not yield


def test_timer_refuses_a_nonsense_duration():
    with pytest.raises(ValueError, match="positive"):
        YieldTimer(0.0)
    assert YieldTimer(None).due(at(100)) == []


def test_a_customer_who_stands_silent_after_walking_yields_once():
    rows = OnlineRows(PRODUCTS, yield_s=1.5)
    turns = walk_in_and_stand(rows, 12.0)
    assert [t.trigger for t in turns] == ["motion_start", "yield"]
    walk, quiet = turns
    # the stop is known once it lasted 1 s (the segmenter's min stop); the yield 1.5 s after
    # the customer slowed down (t = 3 s; speed is smoothed over 0.3 s)
    assert 4.4 <= (quiet.stamp_ns - T0) / S <= 5.0
    assert quiet.row.customer_yield and not walk.row.customer_yield
    assert quiet.row.customer_speech == NONE and quiet.row.customer_from == NONE
    assert quiet.row.trial == walk.row.trial and quiet.row.index == walk.row.index + 1
    assert quiet.interaction is walk.interaction


def test_speech_puts_the_yield_off_and_the_customer_who_spoke_waits_for_an_answer():
    rows = OnlineRows(PRODUCTS, yield_s=1.5)
    # the shopkeeper greets as the customer slows down, the customer asks, no answer comes
    turns = walk_in_and_stand(rows, 15.0, speak=[said("hello there", 4.0, "shopkeeper", 2),
                                                 said("how much is this", 7.0, "customer", 1)])
    kinds = [(t.trigger, round((t.stamp_ns - T0) / S, 1)) for t in turns]
    # a yield 1.5 s after the greeting; after the question, none (the floor is the shop's)
    assert kinds == [("motion_start", 1.0), ("yield", 5.5), ("speech", 7.0)]
    # the answer comes: the customer's silence after it is a yield again
    rows2 = OnlineRows(PRODUCTS, yield_s=1.5)
    turns = walk_in_and_stand(rows2, 15.0, speak=[said("how much is this", 4.5, "customer", 1),
                                                  said("it's 650 dollars", 8.0, "shopkeeper", 2)])
    assert [(t.trigger, round((t.stamp_ns - T0) / S, 1)) for t in turns] == [
        ("motion_start", 1.0), ("speech", 4.5), ("yield", 9.5)]


def test_the_robot_speaking_counts_as_the_shop_side_heard():
    rows = OnlineRows(PRODUCTS, yield_s=1.5)
    turns = []
    for k in range(150):
        t = k / 10
        x = 1.0 + min(t, 3.0) if t >= 1.0 else 1.0
        if 3.0 <= t <= 8.0:  # the robot speaks from 3 s to 8 s
            rows.hear_shop_side(at(t))
        turns += rows.see_track(track(1, x, 1.0, t))
    assert [(t.trigger, round((t.stamp_ns - T0) / S, 1)) for t in turns] == [
        ("motion_start", 1.0), ("yield", 9.5)]


def test_without_yield_s_there_are_no_yields():
    rows = OnlineRows(PRODUCTS, yield_s=None)
    assert [t.trigger for t in walk_in_and_stand(rows, 12.0)] == ["motion_start"]
