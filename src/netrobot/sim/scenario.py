"""Scenario files: a shop described as data (YAML), validated with errors that name the field.

Coordinates are metres in the shop's world frame: x along the room's width, y along its depth,
z up from the floor, angles in degrees in the file (radians in code), counter-clockwise from +x.
"""

from __future__ import annotations

import functools
import importlib.resources
import math
import string
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import msgspec
import msgspec.yaml

from netrobot.errors import ConfigError
from netrobot.yamlfile import read_yaml


class _Spec(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    pass


class Box(_Spec, kw_only=True):
    """An axis-aligned static solid on the floor (counter, display table, shelf)."""

    name: str
    x: float
    y: float
    width: float
    depth: float
    height: float

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (
            abs(x - self.x) <= self.width / 2 + margin
            and abs(y - self.y) <= self.depth / 2 + margin
        )


class Place(_Spec, kw_only=True):
    """A named spot people stop at; ``facing_deg`` is how a person there usually faces."""

    name: str
    x: float
    y: float
    facing_deg: float = 0.0


class Display(_Spec, kw_only=True):
    """A product display: the table it stands on and the spot a customer looks at it from."""

    product: str
    table: Box
    viewpoint: Place


class Product(_Spec, kw_only=True):
    id: str
    brand: str
    model: str
    attributes: dict[str, str]


class Room(_Spec, kw_only=True):
    width: float
    depth: float
    wall_height: float = 2.7
    door: Place
    counter: Box
    shopkeeper_home: Place
    obstacles: list[Box] = []


SensorModel = Literal["kinect_v1", "kinect_v2"]
SENSOR_DEFAULTS: dict[str, dict[str, float]] = {
    # width, height, horizontal and vertical field of view (degrees), range (m)
    "kinect_v1": {
        "width": 640,
        "height": 480,
        "hfov": 57.0,
        "vfov": 43.0,
        "min_m": 0.8,
        "max_m": 4.0,
    },
    "kinect_v2": {
        "width": 512,
        "height": 424,
        "hfov": 70.6,
        "vfov": 60.0,
        "min_m": 0.5,
        "max_m": 4.5,
    },
}


class Sensor(_Spec, kw_only=True):
    """A ceiling depth camera looking straight down, rotated ``yaw_deg`` about the vertical."""

    id: str
    model: SensorModel = "kinect_v2"
    x: float
    y: float
    height_m: float = 3.0
    yaw_deg: float = 0.0
    fx: float | None = None
    fy: float | None = None

    @property
    def width(self) -> int:
        return int(SENSOR_DEFAULTS[self.model]["width"])

    @property
    def height(self) -> int:
        return int(SENSOR_DEFAULTS[self.model]["height"])

    @property
    def focal(self) -> tuple[float, float]:
        """(fx, fy) in pixels, from the model's field of view unless given."""
        d = SENSOR_DEFAULTS[self.model]
        fx = self.fx or (d["width"] / 2) / math.tan(math.radians(d["hfov"]) / 2)
        fy = self.fy or (d["height"] / 2) / math.tan(math.radians(d["vfov"]) / 2)
        return fx, fy

    @property
    def range_m(self) -> tuple[float, float]:
        d = SENSOR_DEFAULTS[self.model]
        return d["min_m"], d["max_m"]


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


class Scenario(_Spec, kw_only=True):
    name: str
    description: str = ""
    site: str = "shop1"
    room: Room
    displays: list[Display]
    products: list[Product]
    sensors: list[Sensor]
    behaviour: Behaviour = Behaviour()
    dialogue: Dialogue
    asr: Asr = Asr()

    @property
    def places(self) -> dict[str, Place]:
        """Every named stop place: door, counter (shopkeeper's home) and product viewpoints."""
        out = {
            self.room.door.name: self.room.door,
            self.room.shopkeeper_home.name: self.room.shopkeeper_home,
        }
        out.update({d.product: d.viewpoint for d in self.displays})
        return out

    @property
    def obstacles(self) -> list[Box]:
        return [self.room.counter, *self.room.obstacles, *(d.table for d in self.displays)]

    def product(self, product_id: str) -> Product:
        return next(p for p in self.products if p.id == product_id)

    def intent(self, intent_id: str) -> Intent:
        return next(i for i in self.dialogue.intents if i.id == intent_id)

    def answers_right(self, product_id: str, intent_id: str, text: str) -> bool:
        """Whether ``text`` states this product's value of what the intent asks about (the
        value's words appear in it, case aside): "right product, right attribute"."""
        attribute = self.intent(intent_id).attribute
        if attribute is None:
            raise ValueError(f"intent {intent_id!r} does not ask about one attribute")
        value = self.product(product_id).attributes[attribute]
        return value.lower() in text.lower()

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

    room = scenario.room
    product_ids = [p.id for p in scenario.products]
    if len(set(product_ids)) != len(product_ids):
        fail("products", "product ids must be unique")
    for i, display in enumerate(scenario.displays):
        if display.product not in product_ids:
            fail(f"displays[{i}].product", f"{display.product!r} is not a product id {product_ids}")
    for where, place in [
        ("room.door", room.door),
        ("room.shopkeeper_home", room.shopkeeper_home),
        *((f"displays[{i}].viewpoint", d.viewpoint) for i, d in enumerate(scenario.displays)),
    ]:
        if not (0 <= place.x <= room.width and 0 <= place.y <= room.depth):
            fail(
                where, f"({place.x}, {place.y}) lies outside the {room.width} x {room.depth} m room"
            )
        for box in scenario.obstacles:
            if box.contains(place.x, place.y, margin=0.15):
                fail(where, f"({place.x}, {place.y}) is inside or touching {box.name!r}")
    if not scenario.sensors:
        fail("sensors", "at least one ceiling sensor is needed")
    for i, sensor in enumerate(scenario.sensors):
        if not (1.5 <= sensor.height_m <= room.wall_height + 0.5):
            fail(f"sensors[{i}].height_m", f"{sensor.height_m} m is not a ceiling height")
    asr = scenario.asr
    if not math.isclose(asr.correct + asr.minor + asr.nonsense, 1.0, abs_tol=1e-6):
        fail("asr", "correct + minor + nonsense must sum to 1")
    b = scenario.behaviour
    for name in ("proactive_share", "p_decline_help", "p_wander", "p_customer_farewell"):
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
            for product in scenario.products:
                known = {"brand", "model", *product.attributes}
                missing = _template_fields(template) - known
                if missing:
                    fail(
                        f"dialogue.intents[{i}] ({intent.id})",
                        f"answer {template!r} uses {sorted(missing)} which product "
                        f"{product.id!r} does not define",
                    )
    return scenario


def scenario_dir() -> Path:
    """Shipped scenarios: packaged copy in a wheel, ``scenarios/`` in a checkout."""
    packaged = importlib.resources.files("netrobot") / "_scenarios"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[3] / "scenarios"


def builtin_scenarios() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


@functools.lru_cache(maxsize=16)
def load_scenario(name_or_path: str | Path = "camera-shop") -> Scenario:
    """Load a shipped scenario by name (``camera-shop``) or any YAML file by path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = scenario_dir() / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ConfigError(f"no scenario named {name_or_path!r}; shipped: {builtin_scenarios()}")
    return check(read_yaml(path, Scenario, "scenario"), str(path))
