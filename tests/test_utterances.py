"""UtteranceClusterer on constructed paraphrase groups, and against the authors' clusters."""

from __future__ import annotations

import io
import json
import time
from collections import Counter

import numpy as np
import pytest
from helpers import REAL_DATA
from sklearn.metrics import adjusted_mutual_info_score

from netrobot.learning.rows import NONE, read_interactions_csv
from netrobot.learning.text import SpeechVectorizer
from netrobot.learning.utterances import UNASSIGNED, UtteranceClusterer, typical_index

DATA = REAL_DATA

# Each group: the clean utterance (said several times) and recogniser-corrupted variants.
GROUPS = {
    "video": ["can it shoot video"] * 3
    + ["can it should video", "can it shoot videos", "can it shoot a video clip"],
    "colour": ["it comes in red and silver"] * 3
    + ["it comes in red and silva", "it come in red and silver", "comes in red and silver too"],
    "price": ["this camera is 68 dollars"] * 3
    + ["this camera is 68 dollar", "this camera is only 68 dollars", "the camera is 68 dollars"],
    "greet": ["good afternoon how can I help you"] * 3
    + [
        "good afternoon how can I help",
        "good afternoon how can help you",
        "good after noon how can I help you",
    ],
}
NOISE = [
    "is the lens include North Florida",
    "purple monkey dishwasher",
    "Chevy parking ticket tomorrow",
    "banana helicopter",
]

TOY = {"min_cluster_size": 2, "pam_stage": False}
"""Toy corpora of a few utterances per group: clusters of two count, no PAM stage."""


def _corpus() -> tuple[list[str], list[str]]:
    texts, truth = [], []
    for name, utterances in GROUPS.items():
        texts += utterances
        truth += [name] * len(utterances)
    texts += NOISE
    truth += ["noise"] * len(NOISE)
    return texts, truth


def test_paraphrase_groups_cluster_together_and_noise_is_junk() -> None:
    texts, truth = _corpus()
    model = UtteranceClusterer(**TOY).fit(texts)
    labels = model.labels_
    for name in GROUPS:
        group = {int(labels[i]) for i, t in enumerate(truth) if t == name}
        assert len(group) == 1 and UNASSIGNED not in group, (name, group)
    assert len({int(labels[truth.index(name)]) for name in GROUPS}) == len(GROUPS)
    noise = np.array([t == "noise" for t in truth])
    assert model.junk_mask(labels)[noise].all()
    assert not model.junk_mask(labels)[~noise].any()


def test_typical_utterance_is_the_clean_variant() -> None:
    texts, truth = _corpus()
    model = UtteranceClusterer(**TOY).fit(texts)
    for name, utterances in GROUPS.items():
        label = int(model.labels_[truth.index(name)])
        assert model.typical_utterance(label) == utterances[0]
    assert model.typical_utterance(UNASSIGNED) is None
    # the clean one wins on edit distance even without repetitions
    variants = [
        "can it shoot video",
        "can it should video",
        "can it shoot videos",
        "can eat shoot video",
    ]
    assert typical_index(variants)[0] == 0


def test_mutually_dissimilar_cluster_is_junk() -> None:
    # grouped by a shared word, but the strings say different things
    texts = ["the lens North Florida parking", "lens", "a lens of Chevy tomorrow morning sale"]
    x = SpeechVectorizer().fit_transform(texts)
    x[:] = x[0]  # force one cluster in vector space
    model = UtteranceClusterer(**TOY).fit(texts, vectors=x)
    assert model.n_clusters_ == 1
    assert model.cohesion_[0] < model.junk_similarity and model.junk_[0]
    assert model.typical_utterance(0) is None


def test_predict_new_paraphrase_and_far_utterance() -> None:
    texts, truth = _corpus()
    model = UtteranceClusterer(**TOY).fit(texts)
    pred = model.predict(["can it shoot video please", "xylophone quantum", NONE])
    assert pred[0] == model.labels_[truth.index("video")]
    assert pred[1] == UNASSIGNED and pred[2] == UNASSIGNED


def test_none_and_empty_utterances_are_unassigned() -> None:
    texts, _ = _corpus()
    model = UtteranceClusterer(**TOY).fit([*texts, NONE, ""])
    assert (model.labels_[-2:] == UNASSIGNED).all()


def test_round_trip_without_pickle_predicts_identically() -> None:
    texts, _ = _corpus()
    model = UtteranceClusterer(**TOY).fit(texts)
    config = json.loads(json.dumps(model.to_config()))
    buf = io.BytesIO()
    np.savez(buf, **model.to_arrays())
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    restored = UtteranceClusterer.from_arrays(config, arrays)
    probe = [*texts, "does it shoot red video", "nothing like it", NONE]
    assert np.array_equal(restored.predict(probe), model.predict(probe))
    assert restored.typical_ == model.typical_
    assert np.array_equal(restored.junk_mask(model.labels_), model.junk_mask(model.labels_))
    assert restored.to_config() == model.to_config()


