"""Feature groups of the shopkeeper predictor: what the robot knows when a customer acts.

The reference paper (sections III and V.B) describes each customer action by three feature
groups, F_spatial, F_formation and F_speech, and its naive Bayes multiplies, per group, the
probabilities that each *term* of the group appears given the robot action. So a row here
becomes ``dict[group name -> frozenset of terms]``: a term is a string such as
``"customer_location=SONY"`` or a stemmed word or bigram of the customer's utterance. The
same representation feeds the faithful naive Bayes, the improved model and (one-hot /
TF-IDF encoded) the off-the-shelf scikit-learn classifiers, so they differ only in the model.

The paper's own list of limitations (VI.B) starts with *no interaction history*: after a
customer said "no, thanks" the robot offered help again. :func:`extract_features` can add
history groups, computed strictly from EARLIER rows of the same trial (their inputs and the
shopkeeper responses that actually followed them), never from the row itself or later ones,
so that the robot could compute them online. :class:`TrialHistory` is that online state.

Everything here is pure (no I/O); the only optional import is a Porter stemmer.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from itertools import pairwise

from netrobot.learning.rows import NONE, ActionPair

Features = dict[str, frozenset[str]]
"""One row: feature group name -> the set of terms present in that group."""

SPATIAL = "spatial"
FORMATION = "formation"
SPEECH = "speech"
BASE_GROUPS = (SPATIAL, FORMATION, SPEECH)
"""The paper's F_spatial, F_formation, F_speech."""

PREV_SHOPKEEPER_SPEECH = "prev_shopkeeper_speech"
PREV_CUSTOMER_SPEECH = "prev_customer_speech"
HISTORY = "history"
HISTORY_GROUPS = (PREV_SHOPKEEPER_SPEECH, PREV_CUSTOMER_SPEECH, HISTORY)
"""Groups added by the improved model; each term is a function of earlier rows only."""
TEXT_GROUPS = (SPEECH, PREV_SHOPKEEPER_SPEECH, PREV_CUSTOMER_SPEECH)
"""Groups whose terms are words of an utterance (TF-IDF encoded by the linear models; the
other groups are one-hot)."""

SILENT = "<silent>"
"""The speech term of a row without an utterance. Silence is informative (a customer who
walks in without a word is answered differently), and the naive Bayes formula only scores
terms that appear, so silence must be a term rather than an empty set."""
START = "<start>"
"""The previous-turn term of the first row of a trial (there is no previous turn)."""

# Function words removed before stemming (the paper removes stopwords). A short list of our
# own rather than scikit-learn's: that one drops "no", "not", "thanks"-adjacent words and
# question words, which are exactly what distinguishes "no thanks" or "how much" here.
STOPWORDS = frozenset({
    "a", "an", "the", "and", "or", "but", "if", "so", "of", "to", "in", "on", "at", "for", "with",
    "by", "from", "as", "is", "are", "was", "were", "be", "been", "being", "am", "it", "its",
    "it's", "this", "that", "these", "those", "i", "i'm", "me", "my", "we", "our", "you", "your",
    "he", "she", "they", "them", "their", "do", "does", "did", "have", "has", "had", "will",
    "would", "can", "could", "shall", "should", "may", "might", "must", "um", "uh", "hm", "hmm",
    "oh", "ah", "er"
})

_TOKEN = re.compile(r"[a-z0-9$]+(?:'[a-z]+)?")


def _load_stemmer() -> Callable[[str], str]:
    """Porter stemmer (as in the paper) from ``snowballstemmer`` when installed, else a
    minimal suffix stripper: stemming only merges inflections, so the fallback changes the
    vocabulary a little, not the method."""
    try:
        import snowballstemmer  # type: ignore[import-not-found]
    except ImportError:  # pragma: no cover - depends on the environment
        suffixes = ("ingly", "edly", "ing", "ies", "ed", "es", "ly", "s")

        def strip(word: str) -> str:
            for suf in suffixes:
                if word.endswith(suf) and len(word) - len(suf) >= 3:
                    return word[: -len(suf)] + ("y" if suf == "ies" else "")
            return word

        return strip
    porter = snowballstemmer.stemmer("porter")
    cache: dict[str, str] = {}

    def stem(word: str) -> str:
        if word not in cache:
            cache[word] = porter.stemWord(word)
        return cache[word]

    return stem


