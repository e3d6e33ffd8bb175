"""Person detector on simulated ceiling depth frames: accuracy, close pairs, the robot, the
background model (furniture moved in or out, people standing still) and input validation.

The scene is the camera shop's room with furniture placed for these tests (the shipped
scenario's layout may change) under one test sensor at 3 m: counter, display table and pillar
are in view, people stand on the free floor between them.
"""

import math

import msgspec
import numpy as np
import pytest

from netrobot.errors import SampleError
from netrobot.perception.detector import PersonDetector
from netrobot.shop.site import Box, Sensor, load_site
from netrobot.sim.depth import ROBOT_HEIGHT_M, DepthNoise, DepthRenderer, PersonPose

NOISE = DepthNoise(frame_drop=0.0)
FRAME_NS = 33_333_333
CENTRE = (2.5, 2.2)


def scene(yaw_deg=0.0, extra=()):
    shop = load_site("camera-shop")
    room = msgspec.structs.replace(
        shop.room, width=6.0, depth=4.5, wall_height=3.0,
        counter=Box(name="counter", x=3.8, y=1.0, width=1.2, depth=0.6, height=1.0),
        obstacles=[Box(name="table", x=1.6, y=3.3, width=1.0, depth=0.5, height=0.9),
                   Box(name="pillar", x=3.6, y=2.9, width=0.3, depth=0.3, height=3.0),
                   *extra])
    sensor = Sensor(id="test-cam", x=CENTRE[0], y=CENTRE[1], height_m=3.0, yaw_deg=yaw_deg)
    return msgspec.structs.replace(shop, room=room, displays=[], sensors=[sensor])


def setup(yaw_deg=0.0, seed=1, **params):
    """A renderer and a detector whose background is learned from empty frames."""
    renderer = DepthRenderer(scene(yaw_deg), "test-cam", seed=seed, noise=NOISE)
    detector = PersonDetector(camera=renderer.camera, sensor_id="test-cam", **params)
    for _ in range(detector.warmup_frames):
        detector.learn_background(renderer.render([]))
    assert detector.ready
    return renderer, detector


class Clock:
    def __init__(self, step_ns=FRAME_NS):
        self.t, self.step = 1_700_000_000_000_000_000, step_ns

    def __call__(self):
        self.t += self.step
        return self.t


@pytest.fixture(scope="module")
def shop_cam():
    return setup()


def at(p, detections, tol):
    return [d for d in detections if math.hypot(d.x - p.x, d.y - p.y) < tol]


def angle_error(a, b):
    """Difference of two axes (mod pi), radians in [0, pi/2]."""
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2)


# --- accuracy ---------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw_deg", [0.0, 37.0])
@pytest.mark.parametrize(("dx", "dy", "height"), [(0.0, 0.0, 1.68), (0.55, 0.35, 1.5),
                                                  (-0.6, -0.4, 1.9), (0.3, -0.45, 1.75)])
def test_one_person_is_found_at_its_head_centre(yaw_deg, dx, dy, height):
    renderer, detector = setup(yaw_deg)
    person = PersonPose(CENTRE[0] + dx, CENTRE[1] + dy, heading_rad=0.4, height_m=height)
    clock = Clock()
    errors, heights = [], []
    for _ in range(30):
        detections = detector.detect(renderer.render([person]), clock())
        assert len(detections) == 1
        (d,) = detections
        assert d.sensor_id == "test-cam" and d.stamp_ns == clock.t
        errors.append(math.hypot(d.x - person.x, d.y - person.y))
        heights.append(d.head_height_m)
        assert 0.6 < d.score <= 1.0
        cov = np.array(d.covariance).reshape(2, 2)
        assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
        assert math.sqrt(cov[0, 0]) < 0.05
    assert math.sqrt(np.mean(np.square(errors))) < 0.03
    assert max(errors) < 0.03
    assert abs(np.mean(heights) - height) < 0.03


@pytest.mark.parametrize(("line_deg", "heading_deg", "heights"), [
    (0, 90, (1.7, 1.7)),  # side by side, shoulders almost touching
    (0, 0, (1.65, 1.8)),  # one behind the other
    (90, 90, (1.55, 1.85)),  # face to face ...
    (45, -135, (1.9, 1.6)),  # ... diagonally in the image
    (120, 30, (1.5, 1.5)),
])
def test_two_people_40_cm_apart_are_two_detections(shop_cam, line_deg, heading_deg, heights):
    renderer, detector = shop_cam
    a, h = math.radians(line_deg), math.radians(heading_deg)
    cx, cy = CENTRE[0] + 0.2, CENTRE[1] - 0.1
    pair = [PersonPose(cx + 0.2 * math.cos(a), cy + 0.2 * math.sin(a), h, heights[0]),
            PersonPose(cx - 0.2 * math.cos(a), cy - 0.2 * math.sin(a),
                       h + (math.pi if line_deg == 90 else 0.0), heights[1])]
    clock = Clock()
    for _ in range(5):
        detections = detector.detect(renderer.render(pair), clock())
        assert len(detections) == 2
        for person in pair:
            (d,) = at(person, detections, 0.05)
            assert abs(d.head_height_m - person.height_m) < 0.03


