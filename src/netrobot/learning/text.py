"""Speech as vectors: the reference paper's F_speech (section III.C).

An utterance goes through lowercasing, tokenising, stopword removal, a Porter stemmer and word
1-2-grams, then TF-IDF and LSA (truncated SVD to about 350 dimensions) and an L2 normalisation,
so that cosine similarity is a plain dot product. The fitted state is a vocabulary, an IDF
vector and the SVD components, so it is saved as arrays and a JSON-able config, never pickled.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from sklearn.decomposition import TruncatedSVD
from sklearn.feature_extraction.text import ENGLISH_STOP_WORDS, TfidfVectorizer
from sklearn.preprocessing import normalize

from netrobot.learning.features import stem

NONE = "NONE"
"""The dataset's "no speech" value: it (and the empty string) becomes a zero vector."""

_TOKEN = re.compile(r"[a-z0-9]+")
_APOSTROPHE = re.compile(r"['’`]")


def tokens(text: str, *, stopword_fallback: bool = True) -> list[str]:
    """Lowercased, stemmed word tokens of one utterance, stopwords removed.

    Apostrophes are dropped before tokenising ("it's" -> "its") so contractions stay one
    token. With ``stopword_fallback``, an utterance made only of stopwords ("here you are")
    keeps its stemmed stopwords instead of vanishing into a zero vector.
    """
    if not text or text == NONE:
        return []
    words = _TOKEN.findall(_APOSTROPHE.sub("", text.lower()))
    kept = [w for w in words if w not in ENGLISH_STOP_WORDS]
    if not kept and stopword_fallback:
        kept = words
    return [stem(w) for w in kept]  # cached: a corpus repeats its words


def ngrams(toks: Sequence[str], ngram_range: tuple[int, int]) -> list[str]:
    """Word n-grams of the tokens, joined by one space, shortest first."""
    lo, hi = ngram_range
    return [" ".join(toks[i : i + n]) for n in range(lo, hi + 1) for i in range(len(toks) - n + 1)]


