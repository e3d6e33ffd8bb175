"""Product facts in shopkeeper speech: where in an utterance a product's attribute value goes,
learned from the training utterances, and filled at run time from the *current* product table.

A shopkeeper who says "it's 650 dollars" beside the Sony states the Sony's price. Said by the
robot as recorded, the sentence goes wrong the day the price changes (or beside a product
whose value was never heard). Following Doering, Brščić and Kanda (ACM THRI 10(4), 2021), the
value is not learned, its *place* is:

1. :func:`find_values`: in each training utterance, the spans that approximately match
   (``rapidfuzz``, on word windows, so recognition errors such as "615 dolars" for "650
   dollars" still match) a value of the product the response is about (the presented
   product, :func:`~netrobot.learning.labels.place_of`): any attribute of its table, its
   brand or its model;
2. :class:`ProductSlots`: a speech class (cluster) whose members state one attribute often
   enough (``min_share`` of its members said beside a product) has a **slot** for it; its
   :class:`Template` is the most typical of its members with the values cut out ("it's
   {price}"), so the template comes from data, not from hand-written answers;
3. :meth:`ProductSlots.say`: the template filled from the table given *now* (the site file as
   it is at run time), for the product at the predicted place; with no template, or no such
   product or attribute in the table, ``None`` (the caller says the typical utterance, as
   before).

Pure: no I/O; the product table is passed in (:class:`~netrobot.shop.site.Product`).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rapidfuzz import fuzz

from netrobot.learning.labelers import typical_utterance
from netrobot.shop.site import Product

BRAND, MODEL = "brand", "model"
"""The two product fields that are not in the attribute table but are stated like them."""

_WORD = re.compile(r"[\w$'-]+")


@dataclass(frozen=True, slots=True)
class Span:
    """Characters ``[start, end)`` of an utterance that state ``attribute``'s value."""

    attribute: str
    start: int
    end: int
    score: float
    """Similarity in [0, 100] of the span to the table's value."""


def product_values(product: Product) -> dict[str, str]:
    """Every value of a product a shopkeeper may state: its attributes, brand and model."""
    return {**product.attributes, BRAND: product.brand, MODEL: product.model}


def _best_window(value: str, text: str, words: list[tuple[int, int]], cutoff: float
                 ) -> tuple[float, int, int] | None:
    """The run of whole words of ``text`` most like ``value`` (lower-cased), if any scores
    ``cutoff`` or more."""
    n = len(value.split())
    best: tuple[float, int, int] | None = None
    for size in {max(1, n - 1), n, n + 1}:
        for i in range(len(words) - size + 1):
            start, end = words[i][0], words[i + size - 1][1]
            score = fuzz.ratio(value, text[start:end], score_cutoff=cutoff)
            if score and (best is None or score > best[0]
                          or (score == best[0] and end - start > best[2] - best[1])):
                best = (score, start, end)
    return best


def find_values(text: str, values: Mapping[str, str], *, min_score: float = 80.0,
                min_chars: int = 3) -> list[Span]:
    """The spans of ``text`` that state one of ``values`` (attribute -> value), at most one
    per attribute, none overlapping (the better match wins), in text order.

    A span is a run of whole words whose similarity to the value (``fuzz.ratio``, case
    aside) is at least ``min_score``; values shorter than ``min_chars`` are not looked for
    (too short to tell from other words)."""
    lowered = text.lower()
    words = [(m.start(), m.end()) for m in _WORD.finditer(lowered)]
    found: list[Span] = []
    for attribute, value in values.items():
        value = value.lower().strip()
        if len(value) < min_chars or not words:
            continue
        # a cheap screen first: no part of the text is like the value at all
        if fuzz.partial_ratio(value, lowered, score_cutoff=min_score) == 0:
            continue
        best = _best_window(value, lowered, words, min_score)
        if best is not None:
            found.append(Span(attribute, best[1], best[2], best[0]))
    kept: list[Span] = []
    for span in sorted(found, key=lambda s: (-s.score, -(s.end - s.start))):
        if all(span.end <= k.start or span.start >= k.end for k in kept):
            kept.append(span)
    return sorted(kept, key=lambda s: s.start)


SLOT_WEIGHT = 8
"""Times a slot word is repeated in abstracted text, so that which fact is stated outweighs
the few words around it in the clustering: "it comes in {colours}" and "it comes with
{accessories}" are two things, "it comes in {colours}" and "we have it in {colours}" one
(on the full camera shop, 200 interactions: 3 repeats gave 0.74 right answers, 8 gave 0.93;
``bench/answers.py``)."""


def slot_token(attribute: str) -> str:
    """The one word that stands for any value of ``attribute`` (``slotprice``)."""
    return "slot" + re.sub(r"[^a-z0-9]", "", attribute.lower())


def abstracted(text: str, values: Mapping[str, str], *, min_score: float = 80.0) -> str:
    """``text`` with every value found (:func:`find_values`) replaced by its attribute's
    :func:`slot_token`: "it's 650 dollars" and "it's 400 dollars" beside two products both
    become "it's slotprice", so clustering groups what is said, not which product it was
    said about (the place says that), and keeps apart attributes said alike."""
    out, at = [], 0
    for span in find_values(text, values, min_score=min_score):
        out += [text[at:span.start], " ".join([slot_token(span.attribute)] * SLOT_WEIGHT)]
        at = span.end
    out.append(text[at:])
    return "".join(out)


