"""Shopkeeper utterances -> speech clusters, each with one typical utterance (paper IV.B).

Recognised speech is noisy (about half the utterances have errors), so the robot does not
replay what it heard: utterances are clustered and each cluster speaks its *typical*
utterance, the member most similar to the others on the actual strings, which is the one
least likely to carry a recognition error.

Pipeline of :meth:`UtteranceClusterer.fit`:

1. vectors from :class:`~netrobot.learning.text.SpeechVectorizer` (or given);
2. average linkage on cosine distance (scipy) over the *distinct* vectors (so repeats of one
   wording do not make a cluster by themselves; ``min_cluster_size`` counts distinct
   wordings), then the hybrid dynamic tree cut
   (:func:`~netrobot.learning.treecut.cutree_hybrid`); a wording the cut leaves alone but
   that was said at least ``min_cluster_size`` times is a cluster of its own;
3. per cluster, the similarity matrix of its strings by normalised Levenshtein similarity
   (``rapidfuzz``, lowercased, punctuation stripped): the typical utterance is the member
   with the greatest mean similarity to the others, and the mean off-diagonal similarity is
   the cluster's *cohesion*;
4. **junk**: a cluster is junk when its cohesion is below ``junk_similarity`` (its members
   are grouped by a few shared words but do not say the same thing, like the authors'
   BAD clusters); objects the tree cut leaves unassigned, and utterances without words,
   get the label :data:`UNASSIGNED` and are junk too.

Scale: linkage needs the O(n^2) distance matrix, so at most ``max_fit_samples`` utterances
(default 4000, 64 MB of distances) are clustered. Beyond that, a seeded uniform sample of
the *rows* is clustered (frequent utterances, the ones a robot needs, are all but certain to
be drawn) and every other row is assigned like :meth:`predict` does, in chunks. Memory is
then O(n) plus the fixed sample, about 120k utterances at 100x the corpus.

:meth:`predict` gives a new utterance the cluster of the nearest centroid (cosine) if it is
within ``max_distance_`` (by default the 95th percentile of the fitted members' distances
to their own centroid), else :data:`UNASSIGNED`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from rapidfuzz import process, utils
from rapidfuzz.distance import Levenshtein
from scipy.cluster.hierarchy import linkage
from scipy.spatial.distance import pdist

from netrobot.learning.text import SpeechVectorizer
from netrobot.learning.treecut import cutree_hybrid

UNASSIGNED = -1
"""Label of an utterance in no cluster (tree-cut leftovers, no words, too far to predict)."""

_CHUNK = 4096


def string_similarity(texts: Sequence[str]) -> np.ndarray:
    """(m, m) normalised Levenshtein similarity in [0, 1] of lowercased, depunctuated strings."""
    return process.cdist(
        list(texts),
        list(texts),
        scorer=Levenshtein.normalized_similarity,
        processor=utils.default_process,
        dtype=np.float64,
        workers=1,
    )


def typical_index(texts: Sequence[str]) -> tuple[int, float]:
    """Index of the member most similar to the others, and the cluster's mean similarity."""
    m = len(texts)
    if m == 1:
        return 0, 1.0
    s = string_similarity(texts)
    np.fill_diagonal(s, 0.0)
    mean_to_others = s.sum(axis=1) / (m - 1)
    return int(np.argmax(mean_to_others)), float(mean_to_others.mean())


