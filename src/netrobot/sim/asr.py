"""A phone speech recogniser's mistakes, as a seeded, pure error model.

The reference study recognised customer speech on a phone; of 400 utterances 53 % came out
right, 30 % had minor errors ("can it should video" for "can it shoot video") and 17 % were
nonsense ("is the lens include North Florida"). The robot must learn from such text, so the
simulator passes every customer utterance through :class:`AsrErrorModel`:

* **correct** - the true text, high confidence;
* **minor** - 1-2 plausible edits that keep most words: a phonetically similar word (from a
  built-in homophone table or from the scenario's vocabulary by a cheap phonetic key), a dropped
  function word, an inserted short word, or a word split in two / two words merged;
* **nonsense** - about as many words, nearly all unrelated (vocabulary and common English
  words), sometimes one kept word, low confidence.

Confidence is Beta distributed per outcome (:data:`CONFIDENCE_BETA`) so that it correlates with
correctness, as a real recogniser's does, without being a perfect error detector.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from netrobot.errors import ConfigError

if TYPE_CHECKING:
    from netrobot.sim.scenario import Asr, Scenario

Outcome = Literal["correct", "minor", "nonsense"]
OUTCOMES: tuple[Outcome, ...] = ("correct", "minor", "nonsense")

#: Beta(a, b) of the confidence per outcome; means 0.86 / 0.64 / 0.40, sds 0.09 / 0.12 / 0.12.
#: Overlapping on purpose: a low score hints at an error, it does not prove one.
CONFIDENCE_BETA: dict[Outcome, tuple[float, float]] = {
    "correct": (12.0, 2.0),
    "minor": (9.0, 5.0),
    "nonsense": (6.0, 9.0),
}

def _wordlist(text: str) -> tuple[str, ...]:
    return tuple(text.split())


#: Near-homophones a phone recogniser confuses (word -> space-separated alternatives; an
#: alternative with an underscore stands for two words). Used before the phonetic key because
#: these are the confusions people actually hear, e.g. the paper's "should" for "shoot".
HOMOPHONES: dict[str, str] = {
    "shoot": "should suit", "shoots": "shoes suits", "heavy": "Chevy levy", "weigh": "way whey",
    "weighs": "ways", "weight": "wait eight", "four": "for fore", "for": "four far",
    "zoom": "room zoo", "lens": "lands lends", "lenses": "lessons", "light": "like night",
    "night": "knight light", "price": "prize rice", "cost": "coast cast", "sale": "sail",
    "deal": "dial", "screen": "scream green", "flip": "flick slip", "tilt": "till built",
    "card": "cart car", "cards": "cars carts", "battery": "battle buttery",
    "charge": "change large", "charger": "changer", "video": "radio", "film": "firm fill",
    "selfies": "shelves", "focus": "folks", "pictures": "pitchers", "camera": "comma",
    "Sony": "sunny", "Canon": "cannon", "Lumix": "looks", "wifi": "why_fi wife",
    "bluetooth": "blue_tooth", "rain": "reign train", "wet": "what vet", "dark": "dock",
    "sharp": "shop", "pixels": "pickles", "new": "knew now", "one": "won want",
    "two": "to too", "to": "two too", "buy": "by bye", "there": "their", "right": "write",
    "see": "sea", "red": "read", "travel": "trouble gravel", "sports": "spots ports",
    "fast": "first last", "burst": "first", "tough": "stuff", "dust": "just must",
    "manual": "annual Manuel", "shutter": "shooter shudder", "myself": "my_shelf",
    "mode": "road mold", "touch": "much Dutch", "tap": "top tab", "pocket": "rocket packet",
    "compact": "contact", "big": "bag", "old": "hold cold", "box": "books fox",
    "good": "could wood", "long": "wrong", "last": "lost", "how": "who", "much": "such",
    "this": "these his", "it": "at eat", "is": "his as", "does": "dust doesn't",
    "where": "wear were",
    "kind": "find", "shake": "shape steak", "weather": "whether feather", "hello": "yellow",
    "thanks": "tanks thinks", "thank": "think", "sure": "shore", "please": "police",
    "looking": "cooking booking", "fine": "find five", "later": "letter", "I'll": "aisle",
    "colours": "collars", "colour": "collar", "sealed": "field", "covered": "discovered",
    "discount": "this_count", "waterproof": "water_proof", "outdoors": "out_doors",
    "indoors": "in_doors", "viewfinder": "view_finder", "autofocus": "auto_focus",
    "touchscreen": "touch_screen", "underwater": "under_water", "goodbye": "good_buy",
}

#: Everyday words a recogniser falls back on when it hears nothing it knows.
COMMON_WORDS: tuple[str, ...] = _wordlist("""
    North Florida Chevy Disney Tuesday Monday Friday chicken include morning people water table
    music garden letter story money window orange station doctor football kitchen island
    yesterday number coffee house paper order question really maybe about never little always
    something nothing before after again other under because somebody through school dinner
    family friend birthday office mother brother party summer winter river street city
    country bank market movie phone computer teacher student weekend holiday airport hotel
    restaurant baby dog cat horse bread butter cheese apple banana tomato potato chocolate
    sugar salt pepper lunch breakfast Texas London Paris Tokyo Japan Michael Jennifer John
    anyway actually probably okay yeah alright wow huh well then so also very quite
