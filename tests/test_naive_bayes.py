"""The paper's weighted naive Bayes against hand-computed posteriors and gain ratios."""

from __future__ import annotations

import math

import numpy as np
import pytest

from netrobot.learning.features import SILENT, extract_features, speech_terms
from netrobot.learning.naive_bayes import (
    WeightedNaiveBayes,
    entropy,
    information_gain_ratio,
    log_appearance_probability,
)
from netrobot.learning.rows import ActionPair


def fs(*terms: str) -> frozenset[str]:
    return frozenset(terms)


# g1 separates the classes perfectly; g2 only a little; g3 not at all.
TOY_X = [
    {"g1": fs("a"), "g2": fs("x"), "g3": fs("u")},
    {"g1": fs("a"), "g2": fs("y"), "g3": fs("v")},
    {"g1": fs("a"), "g2": fs("x"), "g3": fs("w")},
    {"g1": fs("b"), "g2": fs("x"), "g3": fs("u")},
    {"g1": fs("b"), "g2": fs("y"), "g3": fs("v")},
    {"g1": fs("b"), "g2": fs("y"), "g3": fs("w")},
]
TOY_Y = ["P", "P", "P", "Q", "Q", "Q"]
H_THIRD = -(1 / 3 * math.log2(1 / 3) + 2 / 3 * math.log2(2 / 3))  # H(1/3, 2/3) = 0.918 bits


def test_entropy() -> None:
    assert entropy([1, 1]) == pytest.approx(1.0)
    assert entropy([5]) == 0.0
    assert entropy([]) == 0.0


def test_igr_informative_vs_useless_group() -> None:
    g = {k: [x[k] for x in TOY_X] for k in ("g1", "g2", "g3")}
    # g1: IG = H(A) = 1 bit, intrinsic value H(V) = 1 bit
    assert information_gain_ratio(g["g1"], TOY_Y) == pytest.approx(1.0)
    # g2: each value is 2:1 one way: IG = 1 - H(1/3), H(V) = 1
    assert information_gain_ratio(g["g2"], TOY_Y) == pytest.approx(1 - H_THIRD)
    # g3: every value occurs once with each class: no information at all
    assert information_gain_ratio(g["g3"], TOY_Y) == pytest.approx(0.0)
    # per-term mode agrees at the extremes
    assert information_gain_ratio(g["g1"], TOY_Y, "term") == pytest.approx(1.0)
    assert information_gain_ratio(g["g3"], TOY_Y, "term") == pytest.approx(0.0)
    # a constant group has no intrinsic value: weight 0, not a division by zero
    assert information_gain_ratio([fs("c")] * 6, TOY_Y) == 0.0


def test_fitted_weights_are_the_gain_ratios() -> None:
    nb = WeightedNaiveBayes().fit(TOY_X, TOY_Y)
    assert nb.weights_["g1"] == pytest.approx(1.0)
    assert nb.weights_["g2"] == pytest.approx(1 - H_THIRD)
    assert nb.weights_["g3"] == pytest.approx(0.0)


def test_hand_computed_posterior() -> None:
    nb = WeightedNaiveBayes(alpha=1.0).fit(TOY_X, TOY_Y)
    query = [{"g1": fs("a"), "g2": fs("y"), "g3": fs("u")}]
    w2 = 1 - H_THIRD
    # Laplace: P(t appears | a_j) = (n + 1) / (N_j + 2), N_j = 3
    # P: P(a)=4/5, P(y)=2/5 ; Q: P(a)=1/5, P(y)=3/5 ; g3 has weight 0
    s_p = math.log(0.5) + math.log(4 / 5) + w2 * math.log(2 / 5)
    s_q = math.log(0.5) + math.log(1 / 5) + w2 * math.log(3 / 5)
    np.testing.assert_allclose(nb.joint_log_likelihood(query)[0], [s_p, s_q])
    p_p = math.exp(s_p) / (math.exp(s_p) + math.exp(s_q))
    np.testing.assert_allclose(nb.predict_proba(query)[0], [p_p, 1 - p_p])
    assert nb.predict(query) == ["P"]
    assert log_appearance_probability(nb, "g2", "y", "Q") == pytest.approx(math.log(3 / 5))


