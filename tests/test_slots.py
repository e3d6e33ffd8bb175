"""Product facts learned from data: where a value goes in an utterance (found by approximate
matching, misrecognitions included), filled from the product table as it is now."""

import os

import msgspec
import pytest

from netrobot.learning.features import TrialHistory
from netrobot.learning.model import ShopkeeperModel
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.slots import ProductSlots, Template, abstracted, find_values, product_values
from netrobot.shop.site import Product, load_site

SITE = load_site("camera-shop")
SONY = SITE.product("sony")


def changed(product: Product, **attributes: str) -> Product:
    return msgspec.structs.replace(product, attributes={**product.attributes, **attributes})


def test_an_attribute_span_is_found_in_misrecognised_text():
    [span] = find_values("this one costs 615 dolars", product_values(SONY))
    assert span.attribute == "price" and span.score >= 80
    assert "this one costs 615 dolars"[span.start:span.end] == "615 dolars"
    # brand and model too, each its own span; nothing in an offer of help
    spans = find_values("this is the Sony Cyber-shot RX100", product_values(SONY))
    assert [s.attribute for s in spans] == ["brand", "model"]
    assert find_values("may I help you", product_values(SONY)) == []
    # a value is matched on whole words, not inside another word
    assert find_values("it is sonyish", {"brand": "sony"}) == []


def test_abstracted_text_names_the_fact_not_the_value():
    a = abstracted("it's 650 dollars", product_values(SONY))
    b = abstracted("it's 400 dollars", product_values(SITE.product("panasonic")))
    assert a == b and "slotprice" in a and "650" not in a


def test_a_template_from_data_is_filled_from_a_changed_table():
    texts = ["it's 650 dollars", "it's 400 dollars", "it's 615 dolars", "it's 1200 dollars",
             "may I help you", "may I help you"]
    places = ["SONY", "PANASONIC", "SONY", "CANON", "SONY", "CANON"]
    classes = ["7", "7", "7", "7", "2", "2"]
    slots = ProductSlots().fit(classes, places, texts, SITE.products)
    assert str(slots.templates_["7"]) == "it's {price}"
    assert "2" not in slots.templates_  # no product fact in it: said as it is
    table = [changed(SONY, price="599 dollars"), *SITE.products[1:]]
    assert slots.say("7", "SONY", table) == "it's 599 dollars"
    assert slots.say("7", "SERVICE_COUNTER", table) is None  # no product there
    assert slots.say("2", "SONY", table) is None
    # a product the table no longer has, or an attribute it lost: no template
    assert slots.say("7", "SONY", SITE.products[1:]) is None
    bare = msgspec.structs.replace(SONY, attributes={"zoom": "none"})
    assert slots.say("7", "SONY", [bare]) is None
    again = ProductSlots.from_config(msgspec.json.decode(msgspec.json.encode(slots.to_config())))
    assert again.say("7", "SONY", table) == "it's 599 dollars"


def test_a_template_with_two_slots():
    t = Template.cut("this is the Sony Cyber-shot RX100",
                     find_values("this is the Sony Cyber-shot RX100", product_values(SONY)))
    assert str(t) == "this is the {brand} {model}"
    assert t.fill({"brand": "Nikon", "model": "Z50"}) == "this is the Nikon Z50"
    assert t.fill({"brand": "Nikon"}) is None


def test_a_bad_template_in_a_model_file_is_refused():
    with pytest.raises(ValueError, match="not text and slots"):
        ProductSlots.from_config({"min_score": 80, "min_share": 0.5, "min_support": 3,
                                  "templates": {"1": ["it's ", "price"]}})


def _rows(n: int = 12) -> list[ActionPair]:
    """Customers asking the price and the zoom at each camera; the shopkeeper answering
    with that camera's value, presenting it."""
    rows = []
    for k in range(n):
        for p in SITE.products:
            for q, a, attr in (("how much is this", "it's {}", "price"),
                               ("how much zoom does it have", "it has {}", "zoom")):
                rows.append(ActionPair(
                    trial=f"T{k}-{p.id}", index=len(rows), formation="PRESENT_X",
                    formation_target=p.id.upper(), customer_location=p.id.upper(),
                    shopkeeper_location=p.id.upper(), customer_speech=q,
                    out_formation="PRESENT_X", out_formation_target=p.id.upper(),
                    out_shopkeeper_location=p.id.upper(),
                    shopkeeper_speech=a.format(p.attributes[attr])))
    return rows


def test_the_model_states_the_current_price_without_retraining(tmp_path):
    model = ShopkeeperModel(site=SITE.name, products=SITE.products).fit(_rows())
    ask = ActionPair(trial="new", formation="PRESENT_X", formation_target="SONY",
                     customer_location="SONY", shopkeeper_location="SONY",
                     customer_speech="how much is this")
    assert model.predict_next(TrialHistory(), ask).utterance == "it's 650 dollars"
    model.save(tmp_path / "m")
    model.use_products([changed(SONY, price="599 dollars"), *SITE.products[1:]])
    assert model.predict_next(TrialHistory(), ask).utterance == "it's 599 dollars"
    # saved and loaded: the templates and the training table come back
    loaded = ShopkeeperModel.load(tmp_path / "m")
    assert loaded.predict_next(TrialHistory(), ask).utterance == "it's 650 dollars"
    assert loaded.use_products([changed(SONY, price="1 dollar")]).predict_next(
        TrialHistory(), ask).utterance == "it's 1 dollar"
    # without a product table the model says the typical utterance at the place, as before
    plain = ShopkeeperModel(site=SITE.name).fit(_rows())
    assert plain.slots_ is None
    assert plain.predict_next(TrialHistory(), ask).utterance == "it's 650 dollars"
    assert NONE not in model.predict_next(TrialHistory(), ask).utterance


def test_the_behaviour_service_reads_an_edited_site_file_and_keeps_the_last_good_one(
        zenoh_peers, tmp_path):
    from netrobot.learning.services import BehaviourService
    from netrobot.shop.site import write_site

    path = write_site(SITE, tmp_path / "shop.yaml")
    [session] = zenoh_peers(1, site=SITE.name)
    service = BehaviourService(session, None, site=load_site(path), site_source=path)
    assert service.current_products()[0].attributes["price"] == "650 dollars"
    edited = msgspec.structs.replace(SITE, products=[changed(SONY, price="599 dollars"),
                                                     *SITE.products[1:]])
    path.unlink()
    write_site(edited, path)
    os.utime(path, ns=(1, 10**18))  # a distinct mtime whatever the clock's granularity
    assert service.current_products()[0].attributes["price"] == "599 dollars"
    path.write_text("name: [not, a, site")  # a broken edit: the last good table stays
    os.utime(path, ns=(1, 2 * 10**18))
    assert service.current_products()[0].attributes["price"] == "599 dollars"
    assert service.counters.snapshot().get("site_reload_failed") == 1
