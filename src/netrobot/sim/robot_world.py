"""The simulated shop with the robot in it: robot-served customers and the robot's body.

:class:`RobotWorld` steps the shop in (``speed``-scaled) real time with robot-served
customers (:mod:`netrobot.sim.robot_customer`). It publishes what the simulator publishes
(truth tracks, customer phone utterances, depth frames when asked), the robot's body as a
track with ``role="robot"`` and ``agent_id=<robot id>``, and places that body where
``robot/state/<robot id>`` says: it simulates the world, not the robot's mind, which is any
robot client on the bus.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import msgspec
import numpy as np
import zenoh

from netrobot import keys
from netrobot.bus.pubsub import subscribe_samples
from netrobot.messages import PersonTrack, RobotState
from netrobot.service import Service
from netrobot.sim.live import publish_keyed, publish_paced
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
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Frame, Simulation

ROBOT_ID = "robot-1"


class RobotWorld(Service):
    """The simulated shop with the robot in it (see the module docstring)."""

    name = "robot-world"

    def __init__(self, session: zenoh.Session, scenario: Scenario,
                 plans: Sequence[CustomerPlan], *, robot_id: str = ROBOT_ID, seed: int = 0,
                 speed: float = 1.0, rate_hz: float = 10.0, depth: bool = False,
                 detections: bool = False, skeletons: bool = True, start_delay_s: float = 1.0,
                 max_s: float = 900.0, perception_tracks: bool = False,
                 **kwargs: object) -> None:
        """``depth``: the ceiling sensors' depth (of sensors with someone in view, after the
        empty shop's warm-up frames), for detector services; ``detections``: each sensor's
        detections from the detection-level sensor model, for a tracker service;
        ``skeletons``: body-tracking skeletons, for the gesture service;
        ``perception_tracks``: copies of the true tracks as ``perception/track`` (a perfect
        tracker, for tests of the robot alone)."""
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
        self.rate_hz = rate_hz
        self.encoder = FrameEncoder(scenario, site=self.site, depth=depth, seed=seed,
                                    epoch_ns=time.time_ns(), detections=detections,
                                    in_view_only=depth, skeletons=skeletons)
        self._lock = threading.Lock()
        self._state: RobotState | None = None
        self.finished = threading.Event()
        self.error: BaseException | None = None

    def setup(self) -> None:
        self.subscribers.append(subscribe_samples(
            self.session, keys.key("robot", "state", self.robot_id, site=self.site),
            self._on_state, counters=self.counters))
        self.start_worker(self._run, "world")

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
                publish_keyed(self, Keyed(keys.key("perception", "track", sample.track_id,
                                                   site=self.site),
                                          msgspec.structs.replace(sample, source="sim-tracker")))
        publish_keyed(self, Keyed(keyed.key, sample, keyed.pixels))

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

    def _frames(self) -> Iterator[Frame]:
        """Step the shop, the robot's body placed where it last said it was."""
        while not self.sim.idle and self.sim.t < self.max_s:
            self._apply_state()
            frame = self.sim.step()
            self.frames.append(frame)
            yield frame

    def _run(self) -> None:
        try:
            if not self.wait(self.start_delay_s) and not self._warm_up():
                publish_paced(self, self._frames(), self.encoder, self.speed, self._publish)
        except BaseException as exc:  # reported by wait_finished
            self.error = exc
            raise
        finally:
            self.finished.set()

    def _warm_up(self) -> bool:
        """The empty shop's depth frames first, a few ms apart so that a detector (which
        follows only the newest frame) sees each; True if stopped meanwhile."""
        for keyed in self.encoder.warm_up(0.0, self.rate_hz):
            publish_keyed(self, keyed)
            if self.wait(0.005):
                return True
        return False

    def wait_finished(self, timeout: float | None = None) -> bool:
        done = self.finished.wait(timeout)
        if self.error is not None:
            raise self.error
        return done


def plans_for(scenario: Scenario, customers: int, seed: int) -> list[CustomerPlan]:
    """``customers`` random customer plans (seeded: the same plans for the same seed)."""
    rng = np.random.default_rng(seed)
    return [random_plan(scenario, rng) for _ in range(customers)]


def load_frames(path: Path) -> list[Frame]:
    """Frames a run saved (``msgspec.msgpack``), for plotting."""
    return msgspec.msgpack.decode(path.read_bytes(), type=list[Frame])
