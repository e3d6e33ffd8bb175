"""The reference paper's classifier: naive Bayes over term sets, weighted per feature group.

Section V.B of the paper scores a robot action a_j for a customer action whose feature
group f_i holds the terms v_i = {t_i1, ..., t_im} as

    a_NB = argmax_j  P(a_j) * prod_i ( prod_k P(t_ik appears in f_i | a_j) ) ^ w_i

with w_i the information gain ratio (IGR) of group i over the training examples.
:class:`WeightedNaiveBayes` is that formula, scikit-learn style, with these choices (the
paper does not spell them out):

* **Only terms that appear contribute** (as the formula is written): a Bernoulli model
  whose absent-term factors are left out. Absence is not evidence here, which matters for
  speech, where any one term is absent from almost every utterance.
* **Laplace smoothing** of each appearance probability over its two outcomes:
  P(t appears in f_i | a_j) = (n_ij(t) + alpha) / (N_j + 2 alpha), where n_ij(t) is the
  number of training examples of class j whose group i contains t and N_j the number of
  examples of class j. A term never seen with a_j keeps a small, class-size-aware mass
  instead of vetoing the class.
* **Terms never seen in training** (in that group, for any class) are ignored: they carry
  no information about any class, and scoring them with the smoothed factor would only
  penalise small classes by the length of the utterance.
* **The prior** is the training frequency N_j / N (every class in ``classes_`` was seen).
* **Log space**: log P(a_j) + sum_i w_i sum_k log P(t_ik | a_j); the product of hundreds of
  small factors underflows otherwise. ``predict_proba`` normalises these scores (softmax);
  with w_i != 1 they are a tempered, not a calibrated, posterior.
* **IGR of a set-valued group** (:func:`information_gain_ratio`), by default ``"group"``:
  the group's whole value (its frozenset of terms) is one discrete variable V, and
  IGR = (H(A) - H(A | V)) / H(V). This is the paper's wording taken literally: "a feature
  f_i" takes "the value v_i", and the weight is "the ratio between information gain and
  intrinsic value for each feature". The intrinsic value H(V) is what stops a group with
  nearly unique values (speech) from getting the top weight only for being unique. The
  alternative ``"term"`` treats each term's presence as a binary variable and averages
  their IGRs weighted by how often each term appears; it is offered for comparison.

``event_model`` (per group if a mapping) also offers ``"multinomial"``, P(t | a_j) =
(n_jt + alpha) / (T_j + alpha V_i) normalised over the group's vocabulary, and ``"bernoulli"``
(absent terms counted too). They are not the paper's: the present-only factor is not
normalised over terms, so a class with few examples scores about 1/3 per term and beats a
large class on long inputs; the improved predictor uses the multinomial where that hurts.

Everything is pure computation on in-memory features (see :mod:`netrobot.learning.features`).

**Saving without pickle**: ``to_config()`` (JSON-able: parameters, weights, vocabularies,
class labels via :func:`netrobot.learning.labels.encode_labels`) and ``to_arrays()``
(class counts and each group's
sparse count matrix as its CSR ``data``/``indices``/``indptr``, loadable with
``np.load(allow_pickle=False)``); ``WeightedNaiveBayes.from_arrays(config, arrays)`` rebuilds
exactly the same score tables, so its predictions are identical.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Hashable, Mapping, Sequence
from typing import Any, Literal

import numpy as np
from scipy import sparse

from netrobot.learning.features import Features
from netrobot.learning.labels import decode_labels, encode_labels

IgrMode = Literal["group", "term"]
EventModel = Literal["present", "multinomial", "bernoulli"]


def entropy(counts: Sequence[int] | np.ndarray) -> float:
    """Shannon entropy in bits of a distribution given by (non-negative) counts."""
    c = np.asarray(counts, dtype=float)
    c = c[c > 0]
    if c.size == 0:
        return 0.0
    p = c / c.sum()
    return float(-(p * np.log2(p)).sum())


def _igr_discrete(values: Sequence[Hashable], labels: Sequence[Hashable]) -> float:
    """Information gain ratio of one discrete variable about the labels (0 if constant)."""
    n = len(labels)
    if n == 0:
        return 0.0
    h_a = entropy(list(Counter(labels).values()))
    by_value: dict[Hashable, Counter[Hashable]] = {}
    for v, a in zip(values, labels, strict=True):
        by_value.setdefault(v, Counter())[a] += 1
    h_a_given_v = sum(sum(c.values()) / n * entropy(list(c.values())) for c in by_value.values())
    intrinsic = entropy([sum(c.values()) for c in by_value.values()])
    if intrinsic <= 0.0:
        return 0.0
    return max(0.0, h_a - h_a_given_v) / intrinsic


def information_gain_ratio(
    values: Sequence[frozenset[str]], labels: Sequence[Hashable], mode: IgrMode = "group"
) -> float:
    """IGR of one set-valued feature group about the labels, over these examples.

    ``"group"``: the whole term set is one discrete value (see the module docstring for why
    this is the default). ``"term"``: each term's presence (0/1) is a variable; the result is
    the mean of their IGRs weighted by document frequency.
    """
    if mode == "group":
        return _igr_discrete(list(values), labels)
    if mode != "term":
        raise ValueError(f"unknown IGR mode {mode!r}")
    df = Counter(t for v in values for t in v)
    if not df:
        return 0.0
    total = sum(df.values())
    return sum(
        n_t / total * _igr_discrete([t in v for v in values], labels) for t, n_t in df.items()
    )


def _sorted_classes(labels: Sequence[Hashable]) -> list[Hashable]:
    unique = list(dict.fromkeys(labels))
    try:
        return sorted(unique)  # type: ignore[type-var]
    except TypeError:  # mixed, unorderable labels: first appearance is still deterministic
        return unique


class WeightedNaiveBayes:
    """The paper's feature-group-weighted naive Bayes (module docstring has the details).

    ``weights``: ``"igr"`` (the paper), ``None`` (all 1: a plain naive Bayes), or a mapping
    group -> weight (groups not in it get 1). ``groups``: restrict to these groups (default:
    every group seen in training).
    """

    def __init__(
        self,
        *,
        alpha: float = 1.0,
        weights: Literal["igr"] | Mapping[str, float] | None = "igr",
        igr: IgrMode = "group",
        groups: Sequence[str] | None = None,
        event_model: EventModel | Mapping[str, EventModel] = "present",
        weight_scale: Mapping[str, float] | None = None,
    ) -> None:
        if alpha <= 0:
            raise ValueError("alpha must be > 0 (Laplace smoothing)")
        self.alpha = alpha
        self.weights = weights
        self.igr = igr
        self.groups = groups
        self.event_model = event_model
        self.weight_scale = dict(weight_scale or {})

    # -- fitting --------------------------------------------------------------------------

    def fit(self, X: Sequence[Features], y: Sequence[Hashable]) -> WeightedNaiveBayes:
        """Count class frequencies and per-class term appearances; compute the weights."""
        if len(X) != len(y):
            raise ValueError(f"{len(X)} feature rows but {len(y)} labels")
        if not X:
            raise ValueError("cannot fit on no examples")
        y = list(y)
        self.classes_ = _sorted_classes(y)
        index = {c: j for j, c in enumerate(self.classes_)}
        y_idx = np.fromiter((index[c] for c in y), dtype=np.int64, count=len(y))
        n_classes = len(self.classes_)
        self.class_count_ = np.bincount(y_idx, minlength=n_classes).astype(float)
        self.class_log_prior_ = np.log(self.class_count_ / self.class_count_.sum())
        seen = list(dict.fromkeys(g for f in X for g in f))
        self.groups_ = tuple(self.groups) if self.groups is not None else tuple(seen)

        onehot = sparse.csr_matrix(
            (np.ones(len(y)), (y_idx, np.arange(len(y)))), shape=(n_classes, len(y))
        )
        # Per group g, the score of class j for a row is
        #   const_g[j] + n_known * base_g[j] + sum over its known terms of bonus_g[j, t]
        # with bonus_g sparse (non-zero only where t was seen with class j): no dense
        # classes x vocabulary matrix is ever built.
        self.vocabulary_: dict[str, dict[str, int]] = {}
        self.term_count_: dict[str, sparse.csr_matrix] = {}
        self._score_parts: dict[str, tuple[np.ndarray, np.ndarray, sparse.csr_matrix]] = {}
        for g in self.groups_:
            vocab: dict[str, int] = {}
            for f in X:
                for t in sorted(f.get(g, ())):
                    vocab.setdefault(t, len(vocab))
            self.vocabulary_[g] = vocab
            counts = (onehot @ self._presence(X, g)).tocsr()
            self.term_count_[g] = counts
            self._score_parts[g] = self._parts(counts, len(vocab), self._event_model(g))
        self._index_bonuses()
        if self.weights == "igr":
            self.weights_ = {
                g: information_gain_ratio([f.get(g, frozenset()) for f in X], y, self.igr)
                for g in self.groups_
            }
        elif self.weights is None:
            self.weights_ = dict.fromkeys(self.groups_, 1.0)
        else:
            self.weights_ = {g: float(self.weights.get(g, 1.0)) for g in self.groups_}
        self.weights_ = {g: w * self.weight_scale.get(g, 1.0) for g, w in self.weights_.items()}
        return self

    def _parts(
        self, counts: sparse.csr_matrix, n_vocab: int, event_model: EventModel
    ) -> tuple[np.ndarray, np.ndarray, sparse.csr_matrix]:
        """(const, base, bonus) of one group for its event model."""
        a = self.alpha
        n_j = self.class_count_
        if event_model == "present":
            # log P(t | a_j) = log(a / (N_j + 2a)) + log(1 + n_jt / a)
            bonus = counts.astype(float)
            bonus.data = np.log1p(bonus.data / a)
            return np.zeros_like(n_j), np.log(a / (n_j + 2 * a)), bonus
        if event_model == "multinomial":
            # P(t | a_j) = (n_jt + a) / (T_j + a V): normalised over the group's vocabulary
            total = np.asarray(counts.sum(axis=1)).ravel()
            bonus = counts.astype(float)
            bonus.data = np.log1p(bonus.data / a)
            return np.zeros_like(n_j), np.log(a / (total + a * n_vocab)), bonus
        if event_model == "bernoulli":
            # present terms: log p - log(1 - p); every term of the vocabulary: log(1 - p)
            coo = counts.tocoo()
            c = coo.data.astype(float)
            nj = n_j[coo.row]
            log_absent_unseen = np.log((n_j + a) / (n_j + 2 * a))
            const = n_vocab * log_absent_unseen
            np.add.at(const, coo.row, np.log((nj - c + a) / (nj + a)))
            base = np.log(a / (n_j + a))
            odds = np.log((c + a) / (nj - c + a)) - base[coo.row]
            bonus = sparse.csr_matrix((odds, (coo.row, coo.col)), shape=counts.shape)
            return const, base, bonus
        raise ValueError(f"unknown event model {event_model!r}")

    def _index_bonuses(self) -> None:
        """Each group's bonus matrix term-major (CSR of vocabulary x classes) as plain arrays:
        a term's row is its non-zero class bonuses, which scoring gathers directly."""
        self._term_bonus: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for g, (_, _, bonus) in self._score_parts.items():
            t = bonus.T.tocsr()
            t.sort_indices()
            self._term_bonus[g] = (np.asarray(t.indptr), np.asarray(t.indices),
                                   np.asarray(t.data, dtype=np.float64))

    def _event_model(self, group: str) -> EventModel:
        if isinstance(self.event_model, str):
            return self.event_model
        return self.event_model.get(group, "present")

    def _presence(self, X: Sequence[Features], group: str) -> sparse.csr_matrix:
        """Rows x vocabulary 0/1 matrix of the known terms of ``group``."""
        vocab = self.vocabulary_[group]
        rows: list[int] = []
        cols: list[int] = []
        for i, f in enumerate(X):
            for t in sorted(f.get(group, ())):  # sorted: the same sums in every process
                j = vocab.get(t)
                if j is not None:
                    rows.append(i)
                    cols.append(j)
        return sparse.csr_matrix(
            (np.ones(len(rows)), (rows, cols)), shape=(len(X), len(vocab))
        )

    # -- serialisation without pickle -----------------------------------------------------

    def to_config(self) -> dict[str, Any]:
        """Parameters and what was learned that is not numeric arrays, JSON-able."""
        return {
            "kind": "WeightedNaiveBayes",
            "alpha": self.alpha,
            "weights": self.weights if self.weights in ("igr", None) else dict(self.weights),
            "igr": self.igr,
            "groups": None if self.groups is None else list(self.groups),
            "event_model": (self.event_model if isinstance(self.event_model, str)
                            else dict(self.event_model)),
            "weight_scale": dict(self.weight_scale),
            "groups_": list(self.groups_),
            "weights_": {g: float(w) for g, w in self.weights_.items()},
            "classes": encode_labels(self.classes_),
            "vocabulary": {g: _vocabulary_list(self.vocabulary_[g]) for g in self.groups_},
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        """``class_count`` and, per group (k-th of ``groups_``), ``group{k}.data|indices|indptr``
        of its (classes x vocabulary) CSR count matrix, stored as is."""
        out = {"class_count": self.class_count_.copy()}
        for k, g in enumerate(self.groups_):
            m = self.term_count_[g]
            out[f"group{k}.data"] = np.asarray(m.data, dtype=np.float64).copy()
            out[f"group{k}.indices"] = np.asarray(m.indices, dtype=np.int64).copy()
            out[f"group{k}.indptr"] = np.asarray(m.indptr, dtype=np.int64).copy()
        return out

    @classmethod
    def from_arrays(
        cls, config: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
    ) -> WeightedNaiveBayes:
        """A fitted model whose scores equal the saved one's exactly."""
        if config.get("kind") != "WeightedNaiveBayes":
            raise ValueError(f"not a WeightedNaiveBayes config: kind={config.get('kind')!r}")
        self = cls(alpha=float(config["alpha"]), weights=config["weights"], igr=config["igr"],
                   groups=config["groups"], event_model=config["event_model"],
                   weight_scale=config.get("weight_scale"))
        self.classes_ = decode_labels(config["classes"])
        self.class_count_ = np.asarray(arrays["class_count"], dtype=np.float64)
        if self.class_count_.shape != (len(self.classes_),):
            raise ValueError(f"{len(self.classes_)} classes but class_count "
                             f"{self.class_count_.shape}")
        self.class_log_prior_ = np.log(self.class_count_ / self.class_count_.sum())
        self.groups_ = tuple(config["groups_"])
        self.weights_ = {g: float(w) for g, w in config["weights_"].items()}
        self.vocabulary_ = {}
        self.term_count_ = {}
        self._score_parts = {}
        for k, g in enumerate(self.groups_):
            words = list(config["vocabulary"][g])
            self.vocabulary_[g] = {t: i for i, t in enumerate(words)}
            counts = sparse.csr_matrix(
                (np.asarray(arrays[f"group{k}.data"], dtype=np.float64),
                 np.asarray(arrays[f"group{k}.indices"]), np.asarray(arrays[f"group{k}.indptr"])),
                shape=(len(self.classes_), len(words)),
            )
            self.term_count_[g] = counts
            self._score_parts[g] = self._parts(counts, len(words), self._event_model(g))
        self._index_bonuses()
        return self

    # -- prediction -----------------------------------------------------------------------

    def joint_log_likelihood(self, X: Sequence[Features]) -> np.ndarray:
        """(n_rows, n_classes) array of log P(a_j) + sum_i w_i sum_k log P(t_ik | a_j).

        Row by row, each group's known terms gather their (sparse) per-class bonuses with one
        ``bincount``: a single online row costs microseconds (no sparse matrix is built per
        call), and a row's scores are the same bits alone or in a batch.
        """
        jll = np.tile(self.class_log_prior_, (len(X), 1))
        n_classes = len(self.classes_)
        for g in self.groups_:
            w = self.weights_[g]
            if w == 0.0:
                continue
            const, base, _ = self._score_parts[g]
            indptr, indices, data = self._term_bonus[g]
            vocab = self.vocabulary_[g]
            for i, f in enumerate(X):
                terms = [vocab[t] for t in sorted(f.get(g, ())) if t in vocab]
                group_ll = len(terms) * base + const
                if terms:
                    picks = np.concatenate([np.arange(indptr[t], indptr[t + 1]) for t in terms])
                    group_ll += np.bincount(indices[picks], weights=data[picks],
                                            minlength=n_classes)
                jll[i] += w * group_ll
        return jll

    def predict_log_proba(self, X: Sequence[Features]) -> np.ndarray:
        """Log of :meth:`predict_proba` (normalised scores, columns in ``classes_`` order)."""
        jll = self.joint_log_likelihood(X)
        top = jll.max(axis=1, keepdims=True)
        log_norm = top + np.log(np.exp(jll - top).sum(axis=1, keepdims=True))
        return jll - log_norm

    def predict_proba(self, X: Sequence[Features]) -> np.ndarray:
        """Scores normalised over classes (a tempered posterior when weights are not 1)."""
        return np.exp(self.predict_log_proba(X))

    def predict(self, X: Sequence[Features]) -> list[Hashable]:
        """The arg-max class per row (ties: the first in ``classes_`` order)."""
        jll = self.joint_log_likelihood(X)
        return [self.classes_[j] for j in jll.argmax(axis=1)]


def _vocabulary_list(vocabulary: Mapping[str, int]) -> list[str]:
    out = [""] * len(vocabulary)
    for term, i in vocabulary.items():
        out[i] = term
    return out


def log_appearance_probability(
    model: WeightedNaiveBayes, group: str, term: str, cls: Hashable
) -> float:
    """log P(term appears in group | cls) as the fitted model uses it (for inspection/tests);
    ``-inf``-free: an unseen pair gets the Laplace mass."""
    j = model.classes_.index(cls)
    col = model.vocabulary_[group].get(term)
    count = 0.0 if col is None else float(model.term_count_[group][j, col])
    return math.log((count + model.alpha) / (model.class_count_[j] + 2 * model.alpha))
