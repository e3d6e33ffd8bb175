"""The row builder on a tracker's tracks, not ground truth: a tentative track is nobody yet,
a lost one is only unseen, and a track first seen walking in walks from where it appeared."""

import math

import numpy as np

from netrobot.learning.online import EXPIRE_S, OnlineRows
from netrobot.learning.stops import StopLocations
from netrobot.messages import PersonTrack
from netrobot.shop.site import load_site

SITE = load_site("camera-shop")
T0 = 1_767_225_600 * 10**9
DOOR = (SITE.room.door.x, SITE.room.door.y)


def _stops() -> StopLocations:
    places = SITE.place_positions()
    rng = np.random.default_rng(0)
    stops = np.array([xy for xy in places.values() for _ in range(5)])
    stops = stops + rng.normal(0.0, 0.05, stops.shape)
    return StopLocations(places, n_clusters=len(places)).fit(
        {"customer": stops, "shopkeeper": stops})


def track(tid, t_s, x, y, vx=0.0, vy=0.0, state="confirmed"):
    return PersonTrack(stamp_ns=T0 + round(t_s * 1e9), frame_id="world", source="tracker",
                       seq=0, track_id=tid, x=x, y=y, vx=vx, vy=vy, speed=math.hypot(vx, vy),
                       motion_angle_rad=math.atan2(vy, vx), height_m=1.7, state=state)


def test_a_tentative_track_starts_no_visit():
    rows = OnlineRows(SITE.product_positions(), stops=_stops())
    for i in range(5):
        rows.see_track(track(9, i * 0.1, 3.0, 2.0, state="tentative"))
    assert rows.started == 0 and not rows.interactions


def test_a_lost_track_is_the_same_visit_when_reacquired():
    rows = OnlineRows(SITE.product_positions(), stops=_stops())
    t = 0.0
    for state in ["confirmed"] * 10 + ["lost"] * 5 + ["confirmed"] * 10:
        rows.see_track(track(1, t, 3.0, 2.0, state=state))
        t += 0.1
    assert rows.started == 1 and 1 in rows.interactions
    rows.see_track(track(2, t + EXPIRE_S + 0.5, 5.2, 1.65))  # someone else, much later
    assert [i.customer_track_id for i in rows.ended] == [1]


def test_a_track_first_seen_walking_in_walks_from_where_it_appeared():
    rows = OnlineRows(SITE.product_positions(), stops=_stops())
    sony = SITE.place_positions()["SONY"]
    dx, dy = sony[0] - DOOR[0], sony[1] - DOOR[1]
    d = math.hypot(dx, dy)
    vx, vy = dx / d, dy / d  # 1 m/s towards the Sony display
    turns = []
    for i in range(20):
        turns += rows.see_track(track(1, i * 0.1, DOOR[0] + vx * 0.1 * i,
                                      DOOR[1] + vy * 0.1 * i, vx, vy))
    [turn] = turns
    assert turn.trigger == "motion_start"
    assert (turn.row.customer_from, turn.row.customer_to) == ("DOOR", "SONY")
