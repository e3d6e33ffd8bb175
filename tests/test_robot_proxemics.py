"""Robot proxemics: target poses for each formation, with known camera-shop geometry."""

import math

from netrobot.messages import Location, PersonTrack, RobotAction
from netrobot.robot.proxemics import (
    FACE_TO_FACE_M,
    ShopGeometry,
    face_to_face_pose,
    present_spot_at,
    project_customer,
    target_pose,
)
from netrobot.shop.navigation import FloorGrid
from netrobot.shop.site import load_site

SHOP = load_site("camera-shop")
GEO = ShopGeometry.from_site(SHOP)
GRID = FloorGrid.from_site(SHOP, clearance=0.25)


def track(x, y, vx=0.0, vy=0.0, tid=1):
    return PersonTrack(stamp_ns=1, frame_id="world", source="t", seq=0, track_id=tid, x=x, y=y,
                       vx=vx, vy=vy, speed=math.hypot(vx, vy), motion_angle_rad=0.0,
                       height_m=1.7, state="confirmed", role="customer")


def action(kind, name=None, x=0.0, y=0.0):
    loc = Location(name=name, x=x, y=y) if name else None
    return RobotAction(stamp_ns=1, frame_id="world", source="t", seq=0, action_id="a",
                       robot_id="robot", target_formation=kind, target_location=loc,
                       model_version="v")


def angle_to(pose, xy):
    return abs(math.remainder(math.atan2(xy[1] - pose[1], xy[0] - pose[0]) - pose[2], math.tau))


def test_present_object_stands_beside_the_product_facing_the_customer():
    customer = track(1.2, 3.2)  # at the Sony viewpoint
    pose = target_pose(action("present_object", "SONY", 1.9, 3.4), GEO, (5.2, 1.65, math.pi),
                       customer=customer, is_free=GRID.is_free)
    # beside the viewpoint (0.75 m to the side, 0.25 m towards the table), robot's side
    assert math.isclose(pose[0], 1.95, abs_tol=1e-6) and math.isclose(pose[1], 3.45, abs_tol=1e-6)
    assert angle_to(pose, (1.2, 3.2)) < 1e-6


def test_present_object_faces_the_projected_position_snapped_to_the_viewpoint():
    # walking towards the Panasonic viewpoint from the left; the action names Panasonic
    customer = track(2.0, 3.2, vx=1.0)
    projected = project_customer(customer, 1.5, [d.viewpoint for d in GEO.displays.values()])
    assert projected == (3.2, 3.2)
    pose = target_pose(action("present_object", "PANASONIC"), GEO, (5.2, 1.65, 0.0),
                       customer=customer, is_free=GRID.is_free)
    assert math.dist(pose[:2], (3.95, 3.45)) < 1e-6
    assert angle_to(pose, (3.2, 3.2)) < 1e-6


def test_present_object_follows_a_customer_to_another_product():
    customer = track(4.7, 3.1)  # at Canon, though the action said Sony
    pose = target_pose(action("present_object", "SONY"), GEO, (3.0, 1.5, 0.0),
                       customer=customer, is_free=GRID.is_free)
    assert math.dist(pose[:2], (4.7, 3.1)) < 1.0 and pose[0] > 4.0
    assert angle_to(pose, (4.7, 3.1)) < 1e-6
    fixed = target_pose(action("present_object", "SONY"), GEO, (3.0, 1.5, 0.0),
                        customer=customer, is_free=GRID.is_free, follow=False)
    assert fixed[0] < 2.5


def test_present_spot_takes_the_other_side_when_one_is_taken():
    (x, y), _ = present_spot_at((3.2, 3.2), (3.2, 4.05), (5.0, 3.0), occupied=[(3.95, 3.45)])
    assert math.isclose(x, 2.45) and math.isclose(y, 3.45)


def test_face_to_face_is_personal_distance_facing_the_customer():
    customer = track(3.0, 1.2)
    pose = target_pose(action("face_to_face"), GEO, (5.0, 1.6, 0.0), customer=customer,
                       is_free=GRID.is_free)
    assert math.isclose(math.dist(pose[:2], (3.0, 1.2)), FACE_TO_FACE_M, abs_tol=1e-6)
    assert angle_to(pose, (3.0, 1.2)) < 1e-6
    assert pose[0] > 3.0  # on the robot's side
    # facing given: in front of the customer; a blocked spot turns the fan
    assert math.dist(face_to_face_pose((2.0, 2.0), (0.0, 0.0), customer_facing=0.0)[:2],
                     (3.0, 2.0)) < 1e-9
    blocked = face_to_face_pose((3.0, 1.2), (3.0, 0.0), is_free=GRID.is_free)
    assert GRID.is_free(*blocked[:2])


def test_waiting_goes_to_the_learned_spot():
    pose = target_pose(action("waiting", "SERVICE_COUNTER", 9, 9), GEO, (1, 1, 0))
    assert pose == (5.2, 1.65, math.pi)
    learned = ShopGeometry.from_site(SHOP, {"SERVICE_COUNTER": (5.0, 1.7)})
    assert target_pose(action("waiting", "SERVICE_COUNTER", 9, 9), learned, (1, 1, 0)) == \
        (5.0, 1.7, math.pi)
    assert target_pose(action("waiting"), GEO, (1, 1, 0)) == (5.2, 1.65, math.pi)
    unknown = target_pose(action("waiting", "MIDDLE", 3.0, 1.0), GEO, (1, 1, 0))
    assert unknown[:2] == (3.0, 1.0)
    assert target_pose(action("none"), GEO, (1, 1, 0)) is None
