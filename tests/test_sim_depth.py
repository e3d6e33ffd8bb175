import math

import msgspec
import numpy as np
import pytest

from netrobot.shop.camera import CameraModel
from netrobot.shop.site import Sensor, load_site
from netrobot.sim.depth import ROBOT_HEIGHT_M, DepthNoise, DepthRenderer, PersonPose

NO_DROP = DepthNoise(frame_drop=0.0)


# These tests place people relative to a fixed six-sensor layout (2 x 3 grid, 2 m apart), so
# they do not change when the shipped site's sensor layout does.
SIX_SENSORS = [Sensor(id=f"kinect-{i + 1}", x=x, y=y) for i, (x, y) in enumerate(
    [(1.0, 1.15), (3.0, 1.15), (5.0, 1.15), (1.0, 3.3), (3.0, 3.3), (5.0, 3.3)])]


@pytest.fixture(scope="module")
def shop():
    return msgspec.structs.replace(load_site("camera-shop"), sensors=SIX_SENSORS)


def renderer(shop, sensor_id="kinect-5", seed=1, noise=NO_DROP):
    return DepthRenderer(shop, sensor_id, seed=seed, noise=noise)


def person_mask(r, people):
    """Pixels where the people are in front of the static scene (ground truth)."""
    clean = r.render_clean(people)
    return (clean > 0) & (clean < r.background - 1e-4), clean


def neighbour_extrema(d):
    """Min and max over each pixel's 4-neighbourhood and itself."""
    p = np.pad(d, 1, mode="edge")
    stack = np.stack([p[1:-1, 1:-1], p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])
    return stack.min(axis=0), stack.max(axis=0)


# --- camera -----------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 37.0, 90.0, -120.0])
def test_camera_round_trip(yaw):
    cam = CameraModel.from_sensor(Sensor(id="s", x=1.3, y=2.1, height_m=2.9, yaw_deg=yaw))
    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, cam.width - 1, 500), rng.uniform(0, cam.height - 1, 500)
    depth = rng.uniform(0.5, 4.5, 500)
    x, y, z = cam.pixel_to_world(u, v, depth)
    np.testing.assert_allclose(z, 2.9 - depth)
    u2, v2, d2 = cam.world_to_pixel(x, y, z)
    np.testing.assert_allclose(u2, u, atol=1e-9)
    np.testing.assert_allclose(v2, v, atol=1e-9)
    np.testing.assert_allclose(d2, depth, atol=1e-12)


def test_principal_pixel_sees_the_floor_under_each_sensor(shop):
    for sensor in shop.sensors:
        cam = CameraModel.from_sensor(sensor)
        assert (cam.cx, cam.cy) == ((sensor.width - 1) / 2, (sensor.height - 1) / 2)
        x, y, z = cam.pixel_to_world(cam.cx, cam.cy, sensor.height_m)
        assert (float(x), float(y), float(z)) == pytest.approx((sensor.x, sensor.y, 0.0))


def test_yaw_zero_is_a_real_downward_camera():
    # a right-handed camera frame with z_cam down and x_cam along world +x has y_cam along -y
    cam = CameraModel.from_sensor(Sensor(id="s", x=1.0, y=2.0, height_m=3.0))
    u, v, d = cam.world_to_pixel([1.0, 1.0, 1.0, 1.5], [2.0, 2.5, 1.5, 2.0], [1.7] * 4)
    np.testing.assert_allclose(d, 1.3)
    assert (float(u[0]), float(v[0])) == pytest.approx((cam.cx, cam.cy))
    assert v[1] < v[0] < v[2]  # larger y: smaller row
    assert u[1] == pytest.approx(cam.cx) and u[2] == pytest.approx(cam.cx)
    assert u[3] > u[0] and v[3] == pytest.approx(cam.cy)  # larger x: larger column
    assert float(v[1]) == pytest.approx(cam.cy - cam.fy * 0.5 / 1.3)
    assert float(u[3]) == pytest.approx(cam.cx + cam.fx * 0.5 / 1.3)
    # and the explicit formulas of the docstring, back from pixels
    x, y, z = cam.pixel_to_world(cam.cx + 130, cam.cy + 65, 2.6)
    assert (float(x), float(y), float(z)) == pytest.approx(
        (1.0 + 130 * 2.6 / cam.fx, 2.0 - 65 * 2.6 / cam.fy, 0.4))


