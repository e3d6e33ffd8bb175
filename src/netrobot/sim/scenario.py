"""Scenarios: a site plus simulated people, as data (YAML), validated with errors that name
the field.

A scenario names the site it simulates (:mod:`netrobot.shop.site`: the room, products,
sensors) and adds what only a simulation has: how customers and shopkeepers behave
(:class:`Behaviour`), what they say (:class:`Dialogue`) and how the speech recogniser errs
(:class:`Asr`). Production code reads sites, never scenarios.
"""

from __future__ import annotations

import math
import string
from collections.abc import Sequence
from pathlib import Path

import msgspec

from netrobot.errors import ConfigError
from netrobot.shop.site import Site, check_site, load_site
from netrobot.yamlfile import read_yaml, shipped_dir, shipped_names


class _Spec(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    pass


class Distribution(_Spec, kw_only=True):
    """A normal distribution clipped to [low, high]."""

    mean: float
    sd: float
    low: float
    high: float


class Behaviour(_Spec, kw_only=True):
    walk_speed: Distribution = Distribution(mean=1.1, sd=0.15, low=0.8, high=1.4)
    max_accel: float = 0.8
    body_height: Distribution = Distribution(mean=1.68, sd=0.09, low=1.45, high=1.95)
    shoulder_width: Distribution = Distribution(mean=0.44, sd=0.04, low=0.34, high=0.54)
    standing_jitter_m: float = 0.015
    speaking_rate_wps: Distribution = Distribution(mean=2.6, sd=0.3, low=1.8, high=3.5)
    reaction_delay_s: Distribution = Distribution(mean=1.0, sd=0.3, low=0.3, high=2.0)
    browse_s: Distribution = Distribution(mean=6.0, sd=2.5, low=2.0, high=15.0)
    proactive_share: float = 0.5
    p_decline_help: float = 0.2
    p_wander: float = 0.25
    questions_per_product: Distribution = Distribution(mean=2.5, sd=1.2, low=1, high=6)
    products_per_visit: Distribution = Distribution(mean=1.8, sd=0.8, low=1, high=3)
    p_customer_farewell: float = 0.7
    p_shake_decline: float = 0.6
    """A decline comes with a head shake ..."""
    p_silent_decline: float = 0.0
    """... and of those, this share has no words at all (0 by default: the shipped
    scenarios' human-human data keeps every decline in words, so models trained on it
    stay as they were; ``bench/gestures.py`` trains on a shop with silent declines)."""
    p_nod_accept: float = 0.5
    p_point_question: float = 0.3
    """A question comes with pointing at the product asked about."""
    p_ignore_offer: float = 0.0
    """A customer does not respond to an offer of help at all (busy looking): the shopkeeper
    goes back and offers again at the next product, as people do (0 by default, as
    ``p_silent_decline``)."""
    p_idle_motion: float = 0.6
    """While browsing, someone glances aside, looks down or raises a hand: no gesture."""


class Intent(_Spec, kw_only=True):
    """A customer question about one product attribute (or none), and the shopkeeper's answers.

    Answers are Python format strings over the product's fields and attributes, e.g.
    ``"It costs {price}."``; every product must define what every answer uses.
    """

    id: str
    paraphrases: list[str]
    answers: list[str]

    @property
    def attribute(self) -> str | None:
        """The one product attribute every answer states (``ask_price`` -> ``price``), or None
        for intents whose answers state none or several."""
        fields = {f for a in self.answers for f in _template_fields(a)} - {"brand", "model"}
        return next(iter(fields)) if len(fields) == 1 else None


class Dialogue(_Spec, kw_only=True):
    greetings: list[str]
    offers_help: list[str]
    customer_declines: list[str]
    customer_accepts: list[str]
    customer_calls: list[str]
    introductions: list[str]
    customer_farewells: list[str]
    shopkeeper_farewells: list[str]
    intents: list[Intent]


class Asr(_Spec, kw_only=True):
    """Shares of recognition outcomes per utterance (reference paper: 53 / 30 / 17 %)."""

    correct: float = 0.53
    minor: float = 0.30
    nonsense: float = 0.17


class ScenarioFile(_Spec, kw_only=True):
    """A scenario as written: the site it simulates is a shipped site's name, a path
    relative to the scenario file, or the site itself inline."""

    name: str
    description: str = ""
    site: str | Site
    behaviour: Behaviour = Behaviour()
    dialogue: Dialogue
    asr: Asr = Asr()


class Scenario(_Spec, kw_only=True):
    """A site plus simulated people: how they behave, what they say, how the recogniser errs."""

    name: str
    description: str = ""
    site: Site
    behaviour: Behaviour = Behaviour()
    dialogue: Dialogue
    asr: Asr = Asr()

    def intent(self, intent_id: str) -> Intent:
        return next(i for i in self.dialogue.intents if i.id == intent_id)

    def answers_right(self, product_id: str, intent_id: str, text: str) -> bool:
        """Whether ``text`` states this product's value of what the intent asks about (the
        value's words appear in it, case aside): "right product, right attribute"."""
        attribute = self.intent(intent_id).attribute
        if attribute is None:
            raise ValueError(f"intent {intent_id!r} does not ask about one attribute")
        value = self.site.product(product_id).attributes[attribute]
        return value.lower() in text.lower()

    def in_site(self, site: Site) -> Scenario:
        """The same people and dialogue in another site (its layout, products, sensors);
        checked, since the answers must fill from that site's products."""
        return check(msgspec.structs.replace(self, site=site), f"scenario {self.name!r}")

    def narrowed(self, intents: Sequence[str], *, perfect_asr: bool = True) -> Scenario:
        """The same shop whose customers ask only these intents, optionally heard perfectly:
        a shop a model trained in seconds can learn completely (tests and benchmarks)."""
        unknown = set(intents) - {i.id for i in self.dialogue.intents}
        if unknown:
            raise ValueError(f"no intents {sorted(unknown)} in scenario {self.name!r}")
        dialogue = msgspec.structs.replace(
            self.dialogue, intents=[i for i in self.dialogue.intents if i.id in intents])
        asr = Asr(correct=1.0, minor=0.0, nonsense=0.0) if perfect_asr else self.asr
        return msgspec.structs.replace(self, dialogue=dialogue, asr=asr)


def _template_fields(template: str) -> set[str]:
    return {name for _, name, _, _ in string.Formatter().parse(template) if name}


def check(scenario: Scenario, origin: str = "scenario") -> Scenario:
    """Checks that types alone cannot express; raises :class:`ConfigError` naming the field."""

    def fail(where: str, what: str) -> None:
        raise ConfigError(f"{origin}: {where}: {what}")

    asr = scenario.asr
    if not math.isclose(asr.correct + asr.minor + asr.nonsense, 1.0, abs_tol=1e-6):
        fail("asr", "correct + minor + nonsense must sum to 1")
    b = scenario.behaviour
    for name in ("proactive_share", "p_decline_help", "p_wander", "p_customer_farewell",
                 "p_shake_decline", "p_silent_decline", "p_nod_accept", "p_point_question",
                 "p_idle_motion", "p_ignore_offer"):
        if not 0 <= getattr(b, name) <= 1:
            fail(f"behaviour.{name}", "must be a probability in [0, 1]")
    for name in b.__struct_fields__:
        d = getattr(b, name)
        if isinstance(d, Distribution) and not (d.low <= d.mean <= d.high and d.sd >= 0):
            fail(f"behaviour.{name}", "needs low <= mean <= high and sd >= 0")
    for i, intent in enumerate(scenario.dialogue.intents):
        if not intent.paraphrases or not intent.answers:
            fail(f"dialogue.intents[{i}] ({intent.id})", "needs paraphrases and answers")
        for template in intent.answers:
            for product in scenario.site.products:
                known = {"brand", "model", *product.attributes}
                missing = _template_fields(template) - known
                if missing:
                    fail(
                        f"dialogue.intents[{i}] ({intent.id})",
                        f"answer {template!r} uses {sorted(missing)} which product "
                        f"{product.id!r} of site {scenario.site.name!r} does not define",
                    )
    return scenario


def scenario_dir() -> Path:
    """Shipped scenarios: packaged copy in a wheel, ``scenarios/`` in a checkout."""
    return shipped_dir("scenarios")


def builtin_scenarios() -> list[str]:
    return shipped_names("scenarios")


def _site_of(spec: ScenarioFile, path: Path) -> Site:
    if isinstance(spec.site, Site):
        return check_site(spec.site, f"{path}: site")
    relative = path.parent / spec.site
    try:
        return load_site(relative if relative.is_file() else spec.site)
    except ConfigError as exc:
        raise ConfigError(f"{path}: site: {exc}") from None


def load_scenario(name_or_path: str | Path = "camera-shop") -> Scenario:
    """Load a shipped scenario by name (``camera-shop``) or any YAML file by path, with the
    site it names."""
    path = Path(name_or_path)
    if not path.suffix:
        path = scenario_dir() / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ConfigError(f"no scenario named {name_or_path!r}; shipped: {builtin_scenarios()}")
    spec = read_yaml(path, ScenarioFile, "scenario")
    fields = {f: getattr(spec, f) for f in spec.__struct_fields__}
    fields["site"] = _site_of(spec, path)
    return check(Scenario(**fields), str(path))
