"""k-nearest-neighbour medoid retrieval: the speech baseline the improved model must beat.

For a customer action, take the ``k`` training customer actions most like it (cosine over
the same encoded inputs the improved model sees: state, customer speech and the history
groups, :class:`~netrobot.learning.encoding.TermEncoder`), and answer with the response
among theirs that is most like the others (the medoid, by the evaluation's own utterance
similarity, :class:`~netrobot.learning.similarity.SpeechSimilarity`; silence is like nothing,
so it is chosen only when every neighbour was silent). The robot says that training
utterance verbatim.

Why a medoid rather than the single nearest neighbour: recognised speech is noisy and one
neighbour's answer often is an idiosyncratic or misrecognised one; what several similar
situations were answered with in common is the safer copy. Every choice is traceable: the
neighbours and the medoid are training rows (:meth:`KnnMedoidRetrieval.neighbours`).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
from scipy import sparse
from sklearn.preprocessing import normalize

from netrobot.learning.encoding import TermEncoder
from netrobot.learning.features import BASE_GROUPS, HISTORY_GROUPS, extract_features
from netrobot.learning.rows import ActionPair
from netrobot.learning.similarity import SpeechSimilarity

KNN_K = 20
"""Neighbours of :class:`KnnMedoidRetrieval`: its best on the real data (grouped 5-fold,
speech similarity by k: 5: 0.115, 10: 0.130, 20: 0.136, 40: 0.134, 80: 0.133)."""
_CHUNK = 512


def top_k(queries: sparse.csr_matrix, index: sparse.csr_matrix, k: int) -> np.ndarray:
    """(n_queries, min(k, n_index)) indices of the most cosine-similar index rows, most
    similar first; ties: the earlier row. Rows must be L2-normalised. Chunked, so memory is
    O(chunk x n_index), never O(n_queries x n_index)."""
    k = min(k, index.shape[0])
    out = np.zeros((queries.shape[0], k), dtype=np.int64)
    for start in range(0, queries.shape[0], _CHUNK):
        sims = (queries[start:start + _CHUNK] @ index.T).toarray()
        # stable sort on -sim: equal similarities keep index order
        order = np.argsort(-sims, axis=1, kind="stable")[:, :k]
        out[start:start + _CHUNK] = order
    return out


def medoid(vectors: sparse.csr_matrix) -> int:
    """Index of the member most similar to the others (sum of cosines; a silent member is a
    zero vector, like nothing); ties: the first (the nearest neighbour)."""
    g = (vectors @ vectors.T).toarray()
    np.fill_diagonal(g, 0.0)
    return int(np.argmax(g.sum(axis=1)))


class KnnMedoidRetrieval:
    """Answers with the medoid of the responses to the ``k`` most similar training customer
    actions (see the module docstring). ``predict`` gives that row's label,
    ``predict_utterances`` its utterance."""

    def __init__(self, k: int = KNN_K,
                 groups: Sequence[str] = (*BASE_GROUPS, *HISTORY_GROUPS)) -> None:
        self.k = k
        self.groups = tuple(groups)

    def fit(self, rows: Sequence[ActionPair], y: Sequence[Hashable]) -> KnnMedoidRetrieval:
        feats = extract_features(rows, history=True)
        self.encoder_ = TermEncoder(self.groups).fit(feats)
        self.inputs_ = normalize(self.encoder_.transform(feats))
        self.labels_ = list(y)
        self.texts_ = [r.shopkeeper_speech for r in rows]
        self.similarity_ = SpeechSimilarity().fit(self.texts_)
        self.responses_ = self.similarity_.transform(self.texts_).tocsr()
        return self

    def neighbours(self, rows: Sequence[ActionPair]) -> np.ndarray:
        """(n, k) training-row indices of each row's nearest customer actions."""
        queries = normalize(self.encoder_.transform(extract_features(rows, history=True)))
        return top_k(queries, self.inputs_, self.k)

    def choices(self, rows: Sequence[ActionPair]) -> list[int]:
        """The training row whose response each row gets."""
        out = []
        for near in self.neighbours(rows):
            out.append(int(near[medoid(self.responses_[near])]))
        return out

    def predict(self, rows: Sequence[ActionPair]) -> list[Hashable]:
        return [self.labels_[i] for i in self.choices(rows)]

    def predict_utterances(self, rows: Sequence[ActionPair]) -> list[str]:
        return [self.texts_[i] for i in self.choices(rows)]
