"""Predictors of the shopkeeper's next action, and what a robot action is.

A robot action (paper section IV) is a speech element (a cluster of shopkeeper utterances,
said as that cluster's typical utterance) plus a target interaction state (formation and its
target) and a target location: :class:`RobotAction`. The predictors do not care what their
class labels are (any hashable), so the speech part can be the dataset authors' clusters
(:class:`ReferenceClusterLabeler`, used for development and tests) or clusters learned from
the shopkeeper's speech (:class:`ClustererLabeler` wraps any ``fit``/``labels_``/``predict``
clusterer, e.g. :class:`netrobot.learning.utterances.UtteranceClusterer`).

Models, all ``fit(rows, y)`` / ``predict(rows)`` on :class:`ActionPair` rows:

* :class:`MajorityPredictor`: always the most frequent training action (the floor).
* :class:`FaithfulPredictor`: the paper's model, :class:`WeightedNaiveBayes` on F_spatial,
  F_formation, F_speech.
* :class:`ShopkeeperPredictor`: the improved model. It removes the limitation the paper
  names first (VI.B): no interaction history. It adds history groups (previous shopkeeper
  and customer utterances, "already greeted/offered help", "customer declined", turn count;
  :class:`netrobot.learning.features.TrialHistory`), computed only from earlier turns.
* :class:`NearestNeighbourRetrieval`: copies the response of the most similar training
  customer action (same spatial state, closest customer speech by TF-IDF cosine).

For evaluation, a row's earlier turns come from the recording (what the human shopkeeper
actually did). On the robot, :class:`TrialHistory` is fed the robot's own executed actions.
"""

from __future__ import annotations

import warnings
from collections import Counter
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
from scipy import sparse

from netrobot.learning.features import (
    BASE_GROUPS,
    FORMATION,
    HISTORY,
    HISTORY_GROUPS,
    PREV_CUSTOMER_SPEECH,
    PREV_SHOPKEEPER_SPEECH,
    SPATIAL,
    SPEECH,
    TEXT_GROUPS,
    Features,
    TrialHistory,
    base_features,
    extract_features,
    speech_terms,
)
from netrobot.learning.naive_bayes import (
    EventModel,
    IgrMode,
    WeightedNaiveBayes,
    decode_labels,
    encode_labels,
)
from netrobot.learning.rows import NONE, ActionPair


class RobotAction(NamedTuple):
    """What the robot does next: say a speech element, reach a formation at a location."""

    speech: str
    """Speech cluster id; :data:`NONE` for "say nothing"."""
    formation: str
    formation_target: str
    location: str

    @property
    def spatial(self) -> tuple[str, str, str]:
        """(out_formation, out_formation_target, out_shopkeeper_location)."""
        return (self.formation, self.formation_target, self.location)


def spatial_target(row: ActionPair) -> tuple[str, str, str]:
    """The spatial half of the shopkeeper's recorded response."""
    return (row.out_formation, row.out_formation_target, row.out_shopkeeper_location)


class ActionLabeler(Protocol):
    """Turns recorded shopkeeper responses into robot-action classes and back into speech."""

    def fit(self, rows: Sequence[ActionPair]) -> ActionLabeler: ...

    def transform(self, rows: Sequence[ActionPair]) -> list[RobotAction]: ...

    def utterance(self, speech: str, place: str | None = None) -> str:
        """The text the robot says for a speech cluster id (``NONE`` for silence), at
        ``place`` (see :func:`place_of`) when given."""
        ...


def _jaccard(a: frozenset[str], b: frozenset[str]) -> float:
    return len(a & b) / len(a | b) if a or b else 1.0


def typical_utterance(texts: Sequence[str]) -> str:
    """The member most similar to the others (paper IV.B: least likely to hold recognition
    errors), by mean word-set Jaccard on the actual strings; ties: the first."""
    if len(texts) <= 2:
        return texts[0]
    sets = [speech_terms(t, bigrams=False) for t in texts]
    scores = [sum(_jaccard(s, o) for o in sets) for s in sets]
    return texts[int(np.argmax(scores))]


def place_of(action: RobotAction) -> str:
    """Where a response is grounded: the formation's target (the product presented), else
    the shopkeeper's location."""
    return action.formation_target if action.formation_target != NONE else action.location


def placed_utterances(
    actions: Sequence[RobotAction], texts: Sequence[str], spoken: Mapping[str, str],
    *, min_support: int = 2,
) -> dict[tuple[str, str], str]:
    """The typical utterance of each speech class *at each place*, for classes that speak.

    A cluster groups what the shopkeeper says alike ("it's 650 dollars", "this one costs 400
    dollars": both state a price); which product it is about is in the action's place. The
    robot presenting the Panasonic must say the Panasonic's price, so each (class, place)
    with ``min_support`` members gets the member said there that is most like the others
    and like the cluster's typical utterance (which keeps misrecognised members out). Junk
    and silent classes (``spoken[class]`` is NONE) get none: the robot says nothing for
    them anyway.
    """
    members: dict[tuple[str, str], list[str]] = {}
    for action, text in zip(actions, texts, strict=True):
        if spoken.get(action.speech, NONE) != NONE:
            members.setdefault((action.speech, place_of(action)), []).append(text)
    return {k: _anchored_typical(v, spoken[k[0]]) for k, v in members.items()
            if len(v) >= min_support}


