"""The robot client: robot actions and person tracks in, robot state out, on the bus.

:class:`RobotController` is the whole behaviour as a pure step function (simulated time,
no bus): it executes the newest :class:`RobotAction` (says its text and, while speaking,
drives to the pose that achieves its formation), re-targets every step from the served
customer's projected position (so it follows a customer who walks to another product), and
avoids the other tracked people. :class:`RobotClient` is the thin bus wiring around it:

* subscribes ``behaviour/action/<robot_id>`` (the newest action wins; actions for another
  robot or older than the current one are counted and ignored, and an action whose stamp
  the robot's clock does not believe is refused, ``invalid.clock``, so that no future
  stamp makes it ignore the real actions after it), ``perception/track/*``
  (people; the robot's own track, ``agent_id == robot_id``, is left out) and
  ``behaviour/customer_action/*`` (to know which track an action answers, via
  ``in_reply_to``);
* runs the controller at ``period_s`` (10 Hz) and publishes ``robot/state/<robot_id>``
  after every step;
* counts bad samples (``invalid.<reason>``) in its health and never stops on one.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import zenoh

from netrobot import keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.clock import ServiceClock
from netrobot.geometry import XY, Pose
from netrobot.messages import CustomerAction, PersonTrack, RobotAction, RobotState
from netrobot.robot.motion import MotionLimits, MotionState, Navigator, Obstacle
from netrobot.robot.proxemics import ShopGeometry, action_display, target_pose
from netrobot.robot.speech import Speaker
from netrobot.service import Service
from netrobot.shop.navigation import FloorGrid
from netrobot.shop.site import Site

log = logging.getLogger(__name__)

SELF_TRACK_M = 0.3
"""An unlabelled track this close to the robot's pose is the robot itself."""


@dataclass(frozen=True)
class RobotStatus:
    """What the controller did in one step."""

    pose: Pose
    v: float
    w: float
    moving: bool
    speaking: bool
    arrived: bool
    action_id: str | None
    speech_text: str | None
    target: Pose | None
    customer_id: int | None