""")

#: Short words a recogniser drops or inserts.
FUNCTION_WORDS = frozenset(
    _wordlist("a an the it is to of in on for and do does with this that at i me my be are can"))
FILLERS: tuple[str, ...] = ("a", "the", "uh", "um", "and", "it", "is", "to", "in", "of", "so", "oh")

_MINOR_OPS: dict[str, float] = {
    "substitute": 0.55, "delete": 0.15, "insert": 0.12, "split": 0.09, "merge": 0.09,
}
_MAX_CONFUSIONS = 5
_MAX_SPELLING = 0.67  # at most two thirds of the letters changed
_STRIP = ",.;:!?\"()[]"
_KEY_RULES: tuple[tuple[re.Pattern[str], str], ...] = tuple((re.compile(p), r) for p, r in (
    (r"^kn", "n"), (r"^wr", "r"), (r"^wh", "w"), (r"^ps", "s"), (r"gh", ""), (r"ph", "f"),
    (r"ck", "k"), (r"sch", "sk"), (r"t?ch", "S"), (r"sh", "S"), (r"th", "T"),
    (r"c(?=[eiy])", "s"), (r"c", "k"), (r"q", "k"), (r"x", "ks"), (r"z", "s"), (r"v", "f"),
    (r"d", "t"), (r"b", "p"), (r"g", "k"),
))


@dataclass(frozen=True)
class Recognition:
    """What the recogniser heard for one utterance, with the truth kept for evaluation."""

    text: str
    true_text: str
    outcome: Outcome
    confidence: float
    #: Runner-up hypotheses (never ``text``), up to 3; minor errors sometimes list the truth.
    alternatives: list[str] = field(default_factory=list)


def words(text: str) -> list[str]:
    """Split on whitespace and strip sentence punctuation; keeps "what's", "Wi-Fi", "2.9"."""
    return [w for w in (t.strip(_STRIP) for t in text.split()) if w]


@functools.lru_cache(maxsize=8192)
def phonetic_key(word: str) -> str:
    """A cheap metaphone-like sound key: merged digraphs and voicing, vowels dropped but the first.

    Words whose keys differ by at most one edit sound alike enough to be confused on a phone
    ("shoot" St / "should" Slt, "zoom" sm / "room" rm, "lens" lns / "lands" lnts).
    """
    w = re.sub(r"[^a-z]", "", word.lower())
    if not w:
        return ""
    for pattern, replacement in _KEY_RULES:
        w = pattern.sub(replacement, w)
    head = "A" if w[0] in "aeiou" else w[0]
    return re.sub(r"(.)\1+", r"\1", head + re.sub(r"[aeiouyhw]", "", w[1:]))


def levenshtein(a: Sequence[object], b: Sequence[object]) -> int:
    """Edit distance between two sequences (characters or words)."""
    previous = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        current = [i]
        for j, y in enumerate(b, 1):
            current.append(min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + (x != y)))
        previous = current
    return previous[-1]


def word_error_rate(ref: str, hyp: str) -> float:
    """Word edits (case-insensitive) from ``ref`` to ``hyp`` over ``ref``'s length; may exceed 1."""
    r = [w.lower() for w in words(ref)]
    h = [w.lower() for w in words(hyp)]
    if not r:
        return 0.0 if not h else 1.0
    return levenshtein(r, h) / len(r)


def outcome_shares(recognitions: Iterable[Recognition]) -> dict[str, float]:
    """Share of each outcome (all three keys; zeros when there are none)."""
    outcomes = [r.outcome for r in recognitions]
    n = max(len(outcomes), 1)
    return {o: outcomes.count(o) / n for o in OUTCOMES}


def dialogue_vocabulary(scenario: Scenario) -> list[str]:
    """Every word the scenario's dialogue can say, answers filled from every product.

    Order of first appearance, deduplicated case-insensitively, so the model built from it is
    the same on every run.
    """
    d = scenario.dialogue
    texts = [*d.greetings, *d.offers_help, *d.customer_declines, *d.customer_accepts,
             *d.customer_calls, *d.customer_farewells, *d.shopkeeper_farewells]
    templates = [*d.introductions]
    for intent in d.intents:
        texts.extend(intent.paraphrases)
        templates.extend(intent.answers)
    for product in scenario.site.products:
        fields = {"brand": product.brand, "model": product.model, **product.attributes}
        texts.extend(t.format_map(fields) for t in templates)
    seen: dict[str, str] = {}
    for text in texts:
        for w in words(text):
            seen.setdefault(w.lower(), w)
    return list(seen.values())