stem = _load_stemmer()


def speech_terms(text: str, *, bigrams: bool = True) -> frozenset[str]:
    """The set of stemmed words (and adjacent-word bigrams) of an utterance.

    A set, not counts: the paper's formula uses P(t appears in f_i | a_j). Bigrams keep a
    little word order ("no thank" vs "thank"); ``NONE`` or an empty text is :data:`SILENT`.
    """
    if not text or text == NONE:
        return frozenset({SILENT})
    words = [stem(w) for w in _TOKEN.findall(text.lower()) if w not in STOPWORDS]
    if not words:
        return frozenset({SILENT})
    terms = set(words)
    if bigrams:
        terms.update(f"{a}_{b}" for a, b in pairwise(words))
    return frozenset(terms)


def spatial_terms(row: ActionPair) -> frozenset[str]:
    """F_spatial: discrete locations of both people and whether (and where) they move; a
    yield (the customer stands still in silence) adds its own term."""
    terms = {
        f"customer_location={row.customer_location}",
        f"shopkeeper_location={row.shopkeeper_location}",
        f"customer_moving={int(row.customer_from != NONE)}",
        f"customer_from={row.customer_from}",
        f"customer_to={row.customer_to}",
        f"shopkeeper_moving={int(row.shopkeeper_from != NONE)}",
    }
    if row.customer_yield:
        terms.add("customer_yield=1")
    return frozenset(terms)


def formation_terms(row: ActionPair) -> frozenset[str]:
    """F_formation: the current interaction state and its target."""
    return frozenset({f"formation={row.formation}", f"formation_target={row.formation_target}"})


def gesture_terms(row: ActionPair) -> frozenset[str]:
    """A head nod or shake, as a term of what the customer said: a shake with no words is
    a "no" (``<shake>`` beside :data:`SILENT`)."""
    if row.customer_gesture == NONE:
        return frozenset()
    return frozenset({f"<{row.customer_gesture.lower()}>"})


def base_features(row: ActionPair) -> Features:
    """The paper's three groups for one row; depends on that row's input side only. Body
    gestures join the speech group: they are said with the head."""
    return {
        SPATIAL: spatial_terms(row),
        FORMATION: formation_terms(row),
        SPEECH: speech_terms(row.customer_speech) | gesture_terms(row),
    }


# -- interaction history --------------------------------------------------------------------

OFFER_HELP = re.compile(
    r"\b(how|can|may|could) i help|\bhelp you\b|anything else i can|let me know if you need"
    r"|\bhappy to help|\bassist you"
)
"""A shopkeeper utterance that offers help ("may I help you", "how can I help")."""
GREETING = re.compile(r"\b(good (afternoon|morning|evening)|hello|hi|welcome)\b")
DECLINE = re.compile(
    r"\bno\b.{0,15}\bthank|\bjust (looking|browsing)|\bi'?m (fine|ok|okay|good)\b"
    r"|\bnot (right )?now\b|\bno,? i'?m\b"
)
"""A customer utterance that declines help ("no thanks", "just looking")."""
THANKS = re.compile(r"\bthank")


def _turn_bucket(n: int) -> str:
    return str(n) if n < 3 else ("3-5" if n < 6 else "6+")


def _action_kind(row: ActionPair) -> str:
    if row.customer_yield:
        return "yield"
    return "speech" if row.customer_speech != NONE else "walk"