class UtteranceClusterer:
    """Cluster utterance strings; fitted ``labels_`` (n,) int64 with :data:`UNASSIGNED` = -1.

    Hyperparameters: ``min_cluster_size``, ``deep_split`` and ``cut_height`` (cosine
    distance, None = the tree cut's default) go to the dynamic tree cut, whose PAM stage is
    on if ``pam_stage``; ``junk_similarity`` is the cohesion below which a cluster is junk;
    ``predict_max_distance`` (cosine) overrides the learned ``max_distance_``;
    ``max_typical_members`` caps the strings compared per cluster (the similarity matrix is
    quadratic).

    Defaults: ``min_cluster_size=5`` and PAM on, chosen on the simulator, whose utterances
    carry true intents (``python bench/learning.py`` reports ``utterance_ami``), and
    ``context_weight=0``: the shopkeeper's words alone. Joining the customer turn
    (``context_weight=1``) raises the AMI, but it also merges the answers to one question
    about different products (every price answers "how much is this"), and splits one answer
    by the question's paraphrase; the robot then answers with another product's price. Right
    product and attribute in answers to held-out questions (``python bench/answers.py``):
    1.0 with words alone vs 0.945 with the turn (``turn_context_rate``), at the price of the
    AMI (``python bench/learning.py``: 0.659 vs 0.711).
    """

    def __init__(
        self,
        *,
        vectorizer: SpeechVectorizer | None = None,
        min_cluster_size: int = 5,
        deep_split: int = 2,
        cut_height: float | None = None,
        pam_stage: bool = True,
        junk_similarity: float = 0.3,
        predict_max_distance: float | None = None,
        max_fit_samples: int = 4000,
        max_typical_members: int = 300,
        context_weight: float = 0.0,
        random_state: int = 0,
    ) -> None:
        self.vectorizer = vectorizer
        self.min_cluster_size = min_cluster_size
        self.deep_split = deep_split
        self.cut_height = cut_height
        self.pam_stage = pam_stage
        self.junk_similarity = junk_similarity
        self.predict_max_distance = predict_max_distance
        self.max_fit_samples = max_fit_samples
        self.max_typical_members = max_typical_members
        self.context_weight = context_weight
        self.random_state = random_state

    # -- fitting --------------------------------------------------------------------------
    def fit(self, texts: Sequence[str], vectors: np.ndarray | None = None,
            context: Sequence[str] | None = None) -> UtteranceClusterer:
        """Cluster ``texts``; ``vectors`` (n, d), if given, are used instead of vectorising.

        Without ``vectors``, ``vectorizer`` (fitted or not; unfitted ones are fitted on
        ``texts``) or a default :class:`SpeechVectorizer` makes them. ``context`` (n,), the
        customer utterance each one answers, joins the vector with ``context_weight``:
        paraphrases that share no words ("have a nice day", "thanks for coming") answer the
        same kind of customer turn, so they fall into one speech element (``utterance_ami`` of
        ``bench/learning.py``; ``context_weight=0`` compares with the words alone).
        """
        texts = list(texts)
        n = len(texts)
        self.context_vectorizer_: SpeechVectorizer | None = None
        self._fit_context: list[str] | None = None
        if context is not None and vectors is None:
            context = list(context)
            if len(context) != n:
                raise ValueError(f"{len(context)} contexts for {n} texts")
            if self.context_weight > 0:
                self.context_vectorizer_ = SpeechVectorizer(random_state=self.random_state)
                self.context_vectorizer_.fit(context)
                self._fit_context = context
        if vectors is not None:
            vectors = np.asarray(vectors, dtype=np.float64)
            if vectors.shape[0] != n:
                raise ValueError(f"{vectors.shape[0]} vectors for {n} texts")
        self.vectorizer_ = self._fitted_vectorizer(texts) if vectors is None else self.vectorizer
        rng = np.random.default_rng(self.random_state)
        fit_idx = np.arange(n)
        if n > self.max_fit_samples:
            fit_idx = np.sort(rng.choice(n, self.max_fit_samples, replace=False))
        x_fit = (
            vectors[fit_idx] if vectors is not None else self._vectors(
                [texts[i] for i in fit_idx], self._context_of(fit_idx))
        )
        fit_labels = self._tree_labels(x_fit)
        self._summarise(texts, fit_idx, x_fit, fit_labels, rng)

        labels = np.full(n, UNASSIGNED, dtype=np.int64)
        labels[fit_idx] = fit_labels
        rest = np.setdiff1d(np.arange(n), fit_idx)
        for start in range(0, rest.size, _CHUNK):
            idx = rest[start : start + _CHUNK]
            x = vectors[idx] if vectors is not None else self._vectors(
                [texts[i] for i in idx], self._context_of(idx))
            labels[idx] = self.predict_vectors(x)
        self.labels_ = labels
        self._fit_context = None
        self.n_fit_samples_ = int(fit_idx.size)
        return self

    def _fitted_vectorizer(self, texts: list[str]) -> SpeechVectorizer:
        vec = (
            self.vectorizer
            if self.vectorizer is not None
            else SpeechVectorizer(random_state=self.random_state)
        )
        if not hasattr(vec, "components_"):
            vec.fit(texts)
        return vec

    def _context_of(self, idx: np.ndarray) -> list[str] | None:
        return None if self._fit_context is None else [self._fit_context[i] for i in idx]

    def _vectors(self, texts: list[str], context: list[str] | None = None) -> np.ndarray:
        if self.vectorizer_ is None:
            raise RuntimeError("no vectorizer: fitted on vectors, so pass vectors to predict")
        words = self.vectorizer_.transform(texts)
        if self.context_vectorizer_ is None:
            return words
        turn = (self.context_vectorizer_.transform(context) if context is not None
                else np.zeros((len(texts), self.context_vectorizer_.n_components_)))
        x = np.hstack([words, self.context_weight * turn])
        norm = np.linalg.norm(x, axis=1, keepdims=True)
        x = np.divide(x, norm, out=np.zeros_like(x), where=norm > 0)
        x[np.linalg.norm(words, axis=1) == 0] = 0.0  # no words: nothing said, whatever the turn
        return x

    def _tree_labels(self, x: np.ndarray) -> np.ndarray:
        """Tree-cut labels 0..K-1 (UNASSIGNED for leftovers and zero vectors)."""
        labels = np.full(x.shape[0], UNASSIGNED, dtype=np.int64)
        live = np.flatnonzero(np.linalg.norm(x, axis=1) > 0)
        if live.size == 0:
            return labels
        # one leaf per distinct vector: repeats of a frequent (possibly misrecognised)
        # wording would otherwise form a tight cluster of their own
        uniq, inverse = np.unique(x[live], axis=0, return_inverse=True)
        inverse = inverse.ravel()
        cut = np.zeros(uniq.shape[0], dtype=np.int64)
        if uniq.shape[0] >= 2:
            d = np.clip(pdist(uniq, "cosine"), 0.0, 2.0)
            cut = cutree_hybrid(
                linkage(d, "average"),
                min_cluster_size=self.min_cluster_size,
                deep_split=self.deep_split,
                cut_height=self.cut_height,
                distances=d if self.pam_stage else None,
                pam_stage=self.pam_stage,
            )
        # a wording left alone by the cut but said often enough is a cluster by itself
        repeats = np.bincount(inverse, minlength=uniq.shape[0])
        alone = np.flatnonzero((cut == 0) & (repeats >= self.min_cluster_size))
        cut[alone] = cut.max() + 1 + np.arange(alone.size)
        row_cut = cut[inverse]
        # relabel 0..K-1 by number of rows, largest first (ties: first appearance)
        ids = [c for c in dict.fromkeys(row_cut.tolist()) if c != 0]
        sizes = {c: int((row_cut == c).sum()) for c in ids}
        order = sorted(ids, key=lambda c: -sizes[c])
        remap = np.full(int(cut.max()) + 1, UNASSIGNED, dtype=np.int64)
        remap[order] = np.arange(len(order))
        labels[live] = remap[row_cut]
        return labels

    def _summarise(
        self,
        texts: list[str],
        fit_idx: np.ndarray,
        x: np.ndarray,
        labels: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        k = int(labels.max()) + 1
        dim = x.shape[1]
        centroids = np.zeros((k, dim))
        typical: list[str] = []
        cohesion = np.zeros(k)
        sizes = np.zeros(k, dtype=np.int64)
        dists: list[np.ndarray] = []
        for c in range(k):
            rows = np.flatnonzero(labels == c)
            sizes[c] = rows.size
            mean = x[rows].mean(axis=0)
            centroids[c] = mean / max(np.linalg.norm(mean), 1e-12)
            dists.append(1.0 - x[rows] @ centroids[c])
            if rows.size > self.max_typical_members:
                rows = np.sort(rng.choice(rows, self.max_typical_members, replace=False))
            members = [texts[i] for i in fit_idx[rows]]
            best, cohesion[c] = typical_index(members)
            typical.append(members[best])
        self.n_clusters_ = k
        self.centroids_ = centroids
        self.typical_ = typical
        self.cohesion_ = cohesion
        self.junk_ = cohesion < self.junk_similarity
        self.sizes_ = sizes
        if self.predict_max_distance is not None:
            self.max_distance_ = float(self.predict_max_distance)
        else:
            all_d = np.concatenate(dists) if dists else np.zeros(0)
            self.max_distance_ = float(np.quantile(all_d, 0.95)) if all_d.size else 0.0

    # -- prediction -----------------------------------------------------------------------
    def predict(self, texts: Sequence[str], context: Sequence[str] | None = None) -> np.ndarray:
        """Cluster labels (n,) int64 of new utterances; UNASSIGNED if none is near enough.
        ``context``: the customer utterances they answer, when known (see :meth:`fit`)."""
        texts = list(texts)
        turns = None if context is None else list(context)
        out = np.full(len(texts), UNASSIGNED, dtype=np.int64)
        for start in range(0, len(texts), _CHUNK):
            out[start : start + _CHUNK] = self.predict_vectors(self._vectors(
                texts[start : start + _CHUNK],
                None if turns is None else turns[start : start + _CHUNK]))
        return out

    def predict_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Labels (n,) int64 for vectors (n, d) in the vectorizer's space."""
        x = np.asarray(vectors, dtype=np.float64)
        if x.shape[0] == 0 or self.n_clusters_ == 0:
            return np.full(x.shape[0], UNASSIGNED, dtype=np.int64)
        sim = x @ self.centroids_.T
        best = np.argmax(sim, axis=1)
        dist = 1.0 - sim[np.arange(x.shape[0]), best]
        ok = (np.linalg.norm(x, axis=1) > 0) & (dist <= self.max_distance_ + 1e-12)
        return np.where(ok, best, UNASSIGNED).astype(np.int64)

    def junk_mask(self, labels: np.ndarray) -> np.ndarray:
        """True where a label is UNASSIGNED or a junk cluster: speech not to be reproduced."""
        labels = np.asarray(labels, dtype=np.int64)
        out = labels == UNASSIGNED
        assigned = ~out
        out[assigned] = self.junk_[labels[assigned]]
        return out

    def typical_utterance(self, label: int) -> str | None:
        """The string the robot says for a cluster; None for UNASSIGNED or junk."""
        if label == UNASSIGNED or self.junk_[label]:
            return None
        return self.typical_[label]

    # -- serialisation without pickle -----------------------------------------------------
    def to_config(self) -> dict[str, Any]:
        """Hyperparameters and per-cluster strings, JSON-able; numbers in :meth:`to_arrays`."""
        return {
            "kind": "UtteranceClusterer",
            "params": {
                "min_cluster_size": self.min_cluster_size,
                "deep_split": self.deep_split,
                "cut_height": self.cut_height,
                "pam_stage": self.pam_stage,
                "junk_similarity": self.junk_similarity,
                "predict_max_distance": self.predict_max_distance,
                "max_fit_samples": self.max_fit_samples,
                "max_typical_members": self.max_typical_members,
                "context_weight": self.context_weight,
                "random_state": self.random_state,
            },
            "vectorizer": None if self.vectorizer_ is None else self.vectorizer_.to_config(),
            "context_vectorizer": (None if self.context_vectorizer_ is None
                                   else self.context_vectorizer_.to_config()),
            "typical": list(self.typical_),
            "max_distance": self.max_distance_,
            "n_fit_samples": self.n_fit_samples_,
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Centroids (K, d), junk flags, cohesion, sizes, and the vectorizer's arrays."""
        arrays = {
            "centroids": self.centroids_.copy(),
            "junk": self.junk_.copy(),
            "cohesion": self.cohesion_.copy(),
            "sizes": self.sizes_.copy(),
        }
        if self.vectorizer_ is not None:
            arrays.update({f"vectorizer.{k}": v for k, v in self.vectorizer_.to_arrays().items()})
        if self.context_vectorizer_ is not None:
            arrays.update({f"context_vectorizer.{k}": v
                           for k, v in self.context_vectorizer_.to_arrays().items()})
        return arrays

    @classmethod
    def from_arrays(
        cls, config: dict[str, Any], arrays: dict[str, np.ndarray]
    ) -> UtteranceClusterer:
        """A fitted clusterer predicting exactly as the saved one (``labels_`` not kept)."""
        if config.get("kind") != "UtteranceClusterer":
            raise ValueError(f"not an UtteranceClusterer config: kind={config.get('kind')!r}")
        self = cls(**config["params"])
        vec_cfg = config["vectorizer"]
        self.vectorizer_ = (
            None
            if vec_cfg is None
            else SpeechVectorizer.from_arrays(
                vec_cfg,
                {k.split(".", 1)[1]: v for k, v in arrays.items() if k.startswith("vectorizer.")},
            )
        )
        ctx_cfg = config.get("context_vectorizer")
        self.context_vectorizer_ = (
            None if ctx_cfg is None else SpeechVectorizer.from_arrays(ctx_cfg, {
                k.split(".", 1)[1]: v for k, v in arrays.items()
                if k.startswith("context_vectorizer.")}))
        self.centroids_ = np.asarray(arrays["centroids"], dtype=np.float64)
        self.junk_ = np.asarray(arrays["junk"], dtype=bool)
        self.cohesion_ = np.asarray(arrays["cohesion"], dtype=np.float64)
        self.sizes_ = np.asarray(arrays["sizes"], dtype=np.int64)
        self.typical_ = list(config["typical"])
        self.n_clusters_ = self.centroids_.shape[0]
        self.max_distance_ = float(config["max_distance"])
        self.n_fit_samples_ = int(config["n_fit_samples"])
        if len(self.typical_) != self.n_clusters_:
            raise ValueError(
                f"{len(self.typical_)} typical utterances for {self.n_clusters_} clusters"
            )
        return self
