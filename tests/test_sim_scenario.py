import math

import msgspec
import msgspec.yaml
import numpy as np
import pytest

from netrobot.errors import ConfigError
from netrobot.sim.camera import CameraModel
from netrobot.sim.scenario import (
    Intent,
    Scenario,
    builtin_scenarios,
    check,
    load_scenario,
    scenario_dir,
)

SHIPPED = ["camera-shop", "phone-shop"]
GRID_M = 0.05
HEAD_Z_M = 1.0


def fields_of(product):
    return {"brand": product.brand, "model": product.model, **product.attributes}


def coverage_counts(scenario: Scenario, z: float = HEAD_Z_M) -> np.ndarray:
    """How many sensors' floor footprints at height ``z`` contain each 5 cm grid cell centre."""
    room = scenario.room
    xs = np.arange(GRID_M / 2, room.width, GRID_M)
    ys = np.arange(GRID_M / 2, room.depth, GRID_M)
    px, py = np.meshgrid(xs, ys)
    counts = np.zeros(px.shape, dtype=int)
    for sensor in scenario.sensors:
        corners = CameraModel.from_sensor(sensor).floor_footprint(z=z)
        inside = np.ones(px.shape, dtype=bool)
        for (x0, y0), (x1, y1) in zip(corners, np.roll(corners, -1, axis=0), strict=True):
            # counter-clockwise polygon: inside means left of (or on) every edge
            inside &= (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0) >= 0
        counts += inside
    return counts


@pytest.fixture(scope="module", params=SHIPPED)
def shipped(request):
    return load_scenario(request.param)


# --- the shipped scenarios ----------------------------------------------------------------------


def test_both_scenarios_ship_load_and_validate(shipped):
    assert set(SHIPPED) <= set(builtin_scenarios())
    assert check(shipped) is shipped
    assert shipped.name in SHIPPED
    assert shipped == load_scenario(scenario_dir() / f"{shipped.name}.yaml")


def test_camera_shop_is_the_reference_shop():
    shop = load_scenario("camera-shop")
    assert len(shop.dialogue.intents) >= 25
    assert shop.room.door.name == "door"
    assert shop.room.counter.name == "service_counter"
    assert shop.room.shopkeeper_home.name == "service_counter"
    brands = {shop.product(d.product).brand for d in shop.displays}
    assert brands == {"Sony", "Panasonic", "Canon"}
    assert set(shop.places) == {"door", "service_counter", "sony", "panasonic", "canon"}


def test_phone_shop_differs_from_the_camera_shop():
    phones, cameras = load_scenario("phone-shop"), load_scenario("camera-shop")
    room = phones.room
    assert (room.width, room.depth) == (8.0, 3.5)
    assert room.width / room.depth > 2 > cameras.room.width / cameras.room.depth
    assert room.door.x < 0.5 and 0.5 < room.door.y < room.depth - 0.5  # the short left wall
    assert cameras.room.door.y < 0.5  # the camera shop's door is in the front wall
    assert room.counter.x > 0.8 * room.width  # the service desk is at the far end
    assert len(phones.displays) == 4
    assert {d.product for d in phones.displays} == {"aurora", "nimbus", "pebble", "orbit"}
    assert not {p.brand for p in phones.products} & {p.brand for p in cameras.products}
    attributes = [set(p.attributes) for p in phones.products]
    assert all(a == attributes[0] for a in attributes) and len(attributes[0]) >= 12
    assert attributes[0] != set(cameras.products[0].attributes)
    assert {s.model for s in phones.sensors} == {"kinect_v1", "kinect_v2"}
    assert {s.yaw_deg for s in phones.sensors} == {0.0, 90.0}
    assert all(2.8 <= s.height_m <= 3.2 for s in phones.sensors)
    assert phones.behaviour != cameras.behaviour and phones.asr != cameras.asr
    intents = phones.dialogue.intents
    assert len(intents) >= 15 and len({i.id for i in intents}) == len(intents)
    assert all(len(i.paraphrases) >= 4 and i.answers for i in intents)
    assert set(phones.places) == {"entrance", "service_desk", "aurora", "nimbus", "pebble",
                                  "orbit"}


def test_every_answer_fills_for_every_product(shipped):
    d = shipped.dialogue
    for product in shipped.products:
        fields = fields_of(product)
        for template in d.introductions:
            assert product.model in template.format_map(fields)
        for intent in d.intents:
            assert intent.paraphrases and intent.answers, intent.id
            assert any("{" in answer for answer in intent.answers), intent.id
            for answer in intent.answers:
                text = answer.format_map(fields)  # KeyError if an attribute is missing
                assert "{" not in text and "}" not in text, (intent.id, product.id)


def test_places_are_inside_the_room_and_off_the_furniture(shipped):
    room = shipped.room
    for name, place in shipped.places.items():
        assert 0.25 <= place.x <= room.width - 0.25 and 0.25 <= place.y <= room.depth - 0.25, name
        blocked = [b.name for b in shipped.obstacles if b.contains(place.x, place.y, margin=0.3)]
        assert not blocked, (name, blocked)


