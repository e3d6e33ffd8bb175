"""A simulated customer served by the robot, and the robot's body in the simulation.

The human-human scripts of :mod:`netrobot.sim.behaviour` have a simulated shopkeeper; here
the shopkeeper is the robot. The customer is the same person (same dialogue, products and
ASR noise: speech goes through :meth:`Simulation.say`, so the phones publish it as
:class:`~netrobot.messages.AsrUtterance`), but after speaking it **waits for the robot's
reply** (with a timeout) instead of running the shopkeeper's lines itself.

* :class:`RobotBody` is a :class:`~netrobot.sim.people.Person` (role ``robot``) whose pose
  is set from outside (the robot's state, i.e. the :class:`~netrobot.robot.RobotController`)
  instead of walking by itself: the simulated sensors and truth tracks see it, the customers
  walk around it.
* :class:`RobotHearing` is what the customer has heard the robot say (sim time, text).
* :class:`CustomerPlan` / :class:`Visit` say what a customer will do: which products,
  which questions, whether to decline an offer of help; :func:`random_plan` draws one as
  :func:`~netrobot.sim.behaviour.interaction` would.
* :func:`robot_served_customer` is the script.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from netrobot.sim.behaviour import _door_clear, _pick, free_spot_near, idle_motion
from netrobot.sim.people import Neighbour, Person, draw
from netrobot.sim.scenario import Behaviour, Scenario
from netrobot.sim.world import Script, Simulation

REPLY_TIMEOUT_S = 10.0
"""How long a customer waits for the robot to answer before moving on."""
OFFER_WAIT_S = 4.0
"""How long a customer at a product waits for the robot to come and offer help."""


@dataclass
class RobotBody(Person):
    """The robot in the simulated shop: a body placed where the robot says it is."""

    robot_id: str = "robot-1"
    _pose: tuple[float, float, float] | None = None

    def set_pose(self, x: float, y: float, theta: float) -> None:
        self._pose = (x, y, theta)

    def step(self, dt: float, behaviour: Behaviour, rng: np.random.Generator,
             neighbours: list[Neighbour] | None = None, grid: object = None) -> None:
        if self._pose is None:
            self.vx = self.vy = 0.0
            return
        x, y, theta = self._pose
        self.vx, self.vy = (x - self.x) / dt, (y - self.y) / dt
        if math.hypot(self.vx, self.vy) > 3.0:  # a jump (first pose), not a walk
            self.vx = self.vy = 0.0
        self.x, self.y, self.heading = x, y, theta


def add_robot(sim: Simulation, robot_id: str = "robot-1", place: str | None = None,
              pose: tuple[float, float, float] | None = None) -> RobotBody:
    """Put the robot's body into ``sim`` (at ``pose``, else at ``place``, else the
    shopkeeper's home); no enter event: the robot belongs to the shop."""
    if pose is None:
        spot = sim.scenario.site.places[place or sim.scenario.site.room.shopkeeper_home.name]
        pose = (spot.x, spot.y, math.radians(spot.facing_deg))
    pid = sim._next_id
    sim._next_id += 1
    body = RobotBody(pid, "robot", 1.2, 0.5, 0.0, pose[0], pose[1], heading=pose[2],
                     robot_id=robot_id)
    body.place = place
    sim.people[pid] = body
    sim._was_walking[pid] = False
    return body


@dataclass
class RobotHearing:
    """What the robot said, as the customers heard it: ``(sim time, action id, text)``."""

    said: list[tuple[float, str, str]] = field(default_factory=list)
    _last_action: str | None = None

    def hear(self, t_s: float, action_id: str | None, text: str | None) -> None:
        """Feed the robot's state: a new action with speech is one new utterance."""
        if text and action_id and action_id != self._last_action:
            self._last_action = action_id
            self.said.append((t_s, action_id, text))

    def since(self, t_s: float) -> list[str]:
        return [text for t, _, text in self.said if t >= t_s]

    def replied(self, t_s: float) -> Callable[[], bool]:
        return lambda: bool(self.since(t_s))


