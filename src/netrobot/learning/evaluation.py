"""Offline evaluation of shopkeeper predictors: grouped cross-validation and its metrics.

Folds are whole trials (:class:`sklearn.model_selection.GroupKFold` on ``ActionPair.trial``):
rows of one interaction share a customer, a shopkeeper and a conversation, so splitting by
row would let a model look up the answer from the same interaction.

Everything that is learned is learned on the training fold only: the robot-action classes
(``make_labeler``: a speech clusterer and its typical utterances), the model, and the
TF-IDF used to compare utterances. Metrics per test row:

* ``spatial_accuracy``: predicted output formation and its target (the dataset's
  ``OUTPUT_SPATIAL_STATE`` / ``OUTPUT_STATE_TARGET``) both equal the actual ones.
* ``speech_similarity``: cosine between TF-IDF vectors (word 1-2-grams, sublinear tf, no
  stop-word removal, fitted on the training fold's shopkeeper utterances) of what the robot
  says and the shopkeeper's actual utterance, averaged over the rows where the shopkeeper
  spoke; a silent prediction scores 0 there.
* ``speak_accuracy``: the robot speaks exactly when the shopkeeper spoke.
* ``action_accuracy``: predicted robot action == actual (speech cluster and spatial target).
* ``repeat_offer_rate``: among rows where the shopkeeper had already offered help in the
  trial, the share whose predicted utterance offers help again (the paper's VI.B failure);
  ``human_repeat_offer_rate`` is the same for what the human shopkeeper actually said.
* ``formation_confusion``: counts of (actual out_formation, predicted out_formation).

Also here: :class:`SklearnPredictor`, off-the-shelf scikit-learn classifiers on the same
features (one-hot spatial/formation/history terms, TF-IDF of the speech terms), as a check
that the naive Bayes is not simply a weak learner.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from netrobot import codec
from netrobot.keys import ROOT
from netrobot.learning.baselines import (
    FaithfulPredictor,
    MajorityPredictor,
    NearestNeighbourRetrieval,
)
from netrobot.learning.features import (
    OFFER_HELP,
    SPEECH,
    TEXT_GROUPS,
    TrialHistory,
    extract_features,
)
from netrobot.learning.labelers import ActionLabeler, ReferenceClusterLabeler
from netrobot.learning.labels import ResponseLabel, place_of, spatial_of
from netrobot.learning.predictor import Predictor, ShopkeeperPredictor
from netrobot.learning.retrieval import KnnMedoidRetrieval
from netrobot.learning.rows import FORMATIONS, NONE, ActionPair
from netrobot.learning.similarity import SpeechSimilarity, spoke
from netrobot.messages import InteractionEvent
from netrobot.recording.reader import read_messages

# -- metrics --------------------------------------------------------------------------------


def spatial_accuracy(predicted: Sequence[ResponseLabel], actual: Sequence[ResponseLabel]) -> float:
    """Share of rows whose output formation and its target (the dataset's
    ``OUTPUT_SPATIAL_STATE`` / ``OUTPUT_STATE_TARGET``) are both right."""
    if not actual:
        return float("nan")
    return sum(p[1:3] == a[1:3] for p, a in zip(predicted, actual, strict=True)) / len(actual)


def action_accuracy(predicted: Sequence[Hashable], actual: Sequence[Hashable]) -> float:
    """Share of rows whose whole robot action (speech cluster and spatial target) is right."""
    if not actual:
        return float("nan")
    return sum(p == a for p, a in zip(predicted, actual, strict=True)) / len(actual)


def speak_accuracy(predicted: Sequence[str], actual: Sequence[str]) -> float:
    """Share of rows where the robot speaks exactly when the shopkeeper spoke (texts,
    :data:`NONE` or ``""`` for silence)."""
    if not actual:
        return float("nan")
    return sum(spoke(p) == spoke(a) for p, a in zip(predicted, actual, strict=True)) / len(
        actual)


def speech_similarity(
    predicted: Sequence[str], actual: Sequence[str], train_texts: Sequence[str]
) -> float:
    """Mean :class:`SpeechSimilarity` over the rows where the shopkeeper spoke."""
    s = SpeechSimilarity().fit(train_texts).scores(predicted, actual)
    return float(np.nanmean(s)) if np.isfinite(s).any() else float("nan")


def formation_confusion(
    predicted: Sequence[ResponseLabel], actual: Sequence[ResponseLabel]
) -> dict[str, Any]:
    """``{"labels": [...], "matrix": [[...]]}``: rows actual, columns predicted formation."""
    labels = list(FORMATIONS) + sorted(
        ({a.formation for a in actual} | {p.formation for p in predicted}) - set(FORMATIONS)
    )
    index = {f: i for i, f in enumerate(labels)}
    matrix = np.zeros((len(labels), len(labels)), dtype=int)
    for p, a in zip(predicted, actual, strict=True):
        matrix[index[a.formation], index[p.formation]] += 1
    return {"labels": labels, "matrix": matrix.tolist()}


def offered_before(rows: Sequence[ActionPair]) -> list[bool]:
    """Per row: had the shopkeeper already offered help earlier in its trial? (The context
    of the paper's "may I help you" repeated after "no thanks".)"""
    states: dict[str, TrialHistory] = {}
    out = []
    for r in rows:
        h = states.setdefault(r.trial, TrialHistory())
        out.append(h.offered_help)
        h.update(r)
    return out


# -- cross-validation -----------------------------------------------------------------------


def _as_action(label: Hashable) -> ResponseLabel:
    if isinstance(label, ResponseLabel):
        return label
    if isinstance(label, tuple) and len(label) == 4:
        return ResponseLabel(*label)
    raise TypeError(f"a model predicted {label!r}, not a ResponseLabel")


class CachedLabelers:
    """A ``make_labeler`` for :func:`cross_validate` that fits one labeler per training
    fold and shares it among every model compared (the folds are deterministic, so each
    model sees the same ones and the clustering is done once per fold)."""

    def __init__(self, make: Callable[[], ActionLabeler]) -> None:
        self.make = make
        self.cache: dict[tuple[int, ...], ActionLabeler] = {}

    def __call__(self) -> CachedLabelers:
        return self

    def fit(self, rows: Sequence[ActionPair]) -> ActionLabeler:
        key = tuple(id(r) for r in rows)
        if key not in self.cache:
            self.cache[key] = self.make().fit(rows)
        return self.cache[key]


def said_by(model: Any, rows: Sequence[ActionPair], predicted: Sequence[ResponseLabel],
            labeler: ActionLabeler) -> list[str]:
    """What the robot says for each predicted action: the model's own words when it chooses
    them (``predict_utterances``: retrieval, the improved model's expected-similarity
    choice), else (or where it gives None) the labeler's utterance of the predicted class
    at its place."""
    own: Sequence[str | None] = (model.predict_utterances(rows)
                                 if hasattr(model, "predict_utterances") else [None] * len(rows))
    return [labeler.utterance(p.speech, place_of(p)) if t is None else (t or NONE)
            for p, t in zip(predicted, own, strict=True)]


def score_rows(predicted: Sequence[ResponseLabel], actual: Sequence[ResponseLabel],
               said: Sequence[str], rows: Sequence[ActionPair],
               similarity: SpeechSimilarity) -> dict[str, Any]:
    """The metrics of one set of predictions, as sums (pooled over folds by the caller):
    ``n``, ``n_spoken`` (rows where the shopkeeper spoke) and the sums of each metric."""
    actual_text = [r.shopkeeper_speech for r in rows]
    sims = similarity.scores(said, actual_text)
    spoken = np.isfinite(sims)
    return {
        "n": len(rows),
        "n_spoken": int(spoken.sum()),
        "spatial_accuracy": spatial_accuracy(predicted, actual) * len(rows) if rows else 0.0,
        "speech_similarity": float(sims[spoken].sum()),
        "speak_accuracy": speak_accuracy(said, actual_text) * len(rows) if rows else 0.0,
        "action_accuracy": action_accuracy(predicted, actual) * len(rows) if rows else 0.0,
    }


METRICS = ("spatial_accuracy", "speech_similarity", "speak_accuracy", "action_accuracy")
"""What :func:`cross_validate` reports per model (pooled over the test rows of all folds;
speech similarity over the rows where the shopkeeper spoke)."""


def metric_means(sums: dict[str, Any]) -> dict[str, float]:
    n, n_spoken = sums["n"], sums["n_spoken"]
    return {k: (sums[k] / (n_spoken if k == "speech_similarity" else n)
                if (n_spoken if k == "speech_similarity" else n) else float("nan"))
            for k in METRICS}


def cross_validate(
    rows: Sequence[ActionPair],
    make_model: Callable[[], Predictor],
    folds: int = 5,
    *,
    make_labeler: Callable[[], ActionLabeler] = ReferenceClusterLabeler,
) -> dict[str, Any]:
    """Grouped K-fold (by trial) evaluation of a model; pure apart from the model's work.

    Returns the pooled :data:`METRICS` (means over all test rows, speech similarity over
    those where the shopkeeper spoke), their per-fold values under ``"per_fold"``,
    ``formation_confusion`` (summed over folds), and ``n_rows``, ``n_trials``, ``folds``.
    """
    from sklearn.model_selection import GroupKFold

    rows = list(rows)
    groups = [r.trial for r in rows]
    n_trials = len(set(groups))
    if n_trials < folds:
        raise ValueError(f"{n_trials} trials cannot make {folds} grouped folds")
    per_fold: dict[str, list[float]] = {k: [] for k in METRICS}
    pooled: dict[str, Any] = dict.fromkeys(("n", "n_spoken", *METRICS), 0.0)
    confusion: dict[str, Any] | None = None
    n_offered = n_repeats = n_human_repeats = 0
    for train_idx, test_idx in GroupKFold(n_splits=folds).split(rows, groups=groups):
        # keep each fold in input order: "earlier rows of a trial" must stay earlier
        train = [rows[i] for i in sorted(train_idx)]
        test = [rows[i] for i in sorted(test_idx)]
        labeler = make_labeler().fit(train)
        y_train = labeler.transform(train)
        actual = labeler.transform(test)
        model = make_model().fit(train, y_train)
        predicted = [_as_action(p) for p in model.predict(test)]
        said = said_by(model, test, predicted, labeler)
        sim = SpeechSimilarity().fit([r.shopkeeper_speech for r in train])
        fold = score_rows(predicted, actual, said, test, sim)
        offered = offered_before(test)
        n_offered += sum(offered)
        n_repeats += sum(o and bool(OFFER_HELP.search(t.lower())) for o, t in zip(
            offered, said, strict=True))
        n_human_repeats += sum(o and bool(OFFER_HELP.search(r.shopkeeper_speech.lower()))
                               for o, r in zip(offered, test, strict=True))
        for k, v in metric_means(fold).items():
            per_fold[k].append(v)
        for k in pooled:
            pooled[k] += fold[k]
        c = formation_confusion(predicted, actual)
        confusion = c if confusion is None else _add_confusion(confusion, c)
    result: dict[str, Any] = metric_means(pooled)
    result["repeat_offer_rate"] = n_repeats / n_offered if n_offered else float("nan")
    result["human_repeat_offer_rate"] = (
        n_human_repeats / n_offered if n_offered else float("nan"))
    result.update(per_fold=per_fold, formation_confusion=confusion, n_rows=len(rows),
                  n_trials=n_trials, folds=folds)
    return result


def _add_confusion(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    labels = list(dict.fromkeys(a["labels"] + b["labels"]))
    index = {f: i for i, f in enumerate(labels)}
    matrix = np.zeros((len(labels), len(labels)), dtype=int)
    for c in (a, b):
        for i, fi in enumerate(c["labels"]):
            for j, fj in enumerate(c["labels"]):
                matrix[index[fi], index[fj]] += c["matrix"][i][j]
    return {"labels": labels, "matrix": matrix.tolist()}


# -- off-the-shelf classifiers --------------------------------------------------------------


def _identity(terms: Sequence[str]) -> Sequence[str]:
    return terms


class SklearnPredictor:
    """A scikit-learn classifier on the feature groups: one-hot for the discrete groups,
    TF-IDF for the speech groups. ``history`` adds the improved model's history groups.

    With robot-action labels the estimator predicts the spatial target only (12 classes on
    the real data; ~1,600 joint classes in 2,400 rows are more than these estimators can fit
    in reasonable memory, and mostly singletons), and the speech element is retrieved: the
    response of the training row with that spatial target whose customer speech is closest
    (TF-IDF cosine). Other labels are classified directly.
    """

    def __init__(self, estimator: Any, *, history: bool = False) -> None:
        self.estimator = estimator
        self.history = history

    def _encode(self, rows: Sequence[ActionPair], fit: bool) -> Any:
        from scipy import sparse
        from sklearn.feature_extraction import DictVectorizer
        from sklearn.feature_extraction.text import TfidfVectorizer

        feats = extract_features(rows, history=self.history)
        discrete = [
            {f"{g}:{t}": 1.0 for g, terms in f.items() if g not in TEXT_GROUPS for t in terms}
            for f in feats
        ]
        texts = {g: [sorted(f[g]) for f in feats] for g in TEXT_GROUPS if g in feats[0]}
        if fit:
            self.onehot_ = DictVectorizer().fit(discrete)
            self.tfidf_ = {
                g: TfidfVectorizer(analyzer=_identity, sublinear_tf=True).fit(docs)
                for g, docs in texts.items()
            }
        blocks = [self.onehot_.transform(discrete)]
        blocks += [self.tfidf_[g].transform(docs) for g, docs in texts.items()]
        return sparse.hstack(blocks).tocsr()

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> SklearnPredictor:
        from sklearn.base import clone

        labels = list(y)
        spatial = [spatial_of(a) for a in labels]
        self.factorised_ = all(s is not None for s in spatial)
        targets: list[Hashable] = list(spatial) if self.factorised_ else labels
        self.classes_ = list(dict.fromkeys(targets))
        index = {c: i for i, c in enumerate(self.classes_)}
        X = self._encode(rows, fit=True)
        self.model_ = clone(self.estimator).fit(X, np.array([index[c] for c in targets]))
        if self.factorised_:
            self.labels_ = labels
            self.speech_ = self.tfidf_[SPEECH].transform(
                [sorted(f[SPEECH]) for f in extract_features(rows)])
            self.by_spatial_: dict[Hashable, list[int]] = {}
            for i, s in enumerate(spatial):
                self.by_spatial_.setdefault(s, []).append(i)
        return self

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        predicted = [self.classes_[int(i)] for i in self.model_.predict(self._encode(rows, False))]
        if not self.factorised_:
            return predicted
        queries = self.tfidf_[SPEECH].transform([sorted(f[SPEECH]) for f in extract_features(rows)])
        out: list[Hashable] = []
        for i, s in enumerate(predicted):
            candidates = self.by_spatial_[s]
            sims = (self.speech_[candidates] @ queries[i].T).toarray().ravel()
            out.append(self.labels_[candidates[int(np.argmax(sims))]])
        return out


def sklearn_models(*, history: bool = True, seed: int = 0) -> dict[str, Callable[[], Predictor]]:
    """Factories of the off-the-shelf comparison models (fixed seeds: reproducible)."""
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.svm import LinearSVC

    return {
        "logistic_regression": lambda: SklearnPredictor(
            LogisticRegression(C=10.0, max_iter=1000), history=history),
        "random_forest": lambda: SklearnPredictor(
            RandomForestClassifier(n_estimators=200, random_state=seed, n_jobs=1),
            history=history),
        "linear_svc": lambda: SklearnPredictor(LinearSVC(C=0.5), history=history),
    }


def standard_models() -> dict[str, Callable[[], Predictor]]:
    """The models compared by ``netrobot`` commands and the real-data test."""
    return {
        "majority": MajorityPredictor,
        "faithful_nb": FaithfulPredictor,
        "improved": ShopkeeperPredictor,
        "nn_retrieval": NearestNeighbourRetrieval,
        "knn_medoid": KnnMedoidRetrieval,
    }


def read_truth_events(paths: Sequence[str | Path]) -> list[InteractionEvent]:
    """The simulator's ground-truth interaction events (``truth/event``) of recordings, in
    time order: for scoring what was learned from the sensor network's own samples."""
    out = []
    for msg in read_messages([Path(p) for p in paths], topics=[f"{ROOT}/*/truth/event/*"],
                             include_invalid=False):
        sample = codec.decode_json(msg.data, msg.schema_name, key=msg.topic)
        if isinstance(sample, InteractionEvent):
            out.append(sample)
    return sorted(out, key=lambda e: e.stamp_ns)
