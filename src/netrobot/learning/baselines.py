"""Baselines the improved predictor is measured against: the majority response, the paper's
weighted naive Bayes (kept faithful), and nearest-neighbour retrieval of a training response.

All are ``fit(rows, y)`` / ``predict(rows)`` on :class:`~netrobot.learning.rows.ActionPair`
rows, as :func:`netrobot.learning.evaluation.cross_validate` needs.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import sparse

from netrobot.learning.features import BASE_GROUPS, extract_features, speech_terms
from netrobot.learning.labels import ResponseLabel, decode_labels, encode_labels
from netrobot.learning.model_store import check_kind, prefixed, unprefixed
from netrobot.learning.naive_bayes import IgrMode, WeightedNaiveBayes
from netrobot.learning.rows import NONE, ActionPair


class MajorityPredictor:
    """The majority answer for every row: the floor any model must beat.

    For robot actions, element by element (the most frequent joint action is silence on
    the real data, though the shopkeeper speaks in 4 rows out of 5): the most frequent
    spatial target; speak if the shopkeeper spoke in most rows, then the most frequent
    speech class, else silence. Other labels: the most frequent one.
    """

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> MajorityPredictor:
        labels = list(y)
        self.label_ = Counter(labels).most_common(1)[0][0]
        self.utterance_: str | None = None
        if all(isinstance(a, ResponseLabel) for a in labels):
            spatial = Counter(a.spatial for a in labels).most_common(1)[0][0]
            spoken = [a.speech for a in labels if a.speech != NONE]
            speaks = 2 * len(spoken) > len(labels)
            speech = Counter(spoken).most_common(1)[0][0] if speaks else NONE
            self.label_ = ResponseLabel(speech, *spatial)
            said = [r.shopkeeper_speech for r in rows if r.shopkeeper_speech != NONE]
            self.utterance_ = Counter(said).most_common(1)[0][0] if speaks and said else NONE
        return self

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        return [self.label_] * len(rows)

    def predict_utterances(self, rows: Sequence[ActionPair]) -> list[str | None]:
        """The most frequent training utterance when the shopkeeper mostly spoke (its
        class's words may be a junk cluster's silence); None: the class's words."""
        return [getattr(self, "utterance_", None)] * len(rows)

    def to_config(self) -> dict[str, Any]:
        return {"kind": "MajorityPredictor", "label": encode_labels([self.label_]),
                "utterance": getattr(self, "utterance_", None)}

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {}

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> MajorityPredictor:
        del arrays
        check_kind(config, "MajorityPredictor")
        self = cls()
        (self.label_,) = decode_labels(config["label"])
        self.utterance_ = config.get("utterance")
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
        return prefixed("model.", self.model_.to_arrays())

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> FaithfulPredictor:
        check_kind(config, "FaithfulPredictor")
        self = cls(alpha=float(config["alpha"]), igr=config["igr"])
        self.model_ = WeightedNaiveBayes.from_arrays(config["model"], unprefixed("model.", arrays))
        self.classes_ = self.model_.classes_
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
        self.texts_ = [r.shopkeeper_speech for r in rows]
        self._build_index([spatial_key(r) for r in rows])
        return self

    def _build_index(self, keys: Sequence[tuple[str, ...]]) -> None:
        self.keys_ = [tuple(k) for k in keys]
        self.index_: list[dict[tuple[str, ...], list[int]]] = [{}, {}, {}]
        for i, key in enumerate(self.keys_):
            for level, k in enumerate((key, key[:3], ())):
                self.index_[level].setdefault(k, []).append(i)

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        return [self.labels_[i] for i in self.choices(rows)]

    def predict_utterances(self, rows: Sequence[ActionPair]) -> list[str]:
        """The retrieved response's own words (a retrieval says what was said)."""
        return [self.texts_[i] for i in self.choices(rows)]

    def choices(self, rows: Sequence[ActionPair]) -> list[int]:
        """The training row whose response each row gets."""
        queries = self.vectorizer_.transform([r.customer_speech for r in rows])
        out: list[int] = []
        for i, r in enumerate(rows):
            for level in range(3):
                candidates = self.index_[level].get(spatial_key(r, level))
                if candidates:
                    break
            assert candidates  # level 2 (the empty key) holds every training row
            sims = (self.matrix_[candidates] @ queries[i].T).toarray().ravel()
            out.append(candidates[int(np.argmax(sims))])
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
                "keys": np.array(self.keys_, dtype=str).reshape(len(self.keys_), 6),
                "texts": np.array(self.texts_, dtype=str)}

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> NearestNeighbourRetrieval:
        from sklearn.feature_extraction.text import TfidfVectorizer

        check_kind(config, "NearestNeighbourRetrieval")
        self = cls()
        words = list(config["vocabulary"])
        self.vectorizer_ = TfidfVectorizer(
            analyzer=_speech_analyzer, vocabulary={t: i for i, t in enumerate(words)})
        self.vectorizer_.idf_ = np.asarray(arrays["idf"], dtype=np.float64)
        self.labels_ = decode_labels(config["labels"])
        self.texts_ = [str(t) for t in arrays["texts"]] if "texts" in arrays else [
            NONE] * len(self.labels_)
        self.matrix_ = sparse.csr_matrix(
            (arrays["matrix.data"], arrays["matrix.indices"], arrays["matrix.indptr"]),
            shape=(len(self.labels_), len(words)))
        self._build_index([tuple(str(x) for x in k) for k in arrays["keys"]])
        return self


def _speech_analyzer(text: str) -> list[str]:
    return sorted(speech_terms(text))
