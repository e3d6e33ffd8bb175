"""ShopkeeperModel: fit/predict on a corpus with known answers, causality, storage."""

import json

import msgspec
import numpy as np
import pytest

from netrobot.learning.model import Prediction, ShopkeeperModel, inputs_only
from netrobot.learning.model_store import ModelError
from netrobot.learning.rows import FORMATIONS, NONE, ActionPair

GREET = ["hello, welcome to the shop", "hello welcome to our shop", "hi, welcome to the shop"]
PRICE = ["this camera costs 500 dollars", "this one costs 500 dollars",
         "the camera costs 500 dollars"]
BYE = ["thank you, have a nice day", "thank you have a nice day", "thanks, have a nice day"]


def _trial(n: int) -> list[ActionPair]:
    """Customer enters -> shopkeeper greets at the counter; customer walks to the Sony ->
    shopkeeper comes to present it; asks the price -> the price; says thanks and leaves ->
    goodbye, back to the counter."""
    t = f"T{n}"
    k = n % 3
    return [
        ActionPair(trial=t, index=0, customer_from="DOOR", customer_to="MIDDLE",
                   customer_location="MIDDLE", shopkeeper_location="SERVICE_COUNTER",
                   out_formation="WAITING", out_shopkeeper_location="SERVICE_COUNTER",
                   shopkeeper_speech=GREET[k]),
        ActionPair(trial=t, index=1, customer_from="MIDDLE", customer_to="SONY",
                   customer_location="SONY", shopkeeper_location="SERVICE_COUNTER",
                   out_formation="PRESENT_X", out_formation_target="SONY",
                   out_shopkeeper_location="SONY", shopkeeper_speech=NONE),
        ActionPair(trial=t, index=2, formation="PRESENT_X", formation_target="SONY",
                   customer_location="SONY", shopkeeper_location="SONY",
                   customer_speech="how much is this camera",
                   out_formation="PRESENT_X", out_formation_target="SONY",
                   out_shopkeeper_location="SONY", shopkeeper_speech=PRICE[k]),
        ActionPair(trial=t, index=3, formation="PRESENT_X", formation_target="SONY",
                   customer_from="SONY", customer_to="DOOR", customer_location="DOOR",
                   shopkeeper_location="SONY", customer_speech="ok thanks bye",
                   out_formation="WAITING", out_shopkeeper_location="SERVICE_COUNTER",
                   shopkeeper_speech=BYE[k]),
    ]


@pytest.fixture(scope="module")
def corpus():
    return [r for n in range(12) for r in _trial(n)]


@pytest.fixture(scope="module", params=["improved", "faithful"])
def fitted(request, corpus):
    return ShopkeeperModel(kind=request.param).fit(corpus)


def test_known_answers(fitted, corpus):
    test = _trial(99)
    preds = fitted.predict_trial(test)
    assert [type(p) for p in preds] == [Prediction] * 4
    for p, r in zip(preds, test, strict=True):
        assert (p.formation, p.target, p.location) == (
            r.out_formation, r.out_formation_target, r.out_shopkeeper_location)
        assert 0.0 < p.confidence <= 1.0 + 1e-9
    assert preds[0].utterance in GREET
    assert preds[1].utterance == "" and preds[1].speech_cluster == NONE
    assert preds[2].utterance in PRICE
    assert preds[3].utterance in BYE
    scores = fitted.score(corpus)
    assert scores["spatial_accuracy"] == 1.0
    # actual classes of scored rows are re-predicted by nearest centroid, which leaves a
    # few outlying wordings ("hi, welcome ...") unassigned: not every speech class matches
    assert scores["action_accuracy"] > 0.8


def test_majority_predicts_one_action(corpus):
    model = ShopkeeperModel(kind="majority").fit(corpus)
    preds = model.predict_trial(_trial(5))
    assert len({(p.formation, p.target, p.location, p.utterance) for p in preds}) == 1
    assert preds[0].formation in FORMATIONS
    with pytest.raises(ValueError, match="unknown predictor"):
        ShopkeeperModel(kind="oracle")


def test_the_row_s_own_response_is_never_seen(fitted):
    test = _trial(7)
    lying = [msgspec.structs.replace(r, out_formation="FACE_TO_FACE", out_formation_target=NONE,
                                     out_shopkeeper_location="DOOR",
                                     shopkeeper_speech="something else entirely")
             for r in test]
    for online in (False, True):
        assert (fitted.predict_trial(lying, online=online)[0]
                == fitted.predict_trial(test, online=online)[0])
    assert inputs_only(test[2]).shopkeeper_speech == NONE
    assert inputs_only(test[2]).customer_speech == test[2].customer_speech