class RobotController:
    """The robot's behaviour as ``step(dt, action, tracks) -> RobotStatus``."""

    def __init__(self, geometry: ShopGeometry, grid: FloorGrid, *, robot_id: str = "robot",
                 start: Pose | None = None, speaker: Speaker | None = None,
                 limits: MotionLimits | None = None, robot_radius: float = 0.25,
                 horizon_s: float = 1.5) -> None:
        self.geometry = geometry
        self.grid = grid
        self.robot_id = robot_id
        start = start or geometry.place(geometry.waiting) or Pose(1.0, 1.0, 0.0)
        self.nav = Navigator(grid, MotionState(*start), limits or MotionLimits(),
                             robot_radius=robot_radius)
        self.speaker = speaker or Speaker(espeak=False)
        self.horizon_s = horizon_s
        self.t = 0.0
        self.action: RobotAction | None = None
        self.customer_id: int | None = None
        self.target: Pose | None = None

    @classmethod
    def from_site(cls, site: Site, *, stop_centres: Mapping[str, XY] | None = None,
                  **kwargs: Any) -> RobotController:
        """A controller for a shop: its geometry, its floor grid grown by the robot's
        radius (the site's), starting at the robot's home."""
        radius = site.robot.radius_m
        return cls(ShopGeometry.from_site(site, stop_centres),
                   FloorGrid.from_site(site, clearance=radius), robot_radius=radius, **kwargs)

    @property
    def pose(self) -> Pose:
        return self.nav.state.pose

    # -- one step ----------------------------------------------------------------------------
    def step(self, dt: float, action: RobotAction | None, tracks: Iterable[PersonTrack],
             customer_hint: int | None = None) -> RobotStatus:
        """Advance ``dt`` seconds under the newest ``action``, seeing ``tracks``;
        ``customer_hint`` is the track the action answers, when known."""
        people = self.decide(dt, action, tracks, customer_hint)
        self.nav.set_goal(self.target)
        state = self.nav.step(dt, [Obstacle(p.x, p.y, p.vx, p.vy) for p in people.values()])
        return self.status(v=state.v, w=state.w, moving=state.moving, arrived=state.arrived)

    def decide(self, dt: float, action: RobotAction | None, tracks: Iterable[PersonTrack],
               customer_hint: int | None = None) -> dict[int, PersonTrack]:
        """What :meth:`step` does before it drives: advance ``dt``, take up a new action (say
        it, choose its customer) and re-target :attr:`target` from where the customer is
        going; all a body that drives itself (a Nav2 robot) needs. Returns the people seen."""
        self.t += dt
        people = self._people(tracks)
        if action is not None and (self.action is None
                                   or action.action_id != self.action.action_id):
            self._start(action, people, customer_hint)
        customer = self._customer(people)
        if self.action is not None:
            others = [(p.x, p.y) for p in people.values() if p.track_id != self.customer_id]
            self.target = target_pose(self.action, self.geometry, self.pose,
                                      customer=customer, horizon_s=self.horizon_s,
                                      is_free=self.grid.is_free, occupied=others)
        return people

    def place(self, pose: Pose) -> None:
        """Where the body is by its own localisation, for a body that drives itself: the
        navigator's integrated pose is replaced, so targets are chosen from the real one."""
        state = self.nav.state
        state.x, state.y, state.theta = pose

    def status(self, *, v: float = 0.0, w: float = 0.0, moving: bool = False,
               arrived: bool = False) -> RobotStatus:
        """The controller's status at its current pose and time."""
        utt = self.speaker.current(self.t)
        return RobotStatus(
            pose=self.pose, v=v, w=w, moving=moving,
            speaking=utt is not None, arrived=arrived,
            action_id=self.action.action_id if self.action else None,
            speech_text=utt.text if utt is not None else None,
            target=self.target, customer_id=self.customer_id)

    def _start(self, action: RobotAction, people: Mapping[int, PersonTrack],
               hint: int | None) -> None:
        self.action = action
        if action.speech_text:
            self.speaker.say(action.speech_text, at=self.t)
        else:
            self.speaker.stop(at=self.t)
        self.customer_id = hint if hint in people else None
        if self.customer_id is None:
            self.customer_id = self._choose_customer(people)

    def _people(self, tracks: Iterable[PersonTrack]) -> dict[int, PersonTrack]:
        x, y, _ = self.pose
        return {t.track_id: t for t in tracks
                if t.state != "lost" and t.agent_id != self.robot_id and t.role != "robot"
                and not (t.agent_id is None and math.hypot(t.x - x, t.y - y) < SELF_TRACK_M)}

    def _choose_customer(self, people: Mapping[int, PersonTrack]) -> int | None:
        """The customer the action is for: a customer (or unknown role) track, nearest the
        presented product's viewpoint for present_object, else nearest the robot."""
        if self.action is None:
            return None
        pool = [p for p in people.values() if p.role in ("customer", "unknown")]
        if not pool:
            return None
        anchor = self.pose[:2]
        if self.action.target_formation == "present_object":
            anchor = action_display(self.geometry, self.action).viewpoint
        return min(pool, key=lambda p: math.dist((p.x, p.y), anchor)).track_id

    def _customer(self, people: Mapping[int, PersonTrack]) -> PersonTrack | None:
        if self.customer_id not in people:
            self.customer_id = self._choose_customer(people)
        return people.get(self.customer_id) if self.customer_id is not None else None


