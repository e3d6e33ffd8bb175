"""The trained shopkeeper: speech clusters + robot-action predictor, saved without pickle.

:class:`ShopkeeperModel` is what ``netrobot train`` writes and ``netrobot predict`` (and the
robot) loads. It holds

* an :class:`~netrobot.learning.utterances.UtteranceClusterer` fitted on the shopkeeper's
  utterances, and the typical utterance of every cluster;
* a predictor of the next robot action (``kind``: ``"improved"``
  :class:`~netrobot.learning.predictor.ShopkeeperPredictor`, ``"faithful"``
  :class:`~netrobot.learning.baselines.FaithfulPredictor` or ``"majority"``
  :class:`~netrobot.learning.baselines.MajorityPredictor`) whose classes are
  :class:`~netrobot.learning.labels.ResponseLabel` (speech cluster id or ``NONE``, output
  formation, its target, shopkeeper location);
* optionally the :class:`~netrobot.learning.stops.StopLocations` the rows were labelled
  with (when trained from MCAP recordings: a robot needs them to name where people are),
  and the name of the site it was trained in (models saved before sites existed stored a
  scenario name there, which is the same name).

**Junk speech.** Utterances in a junk cluster (low cohesion: its members share a few words
but do not say the same thing) or in no cluster keep their own class in training
(``"<id>"`` or ``"-1"``): the spatial part of those responses is real, and merging them
into "silent" would teach the robot that the shopkeeper says nothing where the shopkeeper
did say something. But when such a class is predicted, **the robot says nothing**
(``utterance == ""``): a junk cluster's "typical" member is no better than a random one,
and a wrong sentence is worse than silence. ``speech_cluster`` still names the class.

**Causality.** :meth:`ShopkeeperModel.predict_trial` predicts row *i* from row *i*'s
inputs (its response fields are blanked before the predictor sees it) and the rows before
it in the same trial (inputs and actual responses, through
:class:`~netrobot.learning.features.TrialHistory`), never from later rows: exactly what a
robot knows at that moment when the earlier turns are the recorded ones.

**Storage** (:mod:`netrobot.learning.model_store`): ``config.json`` holds
``{"model": ..., "clusterer": ..., "predictor": ..., "stops": ...}`` and ``arrays.npz`` the
arrays under ``clusterer.*`` and ``predictor.*``; loading reads arrays with
``allow_pickle=False``, so a tampered model with object arrays is refused, not executed.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import msgspec
import numpy as np

from netrobot.learning.baselines import FaithfulPredictor, MajorityPredictor
from netrobot.learning.evaluation import (
    SpeechSimilarity,
    formation_confusion,
    metric_means,
    score_rows,
)
from netrobot.learning.features import TrialHistory
from netrobot.learning.initiative import YIELD_S
from netrobot.learning.labelers import ClustererLabeler
from netrobot.learning.labels import ResponseLabel, place_of, spatial_target
from netrobot.learning.model_store import ModelError, StoredModel, load_model, save_model
from netrobot.learning.people import Person
from netrobot.learning.predictor import ShopkeeperPredictor
from netrobot.learning.rows import NONE, ActionPair
from netrobot.learning.slots import ProductSlots
from netrobot.learning.stops import StopLocations
from netrobot.learning.utterances import UNASSIGNED, UtteranceClusterer
from netrobot.recording.reader import FileDamageHandler
from netrobot.shop.site import Product, Site, load_site

PredictorKind = Literal["improved", "faithful", "majority"]
PREDICTORS: dict[str, type] = {
    "improved": ShopkeeperPredictor,
    "faithful": FaithfulPredictor,
    "majority": MajorityPredictor,
}
MODEL_KIND = "ShopkeeperModel"
MODEL_VERSION = 1

_RESPONSE_BLANK = {
    "out_formation": "WAITING",
    "out_formation_target": NONE,
    "out_shopkeeper_location": NONE,
    "out_shopkeeper_from": NONE,
    "out_shopkeeper_to": NONE,
    "shopkeeper_speech": NONE,
    "reference_cluster": NONE,
    "reference_cluster_bad": False,
}


def inputs_only(row: ActionPair) -> ActionPair:
    """The row with its response (the thing to predict) blanked out."""
    return msgspec.structs.replace(row, **_RESPONSE_BLANK)


class Prediction(msgspec.Struct, frozen=True, kw_only=True):
    """What the robot does next for one row."""

    formation: str
    target: str
    location: str
    utterance: str
    """Text to say; ``""`` when silent (NONE, junk or unassigned cluster)."""
    speech_cluster: str
    """The predicted speech class: a cluster id, ``"-1"`` (unassigned) or ``NONE``."""
    confidence: float

    @property
    def action(self) -> ResponseLabel:
        return ResponseLabel(self.speech_cluster, self.formation, self.target, self.location)


def _as_action(label: Any) -> ResponseLabel:
    if isinstance(label, ResponseLabel):
        return label
    if isinstance(label, (tuple, list)) and len(label) == 4:
        return ResponseLabel(*(str(v) for v in label))
    raise ModelError(f"predictor class {label!r} is not a robot action")


def _typical(clusterer: UtteranceClusterer, label: Hashable) -> str:
    text = clusterer.typical_utterance(int(label))  # None for junk / UNASSIGNED
    return NONE if text is None else text


def make_labeler(**clusterer_params: Any) -> ClustererLabeler:
    """Shopkeeper speech -> robot-action classes with this module's junk policy."""
    return ClustererLabeler(UtteranceClusterer(**clusterer_params), typical=_typical)