def test_yaw_convention_with_a_90_degree_sensor():
    cam = CameraModel.from_sensor(Sensor(id="s", x=1.0, y=2.0, height_m=3.0, yaw_deg=90))
    # the camera turned counter-clockwise by 90 degrees: u runs along world +y, v along +x
    u, v, d = cam.world_to_pixel(1.0, 2.5, 0.0)
    assert (float(u), float(v), float(d)) == pytest.approx((cam.cx + cam.fx * 0.5 / 3, cam.cy, 3))
    u, v, _ = cam.world_to_pixel(1.5, 2.0, 0.0)
    assert (float(u), float(v)) == pytest.approx((cam.cx, cam.cy + cam.fy * 0.5 / 3))
    x, y, _ = cam.pixel_to_world(cam.cx + 100, cam.cy, 3.0)
    assert float(x) == pytest.approx(1.0) and float(y) > 2.0
    x, y, _ = cam.pixel_to_world(cam.cx, cam.cy - 100, 3.0)
    assert float(x) < 1.0 and float(y) == pytest.approx(2.0)


def test_footprint_and_sees():
    sensor = Sensor(id="s", x=1.0, y=2.0, height_m=3.0)
    cam = CameraModel.from_sensor(sensor)
    corners = cam.floor_footprint()
    half_w = 3.0 * math.tan(math.radians(70.6 / 2))
    half_h = 3.0 * math.tan(math.radians(60.0 / 2))
    np.testing.assert_allclose(corners, [[1 - half_w, 2 - half_h], [1 + half_w, 2 - half_h],
                                         [1 + half_w, 2 + half_h], [1 - half_w, 2 + half_h]])
    x, y = corners[:, 0], corners[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise
    assert cam.floor_footprint(z=1.5)[1, 0] == pytest.approx(1 + half_w / 2)
    seen = cam.sees([1.0, 1.0 + half_w * 0.99, 1.0 + half_w * 1.01, 1.0], [2.0] * 4,
                    [0.0, 0.0, 0.0, 2.8])
    assert seen.tolist() == [True, True, False, False]  # the last is nearer than 0.5 m


# --- renderer ---------------------------------------------------------------------------------


def test_frame_type_and_shape(shop):
    frame = renderer(shop).render([PersonPose(3.0, 3.3)])
    assert frame.dtype == np.uint16 and frame.shape == (424, 512)


@pytest.mark.parametrize(("x", "y", "heading", "height"),
                         [(3.4, 3.0, 0.7, 1.75), (2.3, 3.9, -2.0, 1.6), (3.0, 3.3, 0.0, 1.9)])
def test_person_head_top_back_projects_to_the_person(shop, x, y, heading, height):
    r = renderer(shop)
    people = [PersonPose(x, y, heading, height)]
    mask, _ = person_mask(r, people)
    frame = r.render(people).astype(np.float64) / 1000
    depth = np.where(mask & (frame > 0), frame, np.inf)
    v, u = np.unravel_index(np.argmin(depth), depth.shape)
    wx, wy, wz = r.camera.pixel_to_world(u, v, depth[v, u])
    assert math.hypot(wx - x, wy - y) < 0.05
    assert abs(wz - height) < 0.03


def test_yawed_sensor_renders_people_where_the_camera_model_says(shop):
    sensor = msgspec.structs.replace(shop.sensors[4], yaw_deg=30.0)
    r = DepthRenderer(shop, sensor, seed=2, noise=NO_DROP)
    people = [PersonPose(3.6, 3.0, 0.4, 1.8)]
    mask, _ = person_mask(r, people)
    frame = r.render(people).astype(np.float64) / 1000
    depth = np.where(mask & (frame > 0), frame, np.inf)
    v, u = np.unravel_index(np.argmin(depth), depth.shape)
    wx, wy, wz = r.camera.pixel_to_world(u, v, depth[v, u])
    assert math.hypot(wx - 3.6, wy - 3.0) < 0.05 and abs(wz - 1.8) < 0.03


@pytest.mark.parametrize(("yaw", "dx", "dy", "side"),
                         [(0.0, 0.0, 0.5, "up"), (0.0, 0.5, 0.0, "right"),
                          (90.0, 0.0, 0.5, "right"), (90.0, 0.5, 0.0, "down")])
def test_rendered_frame_is_what_a_real_downward_camera_sees(shop, yaw, dx, dy, side):
    """At yaw 0 a person further along +y is higher up in the frame (smaller row) and one
    further along +x is to the right; a 90 degree yaw turns both a quarter turn."""
    sensor = msgspec.structs.replace(shop.sensors[4], yaw_deg=yaw)
    r = DepthRenderer(shop, sensor, seed=3, noise=DepthNoise.off())
    mask, _ = person_mask(r, [PersonPose(sensor.x + dx, sensor.y + dy, 0.0, 1.7)])
    rows, cols = np.nonzero(mask)
    dv, du = rows.mean() - r.camera.cy, cols.mean() - r.camera.cx
    expected = {"up": (-1, 0), "down": (1, 0), "right": (0, 1)}[side]
    for got, sign in zip((dv, du), expected, strict=True):
        assert got * sign > 40 if sign else abs(got) < 5


def test_shoulders_lie_across_the_heading(shop):
    r = renderer(shop)
    mask, _ = person_mask(r, [PersonPose(3.0, 3.3, heading_rad=0.0)])  # facing +x = +u
    rows, cols = np.nonzero(mask)
    assert np.ptp(rows) > 1.5 * np.ptp(cols)


def test_two_people_40_cm_apart_give_two_head_maxima(shop):
    r = renderer(shop)
    people = [PersonPose(3.0, 3.1, 0.0, 1.7), PersonPose(3.0, 3.5, 0.0, 1.7)]
    frame = r.render(people).astype(np.float64) / 1000
    cam = r.camera
    _, (v_a, v_b), _ = cam.world_to_pixel([3.0, 3.0], [3.1, 3.5], [1.7, 1.7])
    assert v_b < v_a  # the one further along +y is higher up in the image
    col = round(cam.cx)
    strip = frame[math.floor(v_b) - 6: math.ceil(v_a) + 7, col - 2: col + 3]
    height = np.where(strip > 0, 3.0 - strip, np.nan)
    profile = np.nanmax(height, axis=1)  # highest reading per image row
    third = len(profile) // 3
    first, middle, last = profile[:third], profile[third:-third], profile[-third:]
    assert np.nanmax(first) == pytest.approx(1.7, abs=0.03)
    assert np.nanmax(last) == pytest.approx(1.7, abs=0.03)
    assert np.nanmin(middle) < 1.7 - 0.15


def test_counter_appears_at_its_height(shop):
    r = renderer(shop, "kinect-3")
    counter = shop.room.counter
    u, v, _ = r.camera.world_to_pixel(counter.x, counter.y, counter.height)
    patch = r.render([]).astype(np.float64)[round(v) - 3: round(v) + 4, round(u) - 3: round(u) + 4]
    assert np.median(patch[patch > 0]) == pytest.approx(3000 - 1000 * counter.height, abs=8)


def test_robot_is_a_cylinder_of_robot_height(shop):
    r = renderer(shop, noise=DepthNoise.off())
    u, v, _ = r.camera.world_to_pixel(3.2, 3.4, ROBOT_HEIGHT_M)
    frame = r.render([PersonPose(3.2, 3.4, kind="robot")])
    assert frame[round(v), round(u)] == round(1000 * (3.0 - ROBOT_HEIGHT_M))


def test_floor_noise_is_in_band_and_quantised(shop):
    noise = NO_DROP
    r = renderer(shop, "kinect-1", noise=noise)
    cy, cx = 212, 256
    frames = np.stack([r.render([]) for _ in range(32)])
    floor = frames[:, cy - 40: cy + 40, cx - 40: cx + 40].astype(np.float64)
    valid = floor[floor > 0]
    assert valid.size > 0.99 * floor.size * (1 - noise.dropout) - 100
    expected = noise.expected_std(3.0) * 1000
    assert 0.85 * expected < valid.std() < 1.15 * expected
    assert abs(valid.mean() - 3000) < 1.0
    n = np.arange(1, 10_000)
    lattice = set(np.rint(1000 / (n * noise.quant_k)).astype(int).tolist())
    assert set(np.unique(valid).astype(int).tolist()) <= lattice
    # the noise is depth-dependent: the counter top, 1 m nearer, is quieter
    counter = renderer(shop, "kinect-3", noise=noise)
    u, v, _ = counter.camera.world_to_pixel(5.2, 0.9, 1.0)
    top = np.stack([counter.render([]) for _ in range(32)])[
        :, round(v) - 20: round(v) + 20, round(u) - 40: round(u) + 40].astype(np.float64)
    assert top[top > 0].std() < 0.8 * valid.std()


def test_edges_have_missing_and_flying_pixels(shop):
    r = renderer(shop)
    people = [PersonPose(3.3, 3.0, 0.5), PersonPose(2.6, 3.6, 2.0)]
    mask, clean = person_mask(r, people)
    lo, hi = neighbour_extrema(clean)
    edge = ((hi - lo) > r.noise.edge_threshold_m) & (clean > 0)
    frame = r.render(people).astype(np.float64) / 1000
    interior = mask & ~edge
    assert edge.sum() > 200
    assert (frame[edge] == 0).mean() > 0.35
    assert (frame[interior] == 0).mean() < 0.02
    # flying pixels: readings well between the near and far side of the discontinuity
    between = (frame > lo + 0.05) & (frame < hi - 0.05) & edge
    assert between.sum() > 0.05 * edge.sum()


def test_frame_drop_rate(shop):
    r = renderer(shop, noise=DepthNoise(frame_drop=0.2, bank_size=2))
    dropped = sum(r.render([]) is None for _ in range(5000))
    assert abs(dropped / 5000 - 0.2) < 0.02


def test_same_seed_same_frames_other_seed_other_noise(shop):
    people = [PersonPose(3.1, 3.2, 1.0), PersonPose(2.5, 2.8, -0.4, kind="robot")]
    noise = DepthNoise(frame_drop=0.3)

    def frames(seed):
        r = renderer(shop, seed=seed, noise=noise)
        return [r.render(people) for _ in range(6)]

    a, b, c = frames(5), frames(5), frames(6)
    assert [f is None for f in a] == [f is None for f in b]
    assert all(x is None or np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    a_ok = next(f for f in a if f is not None)
    c_ok = next(f for f in c if f is not None)
    assert not np.array_equal(a_ok, c_ok)


def test_people_out_of_view_or_clipped_are_fine(shop):
    r = renderer(shop, noise=DepthNoise.off())
    empty = r.render([])
    assert np.array_equal(r.render([PersonPose(-5.0, -5.0)]), empty)
    clipped = r.render([PersonPose(5.0, 3.3)])  # at the image border
    assert clipped.shape == empty.shape and not np.array_equal(clipped, empty)


def test_noise_off_is_exact_and_bad_noise_is_refused(shop):
    r = renderer(shop, noise=DepthNoise.off())
    expected = np.rint(r.background * 1000)
    expected[(r.background < 0.5) | (r.background > 4.5)] = 0
    np.testing.assert_array_equal(r.render([]), expected.astype(np.uint16))
    with pytest.raises(ValueError, match="probability"):
        DepthNoise(dropout=1.5)
    with pytest.raises(ValueError, match="exceed"):
        DepthNoise(edge_dropout=0.8, flying_fraction=0.3)
