"""The improved predictor of the shopkeeper's next action.

:class:`ShopkeeperPredictor` removes the limitation the paper names first (VI.B): no
interaction history. It adds history groups (previous shopkeeper and customer utterances,
"already greeted/offered help", "customer declined", turn count;
:class:`netrobot.learning.features.TrialHistory`), computed only from earlier turns, and
chooses the spatial target and the speech element with linear heads
(:mod:`netrobot.learning.heads`). Its classes are
:class:`~netrobot.learning.labels.ResponseLabel`; the baselines it is measured against are in
:mod:`netrobot.learning.baselines`.

For evaluation, a row's earlier turns come from the recording (what the human shopkeeper
actually did). On the robot, :class:`TrialHistory` is fed the robot's own executed actions.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Any, Literal, Protocol

import numpy as np

from netrobot.learning.features import (
    BASE_GROUPS,
    FORMATION,
    HISTORY,
    HISTORY_GROUPS,
    PREV_CUSTOMER_SPEECH,
    PREV_SHOPKEEPER_SPEECH,
    SPATIAL,
    SPEECH,
    Features,
    TrialHistory,
    base_features,
    extract_features,
)
from netrobot.learning.heads import SPEECH_C, SPEECH_C_GRID, LinearHead, softmax
from netrobot.learning.labels import spatial_of
from netrobot.learning.model_store import check_kind, prefixed, unprefixed
from netrobot.learning.naive_bayes import EventModel, IgrMode, WeightedNaiveBayes
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.speech_choice import UtteranceChooser


class Predictor(Protocol):
    """What :func:`netrobot.learning.evaluation.cross_validate` needs of a model."""

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> Predictor: ...

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]: ...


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

    4. **Words** (``wording="expected"``, default): what the robot says is chosen by
       :class:`~netrobot.learning.speech_choice.UtteranceChooser` from ``predict_proba``:
       the training utterance with the highest expected similarity to the shopkeeper's,
       silent when the silent actions hold over 90 % (``predict_said``). The single most
       probable class is often a junk or near-singleton one on the real data; the expected
       similarity pools the many classes that say nearly the same. Real data, grouped
       5-fold (``netrobot evaluate CSV``): speech similarity 0.182 against the class's
       typical utterance 0.113 and k-NN medoid retrieval 0.136; speak accuracy 0.864
       (always speaking: 0.814). ``wording="class"`` (and models saved before) say the
       predicted class's typical utterance.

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
        wording: Literal["expected", "class"] = "expected",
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
        self.wording = wording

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
        self.chooser_: UtteranceChooser | None = None
        if self.wording == "expected" and all(hasattr(c, "speech") for c in self.classes_):
            self.chooser_ = UtteranceChooser().fit(
                [r.shopkeeper_speech for r in rows], labels, self.classes_,
                [c.speech == NONE for c in self.classes_])  # type: ignore[attr-defined]
        elif self.wording not in ("expected", "class"):
            raise ValueError(f"unknown wording {self.wording!r}")
        return self

    def _fit_speech_head(self, feats: Sequence[Features], labels: Sequence[Hashable],
                         trial_ids: Sequence[str]) -> None:
        if self.speech_head == "nb":
            return
        if self.speech_head != "linear":
            raise ValueError(f"unknown speech head {self.speech_head!r}")
        speech = [a.speech for a in labels]  # type: ignore[attr-defined]
        self.speech_model_ = LinearHead((*BASE_GROUPS, *HISTORY_GROUPS), C=self.speech_C,
                                        grid=SPEECH_C_GRID, calibration="holdout",
                                        ).fit(feats, speech, trial_ids)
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
            p = np.vstack([softmax(j[None, :]) for j in jll]) if len(jll) else jll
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
            p_spatial = softmax(spatial_scores[i][None, :])[0]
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

    def predict_said(self, rows: Sequence[ActionPair]) -> list[tuple[Hashable, float, str | None]]:
        """(action, its probability, what to say) per row; the words are the
        :class:`UtteranceChooser`'s (``NONE``: silent), None when the wording is the
        class's (``wording="class"``, or a model saved before the chooser)."""
        proba, chosen = self._proba_and_choice(extract_features(rows, history=True))
        return [(self.classes_[j], float(proba[i, j]), self._words(proba[i]))
                for i, j in enumerate(chosen)]

    def predict_utterances(self, rows: Sequence[ActionPair]) -> list[str | None]:
        """What the robot says for each row (None: its class's utterance; see
        :meth:`predict_said`)."""
        return [t for _, _, t in self.predict_said(rows)]

    def _words(self, proba: np.ndarray) -> str | None:
        chooser = getattr(self, "chooser_", None)
        return None if chooser is None else chooser.choose(proba)

    def predict_next_said(self, history: TrialHistory, row: ActionPair
                          ) -> tuple[Hashable, float, str | None]:
        """:meth:`predict_next` and what to say (as :meth:`predict_said`)."""
        feats = base_features(row)
        feats.update(history.features(row))
        proba, chosen = self._proba_and_choice([feats])
        return self.classes_[int(chosen[0])], float(proba[0, chosen[0]]), self._words(proba[0])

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
            "wording": self.wording,
            "chooser": None if self.chooser_ is None else self.chooser_.to_config(),
            "action_model": self.model_.to_config(),
            "spatial_model": spatial,
            "speech_model": (None if self.speech_model_ is None
                             else self.speech_model_.to_config()),
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        out = prefixed("action.", self.model_.to_arrays())
        if self.spatial_model_ is not None:
            out.update(prefixed("spatial.", self.spatial_model_.to_arrays()))
            out["class_spatial"] = self.class_spatial_.astype(np.int64)
        if self.speech_model_ is not None:
            out.update(prefixed("speech.", self.speech_model_.to_arrays()))
            out["class_speech"] = self.class_speech_.astype(np.int64)
        if self.chooser_ is not None:
            out.update(prefixed("chooser.", self.chooser_.to_arrays()))
        return out

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> ShopkeeperPredictor:
        """A fitted predictor whose predictions equal the saved one's exactly."""
        check_kind(config, "ShopkeeperPredictor")
        self = cls(alpha=float(config["alpha"]), igr=config["igr"], groups=config["groups"],
                   spatial_head=config["spatial_head"], spatial_groups=config["spatial_groups"],
                   spatial_weights=config["spatial_weights"], spatial_C=config["spatial_C"],
                   event_models=config["event_models"],
                   weight_scale=config.get("weight_scale"),
                   speech_head=config.get("speech_head", "nb"),
                   speech_C=config.get("speech_C", SPEECH_C),
                   wording=config.get("wording", "class"))
        self.model_ = WeightedNaiveBayes.from_arrays(
            config["action_model"], unprefixed("action.", arrays))
        self.classes_ = self.model_.classes_
        spatial = config["spatial_model"]
        self.spatial_model_ = None
        if spatial is not None:
            kind = {"LinearHead": LinearHead, "LinearSpatialHead": LinearHead,
                    "WeightedNaiveBayes": WeightedNaiveBayes}[spatial["kind"]]
            self.spatial_model_ = kind.from_arrays(spatial, unprefixed("spatial.", arrays))
            self.class_spatial_ = np.asarray(arrays["class_spatial"], dtype=np.int64)
        self.speech_model_ = None
        if config.get("speech_model") is not None:
            self.speech_model_ = LinearHead.from_arrays(config["speech_model"],
                                                        unprefixed("speech.", arrays))
            self.class_speech_ = np.asarray(arrays["class_speech"], dtype=np.int64)
        self.chooser_ = None
        if config.get("chooser") is not None:
            self.chooser_ = UtteranceChooser.from_arrays(config["chooser"],
                                                         unprefixed("chooser.", arrays))
        return self
