"""The evaluation's metrics and the retrieval baselines on constructed rows with known
answers: spatial accuracy on the output formation and target, TF-IDF speech similarity over
the rows where the shopkeeper spoke, speak accuracy, the element-wise majority, k-NN medoid
retrieval and the improved model's expected-similarity choice of words."""

from __future__ import annotations

import numpy as np
import pytest

from netrobot.learning.baselines import MajorityPredictor
from netrobot.learning.evaluation import (
    cross_validate,
    spatial_accuracy,
    speak_accuracy,
    speech_similarity,
)
from netrobot.learning.labels import ResponseLabel
from netrobot.learning.retrieval import KnnMedoidRetrieval, medoid
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.similarity import SpeechSimilarity
from netrobot.learning.speech_choice import UtteranceChooser

SONY = ResponseLabel("price", "PRESENT_X", "SONY", "SONY")


def test_spatial_accuracy_is_output_formation_and_target_only() -> None:
    moved = ResponseLabel("other", "PRESENT_X", "SONY", "MIDDLE")  # location differs
    canon = ResponseLabel("price", "PRESENT_X", "CANON", "CANON")
    waiting = ResponseLabel("price", "WAITING", "SONY", "SONY")
    assert spatial_accuracy([moved, canon, waiting, SONY], [SONY] * 4) == 0.5


def test_speech_similarity_tfidf_bigrams_no_stopwords_spoken_rows_only() -> None:
    train = ["it is 500 dollars", "may i help you", "it has a big zoom", NONE]
    sim = SpeechSimilarity().fit(train)
    s = sim.scores(["it is 500 dollars", NONE, "you help i may", "it is 500 dollars", "x"],
                   ["It is 500 dollars.", "may i help you", "may i help you", NONE, NONE])
    assert s[0] == pytest.approx(1.0)
    assert s[1] == 0.0  # silent where the shopkeeper spoke
    assert 0.3 < s[2] < 0.9  # the same words, none of the bigrams
    assert np.isnan(s[3]) and np.isnan(s[4])  # the shopkeeper was silent: not scored
    # stop words count: "it is" is all that "it is" and "it has" share... and it is shared
    assert sim.scores(["it is"], ["it is 500 dollars"])[0] > 0.0
    assert speech_similarity(["it is 500 dollars", NONE, "it is 500 dollars"],
                             ["it is 500 dollars", "may i help you", NONE], train) == 0.5
    # sublinear tf: a repeated word weighs 1 + ln(count), not its count
    v = sim.transform(["zoom zoom zoom big"]).toarray()[0]
    vocab = sim.vectorizer_.vocabulary_
    ratio = v[vocab["zoom"]] / v[vocab["big"]]
    idf = sim.vectorizer_.idf_
    assert ratio == pytest.approx((1 + np.log(3)) * idf[vocab["zoom"]] / idf[vocab["big"]])


def test_speak_accuracy() -> None:
    assert speak_accuracy(["hello", NONE, "", "hi"], ["yes", NONE, "no", NONE]) == 0.5


def _row(trial: str, speech: str, said: str, **kw: str) -> ActionPair:
    return ActionPair(trial=trial, customer_location=kw.get("at", "SONY"),
                      customer_speech=speech, out_formation="PRESENT_X",
                      out_formation_target=kw.get("at", "SONY"),
                      out_shopkeeper_location=kw.get("at", "SONY"), shopkeeper_speech=said)


def test_majority_speaks_when_the_shopkeeper_mostly_does() -> None:
    y = [SONY, SONY, ResponseLabel(NONE, "WAITING", NONE, "SERVICE_COUNTER"),
         ResponseLabel(NONE, "WAITING", NONE, "SERVICE_COUNTER"),
         ResponseLabel(NONE, "WAITING", NONE, "SERVICE_COUNTER"),
         ResponseLabel("greet", "WAITING", NONE, "SERVICE_COUNTER")]
    assert MajorityPredictor().fit([], y).label_ == ResponseLabel(
        NONE, "WAITING", NONE, "SERVICE_COUNTER")  # 3 of 6 spoke: no majority for speaking
    y.append(SONY)
    assert MajorityPredictor().fit([], y).label_ == ResponseLabel(
        "price", "WAITING", NONE, "SERVICE_COUNTER")


