"""Predictors: history where the faithful model cannot have it, no leakage, real-data numbers."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import numpy as np
import pytest
from helpers import REAL_DATA

from netrobot.learning.baselines import (
    FaithfulPredictor,
    MajorityPredictor,
    NearestNeighbourRetrieval,
)
from netrobot.learning.evaluation import (
    CachedLabelers,
    cross_validate,
    formation_confusion,
    sklearn_models,
    spatial_accuracy,
    standard_models,
)
from netrobot.learning.features import TrialHistory, extract_features
from netrobot.learning.labelers import ReferenceClusterLabeler
from netrobot.learning.labels import ResponseLabel, place_of
from netrobot.learning.model import make_labeler
from netrobot.learning.predictor import ShopkeeperPredictor
from netrobot.learning.rows import NONE, ActionPair, read_interactions_csv, trials

REAL = REAL_DATA

OFFER = ResponseLabel("offer", "PRESENT_X", "SONY", "SONY")
GREET = ResponseLabel("greet", "PRESENT_X", "SONY", "SONY")
EXPLAIN = ResponseLabel("explain", "PRESENT_X", "SONY", "SONY")
STAY = ResponseLabel(NONE, "WAITING", "NONE", "SERVICE_COUNTER")
OFFER_CANON = ResponseLabel("offer", "PRESENT_X", "CANON", "CANON")
TEXT = {"offer": "may I help you", "greet": "good afternoon", "explain": "it has a big zoom",
        NONE: NONE}


def row(trial: str, action: ResponseLabel, **kw: object) -> ActionPair:
    base = {"customer_location": "SONY", "shopkeeper_location": "SERVICE_COUNTER"}
    base.update(kw)  # type: ignore[arg-type]
    return ActionPair(
        trial=trial, out_formation=action.formation, out_formation_target=action.formation_target,
        out_shopkeeper_location=action.location, shopkeeper_speech=TEXT[action.speech],
        **base,  # type: ignore[arg-type]
    )


def history_toy() -> tuple[list[ActionPair], list[ResponseLabel]]:
    """Turn 2 looks the same in every trial ("hm" at SONY); the right answer is EXPLAIN after
    an offer and OFFER after a mere greeting: only the previous shopkeeper action tells."""
    rows, y = [], []
    for k in range(6):
        first = OFFER if k % 2 == 0 else GREET
        second = EXPLAIN if first == OFFER else OFFER
        loc = "SONY" if k % 2 == 0 else "CANON"
        rows += [row(f"t{k}", first, customer_from="DOOR", customer_to=loc,
                     customer_location=loc),
                 row(f"t{k}", second, customer_speech="hm", formation="PRESENT_X",
                     formation_target="SONY", shopkeeper_location="SONY")]
        y += [first, second]
    return rows, y


def test_improved_uses_the_previous_shopkeeper_action_faithful_cannot() -> None:
    rows, y = history_toy()
    second_turns = slice(1, None, 2)
    improved = ShopkeeperPredictor().fit(rows, y).predict(rows)
    faithful = FaithfulPredictor().fit(rows, y).predict(rows)
    assert improved[second_turns] == y[second_turns]
    # identical inputs, so the faithful model answers all second turns alike: half wrong
    assert len(set(faithful[second_turns])) == 1
    assert sum(p == a for p, a in zip(faithful[second_turns], y[second_turns],
                                      strict=True)) == 3


def no_thanks_toy() -> tuple[list[ActionPair], list[ResponseLabel]]:
    """The paper's VI.B failure. Customers who walk SONY -> CANON are usually offered help
    (trials n*), but one who was offered help at SONY and said "no thanks" is left alone."""
    rows, y = [], []
    for k in range(4):
        rows.append(row(f"n{k}", OFFER_CANON, customer_from="SONY", customer_to="CANON",
                        customer_location="CANON"))
        y.append(OFFER_CANON)
    for k in range(3):
        trial = [
            (row(f"d{k}", OFFER, customer_from="DOOR", customer_to="SONY"), OFFER),
            (row(f"d{k}", STAY, customer_speech="no thanks", formation="PRESENT_X",
                 formation_target="SONY", shopkeeper_location="SONY"), STAY),
            (row(f"d{k}", STAY, customer_from="SONY", customer_to="CANON",
                 customer_location="CANON"), STAY),
        ]
        rows += [r for r, _ in trial]
        y += [a for _, a in trial]
    return rows, y


def test_no_thanks_then_the_offer_is_not_repeated() -> None:
    rows, y = no_thanks_toy()
    query = [r for r in rows if r.trial == "d0"]
    faithful = FaithfulPredictor().fit(rows, y).predict(query)
    improved = ShopkeeperPredictor().fit(rows, y).predict(query)
    assert faithful[2] == OFFER_CANON  # "may I help you" again
    assert improved == [OFFER, STAY, STAY]


def test_history_features_see_only_earlier_rows() -> None:
    rows, _ = no_thanks_toy()
    feats = extract_features(rows, history=True)
    first_of_d0 = next(i for i, r in enumerate(rows) if r.trial == "d0")
    assert "offered_help=0" in feats[first_of_d0]["history"]
    assert "offered_help=1" in feats[first_of_d0 + 1]["history"]
    assert "declined_after_offer=1" in feats[first_of_d0 + 2]["history"]


@pytest.mark.parametrize("make", [ShopkeeperPredictor, FaithfulPredictor,
                                  NearestNeighbourRetrieval])
def test_no_leakage_from_later_rows(make: type) -> None:
    rows, y = history_toy()
    extra, extra_y = no_thanks_toy()
    model = make().fit(rows + extra, y + extra_y)
    trial = [r for r in extra if r.trial == "d1"]
    before = model.predict(trial)
    for i in range(len(trial)):
        altered = trial[: i + 1] + [
            msgspec.structs.replace(r, customer_speech="something else entirely",
                                    shopkeeper_speech="may I help you", out_formation="WAITING",
                                    customer_from="DOOR")
            for r in trial[i + 1:]
        ]
        assert model.predict(altered)[: i + 1] == before[: i + 1]


def test_baselines() -> None:
    rows, y = no_thanks_toy()
    # element by element: the commonest spatial target (STAY's), and speech because 7 of
    # the 13 responses speak, with the commonest spoken class
    assert set(MajorityPredictor().fit(rows, y).predict(rows[:3])) == {
        ResponseLabel("offer", *STAY.spatial)}
    nn = NearestNeighbourRetrieval().fit(rows, y)
    assert nn.predict([rows[0]]) == [OFFER_CANON]
    assert nn.predict([msgspec.structs.replace(rows[5], customer_speech="no thank you")]) == [
        STAY]


def test_metrics() -> None:
    assert spatial_accuracy([OFFER, STAY], [GREET, OFFER]) == 0.5
    conf = formation_confusion([OFFER, STAY], [GREET, OFFER])
    i = conf["labels"].index("PRESENT_X")
    assert conf["matrix"][i][i] == 1


def test_cross_validation_splits_by_trial() -> None:
    rows, _ = no_thanks_toy()
    seen: list[tuple[set[str], set[str]]] = []

    class Spy(MajorityPredictor):
        def fit(self, rows, y):  # type: ignore[no-untyped-def]
            self.train = {r.trial for r in rows}
            return super().fit(rows, y)

        def predict(self, rows):  # type: ignore[no-untyped-def]
            seen.append((self.train, {r.trial for r in rows}))
            return super().predict(rows)

    class ToyLabeler:
        def fit(self, rows):  # type: ignore[no-untyped-def]
            return self

        def transform(self, rows):  # type: ignore[no-untyped-def]
            inv = {v: k for k, v in TEXT.items()}
            return [ResponseLabel(inv[r.shopkeeper_speech], r.out_formation,
                                r.out_formation_target, r.out_shopkeeper_location) for r in rows]

        def utterance(self, speech, place=None):  # type: ignore[no-untyped-def]
            return TEXT[speech]

    result = cross_validate(rows, Spy, folds=3, make_labeler=ToyLabeler)
    assert len(seen) == 3
    assert all(not (train & test) for train, test in seen)
    assert set().union(*(test for _, test in seen)) == {r.trial for r in rows}
    assert result["n_rows"] == len(rows) and 0.0 <= result["spatial_accuracy"] <= 1.0


def saved_and_loaded(model, tmp_path: Path):  # type: ignore[no-untyped-def]
    """``model`` through JSON config + ``np.savez`` / ``np.load(allow_pickle=False)``."""
    config = json.loads(json.dumps(model.to_config()))
    arrays = model.to_arrays()
    for k, v in arrays.items():
        assert v.dtype.kind in "biufU", (k, v.dtype)  # numbers or fixed-width unicode only
    np.savez(tmp_path / "m.npz", **arrays)
    with np.load(tmp_path / "m.npz", allow_pickle=False) as npz:
        loaded = {k: npz[k] for k in npz.files}
    return type(model).from_arrays(config, loaded)


ROUND_TRIP_MODELS = [MajorityPredictor, FaithfulPredictor, ShopkeeperPredictor,
                     lambda: ShopkeeperPredictor(spatial_head="nb"), NearestNeighbourRetrieval]


@pytest.mark.parametrize("make", ROUND_TRIP_MODELS)
def test_round_trip_without_pickle_toy(make, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rows, y = no_thanks_toy()
    extra, extra_y = history_toy()
    model = make().fit(rows + extra, y + extra_y)
    restored = saved_and_loaded(model, tmp_path)
    assert restored.predict(rows + extra) == model.predict(rows + extra)
    assert all(isinstance(a, ResponseLabel) for a in restored.predict(rows))
    if hasattr(model, "predict_proba"):
        np.testing.assert_array_equal(restored.predict_proba(rows), model.predict_proba(rows))
    assert json.loads(json.dumps(restored.to_config())) == json.loads(
        json.dumps(model.to_config()))


def test_round_trip_of_plain_labels(tmp_path: Path) -> None:
    rows, y = no_thanks_toy()
    names = [a.speech for a in y]  # str labels: no spatial stage
    model = ShopkeeperPredictor().fit(rows, names)
    assert model.spatial_model_ is None
    assert saved_and_loaded(model, tmp_path).predict(rows) == model.predict(rows)


def test_predict_next_equals_batch_predict() -> None:
    rows, y = no_thanks_toy()
    extra, extra_y = history_toy()
    model = ShopkeeperPredictor().fit(rows + extra, y + extra_y)
    for trial in trials(rows + extra):
        batch = model.predict_with_confidence(trial)
        history = TrialHistory()
        for r, expected in zip(trial, batch, strict=True):
            assert model.predict_next(history, r) == expected
            history.update(r)
    label, confidence = model.predict_next(TrialHistory(), rows[0])
    assert label == model.predict([rows[0]])[0] and 0.0 < confidence <= 1.0
    np.testing.assert_allclose(model.predict_proba(rows).sum(axis=1), 1.0)


def test_fixed_spatial_c_skips_the_inner_search() -> None:
    rows, y = no_thanks_toy()
    model = ShopkeeperPredictor(spatial_C=0.5).fit(rows, y)
    assert model.spatial_model_.C_ == 0.5  # type: ignore[union-attr]


def real_rows() -> list[ActionPair]:
    if not REAL.exists():
        pytest.skip(f"{REAL} is absent")
    return read_interactions_csv(REAL)


def test_real_data_round_trip_and_online_api(tmp_path: Path) -> None:
    rows = real_rows()
    ids = list(dict.fromkeys(r.trial for r in rows))
    held_out = set(ids[len(ids) * 4 // 5:])  # the last fifth of the trials
    train = [r for r in rows if r.trial not in held_out]
    test = [r for r in rows if r.trial in held_out]
    labeler = ReferenceClusterLabeler().fit(train)
    y = labeler.transform(train)
    for make in (MajorityPredictor, FaithfulPredictor, ShopkeeperPredictor,
                 NearestNeighbourRetrieval):
        model = make().fit(train, y)
        assert saved_and_loaded(model, tmp_path).predict(test) == model.predict(test), make
    model = ShopkeeperPredictor().fit(train, y)
    batch = model.predict_with_confidence(test)
    online = []
    for trial in trials(test):
        history = TrialHistory()
        for r in trial:
            online.append((r, model.predict_next(history, r)))
            history.update(r)
    order = {id(r): i for i, r in enumerate(test)}
    assert [p for _, p in sorted(online, key=lambda rp: order[id(rp[0])])] == batch


def test_real_data_grouped_cross_validation() -> None:
    rows = real_rows()
    models = dict(standard_models())
    models["logreg"] = sklearn_models()["logistic_regression"]
    labelers = CachedLabelers(make_labeler)  # netrobot train's speech classes, as the bench
    results = {name: cross_validate(rows, make, folds=5, make_labeler=labelers)
               for name, make in models.items()}
    print(f"\n{len(rows)} rows, {results['majority']['n_trials']} trials, grouped 5-fold")
    print(f"{'model':14s} {'spatial':>8s} {'speech':>8s} {'speak':>8s} {'re-offer':>9s}")
    for name, r in results.items():
        print(f"{name:14s} {r['spatial_accuracy']:8.3f} {r['speech_similarity']:8.3f} "
              f"{r['speak_accuracy']:8.3f} {r['repeat_offer_rate']:9.3f}")
    spatial = {name: r["spatial_accuracy"] for name, r in results.items()}
    speech = {name: r["speech_similarity"] for name, r in results.items()}
    speak = {name: r["speak_accuracy"] for name, r in results.items()}
    assert spatial["improved"] > spatial["faithful_nb"] > spatial["majority"]
    assert spatial["improved"] >= spatial["logreg"] - 0.005
    assert speech["improved"] >= speech["knn_medoid"] + 0.03
    assert speech["improved"] > speech["nn_retrieval"] > speech["majority"]
    assert speak["improved"] >= speak["majority"]
    # it offers help again no more often than the human shopkeepers did (~1.2 % vs 1.5 %)
    improved = results["improved"]
    assert improved["repeat_offer_rate"] <= improved["human_repeat_offer_rate"]


def _answer(trial: str, product: str, said: str, cluster: str = "price") -> ActionPair:
    return ActionPair(trial=trial, customer_location=product, customer_speech="how much",
                      out_formation="PRESENT_X", out_formation_target=product,
                      out_shopkeeper_location=product, shopkeeper_speech=said,
                      reference_cluster=cluster)


def test_a_class_is_said_the_way_it_was_said_at_the_predicted_place() -> None:
    rows = [_answer("a", "SONY", "it's 500 dollars"), _answer("b", "SONY", "it costs 500 dollars"),
            _answer("c", "SONY", "it's 500 dollars"), _answer("d", "CANON", "it's 900 dollars"),
            _answer("e", "CANON", "that one is 900 dollars"),
            _answer("f", "LUMIX", "it's 300 dollars")]  # said once there: not enough
    labeler = ReferenceClusterLabeler().fit(rows)
    assert labeler.utterance("price", "SONY") == "it's 500 dollars"
    assert "900 dollars" in labeler.utterance("price", "CANON")
    # one member is no evidence of how it is said there; nor is a place never seen
    assert labeler.utterance("price", "LUMIX") == labeler.utterance("price")
    assert labeler.utterance("price", "OLYMPUS") == labeler.utterance("price")
    assert labeler.utterance(NONE, "SONY") == NONE


def test_the_place_of_an_action_is_its_target_else_where_the_robot_stands() -> None:
    assert place_of(OFFER_CANON) == "CANON"
    assert place_of(STAY) == "SERVICE_COUNTER"


def test_a_model_saved_before_the_linear_head_was_renamed_still_loads() -> None:
    """Spatial heads were saved as kind "LinearSpatialHead"; such models load unchanged."""
    rows, y = no_thanks_toy()
    model = ShopkeeperPredictor().fit(rows, y)
    config = json.loads(json.dumps(model.to_config()))
    assert config["spatial_model"]["kind"] == "LinearHead"
    config["spatial_model"]["kind"] = "LinearSpatialHead"
    old = ShopkeeperPredictor.from_arrays(config, model.to_arrays())
    assert old.predict_with_confidence(rows) == model.predict_with_confidence(rows)