def _anchored_typical(texts: Sequence[str], anchor: str) -> str:
    """The member most like the others and like ``anchor`` (the cluster's typical
    utterance): the cluster's way of saying it, said here, not a misrecognised member."""
    sets = [speech_terms(t, bigrams=False) for t in texts]
    ref = speech_terms(anchor, bigrams=False)
    scores = [sum(_jaccard(s, o) for o in sets) + _jaccard(s, ref) for s in sets]
    return texts[int(np.argmax(scores))]


class _Utterances:
    """What a labeler says for a class: its typical utterance at the place if there is one."""

    utterances_: dict[str, str]
    placed_: dict[tuple[str, str], str]

    def _learn_places(self, rows: Sequence[ActionPair], speech: Sequence[str]) -> None:
        """``speech``: the class of each spoken row of ``rows``, in order."""
        said = [r for r in rows if r.shopkeeper_speech != NONE]
        actions = [RobotAction(c, *spatial_target(r)) for c, r in zip(speech, said, strict=True)]
        self.placed_ = placed_utterances(actions, [r.shopkeeper_speech for r in said],
                                         self.utterances_)

    def utterance(self, speech: str, place: str | None = None) -> str:
        if speech == NONE:
            return NONE
        if place is not None and (speech, place) in self.placed_:
            return self.placed_[speech, place]
        return self.utterances_.get(speech, NONE)


class ReferenceClusterLabeler(_Utterances):
    """Speech classes from the dataset authors' clusters (``CLUSTER_ID_SHOPKEEPER``'s id).

    A silent response is :data:`NONE` whatever its cluster id (the dataset mixes silent rows
    into id 0). Typical utterances are computed from the training rows only.
    """

    def fit(self, rows: Sequence[ActionPair]) -> ReferenceClusterLabeler:
        members: dict[str, list[str]] = {}
        for r, a in zip(rows, self.transform(rows), strict=True):
            if a.speech != NONE:
                members.setdefault(a.speech, []).append(r.shopkeeper_speech)
        self.utterances_ = {k: typical_utterance(v) for k, v in members.items()}
        self._learn_places(rows, [a.speech for r, a in zip(rows, self.transform(rows), strict=True)
                                  if r.shopkeeper_speech != NONE])
        return self

    def transform(self, rows: Sequence[ActionPair]) -> list[RobotAction]:
        return [
            RobotAction(
                NONE if r.shopkeeper_speech == NONE else r.reference_cluster.split(";")[0],
                *spatial_target(r),
            )
            for r in rows
        ]


class ClustererLabeler(_Utterances):
    """Speech classes from a shopkeeper-utterance clusterer fitted on the training rows.

    Needs only ``clusterer.fit(texts)`` setting ``labels_`` and ``clusterer.predict(texts)``;
    the typical utterance of a cluster is ``typical(clusterer, label)`` when given, else
    :func:`typical_utterance` over its training members.
    """

    def __init__(self, clusterer: Any, typical: Callable[[Any, Any], str] | None = None):
        self.clusterer = clusterer
        self.typical = typical

    def _answered(self, rows: Sequence[ActionPair]) -> dict[str, list[str]]:
        """The spoken responses, and (for clusterers that use it) what each answered."""
        said = [r for r in rows if r.shopkeeper_speech != NONE]
        out = {"texts": [r.shopkeeper_speech for r in said]}
        if getattr(self.clusterer, "context_weight", 0):
            out["context"] = [r.customer_speech for r in said]
        return out

    def fit(self, rows: Sequence[ActionPair]) -> ClustererLabeler:
        spoken = [r.shopkeeper_speech for r in rows if r.shopkeeper_speech != NONE]
        self.clusterer.fit(**self._answered(rows))
        members: dict[str, list[str]] = {}
        for text, label in zip(spoken, self.clusterer.labels_, strict=True):
            members.setdefault(str(label), []).append(text)
        if self.typical is not None:
            self.utterances_ = {k: self.typical(self.clusterer, k) for k in members}
        else:
            self.utterances_ = {k: typical_utterance(v) for k, v in members.items()}
        self._learn_places(rows, [str(label) for label in self.clusterer.labels_])
        return self

    def transform(self, rows: Sequence[ActionPair]) -> list[RobotAction]:
        answered = self._answered(rows)
        labels = iter(self.clusterer.predict(**answered) if answered["texts"] else [])
        return [
            RobotAction(
                NONE if r.shopkeeper_speech == NONE else str(next(labels)), *spatial_target(r)
            )
            for r in rows
        ]


class Predictor(Protocol):
    """What :func:`netrobot.learning.evaluation.cross_validate` needs of a model."""

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> Predictor: ...

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]: ...


class MajorityPredictor:
    """The most frequent training action for every row: the floor any model must beat."""

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> MajorityPredictor:
        del rows
        self.label_ = Counter(y).most_common(1)[0][0]
        return self

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        return [self.label_] * len(rows)

    def to_config(self) -> dict[str, Any]:
        return {"kind": "MajorityPredictor", "label": encode_labels([self.label_])}

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {}

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> MajorityPredictor:
        del arrays
        _check_kind(config, "MajorityPredictor")
        self = cls()
        (self.label_,) = decode_labels(config["label"])
        return self