class RobotClient(Service):
    """The robot on the bus around a :class:`RobotController` (see the module docstring)."""

    name = "robot"
    step_on_action: ClassVar[bool] = False
    """Whether a new action is stepped on at once in the subscriber's callback (a short step)
    rather than by the control thread woken for it (the simulated body's step drives)."""

    def __init__(self, session: zenoh.Session, controller: RobotController, *,
                 period_s: float = 0.1, track_timeout_s: float = 1.5, speed: float = 1.0,
                 **kwargs: object) -> None:
        """``speed``: controller time per wall-clock second (a simulated shop run faster than
        real time); the loop also ticks faster, by its square root, to keep steps short, and
        the robot's clock follows the simulated timeline at that speed."""
        kwargs.setdefault("clock", ServiceClock(speed=None if speed == 1 else speed))
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.controller = controller
        self.robot_id = controller.robot_id
        self.speed = speed if speed > 0 else 1.0
        self.period_s = period_s
        self.track_timeout_s = track_timeout_s
        self.last_status: RobotStatus | None = None
        self._lock = threading.Lock()
        self._kick = threading.Event()  # a new action: step now, not at the next tick
        self._step_lock = threading.Lock()
        self._last_step = time.monotonic()
        self._action: RobotAction | None = None
        self._action_ns = 0  # the current action's stamp, never later than the clock
        self._tracks: dict[int, tuple[float, PersonTrack]] = {}
        self._answers: dict[str, int] = {}  # customer action id -> customer track id
        self._state_pub = SamplePublisher(
            session, keys.key("robot", "state", self.robot_id, site=self.site),
            RobotState.schema_name, source=self.instance)

    def setup(self) -> None:
        site = self.site
        self.subscribers += [
            subscribe_samples(self.session, keys.key("behaviour", "action", self.robot_id,
                                                     site=site),
                              self._on_action, counters=self.counters, clock=self.clock),
            subscribe_samples(self.session, keys.kind_expr("perception", "track", site=site),
                              self._on_track, counters=self.counters),
            subscribe_samples(self.session,
                              keys.kind_expr("behaviour", "customer_action", site=site),
                              self._on_customer_action, counters=self.counters),
        ]
        self._last_step = time.monotonic()
        self.start_worker(self._loop, "control")

    # -- inputs (Zenoh threads: store and return) -------------------------------------------
    def _on_action(self, key: str, action: object) -> None:
        if not isinstance(action, RobotAction):
            self.counters.incr("invalid.schema")
            return
        if action.robot_id != self.robot_id:
            self.counters.incr("ignored.other_robot")
            return
        stamp = self.clock.capped(action.stamp_ns)
        with self._lock:
            if self._action is not None and stamp < self._action_ns:
                self.counters.incr("ignored.stale_action")
                return
            self._action, self._action_ns = action, stamp
        self.counters.incr("actions")
        if self.step_on_action:
            self.tick()  # on Zenoh's thread: the step is short (a body that drives itself)
        else:
            self._kick.set()

    def _on_track(self, key: str, track: object) -> None:
        if not isinstance(track, PersonTrack):
            self.counters.incr("invalid.schema")
            return
        with self._lock:
            if track.state == "lost":
                self._tracks.pop(track.track_id, None)
            else:
                self._tracks[track.track_id] = (time.monotonic(), track)

    def _on_customer_action(self, key: str, action: object) -> None:
        if not isinstance(action, CustomerAction):
            self.counters.incr("invalid.schema")
            return
        with self._lock:
            self._answers[action.action_id] = action.customer_track_id
            if len(self._answers) > 1000:
                self._answers.pop(next(iter(self._answers)))

    # -- control loop ------------------------------------------------------------------------
    def _loop(self) -> None:
        period = self.period_s / max(1.0, self.speed) ** 0.5
        while not self.stopping:
            self._kick.wait(period)
            self._kick.clear()
            if self.stopping:
                break
            self.tick()

    def tick(self) -> None:
        """One control step now, from the inputs so far (the loop's, or a new action's)."""
        with self._step_lock:
            if self.stopping:  # a callback's step after stop(): its publishers may be gone
                return
            now = time.monotonic()
            dt, self._last_step = min(now - self._last_step, 0.5) * self.speed, now
            with self._lock:
                for tid in [t for t, (seen, _) in self._tracks.items()
                            if now - seen > self.track_timeout_s]:
                    del self._tracks[tid]
                tracks = [t for _, t in self._tracks.values()]
                action = self._action
                hint = (self._answers.get(action.in_reply_to)
                        if action is not None and action.in_reply_to else None)
            try:
                status = self.advance(dt, action, tracks, hint)
                if status is not None:
                    self.last_status = status
                    self._publish(status)
                self.counters.incr("steps")
            except Exception:
                self.counters.incr("errors")
                log.exception("%s: control step failed", self.instance)

    def advance(self, dt: float, action: RobotAction | None, tracks: list[PersonTrack],
                hint: int | None) -> RobotStatus | None:
        """One control step; its status is published (None: nothing to publish yet). The
        simulated body drives itself; a subclass may drive a real one."""
        return self.controller.step(dt, action, tracks, hint)

    def _publish(self, status: RobotStatus) -> None:
        x, y, theta = status.pose
        try:
            self._state_pub.put(RobotState(
                stamp_ns=0, frame_id="world", source=self.instance, seq=0,
                robot_id=self.robot_id, x=x, y=y, theta_rad=theta, speaking=status.speaking,
                moving=status.moving, current_action_id=status.action_id,
                speech_text=status.speech_text))
        except zenoh.ZError as exc:
            log.warning("%s could not publish state: %s", self.instance, exc)
