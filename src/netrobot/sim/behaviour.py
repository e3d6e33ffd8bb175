"""Scripted human-human behaviour: customers who browse, ask and leave; a shopkeeper who waits,
offers help, presents products and answers.

Each script is a generator over a :class:`~netrobot.sim.world.Simulation`: it commands people
and yields a number of seconds or a condition to wait for. The shopkeeper's style is
``proactive`` (approaches browsing customers and offers help, once: a declined offer is not
repeated) or ``passive`` (waits at the counter until called).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Literal

import numpy as np

from netrobot.shop.site import Display
from netrobot.sim.people import Person, draw
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Script, Simulation

Style = Literal["proactive", "passive"]
PRESENT_SIDE_M = 0.75
PRESENT_FORWARD_M = 0.25
FACE_TO_FACE_M = 1.0


def _pick(rng: np.random.Generator, options: list[str]) -> str:
    return options[int(rng.integers(len(options)))]


def _fill(template: str, scenario: Scenario, product: str) -> str:
    p = scenario.site.product(product)
    return template.format(brand=p.brand, model=p.model, **p.attributes)


def present_spot(
    sim: Simulation, display: Display, shopkeeper: Person
) -> tuple[tuple[float, float], float]:
    """Beside the product, half-facing the customer's viewpoint (Yamaoka et al.'s formation):
    the free side nearer the shopkeeper; returns the spot and the heading to take there."""
    view, table = display.viewpoint, display.table
    fx, fy = table.x - view.x, table.y - view.y
    norm = math.hypot(fx, fy) or 1.0
    fx, fy = fx / norm, fy / norm
    candidates = []
    for extra, side in itertools.product((0.0, 0.35, 0.7), (1.0, -1.0)):
        x = view.x - side * fy * (PRESENT_SIDE_M + extra) + fx * PRESENT_FORWARD_M
        y = view.y + side * fx * (PRESENT_SIDE_M + extra) + fy * PRESENT_FORWARD_M
        crowded = any(math.dist(_bound_for(p), (x, y)) < 0.6 for p in sim.people.values()
                      if p is not shopkeeper)
        blocked = (not sim.grid.is_free(x, y)) + crowded
        # beside the customer when there is room, a step further out past a browser
        candidates.append((blocked, extra, math.hypot(x - shopkeeper.x, y - shopkeeper.y),
                           (x, y)))
    *_, (x, y) = min(candidates)
    mid_x, mid_y = (view.x + table.x) / 2, (view.y + table.y) / 2
    return (x, y), math.atan2(mid_y - y, mid_x - x)


def _bound_for(person: Person) -> tuple[float, float]:
    """Where someone stands, or will stand once they arrive."""
    return person.path[-1] if person.path else (person.x, person.y)


def _arrived(*people: Person) -> Callable[[], bool]:
    return lambda: all(not p.walking for p in people)


def _door_clear(sim: Simulation, radius: float = 0.8) -> Callable[[], bool]:
    """Nobody in the doorway: people come in one after another, not inside each other."""
    door = sim.scenario.site.places[sim.scenario.site.room.door.name]
    return lambda: all(math.dist((p.x, p.y), (door.x, door.y)) >= radius
                       for p in sim.people.values())


def _silent(sim: Simulation, *people: Person) -> Callable[[], bool]:
    return lambda: all(sim.t >= p.speaking_until for p in people)


def _turn(
    sim: Simulation, speaker: Person, text: str, intent: str, product: str | None = None
) -> Script:
    """Say something, then wait for the end plus the listener's reaction delay."""
    sim.say(speaker, text, intent, product)
    yield _silent(sim, speaker)
    yield draw(sim.scenario.behaviour.reaction_delay_s, sim.rng)


def _go_present(sim: Simulation, shopkeeper: Person, customer: Person, display: Display) -> Script:
    spot, heading = present_spot(sim, display, shopkeeper)
    sim.walk(shopkeeper, display.product, xy=spot, facing=heading)
    yield _arrived(shopkeeper, customer)
    sim.set_formation("present_object", display.product, customer, shopkeeper)
    sim.look(customer, shopkeeper)


def idle_motion(sim: Simulation, person: Person) -> None:
    """Sometimes a movement that is no gesture (a glance aside, looking down, a hand to the
    face): what a recogniser must not take for a nod, shake or pointing."""
    rng = sim.body_rng
    if rng.random() < sim.scenario.behaviour.p_idle_motion:
        kind = ("glance", "look_down", "touch_face")[int(rng.integers(3))]
        sim.cue(person, kind, side=1.0 if rng.random() < 0.5 else -1.0)  # type: ignore[arg-type]


def decline(sim: Simulation, customer: Person) -> tuple[bool, float]:
    """How a customer declines: ``(with words, seconds of head shake)`` (0: no shake)."""
    b, rng = sim.scenario.behaviour, sim.body_rng
    if rng.random() >= b.p_shake_decline:
        return True, 0.0
    return rng.random() >= b.p_silent_decline, sim.cue(customer, "shake")


