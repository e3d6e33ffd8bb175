"""The site description: shipped sites load, validate, cover their rooms with sensors, and bad
site files name the field."""

import math

import msgspec
import msgspec.yaml
import numpy as np
import pytest

from netrobot.errors import ConfigError
from netrobot.shop.camera import CameraModel
from netrobot.shop.site import (
    Site,
    builtin_sites,
    check_site,
    load_site,
    site_dir,
    site_name,
    write_site,
)

SHIPPED = ["camera-shop", "phone-shop"]
GRID_M = 0.05
HEAD_Z_M = 1.0


def coverage_counts(site: Site, z: float = HEAD_Z_M) -> np.ndarray:
    """How many sensors' floor footprints at height ``z`` contain each 5 cm grid cell centre."""
    room = site.room
    xs = np.arange(GRID_M / 2, room.width, GRID_M)
    ys = np.arange(GRID_M / 2, room.depth, GRID_M)
    px, py = np.meshgrid(xs, ys)
    counts = np.zeros(px.shape, dtype=int)
    for sensor in site.sensors:
        corners = CameraModel.from_sensor(sensor).floor_footprint(z=z)
        inside = np.ones(px.shape, dtype=bool)
        for (x0, y0), (x1, y1) in zip(corners, np.roll(corners, -1, axis=0), strict=True):
            # counter-clockwise polygon: inside means left of (or on) every edge
            inside &= (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0) >= 0
        counts += inside
    return counts


@pytest.fixture(scope="module", params=SHIPPED)
def shipped(request):
    return load_site(request.param)


def test_both_sites_ship_load_and_validate(shipped):
    assert set(SHIPPED) <= set(builtin_sites())
    assert check_site(shipped) is shipped
    assert shipped.name in SHIPPED  # a site's name is its name on the bus
    assert shipped == load_site(site_dir() / f"{shipped.name}.yaml")


def test_camera_shop_is_the_reference_shop():
    shop = load_site("camera-shop")
    assert shop.room.door.name == "door"
    assert shop.room.counter.name == "service_counter"
    assert shop.robot_home.name == "service_counter"
    brands = {shop.product(d.product).brand for d in shop.displays}
    assert brands == {"Sony", "Panasonic", "Canon"}
    assert set(shop.places) == {"door", "service_counter", "sony", "panasonic", "canon"}
    assert shop.place_positions()["SONY"] == (1.2, 3.2)
    assert shop.product_positions()["SONY"] == (1.2, 4.05)


def test_phone_shop_differs_from_the_camera_shop():
    phones, cameras = load_site("phone-shop"), load_site("camera-shop")
    room = phones.room
    assert (room.width, room.depth) == (8.0, 3.5)
    assert room.width / room.depth > 2 > cameras.room.width / cameras.room.depth
    assert room.door.x < 0.5 and 0.5 < room.door.y < room.depth - 0.5  # the short left wall
    assert cameras.room.door.y < 0.5  # the camera shop's door is in the front wall
    assert room.counter.x > 0.8 * room.width  # the service desk is at the far end
    assert {d.product for d in phones.displays} == {"aurora", "nimbus", "pebble", "orbit"}
    assert not {p.brand for p in phones.products} & {p.brand for p in cameras.products}
    attributes = [set(p.attributes) for p in phones.products]
    assert all(a == attributes[0] for a in attributes) and len(attributes[0]) >= 12
    assert attributes[0] != set(cameras.products[0].attributes)
    assert {s.model for s in phones.sensors} == {"kinect_v1", "kinect_v2"}
    assert {s.yaw_deg for s in phones.sensors} == {0.0, 90.0}
    assert all(2.8 <= s.height_m <= 3.2 for s in phones.sensors)
    assert set(phones.places) == {"entrance", "service_desk", "aurora", "nimbus", "pebble",
                                  "orbit"}


def test_places_are_inside_the_room_and_off_the_furniture(shipped):
    room = shipped.room
    for name, place in shipped.places.items():
        assert 0.25 <= place.x <= room.width - 0.25 and 0.25 <= place.y <= room.depth - 0.25, name
        blocked = [b.name for b in shipped.obstacles if b.contains(place.x, place.y, margin=0.3)]
        assert not blocked, (name, blocked)