@dataclass(frozen=True)
class Visit:
    """One product a customer goes to and what they do there."""

    product: str
    questions: tuple[str, ...] = ()
    """Intent ids (``ask_price``, ...) asked in order."""
    decline: bool = False
    """Decline the robot's offer of help here (and ask nothing)."""
    browse_s: float = 2.0
    decline_by: Literal["words", "shake", "silent_shake"] = "words"
    """How: in words, in words with a head shake, or by a head shake alone."""
    point_at: str | None = None
    """Ask the questions about this other product, pointing at it from here ("how much is
    that one?")."""


@dataclass(frozen=True)
class CustomerPlan:
    visits: tuple[Visit, ...]
    farewell: bool = True


def random_plan(scenario: Scenario, rng: np.random.Generator) -> CustomerPlan:
    """A visit as :func:`~netrobot.sim.behaviour.interaction` draws one: some products in a
    random order, a few questions each, sometimes declining help at the first product."""
    b = scenario.behaviour
    displays = [d.product for d in scenario.site.displays]
    order = [displays[i] for i in rng.permutation(len(displays))]
    order = order[: max(1, round(draw(b.products_per_visit, rng)))]
    intents = [i.id for i in scenario.dialogue.intents]
    visits = []
    for n, product in enumerate(order):
        if n == 0 and len(order) > 1 and rng.random() < b.p_decline_help:
            by = ("words", "shake", "silent_shake")[int(rng.integers(3))]
            visits.append(Visit(product, decline=True, browse_s=float(draw(b.browse_s, rng)) / 3,
                                decline_by=by))  # type: ignore[arg-type]
            continue
        count = max(1, round(draw(b.questions_per_product, rng)))
        questions = tuple(intents[int(rng.integers(len(intents)))] for _ in range(count))
        others = [p for p in displays if p != product]
        point_at = (others[int(rng.integers(len(others)))]
                    if others and rng.random() < b.p_point_question else None)
        visits.append(Visit(product, questions, browse_s=float(rng.uniform(1.0, 3.0)),
                            point_at=point_at))
    return CustomerPlan(tuple(visits), farewell=bool(rng.random() < 0.7))


@dataclass
class Exchange:
    """One customer turn and what the robot said back (the customer's view)."""

    t_s: float
    product: str | None
    intent: str
    customer_text: str
    robot_replies: list[str]


def _paraphrase(scenario: Scenario, intent_id: str, rng: np.random.Generator) -> str:
    intent = next(i for i in scenario.dialogue.intents if i.id == intent_id)
    return _pick(rng, list(intent.paraphrases))


def _ask(sim: Simulation, customer: Person, hearing: RobotHearing, text: str | None,
         intent: str, product: str | None, log: list[Exchange], timeout_s: float,
         cue_s: float = 0.0) -> Script:
    """Say ``text`` (None: only the body speaks, for ``cue_s`` seconds), wait for the robot
    to answer (or the timeout), note the exchange."""
    t0 = sim.t
    if text is None:
        yield cue_s
    else:
        sim.say(customer, text, intent, product)
    yield lambda: sim.t >= customer.speaking_until
    deadline = sim.t + timeout_s
    yield lambda: bool(hearing.since(t0)) or sim.t >= deadline
    replies = hearing.since(t0)
    log.append(Exchange(t0, product, intent, text or "", replies))
    if replies:  # let the robot finish its sentence, then react
        yield lambda: sim.t >= deadline or not _robot_speaking(sim)
        yield draw(sim.scenario.behaviour.reaction_delay_s, sim.rng)


def deictic(text: str) -> str:
    """A question about the product in front of one made about the one pointed at:
    "how much is this" -> "how much is that one"."""
    for near, far in ((" this one", " that one"), (" this camera", " that one"),
                      (" this", " that one"), (" it", " that one")):
        if near in f" {text}":
            return f" {text}".replace(near, far, 1).strip()
    return f"{text} that one"