def make_predictor(kind: str, **params: Any) -> Any:
    try:
        return PREDICTORS[kind](**params)
    except KeyError:
        raise ValueError(f"unknown predictor {kind!r}; one of {sorted(PREDICTORS)}") from None


def _prefixed(arrays: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    p = prefix + "."
    return {k[len(p):]: v for k, v in arrays.items() if k.startswith(p)}


@dataclass
class ShopkeeperModel:
    """Fitted speech clusters and next-action predictor; see the module docstring."""

    kind: str = "improved"
    site: str | None = None
    """The name of the site the rows came from (None for rows from dataset CSV files)."""
    stops: StopLocations | None = None
    clusterer_params: dict[str, Any] | None = None
    predictor_params: dict[str, Any] | None = None
    """Keyword arguments of the predictor (e.g. ``groups`` of the improved one)."""
    yield_s: float | None = None
    """How long a customer stood still in silence before that was a yield in the training
    rows (:mod:`~netrobot.learning.initiative`); the behaviour service raises yields after
    as long. None: :data:`~netrobot.learning.initiative.YIELD_S` if the rows hold yields,
    else no yields (rows built without them, models saved before them)."""
    products: Sequence[Product] | None = None
    """The product table of the training site: with it, :meth:`fit` learns where product
    facts go in the speech classes (:mod:`~netrobot.learning.slots`), and the robot states
    them from the table given by :meth:`use_products` (the current site file) or else this
    one."""

    def __post_init__(self) -> None:
        if self.kind not in PREDICTORS:
            raise ValueError(f"unknown predictor {self.kind!r}; one of {sorted(PREDICTORS)}")

    # -- fitting ----------------------------------------------------------------------------
    def fit(self, rows: Sequence[ActionPair], *, progress: bool = False) -> ShopkeeperModel:
        """Cluster the shopkeeper's utterances, label every row, fit the predictor."""
        from tqdm import tqdm

        rows = list(rows)
        if not rows:
            raise ValueError("no rows to train on")
        steps = tqdm(total=3, desc="training", unit="step", disable=not progress)
        steps.set_postfix_str("clustering speech")
        self.labeler_ = make_labeler(**(self.clusterer_params or {})).fit(self._abstracted(rows))
        self.abstracted_ = self.products is not None
        if self.abstracted_ and all(t == NONE for t in self.labeler_.utterances_.values()):
            # too few utterances per fact to make a class of any (a dozen interactions):
            # cluster the words as said, as without a product table
            self.labeler_ = make_labeler(**(self.clusterer_params or {})).fit(rows)
            self.abstracted_ = False
        if self.abstracted_:
            self._say_as_said(rows)
        steps.update()
        steps.set_postfix_str("labelling")
        # the training rows get the clusters the clustering gave them (``labels_``), not a
        # re-prediction: nearest-centroid prediction rejects the farthest ~5% of members
        labels = iter(self.clusterer.labels_.tolist())
        y = [ResponseLabel(NONE if r.shopkeeper_speech == NONE else str(next(labels)),
                         r.out_formation, r.out_formation_target, r.out_shopkeeper_location)
             for r in rows]
        steps.update()
        steps.set_postfix_str(f"fitting {self.kind}")
        self.predictor_ = make_predictor(self.kind, **(self.predictor_params or {})
                                          ).fit(rows, y)
        steps.update()
        steps.close()
        self.slots_ = None if self.products is None else self._fit_slots(rows)
        if self.yield_s is None and any(r.customer_yield for r in rows):
            self.yield_s = YIELD_S
        self.n_rows_ = len(rows)
        self.n_trials_ = len({r.trial for r in rows})
        self.n_classes_ = len(set(y))
        self.majority_share_ = max(Counter(y).values()) / len(y)
        return self

    def _abstracted(self, rows: Sequence[ActionPair]) -> list[ActionPair]:
        """With a product table, the rows with the product values in the shopkeeper's speech
        replaced by slot words (:func:`~netrobot.learning.slots.abstracted`), which is what
        speech is clustered on: a class is what is said, whichever product it is about."""
        if self.products is None or not getattr(self, "abstracted_", True):
            return list(rows)
        said = [r for r in rows if r.shopkeeper_speech != NONE]
        places = [place_of(ResponseLabel(NONE, *spatial_target(r))) for r in said]
        texts = iter(ProductSlots().abstract(places, [r.shopkeeper_speech for r in said],
                                             self.products))
        return [r if r.shopkeeper_speech == NONE
                else msgspec.structs.replace(r, shopkeeper_speech=next(texts)) for r in rows]

    def _say_as_said(self, rows: Sequence[ActionPair]) -> None:
        """Typical utterances (per class, and per class and place) of what was actually
        said, for classes clustered on abstracted speech; junk classes stay silent."""
        from netrobot.learning.labelers import typical_utterance

        labeler = self.labeler_
        labels = [str(c) for c in self.clusterer.labels_.tolist()]
        said = [r.shopkeeper_speech for r in rows if r.shopkeeper_speech != NONE]
        members: dict[str, list[str]] = {}
        for label, text in zip(labels, said, strict=True):
            members.setdefault(label, []).append(text)
        labeler.utterances_ = {k: NONE if labeler.utterances_.get(k, NONE) == NONE
                               else typical_utterance(v) for k, v in members.items()}
        labeler._learn_places(rows, labels)

    def _fit_slots(self, rows: Sequence[ActionPair]) -> ProductSlots:
        said = [r for r in rows if r.shopkeeper_speech != NONE]
        classes = [str(c) for c in self.clusterer.labels_.tolist()]
        places = [place_of(ResponseLabel(c, *spatial_target(r)))
                  for c, r in zip(classes, said, strict=True)]
        return ProductSlots().fit(classes, places, [r.shopkeeper_speech for r in said],
                                  self.products or ())

    def use_products(self, products: Sequence[Product]) -> ShopkeeperModel:
        """State product facts from this table from now on (a reloaded site file's)."""
        self.products = products
        return self

    def say(self, speech_cluster: str, place: str) -> str:
        """What the robot says for a speech class at ``place``: the class's template filled
        from the current product table when it has one and the table has the product at
        ``place`` (:mod:`~netrobot.learning.slots`), else :meth:`utterance`."""
        text = self.utterance(speech_cluster, place)
        slots = getattr(self, "slots_", None)
        if not text or slots is None:
            return text
        return slots.say(speech_cluster, place, self.products or ()) or text

    @property
    def clusterer(self) -> UtteranceClusterer:
        return self.labeler_.clusterer

    def labels(self, rows: Sequence[ActionPair]) -> list[ResponseLabel]:
        """The actual robot-action classes of recorded rows (in this model's clusters)."""
        return self.labeler_.transform(self._abstracted(rows))

    def utterance(self, speech_cluster: str, place: str | None = None) -> str:
        """What the robot says for a speech class (at ``place``: the typical utterance said
        there, see :func:`~netrobot.learning.labelers.placed_utterances`); ``""`` for
        silence/junk/unassigned."""
        text = self.labeler_.utterance(speech_cluster, place)
        return "" if text == NONE else text

    # -- prediction ---------------------------------------------------------------------------
    def _predict_one(self, history: TrialHistory, prefix: list[ActionPair],
                     row: ActionPair) -> tuple[ResponseLabel, float] | tuple[
                         ResponseLabel, float, str | None]:
        predictor = self.predictor_
        if hasattr(predictor, "predict_next_said"):
            label, confidence, text = predictor.predict_next_said(history, row)
            return _as_action(label), float(confidence), text
        if hasattr(predictor, "predict_next"):
            label, confidence = predictor.predict_next(history, row)
            return _as_action(label), float(confidence)
        if isinstance(predictor, MajorityPredictor):
            return _as_action(predictor.label_), float(getattr(self, "majority_share_", 1.0))
        # fallback: the trial so far, then this row; the last prediction is this row's
        batch = [*prefix, row]
        if hasattr(predictor, "predict_proba"):
            p = np.asarray(predictor.predict_proba(batch))[-1]
            j = int(np.argmax(p))
            return _as_action(predictor.classes_[j]), float(p[j])
        return _as_action(predictor.predict(batch)[-1]), 1.0

    def _prediction(self, action: ResponseLabel, confidence: float,
                    text: str | None = None) -> Prediction:
        """``text``: the predictor's own words (``NONE``: silent; None: the class's, see
        :meth:`say`). A class with a product template still states the current table's
        values: the template wins over chosen words, which may hold an old price."""
        place = place_of(action)
        if text is None:
            said = self.say(action.speech, place)
        elif text == NONE:
            said = ""
        else:
            slots = getattr(self, "slots_", None)
            filled = (slots.say(action.speech, place, self.products or ())
                      if slots is not None and self.utterance(action.speech, place) else None)
            said = filled or text
        return Prediction(formation=action.formation, target=action.formation_target,
                          location=action.location, utterance=said,
                          speech_cluster=action.speech, confidence=float(confidence))

    def predict_next(self, history: TrialHistory, row: ActionPair,
                     prefix: Sequence[ActionPair] = ()) -> Prediction:
        """Online: the next action for ``row`` given ``history`` (the trial's earlier turns;
        not modified: call ``history.update(row_with_response)`` once the turn is over).
        ``prefix`` (the earlier rows themselves) is only needed by predictors without
        ``predict_next``; row's own response fields are ignored."""
        return self._prediction(*self._predict_one(history, list(prefix), inputs_only(row)))

    def predict_trial(self, rows: Sequence[ActionPair], *, online: bool = False
                      ) -> list[Prediction]:
        """One prediction per row, in order, each from that row's inputs and the earlier
        rows of its trial only (several interleaved trials are fine).

        By default the rows are scored in one batch: the predictors' features of row i are
        row i's input side plus the history of the rows before it in its trial
        (:func:`~netrobot.learning.features.extract_features`), so this is causal too and
        equals ``online=True``, which replays the trial turn by turn through
        :meth:`predict_next` with row i's response blanked (the robot's way; ~5 ms a row).
        """
        rows = list(rows)
        if not rows:
            return []
        predictor = self.predictor_
        if not online:
            if hasattr(predictor, "predict_said"):
                return [self._prediction(_as_action(a), c, t)
                        for a, c, t in predictor.predict_said(rows)]
            if hasattr(predictor, "predict_with_confidence"):
                return [self._prediction(_as_action(a), c)
                        for a, c in predictor.predict_with_confidence(rows)]
            if isinstance(predictor, FaithfulPredictor):  # no history: rows are independent
                p = np.asarray(predictor.predict_proba(rows))
                best = p.argmax(axis=1)
                return [self._prediction(_as_action(predictor.classes_[j]), p[i, j])
                        for i, j in enumerate(best)]
        histories: dict[str, TrialHistory] = {}
        prefixes: dict[str, list[ActionPair]] = {}
        out: list[Prediction] = []
        for row in rows:
            history = histories.setdefault(row.trial, TrialHistory())
            prefix = prefixes.setdefault(row.trial, [])
            out.append(self.predict_next(history, row, prefix))
            history.update(row)  # the actual response, now that it is past
            prefix.append(row)
        return out

    def score(self, rows: Sequence[ActionPair]) -> dict[str, Any]:
        """Metrics of :meth:`predict_trial` on ``rows`` against what the shopkeeper did
        (speech similarity's IDF from these rows' shopkeeper speech)."""
        rows = list(rows)
        predictions = self.predict_trial(rows)
        predicted = [p.action for p in predictions]
        actual = self.labels(rows)
        said = [p.utterance or NONE for p in predictions]
        sums = score_rows(predicted, actual, said, rows,
                          SpeechSimilarity().fit([r.shopkeeper_speech for r in rows]))
        return {
            **metric_means(sums),
            "formation_confusion": formation_confusion(predicted, actual),
            "n_rows": len(rows),
            "n_trials": len({r.trial for r in rows}),
        }

    # -- storage ------------------------------------------------------------------------------
    def to_config(self) -> dict[str, Any]:
        predictor = self.predictor_
        if isinstance(predictor, MajorityPredictor) and not hasattr(predictor, "to_config"):
            pred_cfg: dict[str, Any] = {"label": list(predictor.label_)}
        else:
            pred_cfg = predictor.to_config()
        return {
            "model": {
                "kind": MODEL_KIND,
                "version": MODEL_VERSION,
                "predictor": self.kind,
                "site": self.site,
                "clusterer_params": self.clusterer_params,
                "predictor_params": self.predictor_params,
                "yield_s": self.yield_s,
                "n_rows": self.n_rows_,
                "n_trials": self.n_trials_,
                "n_classes": self.n_classes_,
                "majority_share": self.majority_share_,
            },
            "clusterer": self.clusterer.to_config(),
            "utterances": dict(self.labeler_.utterances_),
            "placed_utterances": [[c, place, text] for (c, place), text
                                  in sorted(self.labeler_.placed_.items())],
            "predictor": pred_cfg,
            "stops": None if self.stops is None else self.stops.to_config(),
            "products": None if self.products is None else msgspec.to_builtins(
                list(self.products)),
            "slots": None if getattr(self, "slots_", None) is None else self.slots_.to_config(),
            "abstracted": getattr(self, "abstracted_", False),
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {f"clusterer.{k}": v for k, v in self.clusterer.to_arrays().items()}
        if hasattr(self.predictor_, "to_arrays"):
            arrays.update({f"predictor.{k}": v for k, v in self.predictor_.to_arrays().items()})
        return arrays

    @classmethod
    def from_arrays(cls, config: dict[str, Any], arrays: dict[str, np.ndarray]
                    ) -> ShopkeeperModel:
        meta = config.get("model") or {}
        if meta.get("kind") != MODEL_KIND:
            raise ModelError(f"not a shopkeeper model: kind={meta.get('kind')!r}")
        if meta.get("version") != MODEL_VERSION:
            raise ModelError(f"shopkeeper model version {meta.get('version')!r}, "
                             f"expected {MODEL_VERSION}")
        kind = meta.get("predictor")
        if kind not in PREDICTORS:
            raise ModelError(f"unknown predictor {kind!r} in model")
        yield_s = meta.get("yield_s")
        if yield_s is not None and (isinstance(yield_s, bool) or not isinstance(
                yield_s, int | float) or not 0 < yield_s < 3600):
            raise ModelError(f"shopkeeper model yield_s {yield_s!r} is not seconds")
        stops_cfg = config.get("stops")
        self = cls(kind=kind, site=meta.get("site", meta.get("scenario")),
                   stops=None if stops_cfg is None else StopLocations.from_config(stops_cfg),
                   clusterer_params=meta.get("clusterer_params"),
                   predictor_params=meta.get("predictor_params"),
                   yield_s=None if yield_s is None else float(yield_s))
        try:
            clusterer = UtteranceClusterer.from_arrays(config["clusterer"],
                                                       _prefixed(arrays, "clusterer"))
            self.labeler_ = ClustererLabeler(clusterer, typical=_typical)
            self.labeler_.utterances_ = {str(k): str(v) for k, v in config["utterances"].items()}
            self.labeler_.placed_ = {(str(c), str(place)): str(text) for c, place, text
                                     in config.get("placed_utterances", [])}
            pcls = PREDICTORS[kind]
            pred_cfg = config["predictor"]
            if hasattr(pcls, "from_arrays"):
                self.predictor_ = pcls.from_arrays(pred_cfg, _prefixed(arrays, "predictor"))
            elif pcls is MajorityPredictor:
                self.predictor_ = MajorityPredictor()
                self.predictor_.label_ = _as_action(pred_cfg["label"])
            else:  # pragma: no cover - depends on the predictor module's API
                raise ModelError(f"predictor {kind!r} cannot be loaded (no from_arrays)")
            products = config.get("products")
            self.products = (None if products is None
                             else msgspec.convert(products, list[Product]))
            slots = config.get("slots")
            self.slots_ = None if slots is None else ProductSlots.from_config(slots)
            self.abstracted_ = bool(config.get("abstracted", False))
        except (KeyError, ValueError, TypeError, msgspec.ValidationError) as exc:
            raise ModelError(f"inconsistent shopkeeper model: {exc}") from exc
        self.n_rows_ = int(meta.get("n_rows", 0))
        self.n_trials_ = int(meta.get("n_trials", 0))
        self.n_classes_ = int(meta.get("n_classes", 0))
        self.majority_share_ = float(meta.get("majority_share", 1.0))
        return self

    def save(self, directory: str | Path, *, name: str | None = None,
             inputs: Iterable[str | Path] = (), metrics: dict[str, Any] | None = None,
             parameters: dict[str, Any] | None = None) -> StoredModel:
        """Write the versioned model directory (see :mod:`netrobot.learning.model_store`)."""
        directory = Path(directory)
        params = {"predictor": self.kind, "site": self.site,
                  "clusterer": self.clusterer_params or {}, "n_rows": self.n_rows_,
                  "n_trials": self.n_trials_, "n_classes": self.n_classes_,
                  "n_speech_clusters": int(self.clusterer.n_clusters_),
                  "stop_locations": self.stops is not None}
        params.update(parameters or {})
        return save_model(directory, name=name or directory.name, config=self.to_config(),
                          arrays=self.to_arrays(), inputs=list(inputs), parameters=params,
                          metrics=metrics)

    @classmethod
    def load(cls, directory: str | Path) -> ShopkeeperModel:
        """A saved model, read without unpickling anything; :class:`ModelError` if bad."""
        stored = load_model(directory)
        model = cls.from_arrays(stored.config, stored.arrays)
        model.manifest_ = stored.manifest
        return model


# -- inputs ---------------------------------------------------------------------------------


class InputError(ModelError):
    """A training or prediction input that is neither an MCAP recording nor a dataset CSV."""


@dataclass
class TrainingData:
    """Rows read from ``netrobot train`` inputs, and what came with them."""

    rows: list[ActionPair]
    files: list[Path]
    """Every file read (for the manifest's digests)."""
    stops: StopLocations | None = None
    """The stop model fitted on (or given for) the MCAP inputs; None without MCAP."""
    stop_positions: dict[str, np.ndarray] | None = None
    """Stop positions per role of the MCAP inputs (for the stop-location plot)."""
    site: Site | None = None
    """The site of the MCAP inputs; None without MCAP."""
    people: list[Person] = field(default_factory=list)
    """Who the MCAP inputs' tracks are (stitched fragments, roles), over every recording."""

    def summary(self) -> str:
        """What was found, in one line: people and their roles, trials, action pairs."""
        roles = Counter(p.role for p in self.people)
        sources = Counter(p.source for p in self.people)
        said = ", ".join(f"{n} {role}" for role, n in sorted(roles.items())) or "none"
        how = ", ".join(f"{n} by {s}" for s, n in sorted(sources.items()))
        return (f"found {len(self.people)} people ({said}; roles {how or '-'}), "
                f"{len({r.trial for r in self.rows})} trials, {len(self.rows)} action pairs")


def expand_inputs(paths: Iterable[str | Path]) -> list[tuple[str, list[Path]]]:
    """``[(kind, files)]`` per argument: ``("csv", [file])`` or ``("mcap", files)`` (a
    directory is all ``*.mcap`` below it, one recording)."""
    out: list[tuple[str, list[Path]]] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            files = sorted(path.rglob("*.mcap"))
            if not files:
                raise InputError(f"{path}: directory holds no .mcap recordings")
            out.append(("mcap", files))
        elif not path.exists():
            raise InputError(f"{path}: no such file or directory")
        elif path.suffix.lower() == ".mcap":
            out.append(("mcap", [path]))
        elif path.suffix.lower() == ".csv":
            out.append(("csv", [path]))
        else:
            raise InputError(f"{path}: unknown input (expected .mcap recordings, a directory "
                             "of them, or a camera-shop interactions .csv)")
    if not out:
        raise InputError("no inputs given")
    return out


def read_inputs(paths: Iterable[str | Path], site: Site | str = "camera-shop", *,
                stops: StopLocations | None = None, tracks: str = "perception",
                progress: bool = False, on_damage: FileDamageHandler | None = None,
                yield_s: float | None = None,
                cues: Callable[[list[Path]], Iterable[Any]] | None = None) -> TrainingData:
    """Rows of every input, in argument order. MCAP recordings are turned into rows as
    :func:`netrobot.learning.episodes.rows_from_recording` does, with one stop model for
    all of them (``stops``, or fitted on all their stops); with several recordings, trial
    ids are prefixed ``<n>:`` so that interaction ids of different runs stay apart.
    ``site`` (a site, a shipped site's name or a site file) names the stop locations;
    ``tracks`` is the track source (the network's tracker; ``truth`` only for ablations);
    ``on_damage``: skip damaged chunks of recordings and report them to it (else they
    raise); ``yield_s`` is the row builder's yield duration (None: no yield rows).
    ``cues(files)``: more samples of those recordings (the gestures of their
    skeletons, as the gesture service publishes them) for the row builder, merged in by
    stamp."""
    from netrobot.learning.episodes import (
        add_samples,
        read_episode,
        rows_from_episode,
        segment_tracks,
    )
    from netrobot.learning.episodes import stops_by_role as stop_positions_of
    from netrobot.learning.rows import read_interactions_csv

    groups = expand_inputs(paths)
    files = [f for _, fs in groups for f in fs]
    episodes = {}
    n_mcap = sum(kind == "mcap" for kind, _ in groups)
    shop = None
    positions: dict[str, list[np.ndarray]] = {}
    people: list[Person] = []
    if n_mcap:
        shop = site if isinstance(site, Site) else load_site(site)
        for g, (kind, fs) in enumerate(groups):
            if kind == "mcap":
                episode = read_episode(fs, tracks=tracks, site=shop, progress=progress,
                                       on_damage=on_damage)
                people += episode.people
                if cues is not None:
                    add_samples(episode, cues([Path(f) for f in fs]))
                segment_tracks(episode)
                for role, xy in stop_positions_of(episode).items():
                    positions.setdefault(role, []).append(xy)
                episodes[g] = episode
        merged = {r: np.concatenate(v).reshape(-1, 2) for r, v in positions.items()}
        if stops is None:
            stops = StopLocations(shop.place_positions()).fit(merged)
    rows: list[ActionPair] = []
    for g, (kind, fs) in enumerate(groups):
        if kind == "csv":
            rows += read_interactions_csv(fs[0])
            continue
        got, _ = rows_from_episode(episodes[g], shop, stops=stops, yield_s=yield_s)
        if n_mcap > 1:
            got = [msgspec.structs.replace(r, trial=f"{g}:{r.trial}") for r in got]
        rows += got
    return TrainingData(rows, files, stops,
                        {r: np.concatenate(v).reshape(-1, 2) for r, v in positions.items()}
                        if n_mcap else None, shop, people)


__all__ = [
    "PREDICTORS",
    "UNASSIGNED",
    "InputError",
    "Prediction",
    "ShopkeeperModel",
    "TrainingData",
    "expand_inputs",
    "inputs_only",
    "make_labeler",
    "make_predictor",
    "read_inputs",
]
