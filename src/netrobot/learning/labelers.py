"""Recorded shopkeeper responses -> response classes, and back to what the robot says.

The speech part of a :class:`~netrobot.learning.labels.ResponseLabel` can be the dataset
authors' clusters (:class:`ReferenceClusterLabeler`, for development and tests) or clusters
learned from the shopkeeper's speech (:class:`ClustererLabeler` wraps any
``fit``/``labels_``/``predict`` clusterer, e.g.
:class:`netrobot.learning.utterances.UtteranceClusterer`). A labeler also chooses the words
for a class: its typical utterance, at the place the response is grounded when it has one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from netrobot.learning.features import speech_terms
from netrobot.learning.labels import ResponseLabel, place_of, spatial_target
from netrobot.learning.rows import NONE, ActionPair


class ActionLabeler(Protocol):
    """Turns recorded shopkeeper responses into robot-action classes and back into speech."""

    def fit(self, rows: Sequence[ActionPair]) -> ActionLabeler: ...

    def transform(self, rows: Sequence[ActionPair]) -> list[ResponseLabel]: ...

    def utterance(self, speech: str, place: str | None = None) -> str:
        """The text the robot says for a speech cluster id (``NONE`` for silence), at
        ``place`` (see :func:`place_of`) when given."""
        ...


def _jaccard(a: frozenset[str], b: frozenset[str]) -> float:
    return len(a & b) / len(a | b) if a or b else 1.0


def typical_utterance(texts: Sequence[str]) -> str:
    """The member most similar to the others (paper IV.B: least likely to hold recognition
    errors), by mean word-set Jaccard on the actual strings; ties: the first."""
    if len(texts) <= 2:
        return texts[0]
    sets = [speech_terms(t, bigrams=False) for t in texts]
    scores = [sum(_jaccard(s, o) for o in sets) for s in sets]
    return texts[int(np.argmax(scores))]


def placed_utterances(
    actions: Sequence[ResponseLabel], texts: Sequence[str], spoken: Mapping[str, str],
    *, min_support: int = 2,
) -> dict[tuple[str, str], str]:
    """The typical utterance of each speech class *at each place*, for classes that speak.

    A cluster groups what the shopkeeper says alike ("it's 650 dollars", "this one costs 400
    dollars": both state a price); which product it is about is in the action's place. The
    robot presenting the Panasonic must say the Panasonic's price, so each (class, place)
    with ``min_support`` members gets the member said there that is most like the others
    and like the cluster's typical utterance (which keeps misrecognised members out). Junk
    and silent classes (``spoken[class]`` is NONE) get none: the robot says nothing for
    them anyway.
    """
    members: dict[tuple[str, str], list[str]] = {}
    for action, text in zip(actions, texts, strict=True):
        if spoken.get(action.speech, NONE) != NONE:
            members.setdefault((action.speech, place_of(action)), []).append(text)
    return {k: _anchored_typical(v, spoken[k[0]]) for k, v in members.items()
            if len(v) >= min_support}


MAX_COMPARED = 300
"""Members compared per (class, place): the comparison is quadratic, so a larger group is
represented by a seeded sample of its members (the typical wording of a big group is all
but certain to be drawn; as :class:`~netrobot.learning.utterances.UtteranceClusterer`'s
``max_typical_members``)."""


def _anchored_typical(texts: Sequence[str], anchor: str) -> str:
    """The member most like the others and like ``anchor`` (the cluster's typical
    utterance): the cluster's way of saying it, said here, not a misrecognised member."""
    if len(texts) > MAX_COMPARED:
        keep = np.sort(np.random.default_rng(0).choice(len(texts), MAX_COMPARED, replace=False))
        texts = [texts[i] for i in keep]
    sets = [speech_terms(t, bigrams=False) for t in texts]
    ref = speech_terms(anchor, bigrams=False)
    scores = [sum(_jaccard(s, o) for o in sets) + _jaccard(s, ref) for s in sets]
    return texts[int(np.argmax(scores))]


class _Utterances:
    """What a labeler says for a class: its typical utterance at the place if there is one."""

    utterances_: dict[str, str]
    placed_: dict[tuple[str, str], str]

    def _learn_places(self, rows: Sequence[ActionPair], speech: Sequence[str]) -> None:
        """``speech``: the class of each spoken row of ``rows``, in order."""
        said = [r for r in rows if r.shopkeeper_speech != NONE]
        actions = [ResponseLabel(c, *spatial_target(r)) for c, r in zip(speech, said, strict=True)]
        self.placed_ = placed_utterances(actions, [r.shopkeeper_speech for r in said],
                                         self.utterances_)

    def utterance(self, speech: str, place: str | None = None) -> str:
        if speech == NONE:
            return NONE
        if place is not None and (speech, place) in self.placed_:
            return self.placed_[speech, place]
        return self.utterances_.get(speech, NONE)


class ReferenceClusterLabeler(_Utterances):
    """Speech classes from the dataset authors' clusters (``CLUSTER_ID_SHOPKEEPER``'s id).

    A silent response is :data:`NONE` whatever its cluster id (the dataset mixes silent rows
    into id 0). Typical utterances are computed from the training rows only.
    """

    def fit(self, rows: Sequence[ActionPair]) -> ReferenceClusterLabeler:
        members: dict[str, list[str]] = {}
        for r, a in zip(rows, self.transform(rows), strict=True):
            if a.speech != NONE:
                members.setdefault(a.speech, []).append(r.shopkeeper_speech)
        self.utterances_ = {k: typical_utterance(v) for k, v in members.items()}
        self._learn_places(rows, [a.speech for r, a in zip(rows, self.transform(rows), strict=True)
                                  if r.shopkeeper_speech != NONE])
        return self

    def transform(self, rows: Sequence[ActionPair]) -> list[ResponseLabel]:
        return [
            ResponseLabel(
                NONE if r.shopkeeper_speech == NONE else r.reference_cluster.split(";")[0],
                *spatial_target(r),
            )
            for r in rows
        ]


class ClustererLabeler(_Utterances):
    """Speech classes from a shopkeeper-utterance clusterer fitted on the training rows.

    Needs only ``clusterer.fit(texts)`` setting ``labels_`` and ``clusterer.predict(texts)``;
    the typical utterance of a cluster is ``typical(clusterer, label)`` when given, else
    :func:`typical_utterance` over its training members.
    """

    def __init__(self, clusterer: Any, typical: Callable[[Any, Any], str] | None = None):
        self.clusterer = clusterer
        self.typical = typical

    def _answered(self, rows: Sequence[ActionPair]) -> dict[str, list[str]]:
        """The spoken responses, and (for clusterers that use it) what each answered."""
        said = [r for r in rows if r.shopkeeper_speech != NONE]
        out = {"texts": [r.shopkeeper_speech for r in said]}
        if getattr(self.clusterer, "context_weight", 0):
            out["context"] = [r.customer_speech for r in said]
        return out

    def fit(self, rows: Sequence[ActionPair]) -> ClustererLabeler:
        spoken = [r.shopkeeper_speech for r in rows if r.shopkeeper_speech != NONE]
        self.clusterer.fit(**self._answered(rows))
        members: dict[str, list[str]] = {}
        for text, label in zip(spoken, self.clusterer.labels_, strict=True):
            members.setdefault(str(label), []).append(text)
        if self.typical is not None:
            self.utterances_ = {k: self.typical(self.clusterer, k) for k in members}
        else:
            self.utterances_ = {k: typical_utterance(v) for k, v in members.items()}
        self._learn_places(rows, [str(label) for label in self.clusterer.labels_])
        return self

    def transform(self, rows: Sequence[ActionPair]) -> list[ResponseLabel]:
        answered = self._answered(rows)
        labels = iter(self.clusterer.predict(**answered) if answered["texts"] else [])
        return [
            ResponseLabel(
                NONE if r.shopkeeper_speech == NONE else str(next(labels)), *spatial_target(r)
            )
            for r in rows
        ]