class SpeechVectorizer:
    """Utterance strings -> L2-normalised LSA vectors (n_samples, n_components_) float64.

    ``max_components`` caps the LSA size (the paper: about 350); the fitted size is
    ``min(max_components, n_features - 1, n_docs - 1)`` because a truncated SVD cannot keep
    more (``n_docs`` counts the SVD's documents). ``max_svd_docs`` bounds the memory of the
    SVD fit on a large corpus: the IDF is learned on every document, the SVD on a seeded
    sample of that many.
    """

    def __init__(
        self,
        *,
        ngram_range: tuple[int, int] = (1, 2),
        max_components: int = 350,
        stopword_fallback: bool = True,
        max_svd_docs: int | None = 20_000,
        random_state: int = 0,
    ) -> None:
        self.ngram_range = ngram_range
        self.max_components = max_components
        self.stopword_fallback = stopword_fallback
        self.max_svd_docs = max_svd_docs
        self.random_state = random_state

    # -- analysis -------------------------------------------------------------------------
    def analyze(self, text: str) -> list[str]:
        """The terms one utterance contributes to the TF-IDF matrix."""
        toks = tokens(text, stopword_fallback=self.stopword_fallback)
        return ngrams(toks, tuple(self.ngram_range))  # type: ignore[arg-type]

    def _make_tfidf(self, vocabulary: dict[str, int] | None = None) -> TfidfVectorizer:
        return TfidfVectorizer(analyzer=self.analyze, vocabulary=vocabulary, dtype=np.float64)

    # -- estimator API --------------------------------------------------------------------
    def fit(self, texts: Iterable[str]) -> SpeechVectorizer:
        """Learn the vocabulary, IDF and LSA basis from utterances (NONE / empty allowed)."""
        docs = list(texts)
        if not any(self.analyze(t) for t in docs):
            raise ValueError("SpeechVectorizer.fit: no utterance has any word; pass real speech")
        tfidf = self._make_tfidf()
        x = tfidf.fit_transform(docs)
        n_docs, n_features = x.shape
        sample = x
        if self.max_svd_docs is not None and n_docs > self.max_svd_docs:
            rng = np.random.default_rng(self.random_state)
            sample = x[np.sort(rng.choice(n_docs, self.max_svd_docs, replace=False))]
        k = min(self.max_components, n_features - 1, sample.shape[0] - 1)
        if k < 1:  # too little text for an SVD: keep the TF-IDF space itself
            components = np.eye(n_features)
        else:
            svd = TruncatedSVD(n_components=k, random_state=self.random_state)
            svd.fit(sample)
            components = svd.components_
        self.tfidf_ = tfidf
        self.vocabulary_ = _vocabulary_list(tfidf.vocabulary_)
        self.idf_ = np.asarray(tfidf.idf_, dtype=np.float64)
        self.components_ = np.asarray(components, dtype=np.float64)
        self.n_components_ = self.components_.shape[0]
        return self

    def transform(self, texts: Iterable[str]) -> np.ndarray:
        """Vectors (n, n_components_); utterances without known words give zero rows."""
        if not hasattr(self, "components_"):
            raise RuntimeError("SpeechVectorizer is not fitted: call fit(texts) first")
        docs = list(texts)
        if not docs:
            return np.zeros((0, self.n_components_))
        x = self.tfidf_.transform(docs)
        z = np.asarray(x @ self.components_.T)
        return normalize(z, norm="l2")  # zero rows stay zero

    def fit_transform(self, texts: Iterable[str]) -> np.ndarray:
        docs = list(texts)
        return self.fit(docs).transform(docs)

    # -- serialisation without pickle -----------------------------------------------------
    def to_config(self) -> dict[str, Any]:
        """Hyperparameters and vocabulary, JSON-able; arrays are in :meth:`to_arrays`."""
        return {
            "kind": "SpeechVectorizer",
            "ngram_range": list(self.ngram_range),
            "max_components": self.max_components,
            "stopword_fallback": self.stopword_fallback,
            "max_svd_docs": self.max_svd_docs,
            "random_state": self.random_state,
            "vocabulary": list(self.vocabulary_),
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The learned numbers: ``idf`` (n_features,) and ``components`` (k, n_features)."""
        return {"idf": self.idf_.copy(), "components": self.components_.copy()}

    @classmethod
    def from_arrays(cls, config: dict[str, Any], arrays: dict[str, np.ndarray]) -> SpeechVectorizer:
        """A fitted vectorizer whose transform equals the saved one's exactly."""
        if config.get("kind") != "SpeechVectorizer":
            raise ValueError(f"not a SpeechVectorizer config: kind={config.get('kind')!r}")
        self = cls(
            ngram_range=tuple(config["ngram_range"]),  # type: ignore[arg-type]
            max_components=int(config["max_components"]),
            stopword_fallback=bool(config["stopword_fallback"]),
            max_svd_docs=config["max_svd_docs"],
            random_state=int(config["random_state"]),
        )
        vocab = list(config["vocabulary"])
        idf = np.asarray(arrays["idf"], dtype=np.float64)
        components = np.asarray(arrays["components"], dtype=np.float64)
        if not (len(vocab) == idf.shape[0] == components.shape[1]):
            raise ValueError(
                f"inconsistent SpeechVectorizer arrays: {len(vocab)} words, idf {idf.shape}, "
                f"components {components.shape}"
            )
        tfidf = self._make_tfidf({w: i for i, w in enumerate(vocab)})
        tfidf.idf_ = idf  # public setter; also fixes the vocabulary
        self.tfidf_ = tfidf
        self.vocabulary_ = vocab
        self.idf_ = idf
        self.components_ = components
        self.n_components_ = components.shape[0]
        return self


def _vocabulary_list(vocabulary: dict[str, int]) -> list[str]:
    out = [""] * len(vocabulary)
    for word, i in vocabulary.items():
        out[i] = word
    return out