def test_large_corpus_clusters_a_sample_and_assigns_the_rest() -> None:
    texts, truth = _corpus()
    big = texts * 8  # 112 rows, of which only 40 are linkage-clustered
    model = UtteranceClusterer(**TOY, max_fit_samples=40).fit(big)
    assert model.n_fit_samples_ == 40
    assert model.labels_.shape == (len(big),)
    for name in GROUPS:
        got = [int(model.labels_[i]) for i in range(len(big)) if truth[i % len(texts)] == name]
        label, n = Counter(got).most_common(1)[0]
        assert label != UNASSIGNED and n >= 0.8 * len(got)
        assert set(got) <= {label, UNASSIGNED}  # stragglers beyond max_distance_, never wrong


def test_fit_on_given_vectors_needs_vectors_to_predict() -> None:
    texts, _ = _corpus()
    x = SpeechVectorizer().fit_transform(texts)
    model = UtteranceClusterer(**TOY).fit(texts, vectors=x)
    pred = model.predict_vectors(x)
    near = pred != UNASSIGNED  # members beyond the 95th-percentile radius fall out
    assert near[model.labels_ != UNASSIGNED].mean() >= 0.8
    assert np.array_equal(pred[near], model.labels_[near])
    exact = UtteranceClusterer(**TOY, predict_max_distance=2.0).fit(texts, vectors=x)
    assigned = exact.labels_ != UNASSIGNED
    assert np.array_equal(exact.predict_vectors(x)[assigned], exact.labels_[assigned])
    with pytest.raises(RuntimeError, match="vectors"):
        model.predict(["hello"])
    with pytest.raises(ValueError):
        UtteranceClusterer(**TOY).fit(texts, vectors=x[:-1])


def test_real_data_against_authors_clusters() -> None:
    """AMI of our clusters vs CLUSTER_ID_SHOPKEEPER (its speech-cluster id) on the real data.

    The authors' id is ``id;STATE;TARGET``; the speech cluster is the id. Ids that occur once
    in this file (941 of them are WAITING-state rows with one id each) and id 0 (their
    unassigned) are not groups, so AMI is reported on all utterances and on those the
    authors grouped. Our unassigned utterances count as singletons.
    """
    if not DATA.exists():
        pytest.skip(f"real camera-shop data not found at {DATA}")
    rows = [r for r in read_interactions_csv(DATA) if r.shopkeeper_speech != NONE]
    texts = [r.shopkeeper_speech for r in rows]
    ref = np.array([r.reference_cluster.split(";")[0] for r in rows])
    bad = np.array([r.reference_cluster_bad for r in rows])
    counts = Counter(ref.tolist())
    grouped = np.array([counts[c] > 1 and c != "0" for c in ref])

    t0 = time.perf_counter()
    model = UtteranceClusterer().fit(texts)
    fit_s = time.perf_counter() - t0
    labels = model.labels_.copy()
    lonely = labels == UNASSIGNED
    labels[lonely] = -2 - np.arange(lonely.sum())  # each unassigned: its own singleton
    ami_all = adjusted_mutual_info_score(ref, labels)
    ami_grouped = adjusted_mutual_info_score(ref[grouped], labels[grouped])
    junk = model.junk_mask(model.labels_)
    flagged = junk & grouped
    agree = float((junk[grouped] == bad[grouped]).mean())
    hit = int((flagged & bad).sum())
    print(
        f"\nreal data: {len(texts)} utterances -> {model.n_clusters_} clusters "
        f"({int(lonely.sum())} unassigned; paper: 166 from 1233); fit {fit_s:.1f} s\n"
        f"AMI vs reference: all {ami_all:.3f}, authors-grouped ({int(grouped.sum())}) "
        f"{ami_grouped:.3f}\n"
        f"junk clusters {int(model.junk_.sum())}; on grouped utterances: junk {int(flagged.sum())}"
        f", BAD {int((bad & grouped).sum())}, both {hit}, agreement {agree:.3f}"
    )
    assert ami_all > 0.22  # measured 0.241 (exact-string grouping scores 0.223)
    assert ami_grouped > 0.32  # measured 0.371
    assert 120 < model.n_clusters_ < 400  # measured 203
    assert hit / max(int((bad & grouped).sum()), 1) > 0.3  # recall of BAD, measured 0.50


def test_the_customer_turn_joins_paraphrases_that_share_no_words() -> None:
    farewells = ["have a nice day", "thanks for coming", "see you again soon"] * 4
    prices = ["it costs five hundred dollars", "that one is five hundred dollars"] * 6
    texts = farewells + prices
    context = ["thank you goodbye"] * len(farewells) + ["how much is it"] * len(prices)
    words_only = UtteranceClusterer(**TOY, context_weight=0.0).fit(texts, context=context)
    with_turn = UtteranceClusterer(**TOY, context_weight=1.0).fit(texts, context=context)
    assert len(set(words_only.labels_[: len(farewells)].tolist())) > 1  # no shared words
    assert len(set(with_turn.labels_[: len(farewells)].tolist())) == 1  # same kind of turn
    assert with_turn.labels_[0] != with_turn.labels_[-1]
    again = UtteranceClusterer.from_arrays(
        json.loads(json.dumps(with_turn.to_config())), with_turn.to_arrays())
    assert np.array_equal(again.predict(texts, context=context),
                          with_turn.predict(texts, context=context))
