"""The simulated shop in time: people, scripted behaviours, speech and ground truth.

A :class:`Simulation` advances in fixed steps. Behaviours are generator scripts (see
:mod:`netrobot.sim.behaviour`) that command people and yield what to wait for: a number
of seconds or a condition. Every step returns a :class:`Frame` with where everyone is, the
formation the interaction is in, and the ground-truth events that happened in that step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from netrobot.errors import SimulationError
from netrobot.messages import FormationKind, Role
from netrobot.shop.navigation import FloorGrid
from netrobot.sim.asr import AsrErrorModel, Recognition, dialogue_vocabulary
from netrobot.sim.body import Body, BodyPose, BodyStyle, CueKind
from netrobot.sim.people import Neighbour, Person, draw
from netrobot.sim.scenario import Scenario

Wait = float | Callable[[], bool]
Script = Generator[Wait, None, None]
EventKind = Literal["enter", "leave", "motion_start", "stop", "speech"]
TAP_LEAD_S = 0.3


@dataclass(frozen=True)
class Utterance:
    """One thing someone said: true text, what the phone recognised, and when."""

    utterance_id: str
    interaction_id: str
    speaker_id: int
    role: Role
    true_text: str
    intent: str
    product: str | None
    start_s: float
    end_s: float
    tap_start_s: float
    tap_end_s: float
    recognition: Recognition


@dataclass(frozen=True)
class TruthEvent:
    t_s: float
    interaction_id: str
    person_id: int
    role: Role
    kind: EventKind
    place_from: str | None = None
    place_to: str | None = None
    utterance: Utterance | None = None
    style: str | None = None


@dataclass(frozen=True)
class Formation:
    kind: FormationKind
    target: str | None
    participants: tuple[int, ...]
    since_s: float


@dataclass(frozen=True)
class PersonSnapshot:
    id: int
    role: Role
    x: float
    y: float
    vx: float
    vy: float
    heading: float
    height_m: float
    shoulder_width_m: float
    walking: bool
    speaking: bool
    body: BodyPose | None = None
    """Head direction and arms (None: a body without them, such as the robot's)."""


@dataclass(frozen=True)
class Frame:
    t_s: float
    people: tuple[PersonSnapshot, ...]
    formation: Formation
    events: tuple[TruthEvent, ...]
    interaction_id: str | None


@dataclass
class _Running:
    script: Script
    wait: Wait = 0.0
    until_s: float = 0.0


@dataclass
class Simulation:
    """A seeded, deterministic shop simulation stepping ``dt`` seconds at a time."""

    scenario: Scenario
    seed: int = 0
    dt: float = 0.1
    t: float = 0.0
    people: dict[int, Person] = field(default_factory=dict)
    formation: Formation = field(default_factory=lambda: Formation("none", None, (), 0.0))
    interaction_id: str | None = None
    interaction_style: str | None = None

    def __post_init__(self) -> None:
        root = np.random.default_rng(self.seed)
        # spawned children are independent of how many there are: bodies (their styles,
        # head motion and which cues people make) do not change the other streams
        self.rng, self.asr_rng, self.body_rng = root.spawn(3)
        self.grid = FloorGrid.from_site(self.scenario.site)
        self.asr = AsrErrorModel(self.scenario.asr, dialogue_vocabulary(self.scenario))
        self._scripts: list[_Running] = []
        self._events: list[TruthEvent] = []
        self._next_id = 1
        self._utterances = 0
        self._was_walking: dict[int, bool] = {}

    # -- people ------------------------------------------------------------------------------
    def spawn(self, role: Role, place: str) -> Person:
        spot = self.scenario.site.places[place]
        person = Person.draw(self._next_id, role, spot.x, spot.y, self.scenario.behaviour, self.rng)
        person.heading = math.radians(spot.facing_deg)
        person.place = place
        person.body = Body(BodyStyle.draw(self.body_rng))
        self._next_id += 1
        self.people[person.id] = person
        self._was_walking[person.id] = False
        if role != "shopkeeper":
            self.emit(person, "enter", place_to=place)
        return person

    def remove(self, person: Person) -> None:
        self.emit(person, "leave", place_from=person.place)
        person.present = False
        del self.people[person.id]
        if person.id in self.formation.participants:
            self.set_formation("none", None)

    def walk(
        self,
        person: Person,
        place: str,
        xy: tuple[float, float] | None = None,
        facing: float | None = None,
    ) -> None:
        """Walk to a named place (or a spot ``xy`` that belongs to it)."""
        spot = self.scenario.site.places[place]
        goal = xy if xy is not None else (spot.x, spot.y)
        origin, was_walking = person.place, person.walking
        person.walk_to(
            self.grid,
            goal,
            place=place,
            facing=math.radians(spot.facing_deg) if facing is None else facing,
        )
        if person.path and not was_walking:  # a new goal while walking is no new motion start
            self.emit(person, "motion_start", place_from=origin, place_to=place)

    def set_formation(self, kind: FormationKind, target: str | None, *people: Person) -> None:
        if (kind, target) != (self.formation.kind, self.formation.target):
            self.formation = Formation(kind, target, tuple(p.id for p in people), self.t)

    # -- bodies ------------------------------------------------------------------------------
    def cue(self, person: Person, kind: CueKind, *,
            target: tuple[float, float, float] | None = None, side: float = 1.0) -> float:
        """Start a head or arm movement now (a nod, a shake, pointing at ``target``...);
        returns its duration in seconds."""
        cue = person.body.start(kind, self.t, target=target, rng=self.body_rng, side=side)
        return cue.duration_s

    def look(self, person: Person, target: Person | tuple[float, float, float] | None) -> None:
        """Let ``person`` look at someone (their face), a point, or ahead (None)."""
        if isinstance(target, Person):
            target = (target.x, target.y, 0.93 * target.height_m)
        person.body.look_at(target)

    # -- speech ------------------------------------------------------------------------------
    def say(self, person: Person, text: str, intent: str, product: str | None = None) -> float:
        """Start an utterance now; returns its duration in seconds."""
        words = max(1, len(text.split()))
        duration = words / draw(self.scenario.behaviour.speaking_rate_wps, self.rng) + 0.2
        self._utterances += 1
        utterance = Utterance(
            utterance_id=f"u{self.seed}-{self._utterances}",
            interaction_id=self.interaction_id or "",
            speaker_id=person.id,
            role=person.role,
            true_text=text,
            intent=intent,
            product=product,
            start_s=self.t,
            end_s=self.t + duration,
            tap_start_s=self.t - TAP_LEAD_S * float(self.rng.uniform(0.5, 1.5)),
            tap_end_s=self.t + duration + TAP_LEAD_S * float(self.rng.uniform(0.5, 1.5)),
            recognition=self.asr.recognise(text, self.asr_rng),
        )
        person.speaking_until = utterance.end_s
        self.emit(person, "speech", utterance=utterance)
        return duration

    def emit(self, person: Person, kind: EventKind, **fields: object) -> None:
        self._events.append(
            TruthEvent(
                self.t,
                self.interaction_id or "",
                person.id,
                person.role,
                kind,
                style=self.interaction_style,
                **fields,
            )
        )  # type: ignore[arg-type]

    # -- scripts and time --------------------------------------------------------------------
    def run_script(self, script: Script) -> None:
        self._scripts.append(_Running(script))
        self._advance(self._scripts[-1])

    def _advance(self, running: _Running) -> bool:
        """Resume a script until it waits for something not yet true; False when it ended."""
        while True:
            if callable(running.wait):
                if not running.wait():
                    return True
            elif self.t + 1e-9 < running.until_s:
                return True
            try:
                running.wait = next(running.script)
            except StopIteration:
                return False
            if not callable(running.wait):
                running.until_s = self.t + float(running.wait)

    @property
    def idle(self) -> bool:
        return not self._scripts

    def step(self) -> Frame:
        everyone = list(self.people.values())
        seen = {p.id: Neighbour(*p.observed_xy, p.vx, p.vy) for p in everyone}
        for person in everyone:
            others = [n for pid, n in seen.items() if pid != person.id] if person.path else None
            person.step(self.dt, self.scenario.behaviour, self.rng, others, self.grid)
            person.body.step(self.dt, self.t, person.x, person.y, person.heading,
                             person.height_m, self.body_rng)
            walking = person.walking
            if self._was_walking.get(person.id) and not walking:
                self.emit(person, "stop", place_to=person.place)
            self._was_walking[person.id] = walking
        self.t += self.dt
        self._scripts = [r for r in self._scripts if self._advance(r)]
        events, self._events = tuple(self._events), []
        return Frame(self.t, self.snapshot(), self.formation, events, self.interaction_id)

    def snapshot(self) -> tuple[PersonSnapshot, ...]:
        out = []
        for p in self.people.values():
            x, y = p.observed_xy
            out.append(
                PersonSnapshot(
                    p.id,
                    p.role,
                    x,
                    y,
                    p.vx,
                    p.vy,
                    p.heading,
                    p.height_m,
                    p.shoulder_width_m,
                    p.walking,
                    self.t < p.speaking_until,
                    None if p.role == "robot" else
                    p.body.pose(self.t, x, y, p.heading, p.height_m),
                )
            )
        return tuple(out)

    def frames(self, *, max_s: float = math.inf, stall_s: float = 900.0) -> Iterator[Frame]:
        """Step until every script has ended (or ``max_s`` seconds); raise
        :class:`SimulationError` when nothing at all happens for ``stall_s`` seconds."""
        last_event = self.t
        while not self.idle and self.t < max_s:
            frame = self.step()
            if frame.events:
                last_event = frame.t_s
            elif frame.t_s - last_event > stall_s:
                stuck = {p.id: (round(p.x, 2), round(p.y, 2), p.path) for p in self.people.values()}
                raise SimulationError(f"no event for {stall_s:.0f} s at t={self.t:.1f} s: {stuck}")
            yield frame