def test_batch_equals_turn_by_turn(fitted, corpus):
    rows = _trial(50) + corpus[:10] + [msgspec.structs.replace(r, trial="X") for r in _trial(1)]
    batch = fitted.predict_trial(rows)
    online = fitted.predict_trial(rows, online=True)
    assert [(p.action, p.utterance) for p in batch] == [(p.action, p.utterance) for p in online]
    np.testing.assert_allclose([p.confidence for p in batch], [p.confidence for p in online])


@pytest.mark.parametrize("online", [False, True])
def test_later_rows_never_change_earlier_predictions(fitted, online):
    rng = np.random.default_rng(0)
    base = _trial(1) + _trial(2)  # two trials: the second's rows must not affect the first
    reference = fitted.predict_trial(base, online=online)
    for i in range(len(base)):
        for _ in range(3):
            altered = list(base)
            for j in range(i + 1, len(base)):  # scramble every later row, inputs and outputs
                altered[j] = msgspec.structs.replace(
                    base[j], customer_speech=str(rng.choice(["hello", "no thanks", NONE])),
                    customer_location=str(rng.choice(["DOOR", "SONY", "NIKON"])),
                    out_formation=str(rng.choice(FORMATIONS)),
                    shopkeeper_speech=str(rng.choice(GREET + PRICE + [NONE])))
            assert fitted.predict_trial(altered, online=online)[: i + 1] == reference[: i + 1]
            # and dropping the later rows entirely gives the same predictions too
            assert fitted.predict_trial(base[: i + 1], online=online) == reference[: i + 1]


def test_interleaved_trials_are_independent(fitted):
    a, b = _trial(1), _trial(2)
    interleaved = [r for pair in zip(a, b, strict=True) for r in pair]
    preds = fitted.predict_trial(interleaved)
    assert preds[0::2] == fitted.predict_trial(a)
    assert preds[1::2] == fitted.predict_trial(b)


@pytest.mark.parametrize("kind", ["improved", "faithful", "majority"])
def test_save_load_identical_predictions(tmp_path, corpus, kind):
    model = ShopkeeperModel(kind=kind, site="camera-shop").fit(corpus)
    stored = model.save(tmp_path / "m", name="shop", inputs=[],
                        metrics={"spatial_accuracy": 1.0})
    assert {p.name for p in (tmp_path / "m").iterdir()} == {
        "manifest.json", "config.json", "arrays.npz"}
    manifest = json.loads((tmp_path / "m" / "manifest.json").read_text())
    assert manifest["name"] == "shop" and manifest["version"] == stored.version
    assert manifest["parameters"]["predictor"] == kind
    assert manifest["metrics"] == {"spatial_accuracy": 1.0}
    arrays = np.load(tmp_path / "m" / "arrays.npz", allow_pickle=False)
    assert any(k.startswith("clusterer.") for k in arrays.files)
    assert all(k.split(".", 1)[0] in ("clusterer", "predictor") for k in arrays.files)
    loaded = ShopkeeperModel.load(tmp_path / "m")
    assert loaded.kind == kind and loaded.site == "camera-shop"
    rows = _trial(3) + _trial(4) + corpus[:8]
    assert loaded.predict_trial(rows) == model.predict_trial(rows)
    assert loaded.predict_trial(rows, online=True) == model.predict_trial(rows, online=True)
    assert loaded.labeler_.placed_ == model.labeler_.placed_
    # saving again gives the same version: config and arrays round-trip exactly
    again = loaded.save(tmp_path / "m2", name="shop")
    assert again.version == stored.version


def test_pickled_arrays_are_refused(tmp_path, corpus):
    model = ShopkeeperModel(kind="faithful").fit(corpus)
    model.save(tmp_path / "m", name="shop")
    arrays = dict(np.load(tmp_path / "m" / "arrays.npz", allow_pickle=False))
    arrays["clusterer.junk"] = np.array([{"evil": 1}], dtype=object)  # needs pickle to load
    np.savez(tmp_path / "m" / "arrays.npz", **arrays)
    with pytest.raises(ModelError):
        ShopkeeperModel.load(tmp_path / "m")


def test_missing_or_foreign_model_dir(tmp_path, corpus):
    with pytest.raises(ModelError, match="missing"):
        ShopkeeperModel.load(tmp_path / "nothing")
    model = ShopkeeperModel(kind="majority").fit(corpus)
    model.save(tmp_path / "m", name="m")
    config = json.loads((tmp_path / "m" / "config.json").read_text())
    config["model"]["kind"] = "SomethingElse"
    (tmp_path / "m" / "config.json").write_text(json.dumps(config))
    with pytest.raises(ModelError, match="not a shopkeeper model"):
        ShopkeeperModel.load(tmp_path / "m")