def _robot_speaking(sim: Simulation) -> bool:
    return any(isinstance(p, RobotBody) and sim.t < p.speaking_until
               for p in sim.people.values())


def robot_served_customer(sim: Simulation, hearing: RobotHearing, plan: CustomerPlan,
                          number: int, *, log: list[Exchange] | None = None,
                          reply_timeout_s: float = REPLY_TIMEOUT_S,
                          offer_wait_s: float = OFFER_WAIT_S) -> Script:
    """One customer visit, door to door, with the robot as the shopkeeper."""
    scenario, rng, dialogue = sim.scenario, sim.rng, sim.scenario.dialogue
    log = log if log is not None else []
    yield _door_clear(sim)
    sim.interaction_id = f"r{sim.seed}-{number}"
    sim.interaction_style = "proactive"  # the robot, whatever it learned
    customer = sim.spawn("customer", scenario.site.room.door.name)
    customer.robot_plan = plan  # type: ignore[attr-defined]
    engaged = False
    for visit in plan.visits:
        product = visit.product
        walked = sim.t  # an offer made while the customer walks over counts
        sim.walk(customer, product, xy=free_spot_near(sim, product, customer))
        yield lambda: not customer.walking
        sim.look(customer, next((p for p in sim.people.values() if isinstance(p, RobotBody)),
                                None))
        if not engaged:
            deadline = sim.t + offer_wait_s
            yield lambda t=walked, d=deadline: bool(hearing.since(t)) or sim.t >= d
            offered = bool(hearing.since(walked))
            if offered:
                yield lambda d=deadline + reply_timeout_s: sim.t >= d or not _robot_speaking(sim)
                yield draw(scenario.behaviour.reaction_delay_s, rng)
            if visit.decline:
                if offered:
                    shake = (sim.cue(customer, "shake") if visit.decline_by != "words"
                             else 0.0)
                    words = (None if visit.decline_by == "silent_shake"
                             else _pick(rng, dialogue.customer_declines))
                    yield from _ask(sim, customer, hearing, words, "decline", product, log,
                                    reply_timeout_s / 2, cue_s=shake)
                idle_motion(sim, customer)
                yield visit.browse_s
                continue
            if offered:
                yield from _ask(sim, customer, hearing, _pick(rng, dialogue.customer_accepts),
                                "accept", product, log, reply_timeout_s)
            elif visit.questions:
                yield from _ask(sim, customer, hearing, _pick(rng, dialogue.customer_calls),
                                "call", product, log, reply_timeout_s)
            engaged = bool(visit.questions) or offered
        asked = visit.point_at or product
        for intent in visit.questions:
            text = _paraphrase(scenario, intent, rng)
            if visit.point_at is not None:
                sim.cue(customer, "point", target=scenario.site.display(asked).product_point)
                text = deictic(text)
            yield from _ask(sim, customer, hearing, text, intent, asked, log, reply_timeout_s)
        yield visit.browse_s
    if plan.farewell and engaged:
        yield from _ask(sim, customer, hearing, _pick(rng, dialogue.customer_farewells),
                        "farewell", None, log, reply_timeout_s / 2)
    door = scenario.site.room.door
    sim.walk(customer, door.name, xy=free_spot_near(sim, door.name, customer),
             facing=math.radians(door.facing_deg) + math.pi)
    yield lambda: not customer.walking
    sim.remove(customer)
    sim.interaction_id = None


def robot_shop_day(sim: Simulation, hearing: RobotHearing, plans: list[CustomerPlan], *,
                   log: list[Exchange] | None = None, gap_s: float = 2.0,
                   **kwargs: float) -> Script:
    """The customers of ``plans`` one after another, served by the robot."""
    for number, plan in enumerate(plans):
        yield from robot_served_customer(sim, hearing, plan, number, log=log, **kwargs)
        yield gap_s