def test_medoid_is_the_member_most_like_the_others() -> None:
    sim = SpeechSimilarity().fit(["it is 500 dollars", "it is 500", "500 dollars", "hello"])
    v = sim.transform(["hello", "it is 500 dollars", "it is 500", "500 dollars", NONE])
    assert medoid(v.tocsr()) == 1
    assert medoid(sim.transform([NONE, NONE]).tocsr()) == 0  # all silent: the nearest


def test_knn_medoid_says_what_similar_situations_were_answered_with() -> None:
    rows = [
        _row("a", "how much is it", "it is 500 dollars"),
        _row("b", "how much is this", "it costs 500 dollars"),
        _row("c", "how much", "500 dollars sir"),
        _row("d", "how much is it please", "umm yes"),  # the nearest, an odd answer
        _row("e", "does it have zoom", "it has a big zoom", at="CANON"),
        _row("f", "what about zoom", "the zoom is big", at="CANON"),
    ]
    y = [ResponseLabel(str(i), r.out_formation, r.out_formation_target,
                       r.out_shopkeeper_location) for i, r in enumerate(rows)]
    knn = KnnMedoidRetrieval(k=4).fit(rows, y)
    query = [_row("q", "how much is it please", NONE)]
    assert knn.neighbours(query)[0][0] == 3
    # of "it is / it costs 500 dollars" (alike), "500 dollars sir" and "umm yes": the first
    # of the two that are most like the rest
    assert knn.predict_utterances(query) == ["it is 500 dollars"]
    assert knn.predict(query) == [y[0]]
    zoom = [_row("r", "zoom", NONE, at="CANON")]
    assert "zoom" in KnnMedoidRetrieval(k=2).fit(rows, y).predict_utterances(zoom)[0]


def test_chooser_says_what_is_expected_to_be_most_alike_not_the_top_class() -> None:
    texts = ["good afternoon", "it is 500 dollars", "it is 500 dollars sir",
             "yes it is 500 dollars", NONE]
    classes = ["greet", "p1", "p2", "p3", "quiet"]
    chooser = UtteranceChooser(silence_threshold=0.6).fit(
        texts, classes, classes, [False, False, False, False, True])
    # the greeting is the single most probable class; the price, said three ways, is the
    # more probable answer
    proba = np.array([0.34, 0.22, 0.22, 0.22, 0.0])
    assert "500 dollars" in chooser.choose(proba)
    (top, share), *_ = chooser.explain(proba)
    assert classes[top].startswith("p") and 0.0 < share <= 1.0
    assert chooser.choose(np.array([0.9, 0.0, 0.0, 0.0, 0.1])) == "good afternoon"
    assert chooser.choose(np.array([0.1, 0.1, 0.1, 0.0, 0.7])) == NONE
    restored = UtteranceChooser.from_arrays(chooser.to_config(), chooser.to_arrays())
    assert restored.choose(proba) == chooser.choose(proba)


def test_cross_validation_scores_a_model_s_own_words() -> None:
    rows = [_row(f"t{k}", "how much", "it is 500 dollars") for k in range(6)]

    class SaysHello(MajorityPredictor):
        def predict_utterances(self, rows):  # type: ignore[no-untyped-def]
            return ["hello"] * len(rows)

    class Labeler:
        def fit(self, rows):  # type: ignore[no-untyped-def]
            return self

        def transform(self, rows):  # type: ignore[no-untyped-def]
            return [SONY] * len(rows)

        def utterance(self, speech, place=None):  # type: ignore[no-untyped-def]
            return "it is 500 dollars"

    said = cross_validate(rows, MajorityPredictor, 3, make_labeler=Labeler)
    own = cross_validate(rows, SaysHello, 3, make_labeler=Labeler)
    assert said["speech_similarity"] == pytest.approx(1.0) and said["speak_accuracy"] == 1.0
    assert own["speech_similarity"] == 0.0 and own["spatial_accuracy"] == 1.0