@dataclass(frozen=True)
class Template:
    """An utterance with slots: ``parts`` alternate literal text and attribute names
    (``("it's ", "price", "")``: even indices are text, odd ones attributes)."""

    parts: tuple[str, ...]

    @property
    def attributes(self) -> tuple[str, ...]:
        return self.parts[1::2]

    @classmethod
    def cut(cls, text: str, spans: Sequence[Span]) -> Template:
        """``text`` with each span replaced by a slot for its attribute."""
        parts, at = [], 0
        for span in sorted(spans, key=lambda s: s.start):
            parts += [text[at:span.start], span.attribute]
            at = span.end
        parts.append(text[at:])
        return cls(tuple(parts))

    def fill(self, values: Mapping[str, str]) -> str | None:
        """The utterance with every slot's value from ``values``; None if one is missing."""
        out = []
        for i, part in enumerate(self.parts):
            if i % 2 == 0:
                out.append(part)
            elif part in values:
                out.append(values[part])
            else:
                return None
        return "".join(out)

    def __str__(self) -> str:
        return "".join(p if i % 2 == 0 else "{" + p + "}" for i, p in enumerate(self.parts))


def _product_of(place: str, products: Mapping[str, Product]) -> Product | None:
    return products.get(place.lower())


def _table(products: Iterable[Product]) -> dict[str, Product]:
    return {p.id.lower(): p for p in products}


class ProductSlots:
    """Which speech classes state which product attributes, and their templates.

    ``fit(classes, places, texts, products)``: one entry per spoken training response (its
    speech class, its place, what was said) and the product table of the training site.
    ``say(class, place, products)``: the class's template filled with the current table's
    values of the product at ``place``, or None.
    """

    def __init__(self, *, min_score: float = 80.0, min_share: float = 0.5,
                 min_support: int = 3) -> None:
        self.min_score = min_score
        self.min_share = min_share
        self.min_support = min_support

    def fit(self, classes: Sequence[str], places: Sequence[str], texts: Sequence[str],
            products: Iterable[Product]) -> ProductSlots:
        table = _table(products)
        grounded: dict[str, list[tuple[str, list[Span]]]] = {}
        for speech, place, text in zip(classes, places, texts, strict=True):
            product = _product_of(place, table)
            if product is None:
                continue
            spans = find_values(text, product_values(product), min_score=self.min_score)
            grounded.setdefault(speech, []).append((text, spans))
        self.templates_: dict[str, Template] = {}
        for speech, members in grounded.items():
            counts = Counter(s.attribute for _, spans in members for s in spans)
            slots = {a for a, n in counts.items()
                     if n >= self.min_support and n >= self.min_share * len(members)}
            if not slots:
                continue
            cut = [str(Template.cut(text, [s for s in spans if s.attribute in slots]))
                   for text, spans in members
                   if slots <= {s.attribute for s in spans}]
            if not cut:
                continue
            typical = typical_utterance(cut)
            self.templates_[speech] = next(
                Template.cut(text, [s for s in spans if s.attribute in slots])
                for text, spans in members
                if str(Template.cut(text, [s for s in spans if s.attribute in slots]))
                == typical)
        return self

    def abstract(self, places: Sequence[str], texts: Sequence[str],
                 products: Iterable[Product]) -> list[str]:
        """Each text with the values of the product at its place cut out
        (:func:`abstracted`); a text said where no product is stays as it is."""
        table = _table(products)
        out = []
        for place, text in zip(places, texts, strict=True):
            product = _product_of(place, table)
            out.append(text if product is None else
                       abstracted(text, product_values(product), min_score=self.min_score))
        return out

    def say(self, speech: str, place: str, products: Iterable[Product]) -> str | None:
        """What the robot says for ``speech`` at ``place`` from the current table, or None
        (no template for the class, or the table lacks the product or an attribute)."""
        template = self.templates_.get(speech)
        if template is None:
            return None
        product = _product_of(place, _table(products))
        if product is None:
            return None
        return template.fill(product_values(product))

    def to_config(self) -> dict[str, Any]:
        return {"min_score": self.min_score, "min_share": self.min_share,
                "min_support": self.min_support,
                "templates": {k: list(t.parts) for k, t in self.templates_.items()}}

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> ProductSlots:
        self = cls(min_score=float(config["min_score"]), min_share=float(config["min_share"]),
                   min_support=int(config["min_support"]))
        templates = config["templates"]
        for k, parts in templates.items():
            if not isinstance(parts, list) or len(parts) % 2 != 1 or not all(
                    isinstance(p, str) for p in parts):
                raise ValueError(f"template of class {k!r} is not text and slots: {parts!r}")
        self.templates_ = {str(k): Template(tuple(parts)) for k, parts in templates.items()}
        return self


__all__ = ["BRAND", "MODEL", "ProductSlots", "Span", "Template", "abstracted", "find_values",
           "product_values", "slot_token"]
