"""Feature groups -> sparse vectors, the input of the improved predictor's linear heads."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import sparse

from netrobot.learning.features import TEXT_GROUPS, Features
from netrobot.learning.model_store import check_kind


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
        check_kind(config, "TermEncoder")
        self = cls(config["groups"])
        self.vocabulary_ = {g: list(config["vocabulary"][g]) for g in self.groups}
        self.idf_ = {g: np.asarray(arrays[f"idf{k}"], dtype=np.float64)
                     for k, g in enumerate(self.groups) if g in TEXT_GROUPS}
        self._index()
        return self
