"""The closed loop: simulated customers <-> simulated sensors <-> services <-> the robot.

Pieces, each a :class:`~netrobot.service.Service` on its own session (so a test runs them
in-process on in-process peers and the demo runs each as its own process):

* :class:`RobotWorld`: the simulated shop stepping in (``speed``-scaled) real time with
  robot-served customers (:mod:`netrobot.sim.robot_customer`) and the robot's body. It
  publishes what the simulator publishes (truth tracks, customer phone utterances, depth
  frames when asked), the robot's body as a track with ``role="robot"`` and
  ``agent_id=<robot id>``, and places that body where ``robot/state/<robot id>`` says.
* :func:`make_robot`: the :class:`~netrobot.robot.RobotClient` around a
  :class:`~netrobot.robot.RobotController`, its clock scaled by ``speed`` like the world's.
* The learned shopkeeper: :class:`~netrobot.learning.services.SegmentationService`,
  :class:`~netrobot.learning.services.FormationService` and
  :class:`~netrobot.learning.services.BehaviourService` on ``truth`` tracks.
* :class:`Transcript`: customer actions and robot actions from the bus, as scenes.

:func:`closed_loop` starts them all in this process. ``python -m netrobot.sim.live_robot
world|robot ...`` runs the world or the robot as a process.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import click
import msgspec
import numpy as np
import zenoh

from netrobot import keys
from netrobot.bus.pubsub import subscribe_samples
from netrobot.messages import (
    CustomerAction,
    PersonTrack,
    RobotAction,
    RobotState,
)
from netrobot.recording.player import Pacer
from netrobot.robot.client import RobotClient, RobotController
from netrobot.service import Service
from netrobot.sim.live import KeyedPublishers, pace
from netrobot.sim.robot_customer import (
    CustomerPlan,
    Exchange,
    RobotBody,
    RobotHearing,
    add_robot,
    random_plan,
    robot_shop_day,
)
from netrobot.sim.samples import FrameEncoder, Keyed
from netrobot.sim.scenario import Scenario, load_scenario
from netrobot.sim.world import Frame, Simulation

ROBOT_ID = "robot-1"


class RobotWorld(Service):
    """The simulated shop with the robot in it (see the module docstring)."""

    name = "robot-world"

    def __init__(self, session: zenoh.Session, scenario: Scenario,
                 plans: Sequence[CustomerPlan], *, robot_id: str = ROBOT_ID, seed: int = 0,
                 speed: float = 1.0, rate_hz: float = 10.0, depth: bool = False,
                 start_delay_s: float = 1.0, max_s: float = 900.0,
                 perception_tracks: bool = True, **kwargs: object) -> None:
        kwargs.setdefault("site", scenario.site)
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.scenario = scenario
        self.robot_id = robot_id
        self.speed = speed
        self.start_delay_s = start_delay_s
        self.max_s = max_s
        self.perception_tracks = perception_tracks
        self.sim = Simulation(scenario, seed=seed, dt=1.0 / rate_hz)
        self.robot: RobotBody = add_robot(self.sim, robot_id)
        self.hearing = RobotHearing()
        self.exchanges: list[Exchange] = []
        self.frames: list[Frame] = []
        self.sim.run_script(robot_shop_day(self.sim, self.hearing, list(plans),
                                           log=self.exchanges))
        self.encoder = FrameEncoder(scenario, site=self.site, depth=depth, seed=seed,
                                    epoch_ns=time.time_ns())
        self._lock = threading.Lock()
        self._state: RobotState | None = None
        self.publishers = KeyedPublishers(session, self.counters)
        self.finished = threading.Event()
        self.error: BaseException | None = None

    def setup(self) -> None:
        self.subscribers.append(subscribe_samples(
            self.session, keys.key("robot", "state", self.robot_id, site=self.site),
            self._on_state, counters=self.counters))
        self.start_worker(self._run, "world")

    def teardown(self) -> None:
        self.publishers.close()

    def _on_state(self, key: str, state: object) -> None:
        if isinstance(state, RobotState) and state.robot_id == self.robot_id:
            with self._lock:
                self._state = state

    def _publish(self, keyed: Keyed) -> None:
        sample = keyed.sample
        if isinstance(sample, PersonTrack):
            if sample.track_id == self.robot.id:
                sample = msgspec.structs.replace(sample, role="robot", agent_id=self.robot_id)
            if self.perception_tracks:  # a perfect tracker: what the robot client follows
                self.publishers.put(keys.key("perception", "track", sample.track_id,
                                             site=self.site),
                                    msgspec.structs.replace(sample, source="sim-tracker"))
        self.publishers.put(keyed.key, sample, keyed.pixels)

    def _apply_state(self) -> None:
        with self._lock:
            state = self._state
        if state is None:
            return
        self.robot.set_pose(state.x, state.y, state.theta_rad)
        if state.speaking:
            self.robot.speaking_until = self.sim.t + 0.3
        self.hearing.hear(self.sim.t, state.current_action_id,
                          state.speech_text if state.speaking else None)

    def _run(self) -> None:
        try:
            if self.wait(self.start_delay_s):
                return
            pacer = Pacer(self.speed)
            while not self.sim.idle and self.sim.t < self.max_s and not self.stopping:
                self._apply_state()
                frame = self.sim.step()
                self.frames.append(frame)
                if pace(self, pacer, frame.t_s):
                    return
                for keyed in self.encoder.encode(frame):
                    self._publish(keyed)
                self.counters.incr("frames")
            for keyed in self.encoder.flush(self.sim.t):
                self._publish(keyed)
        except BaseException as exc:  # reported by wait_finished
            self.error = exc
            raise
        finally:
            self.finished.set()

    def wait_finished(self, timeout: float | None = None) -> bool:
        done = self.finished.wait(timeout)
        if self.error is not None:
            raise self.error
        return done


def make_robot(session: zenoh.Session, scenario: Scenario, *, robot_id: str = ROBOT_ID,
               speed: float = 1.0, stop_centres: dict | None = None,
               **kwargs: object) -> RobotClient:
    controller = RobotController.from_scenario(scenario, robot_id=robot_id,
                                               stop_centres=stop_centres)
    kwargs.setdefault("site", scenario.site)
    return RobotClient(session, controller, speed=speed, **kwargs)


# -- the transcript ------------------------------------------------------------------------
@dataclass
class Scene:
    """One row of the paper's Table I: a customer action and the robot's reply."""

    t_s: float
    customer_speech: str | None
    customer_motion: str | None
    robot_speech: str | None = None
    robot_motion: str | None = None
    formation: str | None = None
    action_id: str = ""


@dataclass
class Transcript:
    """Customer actions and robot actions on the bus, paired into scenes."""

    scenes: list[Scene] = field(default_factory=list)
    on_scene: Callable[[Scene], None] | None = None
    _by_action: dict[str, Scene] = field(default_factory=dict)
    _early: dict[str, RobotAction] = field(default_factory=dict)
    _t0: int | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _subs: list[zenoh.Subscriber] = field(default_factory=list)

    def attach(self, session: zenoh.Session, site: str) -> Transcript:
        self._subs = [
            subscribe_samples(session, keys.kind_expr("behaviour", "customer_action", site=site),
                              self._on_customer),
            subscribe_samples(session, keys.kind_expr("behaviour", "action", site=site),
                              self._on_robot),
        ]
        return self

    def detach(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._subs = []

    def _t(self, stamp_ns: int) -> float:
        if self._t0 is None:
            self._t0 = stamp_ns
        return (stamp_ns - self._t0) / 1e9

    def _on_customer(self, key: str, action: object) -> None:
        if not isinstance(action, CustomerAction):
            return
        motion = None
        if action.trigger == "motion_start":
            motion = f"walks from {_place(action.location)}"
        with self._lock:
            scene = Scene(self._t(action.stamp_ns), action.speech_text, motion,
                          action_id=action.action_id)
            self._by_action[action.action_id] = scene
            pending = self._early.pop(action.action_id, None)
        if pending is not None:
            self._fill(scene, pending)
        else:
            with self._lock:
                self.scenes.append(scene)

    def _on_robot(self, key: str, action: object) -> None:
        if not isinstance(action, RobotAction):
            return
        with self._lock:
            scene = self._by_action.get(action.in_reply_to or "")
            if scene is None:  # the reply overtook its customer action
                self._early[action.in_reply_to or ""] = action
                return
        self._fill(scene, action)

    def _fill(self, scene: Scene, action: RobotAction) -> None:
        scene.robot_speech = action.speech_text
        target = action.target_location.name if action.target_location else None
        scene.formation = action.target_formation
        scene.robot_motion = (f"{action.target_formation} at {target}" if target
                              else action.target_formation)
        with self._lock:
            if scene not in self.scenes:
                self.scenes.append(scene)
        if self.on_scene is not None:
            self.on_scene(scene)


def _place(location: object) -> str:
    name = getattr(location, "name", None)
    return name if name and name != "NONE" else "somewhere"


# -- in-process --------------------------------------------------------------------------
@dataclass
class ClosedLoop:
    world: RobotWorld
    robot: RobotClient
    services: list[Service]
    transcript: Transcript


@contextlib.contextmanager
def closed_loop(sessions: Sequence[zenoh.Session], scenario: Scenario, model: object,
                plans: Sequence[CustomerPlan], *, speed: float = 4.0, seed: int = 0,
                robot_id: str = ROBOT_ID, **world_kwargs: object) -> Iterator[ClosedLoop]:
    """Every piece of the loop on ``sessions`` (one is enough; three spread them: world,
    robot, learned services), started; stopped on exit."""
    from netrobot.learning.services import BehaviourService, FormationService, SegmentationService

    s_world, s_robot, s_learn = (list(sessions) * 3)[:3]
    site = scenario.site
    services: list[Service] = [
        SegmentationService(s_learn, model, track_kind="truth", site=site),
        FormationService(s_learn, model, track_kind="truth", site=site,
                         scenario=scenario.name),
        BehaviourService(s_learn, model, robot_id=robot_id, track_kind="truth", site=site),
    ]
    stops = getattr(model, "stops", None)
    robot = make_robot(s_robot, scenario, robot_id=robot_id, speed=speed,
                       stop_centres=_stop_centres(stops))
    world = RobotWorld(s_world, scenario, plans, robot_id=robot_id, seed=seed, speed=speed,
                       **world_kwargs)  # type: ignore[arg-type]
    transcript = Transcript().attach(s_world, site)
    with contextlib.ExitStack() as stack:
        for service in [*services, robot]:
            stack.enter_context(service)
        time.sleep(0.3)
        stack.enter_context(world)
        try:
            yield ClosedLoop(world, robot, services, transcript)
        finally:
            transcript.detach()


def _stop_centres(stops: object) -> dict[str, tuple[float, float]] | None:
    """The shopkeeper's learned stop centres, by name (the robot's named places)."""
    if stops is None or "shopkeeper" not in getattr(stops, "centres_", {}):
        return None
    return {name: (float(x), float(y)) for name, (x, y) in
            zip(stops.names_["shopkeeper"], stops.centres_["shopkeeper"].tolist(),
                strict=True)}


def plans_for(scenario: Scenario, customers: int, seed: int) -> list[CustomerPlan]:
    rng = np.random.default_rng(seed)
    return [random_plan(scenario, rng) for _ in range(customers)]


# -- as processes --------------------------------------------------------------------------
@click.group()
def main() -> None:
    """The simulated world or the simulated robot as a process."""


def _session(connect: tuple[str, ...], listen: tuple[str, ...], site: str):
    from netrobot.bus.session import SessionSettings, open_session

    return open_session(SessionSettings(connect=connect, listen=listen, site=site))


_common = [
    click.option("-e", "--connect", multiple=True),
    click.option("-l", "--listen", multiple=True),
    click.option("--scenario", default="camera-shop"),
    click.option("--speed", type=float, default=1.0),
    click.option("--robot-id", default=ROBOT_ID),
    click.option("--site", default=None, help="Site (default: the scenario's)."),
]


def _with_common(func: Callable) -> Callable:
    for option in reversed(_common):
        func = option(func)
    return func


@main.command()
@_with_common
@click.option("--customers", type=int, default=3)
@click.option("--seed", type=int, default=0)
@click.option("--frames", "frames_path", type=click.Path(path_type=Path), default=None,
              help="Write the simulated frames (msgpack) here for plotting.")
@click.option("--exchanges", "exchanges_path", type=click.Path(path_type=Path), default=None)
@click.option("--depth/--no-depth", default=False,
              help="Also publish the ceiling sensors' depth frames (the robot in them).")
def world(connect, listen, scenario, speed, robot_id, site, customers, seed, frames_path,
          exchanges_path, depth) -> None:
    """Run the robot-served shop until the last customer has left."""
    shop = load_scenario(scenario)
    site = site or shop.site
    with _session(connect, listen, site) as session:
        w = RobotWorld(session, shop, plans_for(shop, customers, seed), robot_id=robot_id,
                       seed=seed, speed=speed, start_delay_s=0.5, site=site, depth=depth,
                       rate_hz=30.0 if depth else 10.0)
        with w:
            w.wait_finished()
        if frames_path is not None:
            frames_path.write_bytes(msgspec.msgpack.encode(w.frames))
        if exchanges_path is not None:
            exchanges_path.write_bytes(msgspec.json.encode(w.exchanges))


@main.command()
@_with_common
@click.option("--model", "model_dir", type=click.Path(path_type=Path), default=None)
def robot(connect, listen, scenario, speed, robot_id, site, model_dir) -> None:
    """Run the simulated robot until SIGTERM."""
    from netrobot.cli.options import stop_event

    shop = load_scenario(scenario)
    stops = None
    if model_dir is not None:
        from netrobot.learning.model import ShopkeeperModel

        stops = ShopkeeperModel.load(model_dir).stops
    stop = stop_event()
    site = site or shop.site
    with (_session(connect, listen, site) as session,
          make_robot(session, shop, robot_id=robot_id, speed=speed,
                     stop_centres=_stop_centres(stops), site=site)):
        stop.wait()


def load_frames(path: Path) -> list[Frame]:
    return msgspec.msgpack.decode(path.read_bytes(), type=list[Frame])


if __name__ == "__main__":
    main()