class TrialHistory:
    """What the robot remembers of one interaction, updated after each completed turn.

    Online use: ``h.features(row)`` before acting on ``row``, then ``h.update(row)`` once
    the response to it is known (on the robot: its own executed action). Offline,
    :func:`extract_features` does the same per trial with the recorded responses.
    """

    def __init__(self) -> None:
        self.turns = 0
        self.shopkeeper_turns = 0
        self.previous: ActionPair | None = None
        self.greeted = False
        self.offered_help = False
        self.declined = False
        self.declined_after_offer = False
        self.thanked = False
        self.actions: tuple[str, ...] = ()
        """The kinds of the last customer actions (``walk``, ``speech``, ``yield``), newest
        last: the action sequence as input (Liu et al. 2018)."""

    def update(self, row: ActionPair) -> None:
        """Fold in a finished turn: the customer action and the shopkeeper response to it."""
        customer = row.customer_speech.lower() if row.customer_speech != NONE else ""
        shopkeeper = row.shopkeeper_speech.lower() if row.shopkeeper_speech != NONE else ""
        if (customer and DECLINE.search(customer)) or row.customer_gesture == "SHAKE":
            self.declined = True
            self.declined_after_offer = self.declined_after_offer or self.offered_help
        if customer and THANKS.search(customer):
            self.thanked = True
        if shopkeeper:
            self.shopkeeper_turns += 1
            self.greeted = self.greeted or bool(GREETING.search(shopkeeper))
            self.offered_help = self.offered_help or bool(OFFER_HELP.search(shopkeeper))
        self.actions = (*self.actions[-1:], _action_kind(row))
        if row.customer_yield and not shopkeeper and row.out_shopkeeper_to == NONE:
            return  # a silence nobody answered: the previous turn is still the last exchange
        self.turns += 1
        self.previous = row

    def features(self, row: ActionPair | None = None) -> Features:
        """History groups for the next customer action (``row`` is not looked at: the
        argument is only there so that callers cannot forget which row this is for)."""
        del row
        prev = self.previous
        flags = {
            f"turn={_turn_bucket(self.turns)}",
            f"shopkeeper_turns={_turn_bucket(self.shopkeeper_turns)}",
            f"greeted={int(self.greeted)}",
            f"offered_help={int(self.offered_help)}",
            f"declined={int(self.declined)}",
            f"declined_after_offer={int(self.declined_after_offer)}",
            f"thanked={int(self.thanked)}",
        }
        if prev is None:
            return {
                PREV_SHOPKEEPER_SPEECH: frozenset({START}),
                PREV_CUSTOMER_SPEECH: frozenset({START}),
                HISTORY: frozenset(flags),
            }
        flags.add(f"prev_out_formation={prev.out_formation}:{prev.out_formation_target}")
        if any(a == "yield" for a in self.actions):  # rows without yields keep their terms
            flags.add("last_actions=" + ">".join(self.actions))
        return {
            PREV_SHOPKEEPER_SPEECH: speech_terms(prev.shopkeeper_speech),
            PREV_CUSTOMER_SPEECH: speech_terms(prev.customer_speech),
            HISTORY: frozenset(flags),
        }


def extract_features(rows: Sequence[ActionPair], *, history: bool = False) -> list[Features]:
    """Feature groups for each row, in input order.

    With ``history``, row i also gets the :data:`HISTORY_GROUPS`, built from the rows
    before it *in the same trial* (rows of one trial are taken in input order, as
    :func:`netrobot.learning.rows.trials` defines "earlier"); interleaved trials are fine.
    """
    states: dict[str, TrialHistory] = {}
    out: list[Features] = []
    for row in rows:
        feats = base_features(row)
        if history:
            state = states.setdefault(row.trial, TrialHistory())
            feats.update(state.features(row))
            state.update(row)
        out.append(feats)
    return out


def select_groups(features: Iterable[Features], groups: Iterable[str]) -> list[Features]:
    """The same rows restricted to some groups (to compare feature sets with one model)."""
    keep = tuple(groups)
    return [{g: f[g] for g in keep if g in f} for f in features]