@pytest.mark.parametrize("name", SHIPPED)
def test_sensors_cover_the_room_at_head_height_and_overlap(name):
    counts = coverage_counts(load_site(name))
    assert (counts >= 1).mean() >= 0.90
    assert (counts >= 2).mean() > 0.05  # neighbouring views overlap, for hand-over


def test_footprint_coverage_agrees_with_what_the_sensors_see(shipped):
    """The footprint polygons are the sensors' views (heads at 1 m are within every range)."""
    room = shipped.room
    xs = np.arange(GRID_M / 2, room.width, GRID_M)
    ys = np.arange(GRID_M / 2, room.depth, GRID_M)
    px, py = np.meshgrid(xs, ys)
    seen = np.zeros(px.shape, dtype=int)
    for sensor in shipped.sensors:
        seen += CameraModel.from_sensor(sensor).sees(px, py, np.full(px.shape, HEAD_Z_M))
    counts = coverage_counts(shipped)
    assert np.mean(seen != counts) < 0.01  # differences only on footprint edges


def test_a_site_is_named_or_given_as_a_file(tmp_path):
    assert site_name("camera-shop") == "camera-shop"
    assert site_name("shop7") == "shop7"  # a name only builds keys: it need not be shipped
    mine = msgspec.structs.replace(load_site("camera-shop"), name="my-shop")
    path = write_site(mine, tmp_path / "mine.yaml")
    assert site_name(path) == "my-shop" and load_site(path) == mine
    with pytest.raises(ConfigError, match="no site named 'shop7'"):
        load_site("shop7")
    with pytest.raises(ConfigError, match="does not exist"):
        load_site(tmp_path / "missing.yaml")


def test_an_edited_site_file_is_read_again(tmp_path):
    site = load_site("camera-shop")
    path = write_site(site, tmp_path / "shop.yaml")
    assert load_site(path).product("sony").attributes["price"] == "650 dollars"
    cheaper = msgspec.structs.replace(site.product("sony"), attributes={
        **site.product("sony").attributes, "price": "599 dollars"})
    products = [cheaper if p.id == "sony" else p for p in site.products]
    write_site(msgspec.structs.replace(site, products=products), path)
    assert load_site(path).product("sony").attributes["price"] == "599 dollars"


# --- bad files ----------------------------------------------------------------------------------


def raw_camera_shop() -> dict:
    return msgspec.yaml.decode((site_dir() / "camera-shop.yaml").read_bytes())


def break_room_width(raw):
    raw["room"]["width"] = "six metres"
    return ["room.width", "float"]


def break_unknown_field(raw):
    raw["room"]["door"]["colour"] = "red"
    return ["room.door", "colour"]


def break_display_product(raw):
    raw["displays"][1]["product"] = "nikon"
    return ["displays[1].product", "nikon"]


def break_viewpoint(raw):
    table = raw["displays"][0]["table"]
    raw["displays"][0]["viewpoint"].update(x=table["x"] + 0.1, y=table["y"])
    return ["displays[0].viewpoint", table["name"]]


def break_sensor_type(raw):
    raw["sensors"][3]["model"] = "kinect_v3"
    return ["sensors[3].model", "kinect_v3"]


def break_sensor_height(raw):
    raw["sensors"][0]["height_m"] = math.pi * 2
    return ["sensors[0].height_m", "ceiling height"]


def break_missing_field(raw):
    del raw["room"]["counter"]["height"]
    return ["room.counter", "height"]


def break_name(raw):
    raw["name"] = "my shop/1"
    return ["name", "my shop/1"]


def break_robot_home(raw):
    raw["robot"]["home"] = "the_back"
    return ["robot.home", "the_back"]


@pytest.mark.parametrize("breaker", [
    break_room_width, break_unknown_field, break_display_product, break_viewpoint,
    break_sensor_type, break_sensor_height, break_missing_field, break_name, break_robot_home,
], ids=lambda f: f.__name__.removeprefix("break_"))
def test_bad_files_name_the_field(tmp_path, breaker):
    raw = raw_camera_shop()
    expected = breaker(raw)
    path = tmp_path / "bad.yaml"
    path.write_bytes(msgspec.yaml.encode(raw))
    with pytest.raises(ConfigError) as info:
        load_site(path)
    message = str(info.value)
    assert str(path) in message
    for part in expected:
        assert part in message, message


def test_bad_yaml_is_a_config_error(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("room: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_site(path)
