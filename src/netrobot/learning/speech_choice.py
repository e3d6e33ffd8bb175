"""What the robot says: the training utterance it expects to be most like the shopkeeper's.

The predictor gives a probability for every robot action (speech class x spatial target).
Saying the single most probable class's typical utterance throws the rest away: on the real
data the probability is spread over many small classes, and the most probable one is
often a junk class (which says nothing) or a near-singleton. Instead, like minimum Bayes
risk decoding, choose the utterance ``u`` maximising the expected similarity

    E[sim(u, actual)] = sum_c P(c | x) * mean_{rows r of class c} cos(u, v_r)
                      = u . (sum_c P(c | x) * centroid_c)

with the evaluation's utterance vectors (:class:`~netrobot.learning.similarity.
SpeechSimilarity`; a silent row is a zero vector, so classes that are often silent pull
little). Candidates are real training utterances (the ``per_class`` members nearest each
class's centroid), so every sentence the robot says was said by a shopkeeper and can be
traced to the classes that voted for it (:meth:`UtteranceChooser.explain`). The robot
stays silent when the actions that say nothing hold more than ``silence_threshold`` of
the probability.

Cost: fit is O(rows) (one sparse product); the (candidates x classes) matrix of expected
similarities is bounded by ``per_class`` x classes and computed once; a choice is one
matrix-vector product, done row by row so a row alone and in a batch give the same bits.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import sparse

from netrobot.learning.model_store import check_kind
from netrobot.learning.rows import NONE
from netrobot.learning.similarity import SpeechSimilarity, spoke

SILENCE_THRESHOLD = 0.9
"""Stay silent when P(silent action) exceeds this. Real data, grouped 5-fold, speech
similarity / speak accuracy by threshold: 0.5: 0.166 / 0.892, 0.8: 0.172 / 0.887, 0.9:
0.182 / 0.864, 0.95: 0.186 / 0.846, never silent: 0.182 / 0.814 (always speaking, the
majority's). 0.9 keeps most of the similarity and a clear margin in speak accuracy."""
PER_CLASS = 10
"""Candidate utterances kept per class (those nearest its centroid; real data, at 0.9:
3 -> 0.167, 5 -> 0.178, 10 -> 0.182, every training utterance 0.182)."""


class UtteranceChooser:
    """Expected-similarity choice of a training utterance (see the module docstring)."""

    def __init__(self, *, silence_threshold: float = SILENCE_THRESHOLD,
                 per_class: int = PER_CLASS) -> None:
        self.silence_threshold = silence_threshold
        self.per_class = per_class

    def fit(self, texts: Sequence[str], labels: Sequence[Hashable], classes: Sequence[Hashable],
            silent: Sequence[bool]) -> UtteranceChooser:
        """``texts``/``labels``: each training row's shopkeeper utterance and class;
        ``classes``: the predictor's class order; ``silent``: per class, says nothing."""
        index = {c: k for k, c in enumerate(classes)}
        lab = np.array([index[c] for c in labels], dtype=np.int64)
        n_classes = len(classes)
        vectors = SpeechSimilarity().fit(texts).transform(texts).tocsr()
        member = sparse.csr_matrix((np.ones(len(lab)), (lab, np.arange(len(lab)))),
                                   shape=(n_classes, len(lab)))
        counts = np.maximum(np.asarray(member.sum(axis=1)).ravel(), 1.0)
        centroids = (sparse.diags(1.0 / counts) @ member @ vectors).tocsr()
        central = np.asarray(vectors.multiply(centroids[lab]).sum(axis=1)).ravel()
        chosen: dict[str, int] = {}
        order = np.lexsort((np.arange(len(lab)), -central, lab))  # by class, most central first
        taken = np.zeros(n_classes, dtype=np.int64)
        for i in order:
            if spoke(texts[i]) and taken[lab[i]] < self.per_class:
                key = " ".join(texts[i].lower().split())
                if key not in chosen:
                    chosen[key] = int(i)
                    taken[lab[i]] += 1
        rows = sorted(chosen.values())
        self.texts_ = [texts[i] for i in rows]
        self.expected_ = (vectors[rows] @ centroids.T).toarray() if rows else np.zeros(
            (0, n_classes))
        self.silent_ = np.asarray(silent, dtype=bool)
        return self

    def choose(self, proba: np.ndarray) -> str:
        """The utterance for one row's class probabilities (``NONE``: stay silent)."""
        if not self.texts_ or float(proba[self.silent_].sum()) > self.silence_threshold:
            return NONE
        return self.texts_[int(np.argmax(self.expected_ @ proba))]

    def explain(self, proba: np.ndarray, top: int = 3) -> list[tuple[int, float]]:
        """The classes that contributed most to the chosen utterance: (class index, share
        of its expected similarity)."""
        text = self.choose(proba)
        if text == NONE:
            return []
        contrib = self.expected_[self.texts_.index(text)] * proba
        total = float(contrib.sum()) or 1.0
        best = np.argsort(-contrib, kind="stable")[:top]
        return [(int(c), float(contrib[c] / total)) for c in best]

    def to_config(self) -> dict[str, Any]:
        return {"kind": "UtteranceChooser", "silence_threshold": self.silence_threshold,
                "per_class": self.per_class}

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"texts": np.array(self.texts_, dtype=str), "expected": self.expected_.copy(),
                "silent": self.silent_.astype(np.int8)}

    @classmethod
    def from_arrays(cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
                    ) -> UtteranceChooser:
        check_kind(config, "UtteranceChooser")
        self = cls(silence_threshold=float(config["silence_threshold"]),
                   per_class=int(config["per_class"]))
        self.texts_ = [str(t) for t in arrays["texts"]]
        self.expected_ = np.asarray(arrays["expected"], dtype=np.float64)
        self.silent_ = np.asarray(arrays["silent"]).astype(bool)
        if self.expected_.shape != (len(self.texts_), len(self.silent_)):
            raise ValueError(f"expected similarities {self.expected_.shape} do not fit "
                             f"{len(self.texts_)} utterances x {len(self.silent_)} classes")
        return self