def ask_with_body(sim: Simulation, customer: Person, display: Display) -> None:
    """A question sometimes comes with pointing at the product (and a look at it)."""
    if sim.body_rng.random() < sim.scenario.behaviour.p_point_question:
        sim.cue(customer, "point", target=display.product_point)


def _go_home(sim: Simulation, shopkeeper: Person, customer: Person) -> Script:
    home = sim.scenario.site.room.shopkeeper_home
    sim.walk(shopkeeper, home.name)
    yield _arrived(shopkeeper)
    if customer.present:
        sim.set_formation("waiting", None, customer, shopkeeper)


def interaction(sim: Simulation, shopkeeper: Person, style: Style, number: int) -> Script:
    """One customer visit from the door back to the door."""
    scenario, rng, b = sim.scenario, sim.rng, sim.scenario.behaviour
    dialogue = scenario.dialogue
    yield _door_clear(sim)
    sim.interaction_id = f"i{sim.seed}-{number}"
    sim.interaction_style = style
    customer = sim.spawn("customer", scenario.site.room.door.name)
    displays = list(scenario.site.displays)
    visits = [displays[i] for i in rng.permutation(len(displays))]
    visits = visits[: max(1, round(draw(b.products_per_visit, rng)))]
    engaged = declined = greeted = False
    sim.set_formation("waiting", None, customer, shopkeeper)
    if style == "proactive" and rng.random() < 0.4:
        greeted = True
        yield 0.5
        yield from _turn(sim, shopkeeper, _pick(rng, dialogue.greetings), "greeting")
    for display in visits:
        product = display.product
        sim.walk(customer, product, xy=free_spot_near(sim, product, customer))
        if engaged:
            yield from _go_present(sim, shopkeeper, customer, display)
        yield _arrived(customer)
        sim.look(customer, display.product_point)
        idle_motion(sim, customer)
        if not engaged:
            browse = draw(b.browse_s, rng)
            if style == "proactive" and not declined:
                yield float(rng.uniform(1.0, 3.0))
                yield from _go_present(sim, shopkeeper, customer, display)
                offer = _pick(rng, dialogue.offers_help)
                if not greeted:
                    offer = f"{_pick(rng, dialogue.greetings)} {offer}"
                    greeted = True
                yield from _turn(sim, shopkeeper, offer, "offer_help", product)
                if sim.body_rng.random() < b.p_ignore_offer:  # no answer: offered again later
                    yield 2.0
                    yield from _go_home(sim, shopkeeper, customer)
                    yield browse
                    continue
                if rng.random() < b.p_decline_help:
                    declined = True
                    words, shaking = decline(sim, customer)
                    if words:
                        yield from _turn(sim, customer, _pick(rng, dialogue.customer_declines),
                                         "decline", product)
                    else:  # a head shake and no words
                        yield shaking + 0.8
                    yield from _go_home(sim, shopkeeper, customer)
                    yield browse
                    continue
                if sim.body_rng.random() < b.p_nod_accept:
                    sim.cue(customer, "nod")
                yield from _turn(
                    sim, customer, _pick(rng, dialogue.customer_accepts), "accept", product
                )
                engaged = True
            else:
                yield browse
                if rng.random() < 0.35:
                    continue  # looks on without asking for help
                yield from _turn(
                    sim, customer, _pick(rng, dialogue.customer_calls), "call", product
                )
                yield from _go_present(sim, shopkeeper, customer, display)
                yield from _turn(
                    sim, shopkeeper, _pick(rng, dialogue.offers_help), "offer_help", product
                )
                engaged = True
        if rng.random() < 0.6:
            intro = _fill(_pick(rng, dialogue.introductions), scenario, product)
            yield from _turn(sim, shopkeeper, intro, "introduce", product)
        for _ in range(max(1, round(draw(b.questions_per_product, rng)))):
            intent = dialogue.intents[int(rng.integers(len(dialogue.intents)))]
            ask_with_body(sim, customer, display)
            yield from _turn(sim, customer, _pick(rng, intent.paraphrases), intent.id, product)
            answer = _fill(_pick(rng, intent.answers), scenario, product)
            yield from _turn(sim, shopkeeper, answer, f"answer:{intent.id}", product)
            yield float(rng.uniform(0.3, 2.0))
        if rng.random() < b.p_wander:
            other = _pick(rng, [d.product for d in scenario.site.displays if d.product != product])
            sim.walk(customer, other, xy=free_spot_near(sim, other, customer))
            sim.set_formation("waiting", None, customer, shopkeeper)  # left the formation
            yield _arrived(customer)
            yield draw(b.browse_s, rng) / 2
    yield from _leave(sim, shopkeeper, customer, engaged)