def test_the_robot_is_a_detection_of_its_height(shop_cam):
    renderer, detector = shop_cam
    robot = PersonPose(CENTRE[0] + 0.4, CENTRE[1] + 0.3, kind="robot")
    clock = Clock()
    for _ in range(5):
        (d,) = detector.detect(renderer.render([robot]), clock())
        assert math.hypot(d.x - robot.x, d.y - robot.y) < 0.03
        assert abs(d.head_height_m - ROBOT_HEIGHT_M) < 0.03
        assert d.orientation_rad is None  # a cylinder has no shoulder line


@pytest.mark.parametrize("heading_deg", [0, 30, 75, 90, 140, -60])
def test_orientation_is_the_heading_modulo_pi(shop_cam, heading_deg):
    renderer, detector = shop_cam
    h = math.radians(heading_deg)
    clock = Clock()
    for dx, dy in [(0.0, 0.0), (0.5, 0.3), (-0.45, -0.3)]:
        person = PersonPose(CENTRE[0] + dx, CENTRE[1] + dy, heading_rad=h)
        (d,) = detector.detect(renderer.render([person]), clock())
        assert d.orientation_rad is not None
        assert -math.pi / 2 <= d.orientation_rad < math.pi / 2
        assert angle_error(d.orientation_rad, h) < math.radians(20)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -30.0])
def test_a_head_cut_by_the_image_border_is_uncertain_across_it(yaw_deg):
    renderer, detector = setup(yaw_deg)
    cam = renderer.camera
    e_u = np.array([math.cos(cam.yaw_rad), math.sin(cam.yaw_rad)])  # image columns, world
    e_v = np.array([math.sin(cam.yaw_rad), -math.cos(cam.yaw_rad)])  # image rows, world
    # the head centre 2 cm inside the right image border at the head top: half of it is out
    half_width = (cam.width / 2) * (cam.height_m - 1.68) / cam.fx
    x, y = np.array([cam.x, cam.y]) + (half_width - 0.02) * e_u
    person = PersonPose(float(x), float(y), heading_rad=cam.yaw_rad, height_m=1.68)
    detections = detector.detect(renderer.render([person]), Clock()())
    (d,) = at(person, detections, 0.2)
    assert d.score < 0.6
    assert d.orientation_rad is None
    cov = np.array(d.covariance).reshape(2, 2)
    assert math.sqrt(e_u @ cov @ e_u) > 0.1  # across the border ...
    assert math.sqrt(e_v @ cov @ e_v) < 0.05  # ... not along it


# --- background -------------------------------------------------------------------------------


def test_nothing_is_detected_in_the_empty_shop(shop_cam):
    renderer, detector = shop_cam
    clock = Clock()
    for _ in range(60):
        assert detector.detect(renderer.render([]), clock()) == []


def test_detect_warms_up_by_itself_and_reset_forgets():
    renderer = DepthRenderer(scene(), "test-cam", seed=2, noise=NOISE)
    detector = PersonDetector(camera=renderer.camera, sensor_id="test-cam", warmup_frames=10)
    clock = Clock()
    person = PersonPose(*CENTRE)
    for _ in range(10):
        assert detector.detect(renderer.render([]), clock()) == []
    assert detector.ready
    assert len(detector.detect(renderer.render([person]), clock())) == 1
    detector.reset()
    assert not detector.ready
    assert detector.detect(renderer.render([person]), clock()) == []


def test_new_furniture_is_absorbed_but_a_person_standing_still_is_not():
    _, detector = setup(absorb_s=3.0)
    box = Box(name="new_shelf", x=CENTRE[0] - 0.6, y=CENTRE[1] + 0.3, width=0.45, depth=0.45,
              height=1.35)
    renderer = DepthRenderer(scene(extra=[box]), "test-cam", seed=3, noise=NOISE)
    rng = np.random.default_rng(0)
    clock = Clock(100_000_000)  # 10 frames a second keeps the test short
    sway = np.zeros(2)
    stand = (CENTRE[0] + 0.4, CENTRE[1] - 0.2)
    counts = []
    for _ in range(120):  # 12 s: unprotected, the person would fade after 6-10 s
        sway = np.clip(0.9 * sway + rng.normal(0, 0.007, 2), -0.03, 0.03)
        person = PersonPose(stand[0] + sway[0], stand[1] + sway[1], heading_rad=1.0)
        detections = detector.detect(renderer.render([person]), clock())
        assert len(at(person, detections, 0.05)) == 1
        counts.append(len([d for d in detections if math.hypot(d.x - box.x, d.y - box.y) < 0.1]))
    assert all(counts[:20])  # a box the size of a person is a detection at first ...
    assert not any(counts[-30:])  # ... until it has stood still for absorb_s