class FaithfulPredictor:
    """The paper's predictor: IGR-weighted naive Bayes on F_spatial, F_formation, F_speech."""

    def __init__(self, *, alpha: float = 1.0, igr: IgrMode = "group") -> None:
        self.alpha = alpha
        self.igr = igr

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> FaithfulPredictor:
        self.model_ = WeightedNaiveBayes(alpha=self.alpha, igr=self.igr, groups=BASE_GROUPS)
        self.model_.fit(extract_features(rows), y)
        self.classes_ = self.model_.classes_
        return self

    def predict_proba(self, rows: Sequence[ActionPair]) -> np.ndarray:
        return self.model_.predict_proba(extract_features(rows))

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        return self.model_.predict(extract_features(rows))

    def to_config(self) -> dict[str, Any]:
        return {"kind": "FaithfulPredictor", "alpha": self.alpha, "igr": self.igr,
                "model": self.model_.to_config()}

    def to_arrays(self) -> dict[str, np.ndarray]:
        return _prefixed("model.", self.model_.to_arrays())

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> FaithfulPredictor:
        _check_kind(config, "FaithfulPredictor")
        self = cls(alpha=float(config["alpha"]), igr=config["igr"])
        self.model_ = WeightedNaiveBayes.from_arrays(config["model"], _unprefixed("model.", arrays))
        self.classes_ = self.model_.classes_
        return self


def spatial_of(label: Hashable) -> tuple[str, str, str] | None:
    """The spatial target of a robot-action label, or None for labels that have none."""
    if isinstance(label, RobotAction):
        return label.spatial
    if isinstance(label, tuple) and len(label) == 4:
        return (label[1], label[2], label[3])
    return None


HISTORY_TEXT_SCALE: dict[str, float] = {PREV_SHOPKEEPER_SPEECH: 0.5, PREV_CUSTOMER_SPEECH: 0.5}
"""The speech stage's default ``weight_scale`` (see :class:`ShopkeeperPredictor`, 3.)."""

IMPROVED_EVENT_MODELS: dict[str, EventModel] = {
    SPEECH: "present",
    SPATIAL: "multinomial",
    FORMATION: "multinomial",
    **dict.fromkeys(HISTORY_GROUPS, "multinomial"),
}
"""Event model per group of the improved action stage: the paper's present-only factors
for customer speech, a normalised (multinomial) likelihood for the rest."""


# -- the discriminative spatial stage -------------------------------------------------------


class TermEncoder:
    """Feature groups -> sparse vectors: one-hot terms for the discrete groups, TF-IDF
    (smoothed IDF ``ln((1 + n) / (1 + df)) + 1``, each group's block L2-normalised) for the
    :data:`~netrobot.learning.features.TEXT_GROUPS`. The same encoding as the scikit-learn
    comparison (:class:`netrobot.learning.evaluation.SklearnPredictor`), written out so that
    a saved model needs only its vocabulary and IDF. Terms unseen in training are ignored.
    """

    def __init__(self, groups: Sequence[str]) -> None:
        self.groups = tuple(groups)

    def fit(self, feats: Sequence[Features]) -> TermEncoder:
        n = len(feats)
        self.vocabulary_: dict[str, list[str]] = {}
        self.idf_: dict[str, np.ndarray] = {}
        for g in self.groups:
            df = Counter(t for f in feats for t in f.get(g, ()))
            words = sorted(df)
            self.vocabulary_[g] = words
            if g in TEXT_GROUPS:
                counts = np.array([df[t] for t in words], dtype=np.float64)
                self.idf_[g] = np.log((1.0 + n) / (1.0 + counts)) + 1.0
        self._index()
        return self

    def _index(self) -> None:
        self._local: dict[str, dict[str, int]] = {}
        self._offset: dict[str, int] = {}
        offset = 0
        for g in self.groups:
            self._local[g] = {t: i for i, t in enumerate(self.vocabulary_[g])}
            self._offset[g] = offset
            offset += len(self.vocabulary_[g])
        self.n_features_ = offset

    def encode(self, f: Features) -> tuple[np.ndarray, np.ndarray]:
        """One row's (column indices, values): the non-zeros of its :meth:`transform` row."""
        cols: list[int] = []
        vals: list[float] = []
        for g in self.groups:
            local = self._local[g]
            idx = [local[t] for t in sorted(f.get(g, ())) if t in local]
            if not idx:
                continue
            if g in TEXT_GROUPS:
                w = self.idf_[g][idx]
                vals.extend((w / np.sqrt(np.dot(w, w))).tolist())
            else:
                vals.extend([1.0] * len(idx))
            cols.extend(self._offset[g] + j for j in idx)
        return np.array(cols, dtype=np.int64), np.array(vals, dtype=np.float64)

    def transform(self, feats: Sequence[Features]) -> sparse.csr_matrix:
        encoded = [self.encode(f) for f in feats]
        rows = np.repeat(np.arange(len(feats)), [c.size for c, _ in encoded])
        cols = np.concatenate([c for c, _ in encoded]) if encoded else np.zeros(0, np.int64)
        vals = np.concatenate([v for _, v in encoded]) if encoded else np.zeros(0)
        return sparse.csr_matrix((vals, (rows, cols)), shape=(len(feats), self.n_features_))

    def to_config(self) -> dict[str, Any]:
        return {"kind": "TermEncoder", "groups": list(self.groups),
                "vocabulary": {g: list(v) for g, v in self.vocabulary_.items()}}

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {f"idf{self.groups.index(g)}": v.copy() for g, v in self.idf_.items()}

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> TermEncoder:
        _check_kind(config, "TermEncoder")
        self = cls(config["groups"])
        self.vocabulary_ = {g: list(config["vocabulary"][g]) for g in self.groups}
        self.idf_ = {g: np.asarray(arrays[f"idf{k}"], dtype=np.float64)
                     for k, g in enumerate(self.groups) if g in TEXT_GROUPS}
        self._index()
        return self


