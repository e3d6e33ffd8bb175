"""Scenarios: a site plus simulated people. Shipped scenarios load with their sites, every
answer fills for every product of the site, and bad scenario files name the field."""

import msgspec
import msgspec.yaml
import pytest

from netrobot.errors import ConfigError
from netrobot.shop.site import load_site, site_dir
from netrobot.sim.scenario import (
    Intent,
    builtin_scenarios,
    check,
    load_scenario,
    scenario_dir,
)

SHIPPED = ["camera-shop", "phone-shop"]


def fields_of(product):
    return {"brand": product.brand, "model": product.model, **product.attributes}


@pytest.fixture(scope="module", params=SHIPPED)
def shipped(request):
    return load_scenario(request.param)


# --- the shipped scenarios ----------------------------------------------------------------------


def test_both_scenarios_ship_load_and_validate(shipped):
    assert set(SHIPPED) <= set(builtin_scenarios())
    assert check(shipped) is shipped
    assert shipped.name in SHIPPED
    assert shipped == load_scenario(scenario_dir() / f"{shipped.name}.yaml")
    assert shipped.site == load_site(shipped.name)  # each names the shipped site of its name


def test_camera_shop_asks_the_reference_shops_questions():
    shop = load_scenario("camera-shop")
    assert len(shop.dialogue.intents) >= 25


def test_phone_shop_behaves_and_talks_unlike_the_camera_shop():
    phones, cameras = load_scenario("phone-shop"), load_scenario("camera-shop")
    assert phones.behaviour != cameras.behaviour and phones.asr != cameras.asr
    intents = phones.dialogue.intents
    assert len(intents) >= 15 and len({i.id for i in intents}) == len(intents)
    assert all(len(i.paraphrases) >= 4 and i.answers for i in intents)


def test_every_answer_fills_for_every_product(shipped):
    d = shipped.dialogue
    for product in shipped.site.products:
        fields = fields_of(product)
        for template in d.introductions:
            assert product.model in template.format_map(fields)
        for intent in d.intents:
            assert intent.paraphrases and intent.answers, intent.id
            assert any("{" in answer for answer in intent.answers), intent.id
            for answer in intent.answers:
                text = answer.format_map(fields)  # KeyError if an attribute is missing
                assert "{" not in text and "}" not in text, (intent.id, product.id)


# --- bad files ----------------------------------------------------------------------------------


def raw_camera_shop() -> dict:
    return msgspec.yaml.decode((scenario_dir() / "camera-shop.yaml").read_bytes())


def break_unknown_field(raw):
    raw["behaviour"]["colour"] = "red"
    return ["behaviour", "colour"]


def break_site(raw):
    raw["site"] = "no-such-site"
    return ["no site named 'no-such-site'"]


def break_asr(raw):
    raw["asr"] = {"correct": 0.6, "minor": 0.3, "nonsense": 0.2}
    return ["asr", "sum to 1"]


def break_answer_template(raw):
    index = next(i for i, intent in enumerate(raw["dialogue"]["intents"])
                 if intent["id"] == "ask_zoom")
    raw["dialogue"]["intents"][index]["answers"].append("it has {zoom_range}")
    return [f"dialogue.intents[{index}] (ask_zoom)", "zoom_range", "sony"]


def break_missing_dialogue(raw):
    del raw["dialogue"]
    return ["dialogue"]


@pytest.mark.parametrize("breaker", [
    break_unknown_field, break_site, break_asr, break_answer_template, break_missing_dialogue,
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


def test_a_scenario_names_a_site_file_beside_it_or_holds_its_site(tmp_path):
    raw = raw_camera_shop()
    site = msgspec.yaml.decode((site_dir() / "camera-shop.yaml").read_bytes())
    site["name"] = "my-shop"
    (tmp_path / "my-shop.yaml").write_bytes(msgspec.yaml.encode(site))
    path = tmp_path / "scenario.yaml"
    path.write_bytes(msgspec.yaml.encode({**raw, "site": "my-shop.yaml"}))
    assert load_scenario(path).site.name == "my-shop"
    path.write_bytes(msgspec.yaml.encode({**raw, "site": site}))
    assert load_scenario(path).site.name == "my-shop"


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


def test_a_narrowed_shop_asks_only_its_intents_and_hears_them_perfectly():
    shop = load_scenario("camera-shop")
    narrow = shop.narrowed(["ask_price", "ask_zoom"])
    assert [i.id for i in narrow.dialogue.intents] == ["ask_price", "ask_zoom"]
    assert narrow.asr.correct == 1.0 and narrow.site == shop.site
    assert shop.narrowed(["ask_price"], perfect_asr=False).asr == shop.asr
    with pytest.raises(ValueError, match="ask_nothing"):
        shop.narrowed(["ask_nothing"])


def test_an_answer_is_right_when_it_states_that_products_value():
    shop = load_scenario("camera-shop")
    assert shop.intent("ask_price").attribute == "price"
    price = {p.id: p.attributes["price"] for p in shop.site.products}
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
