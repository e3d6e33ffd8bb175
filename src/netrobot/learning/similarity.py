"""How alike two utterances are, as the evaluation measures it: the shared yardstick of
``speech_similarity`` and of the retrieval models that choose a training utterance by it."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from netrobot.learning.rows import NONE


def spoke(text: str) -> bool:
    """Whether a text is speech (not :data:`NONE`, not empty)."""
    return bool(text) and text != NONE


class SpeechSimilarity:
    """Cosine between TF-IDF vectors of the said and the actual utterance.

    The TF-IDF is word 1-2-grams, sublinear tf, no stop-word removal, fitted on the
    training fold's shopkeeper utterances: its IDF says which words are distinctive in what
    shopkeepers say, without peeking at the test fold. Only rows where the shopkeeper spoke
    are scored (:meth:`scores` gives NaN elsewhere); a silent prediction there scores 0.
    """

    def fit(self, texts: Sequence[str]) -> SpeechSimilarity:
        from sklearn.feature_extraction.text import TfidfVectorizer

        spoken = [t for t in texts if spoke(t)] or ["empty"]
        self.vectorizer_ = TfidfVectorizer(ngram_range=(1, 2), sublinear_tf=True).fit(spoken)
        return self

    def transform(self, texts: Sequence[str]) -> Any:
        """L2-normalised TF-IDF rows (silence: a zero row)."""
        return self.vectorizer_.transform([t if spoke(t) else "" for t in texts])

    def scores(self, predicted: Sequence[str], actual: Sequence[str]) -> np.ndarray:
        """Per pair: the cosine in [0, 1] where the shopkeeper spoke, NaN where not."""
        if len(predicted) != len(actual):
            raise ValueError(f"{len(predicted)} predictions for {len(actual)} rows")
        cos = np.asarray(self.transform(predicted).multiply(self.transform(actual)).sum(axis=1))
        out = np.minimum(cos.ravel(), 1.0) if len(actual) else np.zeros(0)
        out[[not spoke(a) for a in actual]] = np.nan
        return out