SPATIAL_C_GRID = (0.1, 0.25, 0.5, 1.0)
"""Regularisation grid of :class:`LinearHead`, searched by inner grouped CV."""


SPEECH_C = 0.5
"""Regularisation of the speech head (fixed: the inner search would cost a fit per C on
hundreds of classes; 0.5 is the spatial head's usual choice on the real data)."""
SPEECH_C_GRID = (SPEECH_C,)


def _softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


class LinearHead:
    """A linear SVM (one-vs-rest, squared hinge, L2; liblinear) on :class:`TermEncoder`
    vectors of the feature groups, with a softmax confidence: the improved predictor's
    spatial target and speech element (see :class:`ShopkeeperPredictor`).

    **No tuning on test data**: with ``C="cv"`` the regularisation is chosen from
    :data:`SPATIAL_C_GRID` by grouped (by trial) ``inner_folds``-fold CV *inside the rows
    given to fit* (the encoder refitted per inner fold; ties: the smaller C). The
    confidence is ``softmax(decision / T)`` with the temperature T fitted (max likelihood)
    on the same inner out-of-fold decision values, so it is calibrated on held-out trials.
    Prediction is numpy only (``coef``/``intercept``); the sklearn estimator is not kept.
    """

    def __init__(
        self,
        groups: Sequence[str],
        *,
        C: float | Literal["cv"] = "cv",
        grid: Sequence[float] = SPATIAL_C_GRID,
        inner_folds: int = 3,
        random_state: int = 0,
    ) -> None:
        self.groups = tuple(groups)
        self.C = C
        self.grid = tuple(grid)
        self.inner_folds = inner_folds
        self.random_state = random_state

    def _fit_linear(
        self, X: sparse.csr_matrix, y: np.ndarray, n_classes: int, C: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(coef (n_classes, d), intercept (n_classes,)); classes absent from y score -inf."""
        from sklearn.svm import LinearSVC

        present = np.unique(y)
        coef = np.zeros((n_classes, X.shape[1]))
        intercept = np.full(n_classes, -np.inf)
        if present.size == 1:
            intercept[present[0]] = 0.0
            return coef, intercept
        with warnings.catch_warnings():  # many singleton speech classes are expected here
            warnings.filterwarnings("ignore", message="The number of unique classes")
            svc = LinearSVC(C=C, random_state=self.random_state, max_iter=5000).fit(X, y)
        w, b = svc.coef_, svc.intercept_
        if present.size == 2:  # one decision d for classes_[1]; as two scores (-d/2, d/2)
            w, b = np.vstack([-w / 2, w / 2]), np.array([-b[0] / 2, b[0] / 2])
        coef[svc.classes_] = w
        intercept[svc.classes_] = b
        return coef, intercept

    def fit(
        self, feats: Sequence[Features], targets: Sequence[Hashable], trial_ids: Sequence[str]
    ) -> LinearHead:
        self.classes_ = sorted(set(targets))  # type: ignore[type-var]
        index = {c: k for k, c in enumerate(self.classes_)}
        y = np.array([index[t] for t in targets])
        k = len(self.classes_)
        grid = self.grid if self.C == "cv" else (float(self.C),)
        oof = self._out_of_fold(feats, y, trial_ids, grid)
        if oof is None:
            self.C_, self.temperature_ = grid[0] if len(grid) else 1.0, 1.0
        else:
            accs = [float((d.argmax(axis=1) == y).mean()) for d in oof]
            best = int(np.argmax(accs))  # first maximum: the smallest C among ties
            self.C_, self.cv_accuracy_ = grid[best], accs[best]
            self.temperature_ = _fit_temperature(oof[best], y)
        self.encoder_ = TermEncoder(self.groups).fit(feats)
        self.coef_, self.intercept_ = self._fit_linear(
            self.encoder_.transform(feats), y, k, float(self.C_))
        return self

    def _out_of_fold(
        self, feats: Sequence[Features], y: np.ndarray, trial_ids: Sequence[str],
        grid: Sequence[float],
    ) -> list[np.ndarray] | None:
        from sklearn.model_selection import GroupKFold

        folds = min(self.inner_folds, len(set(trial_ids)))
        if folds < 2 or len(set(y.tolist())) < 2:
            return None
        out = [np.zeros((len(y), len(self.classes_))) for _ in grid]
        for tr, te in GroupKFold(n_splits=folds).split(y, groups=list(trial_ids)):
            enc = TermEncoder(self.groups).fit([feats[i] for i in tr])
            Xtr, Xte = enc.transform([feats[i] for i in tr]), enc.transform([feats[i] for i in te])
            for d, C in zip(out, grid, strict=True):
                coef, b = self._fit_linear(Xtr, y[tr], len(self.classes_), C)
                d[te] = np.asarray(Xte @ coef.T) + b
        return out

    def decision_function(self, feats: Sequence[Features]) -> np.ndarray:
        """Row by row, gathering the coefficients of each row's non-zero columns: no sparse
        matrix per online call, and a row's scores are the same bits alone or in a batch."""
        out = np.tile(self.intercept_, (len(feats), 1))
        for i, f in enumerate(feats):
            cols, vals = self.encoder_.encode(f)
            if cols.size:
                out[i] += self.coef_[:, cols] @ vals
        return out

    def predict_proba(self, feats: Sequence[Features]) -> np.ndarray:
        return _softmax(self.decision_function(feats) / self.temperature_)

    def to_config(self) -> dict[str, Any]:
        return {"kind": "LinearHead", "groups": list(self.groups),
                "C": self.C, "grid": list(self.grid), "inner_folds": self.inner_folds,
                "random_state": self.random_state, "C_": float(self.C_),
                "temperature_": float(self.temperature_),
                "classes": encode_labels(self.classes_), "encoder": self.encoder_.to_config()}

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"coef": self.coef_.copy(), "intercept": self.intercept_.copy(),
                **_prefixed("encoder.", self.encoder_.to_arrays())}

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> LinearHead:
        if config.get("kind") == "LinearSpatialHead":  # its name in models saved before
            config = {**config, "kind": "LinearHead"}
        _check_kind(config, "LinearHead")
        self = cls(config["groups"], C=config["C"], grid=config["grid"],
                   inner_folds=int(config["inner_folds"]),
                   random_state=int(config["random_state"]))
        self.C_, self.temperature_ = float(config["C_"]), float(config["temperature_"])
        self.classes_ = decode_labels(config["classes"])
        self.encoder_ = TermEncoder.from_arrays(config["encoder"], _unprefixed("encoder.", arrays))
        self.coef_ = np.asarray(arrays["coef"], dtype=np.float64)
        self.intercept_ = np.asarray(arrays["intercept"], dtype=np.float64)
        if self.coef_.shape != (len(self.classes_), self.encoder_.n_features_):
            raise ValueError(f"coef {self.coef_.shape} does not fit {len(self.classes_)} classes "
                             f"x {self.encoder_.n_features_} features")
        return self