# --- sensor coverage ----------------------------------------------------------------------------


def test_camera_shop_sensors_cover_the_room_at_head_height_and_overlap():
    counts = coverage_counts(load_scenario("camera-shop"))
    assert (counts >= 1).mean() >= 0.90
    assert (counts >= 2).mean() > 0.05  # neighbouring views overlap, for hand-over


def test_phone_shop_sensors_cover_the_room_at_head_height_and_overlap():
    counts = coverage_counts(load_scenario("phone-shop"))
    assert (counts >= 1).mean() >= 0.90
    assert (counts >= 2).mean() > 0.05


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


# --- bad files ----------------------------------------------------------------------------------


def raw_camera_shop() -> dict:
    return msgspec.yaml.decode((scenario_dir() / "camera-shop.yaml").read_bytes())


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


def break_asr(raw):
    raw["asr"] = {"correct": 0.6, "minor": 0.3, "nonsense": 0.2}
    return ["asr", "sum to 1"]


def break_answer_template(raw):
    del raw["products"][2]["attributes"]["zoom"]
    index = next(i for i, intent in enumerate(raw["dialogue"]["intents"])
                 if intent["id"] == "ask_zoom")
    return [f"dialogue.intents[{index}] (ask_zoom)", "zoom", "canon"]


def break_sensor_type(raw):
    raw["sensors"][3]["model"] = "kinect_v3"
    return ["sensors[3].model", "kinect_v3"]


def break_missing_field(raw):
    del raw["room"]["counter"]["height"]
    return ["room.counter", "height"]


@pytest.mark.parametrize("breaker", [
    break_room_width, break_unknown_field, break_display_product, break_viewpoint, break_asr,
    break_answer_template, break_sensor_type, break_missing_field,
], ids=lambda f: f.__name__.removeprefix("break_"))
def test_bad_files_name_the_field(tmp_path, breaker):
    raw = raw_camera_shop()
    expected = breaker(raw)
    path = tmp_path / "bad.yaml"
    path.write_bytes(msgspec.yaml.encode(raw))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message
    for part in expected:
        assert part in message, message


def test_an_unbroken_copy_loads(tmp_path):
    path = tmp_path / "copy.yaml"
    path.write_bytes(msgspec.yaml.encode(raw_camera_shop()))
    assert load_scenario(path) == load_scenario("camera-shop")


def test_missing_scenarios_and_bad_yaml_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="phone-shop"):
        load_scenario("no-such-shop")
    path = tmp_path / "broken.yaml"
    path.write_text("room: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(path)


def test_probabilities_and_distributions_are_checked():
    shop = load_scenario("camera-shop")
    bad = msgspec.structs.replace(
        shop, behaviour=msgspec.structs.replace(shop.behaviour, p_wander=1.5))
    with pytest.raises(ConfigError, match=r"behaviour\.p_wander"):
        check(bad)
    walk = msgspec.structs.replace(shop.behaviour.walk_speed, low=1.2)
    bad = msgspec.structs.replace(
        shop, behaviour=msgspec.structs.replace(shop.behaviour, walk_speed=walk))
    with pytest.raises(ConfigError, match=r"behaviour\.walk_speed"):
        check(bad)
    sensor = msgspec.structs.replace(shop.sensors[0], height_m=math.pi * 2)
    with pytest.raises(ConfigError, match=r"sensors\[0\]\.height_m"):
        check(msgspec.structs.replace(shop, sensors=[sensor, *shop.sensors[1:]]))


def test_a_narrowed_shop_asks_only_its_intents_and_hears_them_perfectly():
    shop = load_scenario("camera-shop")
    narrow = shop.narrowed(["ask_price", "ask_zoom"])
    assert [i.id for i in narrow.dialogue.intents] == ["ask_price", "ask_zoom"]
    assert narrow.asr.correct == 1.0 and narrow.products == shop.products
    assert shop.narrowed(["ask_price"], perfect_asr=False).asr == shop.asr
    with pytest.raises(ValueError, match="ask_nothing"):
        shop.narrowed(["ask_nothing"])


def test_an_answer_is_right_when_it_states_that_products_value():
    shop = load_scenario("camera-shop")
    assert shop.intent("ask_price").attribute == "price"
    price = {p.id: p.attributes["price"] for p in shop.products}
    sony, other = "sony", next(p for p in price if price[p] != price["sony"])
    assert shop.answers_right(sony, "ask_price", f"This one costs {price[sony].upper()}")
    assert not shop.answers_right(other, "ask_price", f"it's {price[sony]}")
    assert not shop.answers_right(sony, "ask_zoom", f"it's {price[sony]}")
    named = Intent(id="ask_name", paraphrases=["what is it"], answers=["the {brand} {model}"])
    assert named.attribute is None  # brand and model name it, they are not attributes
    shop = msgspec.structs.replace(shop, dialogue=msgspec.structs.replace(
        shop.dialogue, intents=[*shop.dialogue.intents, named]))
    with pytest.raises(ValueError, match="one attribute"):
        shop.answers_right(sony, "ask_name", "anything")