def test_a_large_new_object_is_never_a_person():
    _, detector = setup()
    shelf = Box(name="shelf", x=CENTRE[0], y=CENTRE[1], width=1.2, depth=0.5, height=1.6)
    renderer = DepthRenderer(scene(extra=[shelf]), "test-cam", seed=4, noise=NOISE)
    clock = Clock()
    for _ in range(10):
        assert detector.detect(renderer.render([]), clock()) == []


def test_removed_furniture_is_uncovered_quickly():
    crate = Box(name="crate", x=CENTRE[0] + 0.3, y=CENTRE[1], width=0.8, depth=0.6, height=0.8)
    before = DepthRenderer(scene(extra=[crate]), "test-cam", seed=5, noise=NOISE)
    detector = PersonDetector(camera=before.camera, sensor_id="test-cam")
    for _ in range(detector.warmup_frames):
        detector.learn_background(before.render([]))
    after = DepthRenderer(scene(), "test-cam", seed=6, noise=NOISE)
    clock = Clock()
    for _ in range(45):  # 1.5 s > uncover_s: the floor where the crate stood is background
        assert detector.detect(after.render([]), clock()) == []
    # a short person where the crate stood: with the crate's top (0.8 m) as background,
    # only the top 0.6 m of her would be foreground, but she is all there
    person = PersonPose(crate.x, crate.y, height_m=1.5)
    (d,) = detector.detect(after.render([person]), clock())
    assert math.hypot(d.x - person.x, d.y - person.y) < 0.03
    assert detector.background_ is not None
    u, v, _ = after.camera.world_to_pixel(crate.x - 0.3, crate.y, 0.0)  # floor under the crate
    row, col = round(float(v) / detector.stride), round(float(u) / detector.stride)
    assert detector.background_[row, col] == pytest.approx(3000.0, abs=30.0)


# --- input ------------------------------------------------------------------------------------


def test_float_metres_give_the_same_detections(shop_cam):
    renderer, detector = shop_cam
    person = PersonPose(CENTRE[0] + 0.3, CENTRE[1] + 0.2, heading_rad=0.5, height_m=1.8)
    clock = Clock()
    (a,) = detector.detect(renderer.render([person]), clock())
    clean = renderer.render_clean([person])
    for frame in (clean, clean.astype(np.float64)):
        (b,) = detector.detect(frame, clock())
        assert math.hypot(a.x - b.x, a.y - b.y) < 0.01
        assert b.head_height_m == pytest.approx(a.head_height_m, abs=0.01)


def test_a_frame_without_readings_gives_nothing_and_changes_nothing(shop_cam):
    _, detector = shop_cam
    background = detector.background_.copy()
    assert detector.detect(np.zeros((424, 512), np.uint16), Clock()()) == []
    np.testing.assert_array_equal(detector.background_, background)


@pytest.mark.parametrize(("frame", "words"), [
    (np.zeros((424, 512), np.int32), "dtype int32"),
    (np.zeros((424, 512), bool), "dtype bool"),
    (np.zeros((512, 424), np.uint16), "shape (512, 424)"),
    (np.zeros((424, 512, 3), np.uint16), "shape (424, 512, 3)"),
    ([[0] * 512] * 424, "numpy array"),
    (None, "numpy array"),
    (np.full((424, 512), np.nan, np.float32), "NaN"),
    (np.full((424, 512), np.inf), "NaN or infinity"),
    (np.full((424, 512), -1.0, np.float32), "negative"),
    (np.full((424, 512), 3000.0, np.float32), "beyond"),  # millimetres as floats
    (np.random.default_rng(0).integers(0, 65535, (424, 512)).astype(np.uint16), "beyond"),
])
def test_malformed_frames_are_schema_errors(shop_cam, frame, words):
    _, detector = shop_cam
    with pytest.raises(SampleError, match="test-cam") as info:
        detector.detect(frame, Clock()())
    assert info.value.reason == "schema"
    assert words in str(info.value)
    with pytest.raises(SampleError):
        PersonDetector(camera=detector.camera, sensor_id="test-cam").learn_background(frame)


def test_a_nan_pixel_in_a_float_frame_is_rejected(shop_cam):
    renderer, detector = shop_cam
    frame = renderer.render_clean([])
    frame[100, 200] = np.nan
    with pytest.raises(SampleError, match="NaN"):
        detector.detect(frame, Clock()())