def _fit_temperature(decision: np.ndarray, y: np.ndarray) -> float:
    """The T minimising the log loss of softmax(decision / T) (rows whose true class had no
    training example in their inner fold are left out)."""
    from scipy.optimize import minimize_scalar

    ok = np.isfinite(decision[np.arange(len(y)), y])
    if not ok.any():
        return 1.0
    d, t = decision[ok], y[ok]

    def nll(log_t: float) -> float:
        z = d / np.exp(log_t)
        z = z - z.max(axis=1, keepdims=True)
        return float(-(z[np.arange(len(t)), t] - np.log(np.exp(z).sum(axis=1))).mean())

    res = minimize_scalar(nll, bounds=(np.log(1e-3), np.log(1e3)), method="bounded")
    return float(np.exp(res.x))


# -- the improved model ---------------------------------------------------------------------


class ShopkeeperPredictor:
    """The improved predictor: interaction history, a discriminative spatial stage, and the
    paper's naive Bayes for the speech element given that spatial target.

    1. **History** (the limitation the paper names, VI.B): groups for the previous
       shopkeeper and customer utterances and flags "greeted", "offered help", "customer
       declined (after an offer)", "thanked", turn counts
       (:class:`netrobot.learning.features.TrialHistory`), from earlier turns only. After
       "may I help you" / "no thanks", a repeated offer no longer fits: in training,
       ``offered_help=1`` was (almost) never followed by another offer.
    2. **Spatial target first** (formation, target, location): 12 classes on the real data,
       against ~1,600 joint (speech, spatial) classes that are mostly singletons, which would
       leave the spatial decision to whichever near-duplicate utterance wins.
       ``spatial_head="linear"`` (default) is :class:`LinearHead`, a linear SVM on
       one-hot state/history terms and TF-IDF speech terms with C chosen by inner grouped CV
       on the training rows. Why not naive Bayes here: its spatial features are strongly
       correlated (customer location, customer_to, formation target, "moving" flags restate
       one another, and the history flags overlap), and NB multiplies them as if independent,
       over-counting the same evidence. Grouped 5-fold on the real data, spatial accuracy:
       multinomial NB 0.789 (``spatial_head="nb"``) vs the linear head 0.829 (the best
       scikit-learn classifier tried, LinearSVC C=0.5 with history, 0.830; LogisticRegression
       0.826, random forest 0.820); speech similarity rises with it (0.257 -> 0.262).
    3. **Speech element**, among the joint actions with the predicted spatial target:
       ``speech_head="linear"`` (default) scores the speech class with a second
       :class:`LinearHead` (all groups, C = :data:`SPEECH_C`); ``"nb"`` is the paper's
       :class:`WeightedNaiveBayes` over the joint actions (present-only factor for customer
       speech, multinomial for the discrete/history groups; the previous-utterance groups'
       IGR weights scaled by ``weight_scale``, default :data:`HISTORY_TEXT_SCALE`). Why not
       naive Bayes: the previous shopkeeper and customer utterances restate one turn and the
       history flags restate them, and NB adds them up as independent evidence that
       outvotes the question just asked ("how much zoom does it have" after an
       introduction gets the price, the usual first question); "how much" is also shared
       by the price questions, where only a weighing of the terms together tells "zoom" is
       decisive. Measured: right product and attribute in answers to held-out questions of
       the two-attribute simulated shop (``python bench/answers.py``), linear 1.0 vs NB
       0.934 (``nb_rate``); real data, grouped 5-fold (``netrobot evaluate CSV --predictor
       improved --predictor faithful``), speech similarity 0.295 vs the paper's model
       0.236, repeated offers 0.8 % vs 1.35 % (the humans: 1.5 %).

    ``predict_proba`` is P(spatial | x) * P(action | x, spatial) (sums to 1 per row);
    ``predict`` takes the most probable spatial target, then the most probable action with
    it, and :meth:`predict_with_confidence` / :meth:`predict_next` return that action's
    probability. Labels that are not robot actions get the action stage alone.

    ``predict`` needs each trial's earlier rows in the same call (as a recording provides
    them); on the robot, :meth:`predict_next` takes the running :class:`TrialHistory`.
    """

    def __init__(
        self,
        *,
        alpha: float = 1.0,
        igr: IgrMode = "group",
        groups: Sequence[str] = BASE_GROUPS + HISTORY_GROUPS,
        spatial_head: Literal["linear", "nb"] = "linear",
        spatial_groups: Sequence[str] | None = None,
        spatial_weights: Literal["igr"] | None = None,
        spatial_C: float | Literal["cv"] = "cv",
        event_models: Mapping[str, EventModel] | None = None,
        weight_scale: Mapping[str, float] | None = None,
        speech_head: Literal["linear", "nb"] = "linear",
        speech_C: float | Literal["cv"] = SPEECH_C,
    ) -> None:
        self.alpha = alpha
        self.igr = igr
        self.groups = groups
        self.spatial_head = spatial_head
        self.spatial_groups = spatial_groups
        self.spatial_weights = spatial_weights
        self.spatial_C = spatial_C
        self.event_models = event_models
        self.weight_scale = weight_scale
        self.speech_head = speech_head
        self.speech_C = speech_C

    def _spatial_groups(self) -> tuple[str, ...]:
        """Default groups of the spatial stage: every group for the linear head (it weighs
        correlated groups jointly); for NB the paper's plus the history flags (its measured
        best)."""
        if self.spatial_groups is not None:
            return tuple(self.spatial_groups)
        if self.spatial_head == "linear":
            return (*BASE_GROUPS, *HISTORY_GROUPS)
        return (*BASE_GROUPS, HISTORY)

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> ShopkeeperPredictor:
        feats = extract_features(rows, history=True)
        labels = list(y)
        models = dict(IMPROVED_EVENT_MODELS if self.event_models is None else self.event_models)
        self.model_ = WeightedNaiveBayes(
            alpha=self.alpha, igr=self.igr, groups=self.groups, event_model=models,
            weight_scale=(HISTORY_TEXT_SCALE if self.weight_scale is None
                          else self.weight_scale),
        ).fit(feats, labels)
        self.classes_ = self.model_.classes_
        spatial = [spatial_of(a) for a in labels]
        self.spatial_model_: LinearHead | WeightedNaiveBayes | None = None
        self.speech_model_: LinearHead | None = None
        if all(s is not None for s in spatial):
            if self.spatial_head == "linear":
                self.spatial_model_ = LinearHead(
                    self._spatial_groups(), C=self.spatial_C).fit(
                    feats, spatial, [r.trial for r in rows])
            elif self.spatial_head == "nb":
                self.spatial_model_ = WeightedNaiveBayes(
                    alpha=self.alpha, igr=self.igr, groups=self._spatial_groups(),
                    weights=self.spatial_weights, event_model="multinomial",
                ).fit(feats, spatial)
            else:
                raise ValueError(f"unknown spatial head {self.spatial_head!r}")
            index = {c: k for k, c in enumerate(self.spatial_model_.classes_)}
            self.class_spatial_ = np.array([index[spatial_of(c)] for c in self.classes_])
            self._fit_speech_head(feats, labels, [r.trial for r in rows])
        return self

    def _fit_speech_head(self, feats: Sequence[Features], labels: Sequence[Hashable],
                         trial_ids: Sequence[str]) -> None:
        if self.speech_head == "nb":
            return
        if self.speech_head != "linear":
            raise ValueError(f"unknown speech head {self.speech_head!r}")
        speech = [a.speech for a in labels]  # type: ignore[attr-defined]
        self.speech_model_ = LinearHead((*BASE_GROUPS, *HISTORY_GROUPS), C=self.speech_C,
                                        grid=SPEECH_C_GRID).fit(feats, speech, trial_ids)
        index = {c: k for k, c in enumerate(self.speech_model_.classes_)}
        self.class_speech_ = np.array([index[c.speech] for c in self.classes_])  # type: ignore[attr-defined]

    def _speech_scores(self, feats: Sequence[Features]) -> np.ndarray:
        """Log-scale scores of every joint class's speech element (rows x classes)."""
        if self.speech_model_ is None:
            return self.model_.joint_log_likelihood(feats)
        head = self.speech_model_
        return (head.decision_function(feats) / head.temperature_)[:, self.class_speech_]

    def _proba_and_choice(self, feats: Sequence[Features]) -> tuple[np.ndarray, np.ndarray]:
        """(predict_proba rows, chosen class index per row).

        The scores are computed for all rows at once; the normalisations row by row, since
        vectorised ``exp``/``sum`` over a batch can differ from a single row's in the last
        bit, and :meth:`predict_next` must give exactly the batch result.
        """
        if self.spatial_model_ is None:
            jll = self.model_.joint_log_likelihood(feats)
            p = np.vstack([_softmax(j[None, :]) for j in jll]) if len(jll) else jll
            return p, p.argmax(axis=1)
        jll = self._speech_scores(feats)
        if isinstance(self.spatial_model_, LinearHead):
            raw = self.spatial_model_.decision_function(feats)
            spatial_scores = raw / self.spatial_model_.temperature_
        else:
            raw = spatial_scores = self.spatial_model_.joint_log_likelihood(feats)
        groups = self.class_spatial_
        n_spatial = spatial_scores.shape[1]
        proba = np.zeros_like(jll)
        chosen = np.zeros(len(jll), dtype=np.int64)
        for i, z in enumerate(jll):
            p_spatial = _softmax(spatial_scores[i][None, :])[0]
            top = np.full(n_spatial, -np.inf)
            np.maximum.at(top, groups, z)
            e = np.exp(z - top[groups])
            proba[i] = e / np.bincount(groups, weights=e, minlength=n_spatial)[groups] \
                * p_spatial[groups]
            best = int(raw[i].argmax())  # raw scores: no ties made by rounding
            chosen[i] = int(np.where(groups == best, z, -np.inf).argmax())
        return proba, chosen

    def predict_proba(self, rows: Sequence[ActionPair]) -> np.ndarray:
        """P(spatial | x) * P_NB(action | x, spatial), columns in ``classes_`` order."""
        return self._proba_and_choice(extract_features(rows, history=True))[0]

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        return [label for label, _ in self.predict_with_confidence(rows)]

    def predict_with_confidence(self, rows: Sequence[ActionPair]) -> list[tuple[Hashable, float]]:
        """(action, its probability) per row; history from the earlier rows of each trial."""
        proba, chosen = self._proba_and_choice(extract_features(rows, history=True))
        return [(self.classes_[j], float(proba[i, j])) for i, j in enumerate(chosen)]

    def predict_next(self, history: TrialHistory, row: ActionPair) -> tuple[Hashable, float]:
        """Online: the next action for ``row`` given what happened earlier in the trial.

        ``history`` holds the trial's earlier turns (on the robot: ``history.update(r)``
        with the robot's executed response after each turn); it is not modified here. The
        result equals :meth:`predict_with_confidence` on the trial's rows for this row.
        """
        feats = base_features(row)
        feats.update(history.features(row))
        proba, chosen = self._proba_and_choice([feats])
        return self.classes_[int(chosen[0])], float(proba[0, chosen[0]])

    # -- serialisation without pickle -----------------------------------------------------

    def to_config(self) -> dict[str, Any]:
        spatial = None if self.spatial_model_ is None else self.spatial_model_.to_config()
        return {
            "kind": "ShopkeeperPredictor",
            "alpha": self.alpha,
            "igr": self.igr,
            "groups": list(self.groups),
            "spatial_head": self.spatial_head,
            "spatial_groups": None if self.spatial_groups is None else list(self.spatial_groups),
            "spatial_weights": self.spatial_weights,
            "spatial_C": self.spatial_C,
            "event_models": None if self.event_models is None else dict(self.event_models),
            "weight_scale": None if self.weight_scale is None else dict(self.weight_scale),
            "speech_head": self.speech_head,
            "speech_C": self.speech_C,
            "action_model": self.model_.to_config(),
            "spatial_model": spatial,
            "speech_model": (None if self.speech_model_ is None
                             else self.speech_model_.to_config()),
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        out = _prefixed("action.", self.model_.to_arrays())
        if self.spatial_model_ is not None:
            out.update(_prefixed("spatial.", self.spatial_model_.to_arrays()))
            out["class_spatial"] = self.class_spatial_.astype(np.int64)
        if self.speech_model_ is not None:
            out.update(_prefixed("speech.", self.speech_model_.to_arrays()))
            out["class_speech"] = self.class_speech_.astype(np.int64)
        return out

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> ShopkeeperPredictor:
        """A fitted predictor whose predictions equal the saved one's exactly."""
        _check_kind(config, "ShopkeeperPredictor")
        self = cls(alpha=float(config["alpha"]), igr=config["igr"], groups=config["groups"],
                   spatial_head=config["spatial_head"], spatial_groups=config["spatial_groups"],
                   spatial_weights=config["spatial_weights"], spatial_C=config["spatial_C"],
                   event_models=config["event_models"],
                   weight_scale=config.get("weight_scale"),
                   speech_head=config.get("speech_head", "nb"),
                   speech_C=config.get("speech_C", SPEECH_C))
        self.model_ = WeightedNaiveBayes.from_arrays(
            config["action_model"], _unprefixed("action.", arrays))
        self.classes_ = self.model_.classes_
        spatial = config["spatial_model"]
        self.spatial_model_ = None
        if spatial is not None:
            kind = {"LinearHead": LinearHead, "LinearSpatialHead": LinearHead,
                    "WeightedNaiveBayes": WeightedNaiveBayes}[spatial["kind"]]
            self.spatial_model_ = kind.from_arrays(spatial, _unprefixed("spatial.", arrays))
            self.class_spatial_ = np.asarray(arrays["class_spatial"], dtype=np.int64)
        self.speech_model_ = None
        if config.get("speech_model") is not None:
            self.speech_model_ = LinearHead.from_arrays(config["speech_model"],
                                                        _unprefixed("speech.", arrays))
            self.class_speech_ = np.asarray(arrays["class_speech"], dtype=np.int64)
        return self


def spatial_key(row: ActionPair, level: int = 0) -> tuple[str, ...]:
    """The input spatial state used for exact matching, coarser as ``level`` grows."""
    full = (
        row.formation,
        row.formation_target,
        row.customer_location,
        row.shopkeeper_location,
        row.customer_from,
        row.customer_to,
    )
    return full if level == 0 else full[:3] if level == 1 else ()


class NearestNeighbourRetrieval:
    """Copies the response of the most similar training customer action.

    Candidates are the training rows in exactly the same spatial state (formation, target,
    both locations, customer motion); if there are none, the same formation, target and
    customer location; else all rows. Among them, the closest customer speech by TF-IDF
    cosine (stemmed words and bigrams, silence as its own term) wins; ties: the earliest.
    A retrieval baseline in the spirit of example-based dialogue: no generalisation at all.
    """

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> NearestNeighbourRetrieval:
        from sklearn.feature_extraction.text import TfidfVectorizer

        self.vectorizer_ = TfidfVectorizer(analyzer=_speech_analyzer)
        self.matrix_ = self.vectorizer_.fit_transform([r.customer_speech for r in rows])
        self.labels_ = list(y)
        self._build_index([spatial_key(r) for r in rows])
        return self

    def _build_index(self, keys: Sequence[tuple[str, ...]]) -> None:
        self.keys_ = [tuple(k) for k in keys]
        self.index_: list[dict[tuple[str, ...], list[int]]] = [{}, {}, {}]
        for i, key in enumerate(self.keys_):
            for level, k in enumerate((key, key[:3], ())):
                self.index_[level].setdefault(k, []).append(i)

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        queries = self.vectorizer_.transform([r.customer_speech for r in rows])
        out: list[Hashable] = []
        for i, r in enumerate(rows):
            for level in range(3):
                candidates = self.index_[level].get(spatial_key(r, level))
                if candidates:
                    break
            assert candidates  # level 2 (the empty key) holds every training row
            sims = (self.matrix_[candidates] @ queries[i].T).toarray().ravel()
            out.append(self.labels_[candidates[int(np.argmax(sims))]])
        return out

    def to_config(self) -> dict[str, Any]:
        vocab = self.vectorizer_.vocabulary_
        words = [""] * len(vocab)
        for t, i in vocab.items():
            words[i] = t
        return {"kind": "NearestNeighbourRetrieval", "vocabulary": words,
                "labels": encode_labels(self.labels_)}

    def to_arrays(self) -> dict[str, np.ndarray]:
        m = self.matrix_.tocsr()
        return {"idf": np.asarray(self.vectorizer_.idf_, dtype=np.float64),
                "matrix.data": m.data.astype(np.float64), "matrix.indices":
                m.indices.astype(np.int64), "matrix.indptr": m.indptr.astype(np.int64),
                "keys": np.array(self.keys_, dtype=str).reshape(len(self.keys_), 6)}

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> NearestNeighbourRetrieval:
        from sklearn.feature_extraction.text import TfidfVectorizer

        _check_kind(config, "NearestNeighbourRetrieval")
        self = cls()
        words = list(config["vocabulary"])
        self.vectorizer_ = TfidfVectorizer(
            analyzer=_speech_analyzer, vocabulary={t: i for i, t in enumerate(words)})
        self.vectorizer_.idf_ = np.asarray(arrays["idf"], dtype=np.float64)
        self.labels_ = decode_labels(config["labels"])
        self.matrix_ = sparse.csr_matrix(
            (arrays["matrix.data"], arrays["matrix.indices"], arrays["matrix.indptr"]),
            shape=(len(self.labels_), len(words)))
        self._build_index([tuple(str(x) for x in k) for k in arrays["keys"]])
        return self


def _check_kind(config: Mapping[str, Any], kind: str) -> None:
    if config.get("kind") != kind:
        raise ValueError(f"not a {kind} config: kind={config.get('kind')!r}")


def _prefixed(prefix: str, arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {prefix + k: v for k, v in arrays.items()}


def _unprefixed(prefix: str, arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}


def _speech_analyzer(text: str) -> list[str]:
    return sorted(speech_terms(text))