def face_to_face_spot(
    sim: Simulation, customer: Person, shopkeeper: Person
) -> tuple[tuple[float, float], float]:
    """Where a customer stands to talk to the shopkeeper at their spot: Hall's personal
    distance (about 1 m) towards the room, facing them."""
    home = sim.scenario.site.room.shopkeeper_home
    toward = math.radians(home.facing_deg)
    x, y = home.x + FACE_TO_FACE_M * math.cos(toward), home.y + FACE_TO_FACE_M * math.sin(toward)
    x, y = sim.grid.nearest_free(x, y)
    return (x, y), math.atan2(home.y - y, home.x - x)


def _leave(sim: Simulation, shopkeeper: Person, customer: Person, engaged: bool) -> Script:
    rng, dialogue = sim.rng, sim.scenario.dialogue
    home = sim.scenario.site.room.shopkeeper_home
    if engaged and rng.random() < 0.35:  # thanks the shopkeeper face to face at the counter
        spot, facing = face_to_face_spot(sim, customer, shopkeeper)
        sim.walk(customer, home.name, xy=spot, facing=facing)
        sim.walk(shopkeeper, home.name, facing=facing + math.pi)
        yield _arrived(customer, shopkeeper)
        sim.set_formation("face_to_face", home.name, customer, shopkeeper)
        yield from _turn(sim, customer, _pick(rng, dialogue.customer_farewells), "farewell")
        yield from _turn(sim, shopkeeper, _pick(rng, dialogue.shopkeeper_farewells), "farewell")
    elif engaged and rng.random() < sim.scenario.behaviour.p_customer_farewell:
        yield from _turn(sim, customer, _pick(rng, dialogue.customer_farewells), "farewell")
        yield from _turn(sim, shopkeeper, _pick(rng, dialogue.shopkeeper_farewells), "farewell")
    door = sim.scenario.site.room.door
    sim.look(customer, None)
    sim.walk(customer, door.name, xy=free_spot_near(sim, door.name, customer),
             facing=math.radians(door.facing_deg) + math.pi)
    sim.set_formation("waiting", None, customer, shopkeeper)
    if shopkeeper.place != sim.scenario.site.room.shopkeeper_home.name:
        sim.walk(shopkeeper, sim.scenario.site.room.shopkeeper_home.name)
    yield _arrived(customer)
    sim.remove(customer)
    yield _arrived(shopkeeper)
    sim.set_formation("none", None)
    sim.interaction_id = None


def shop_day(
    sim: Simulation, interactions: int, *, gap_s: float = 2.0, style: Style | None = None
) -> Script:
    """A shopkeeper at the counter and ``interactions`` customer visits, one after another;
    each visit draws the shopkeeper's style unless ``style`` fixes it."""
    shopkeeper = sim.spawn("shopkeeper", sim.scenario.site.room.shopkeeper_home.name)
    for number in range(interactions):
        chosen: Style = style or (
            "proactive" if sim.rng.random() < sim.scenario.behaviour.proactive_share else "passive"
        )
        yield from interaction(sim, shopkeeper, chosen, number)
        yield gap_s


def free_spot_near(sim: Simulation, place: str, person: Person, *,
                   spacing: float = 0.6) -> tuple[float, float]:
    """A spot at ``place`` at least ``spacing`` from where everyone else stands or heads,
    so a crowd at one display stands side by side, not inside each other."""
    spot = sim.scenario.site.places[place]
    taken = [_bound_for(p) for p in sim.people.values() if p.id != person.id]
    facing = math.radians(spot.facing_deg)
    side = (-math.sin(facing), math.cos(facing))
    back = (-math.cos(facing), -math.sin(facing))
    candidates = [
        sim.grid.nearest_free(spot.x + k * spacing * side[0] + row * spacing * back[0],
                              spot.y + k * spacing * side[1] + row * spacing * back[1])
        for row in (0, 1) for k in (0, 1, -1, 2, -2, 3, -3)
    ]
    clearance = [min((math.dist(xy, t) for t in taken), default=math.inf) for xy in candidates]
    for xy, free in zip(candidates, clearance, strict=True):
        if free >= spacing:  # the nearest spot in the front row first, then the second row
            return xy
    return candidates[max(range(len(candidates)), key=clearance.__getitem__)]


def browser(sim: Simulation, visits: int = 2) -> Script:
    """A customer who looks at products and leaves without talking (crowds for tracking)."""
    yield _door_clear(sim)
    customer = sim.spawn("customer", sim.scenario.site.room.door.name)
    names = [d.product for d in sim.scenario.site.displays]
    for _ in range(visits):
        place = _pick(sim.rng, names)
        sim.walk(customer, place, xy=free_spot_near(sim, place, customer))
        yield _arrived(customer)
        yield draw(sim.scenario.behaviour.browse_s, sim.rng)
    door = sim.scenario.site.room.door.name
    sim.walk(customer, door, xy=free_spot_near(sim, door, customer))
    yield _arrived(customer)
    sim.remove(customer)