class AsrErrorModel:
    """Turns true utterances into what a phone recogniser would have heard.

    Pure: all randomness comes from the ``rng`` passed to :meth:`recognise`, so a seed fixes
    the output. ``vocabulary`` (see :func:`dialogue_vocabulary`) supplies the words confusions
    and nonsense are drawn from, so errors look like this shop's, not a generic corpus's.
    """

    def __init__(self, config: Asr, vocabulary: Iterable[str]) -> None:
        shares = np.array([config.correct, config.minor, config.nonsense], dtype=float)
        if (shares < 0).any() or shares.sum() <= 0:
            raise ConfigError(f"asr: shares must be non-negative and not all zero, got {shares}")
        self.shares = shares / shares.sum()
        self._cumulative = np.cumsum(self.shares)
        vocab: dict[str, str] = {}
        for w in vocabulary:
            for part in words(w):
                vocab.setdefault(part.lower(), part)
        self.vocabulary: list[str] = list(vocab.values())
        self._homophones = {k.lower(): [a.replace("_", " ") for a in v.split()]
                            for k, v in HOMOPHONES.items()}
        targets = dict.fromkeys([*self.vocabulary, *COMMON_WORDS])
        self._known = {t.lower() for t in targets} | {
            p.lower() for alts in self._homophones.values() for a in alts for p in a.split()}
        self._targets = [t for t in targets if t.isalpha() or "'" in t or "-" in t]
        self._by_variant: dict[str, list[str]] = {}
        for t in self._targets:
            for v in _deletion_variants(phonetic_key(t)):
                self._by_variant.setdefault(v, []).append(t)
        self._by_key: dict[str, list[str]] = {}
        for t in self._targets:
            self._by_key.setdefault(phonetic_key(t), []).append(t)
        self._nonsense_pool = [t for t in dict.fromkeys([*self.vocabulary, *COMMON_WORDS])
                               if not any(ch.isdigit() for ch in t)]
        self._confusions: dict[str, list[str]] = {}
        self._merges: dict[tuple[str, str], str | None] = {}

    # ----------------------------------------------------------------------------- public

    def recognise(self, text: str, rng: np.random.Generator) -> Recognition:
        """Draw an outcome with the configured shares and produce the recognised text.

        A correct result is ``text`` unchanged; errors are plain words without punctuation.
        Text without words comes back unchanged as "correct" (there is nothing to mishear).
        """
        drawn = int(np.searchsorted(self._cumulative, rng.random(), side="right"))
        outcome: Outcome = OUTCOMES[min(drawn, 2)]
        truth = words(text)
        if not truth:
            outcome = "correct"
        if outcome == "correct":
            heard = text
            alternatives = self._variants(truth, rng, int(rng.integers(0, 3)),
                                          avoid={heard, " ".join(truth)})
        elif outcome == "minor":
            heard = self._minor(truth, rng)
            alternatives = self._variants(truth, rng, int(rng.integers(0, 4)),
                                          avoid={heard, " ".join(truth)})
            if alternatives and rng.random() < 0.4:
                alternatives[int(rng.integers(len(alternatives)))] = " ".join(truth)
        else:
            heard = self._nonsense(truth, rng)
            alternatives = self._variants(words(heard), rng, int(rng.integers(0, 4)),
                                          avoid={heard, " ".join(truth)})
        a, b = CONFIDENCE_BETA[outcome]
        confidence = float(np.clip(rng.beta(a, b), 0.0, 1.0))
        return Recognition(heard, text, outcome, confidence, alternatives)

    def confusions(self, word: str) -> list[str]:
        """Words (or word pairs) ``word`` may be misheard as: homophone table, then sound key."""
        lower = word.lower()
        if lower not in self._confusions:
            table = self._homophones.get(lower, [])
            self._confusions[lower] = table + [c for c in self._phonetic(word) if c not in table]
        return self._confusions[lower]

    # ---------------------------------------------------------------------------- private

    def _phonetic(self, word: str) -> list[str]:
        """Closest-sounding targets: key distance <= 1 keeping the onset, then spelling distance.

        The onset and spelling limits keep "video" from becoming "do": a phone mishears
        sounds, it rarely drops a word's first sound and most of its letters.
        """
        if any(ch.isdigit() for ch in word):
            return []
        key, lower = phonetic_key(word), word.lower()
        candidates = {t for v in _deletion_variants(key) for t in self._by_variant.get(v, ())}
        scored = []
        for t in candidates:
            tl = t.lower()
            tkey = phonetic_key(t)
            kd = levenshtein(key, tkey)
            spelling = levenshtein(lower, tl) / max(len(lower), len(tl))
            same_onset = tkey[:1] == key[:1] or len(tkey) == len(key)
            if tl == lower or kd > 1 or not same_onset or spelling > _MAX_SPELLING:
                continue
            scored.append((kd + spelling, tl, t))
        return [t for *_, t in sorted(scored)[:_MAX_CONFUSIONS]]

    def _minor(self, truth: list[str], rng: np.random.Generator) -> str:
        """1-2 plausible edits; always differs (case-insensitively) from the truth."""
        target = " ".join(truth).lower()
        n_edits = 1 if rng.random() < 0.65 else 2
        for _ in range(10):
            heard = list(truth)
            for _ in range(n_edits):
                heard = self._edit(heard, rng)
            if " ".join(heard).lower() != target:
                return " ".join(heard)
        return " ".join([*truth, FILLERS[int(rng.integers(len(FILLERS)))]])

    def _edit(self, ws: list[str], rng: np.random.Generator) -> list[str]:
        """One recogniser slip chosen among the kinds that apply to these words."""
        subs = [i for i, w in enumerate(ws) if self.confusions(w)]
        dels = [i for i, w in enumerate(ws) if w.lower() in FUNCTION_WORDS] if len(ws) > 1 else []
        splits = [(i, s) for i, w in enumerate(ws) if (s := self._split(w))]
        merges = [(i, m) for i in range(len(ws) - 1) if (m := self._merge(ws[i], ws[i + 1]))]
        applicable = {"substitute": subs, "delete": dels, "insert": [True],
                      "split": splits, "merge": merges}
        ops = [op for op in _MINOR_OPS if applicable[op]]
        weights = np.array([_MINOR_OPS[op] for op in ops])
        op = ops[int(rng.choice(len(ops), p=weights / weights.sum()))]
        choices = applicable[op]
        pick = choices[int(rng.integers(len(choices)))]
        if op == "substitute":
            options = self.confusions(ws[pick])
            table = self._homophones.get(ws[pick].lower(), [])
            if table and rng.random() < 0.7:
                options = table
            rank_weights = 1.0 / np.arange(1, len(options) + 1)
            new = options[int(rng.choice(len(options), p=rank_weights / rank_weights.sum()))]
            return [*ws[:pick], *new.split(), *ws[pick + 1:]]
        if op == "delete":
            return ws[:pick] + ws[pick + 1:]
        if op == "insert":
            at = int(rng.integers(len(ws) + 1))
            return [*ws[:at], FILLERS[int(rng.integers(len(FILLERS)))], *ws[at:]]
        i, new = pick
        return [*ws[:i], *new.split(), *ws[i + (1 if op == "split" else 2):]]

    def _split(self, word: str) -> str | None:
        """``word`` as two known words ("viewfinder" -> "view finder"), if it splits so."""
        lower = word.lower()
        for i in range(2, len(lower) - 1):
            if lower[:i] in self._known and lower[i:] in self._known:
                return f"{lower[:i]} {lower[i:]}"
        return None

    def _merge(self, first: str, second: str) -> str | None:
        """Two words heard as one known word that is spelt or sounds like their concatenation."""
        pair = (first.lower(), second.lower())
        if pair not in self._merges:
            joined = pair[0] + pair[1]
            same_sound = self._by_key.get(phonetic_key(joined), [])
            self._merges[pair] = (joined if joined in self._known else
                                  same_sound[0] if same_sound and len(joined) >= 5 else None)
        return self._merges[pair]

    def _nonsense(self, truth: list[str], rng: np.random.Generator) -> str:
        """About as many words, drawn from vocabulary and common words, maybe one kept."""
        n = max(1, len(truth) + int(rng.integers(-1, 2)))
        pool = self._nonsense_pool
        heard = [pool[int(i)] for i in rng.integers(len(pool), size=n)]
        if rng.random() < 0.5:
            kept = int(rng.integers(len(truth)))
            heard[min(round(kept * n / len(truth)), n - 1)] = truth[kept]
        text = " ".join(heard)
        if text.lower() == " ".join(truth).lower():
            text += " " + pool[int(rng.integers(len(pool)))]
        return text

    def _variants(self, ws: list[str], rng: np.random.Generator, k: int,
                  avoid: set[str]) -> list[str]:
        """Up to ``k`` distinct one-edit variants of ``ws`` not in ``avoid`` (n-best runners-up)."""
        out: list[str] = []
        for _ in range(2 * k):
            if len(out) >= k:
                break
            v = " ".join(self._edit(list(ws), rng))
            if v not in avoid and v not in out:
                out.append(v)
        return out


def _deletion_variants(key: str) -> set[str]:
    """The key and every one-deletion of it: keys within one edit share at least one variant."""
    return {key, *(key[:i] + key[i + 1:] for i in range(len(key)))}