def test_only_terms_that_appear_count_and_unknown_terms_are_ignored() -> None:
    nb = WeightedNaiveBayes(weights=None).fit(TOY_X, TOY_Y)
    only_g1 = nb.joint_log_likelihood([{"g1": fs("b")}])
    with_unknown = nb.joint_log_likelihood([{"g1": fs("b", "never-seen")}])
    np.testing.assert_allclose(only_g1, with_unknown)
    np.testing.assert_allclose(only_g1[0], [math.log(0.5 * 1 / 5), math.log(0.5 * 4 / 5)])


def test_plain_weights_and_given_weights() -> None:
    plain = WeightedNaiveBayes(weights=None).fit(TOY_X, TOY_Y)
    assert set(plain.weights_.values()) == {1.0}
    given = WeightedNaiveBayes(weights={"g1": 0.0}).fit(TOY_X, TOY_Y)
    assert given.weights_ == {"g1": 0.0, "g2": 1.0, "g3": 1.0}


def test_multinomial_event_model_is_normalised_over_the_vocabulary() -> None:
    nb = WeightedNaiveBayes(weights=None, event_model="multinomial", groups=["g2"]).fit(
        TOY_X, TOY_Y
    )
    # class P saw x twice, y once (T=3, V=2): P(x|P) = 3/5, P(y|P) = 2/5
    np.testing.assert_allclose(
        nb.joint_log_likelihood([{"g2": fs("x")}])[0],
        [math.log(0.5 * 3 / 5), math.log(0.5 * 2 / 5)],
    )


def test_bad_inputs() -> None:
    with pytest.raises(ValueError):
        WeightedNaiveBayes(alpha=0)
    with pytest.raises(ValueError):
        WeightedNaiveBayes().fit(TOY_X, TOY_Y[:-1])
    with pytest.raises(ValueError):
        information_gain_ratio([fs("a")], ["P"], "nonsense")  # type: ignore[arg-type]


def test_speech_terms_are_stemmed_sets_with_bigrams_and_silence() -> None:
    terms = speech_terms("No thanks, just looking at the cameras")
    assert {"no", "thank", "camera", "no_thank"} <= terms
    assert "the" not in terms
    assert speech_terms("NONE") == {SILENT}
    assert speech_terms("") == {SILENT}


def test_base_features_of_a_row() -> None:
    row = ActionPair(trial="t", customer_from="DOOR", customer_to="SONY",
                     customer_location="SONY", shopkeeper_location="SERVICE_COUNTER")
    (f,) = extract_features([row])
    assert "customer_moving=1" in f["spatial"]
    assert "shopkeeper_moving=0" in f["spatial"]
    assert f["formation"] == {"formation=WAITING", "formation_target=NONE"}
    assert f["speech"] == {SILENT}


def test_round_trip_without_pickle(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from netrobot.learning.labels import ResponseLabel

    for y, kw in [
        (TOY_Y, {}),
        ([ResponseLabel(c, "PRESENT_X", "SONY", "SONY") for c in TOY_Y], {"igr": "term"}),
        ([("F", c, "L") for c in TOY_Y], {"weights": None, "event_model": "multinomial"}),
        ([0, 0, 1, 1, 2, 2], {"weights": {"g1": 0.5},
                              "event_model": {"g1": "bernoulli", "g2": "multinomial"}}),
    ]:
        nb = WeightedNaiveBayes(**kw).fit(TOY_X, y)  # type: ignore[arg-type]
        config = json.loads(json.dumps(nb.to_config()))
        np.savez(tmp_path / "nb.npz", **nb.to_arrays())
        with np.load(tmp_path / "nb.npz", allow_pickle=False) as npz:
            restored = WeightedNaiveBayes.from_arrays(config, {k: npz[k] for k in npz.files})
        query = [*TOY_X, {"g1": fs("a", "new"), "g2": fs("y")}, {}]
        assert restored.classes_ == nb.classes_
        assert type(restored.classes_[0]) is type(nb.classes_[0])
        np.testing.assert_array_equal(restored.joint_log_likelihood(query),
                                      nb.joint_log_likelihood(query))
        assert restored.predict(query) == nb.predict(query)
    with pytest.raises(ValueError):
        WeightedNaiveBayes.from_arrays({"kind": "other"}, {})
