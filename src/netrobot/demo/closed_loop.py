"""The closed loop in one process: simulated customers <-> services <-> the robot.

Every piece is a :class:`~netrobot.service.Service` on its own session, so a test runs them
in-process on in-process peers and ``netrobot demo`` runs each as its own process:

* the simulated shop with robot-served customers (:class:`~netrobot.sim.robot_world.RobotWorld`);
* the robot: a :class:`~netrobot.robot.RobotClient` around a
  :class:`~netrobot.robot.RobotController` for the site, its clock scaled by ``speed`` like
  the world's;
* perception: the simulated ceiling sensors' detections (the detection-level sensor model,
  :mod:`netrobot.sim.detections`) into the real tracker service, which labels the robot's
  track from ``robot/state``;
* the learned shopkeeper: segmentation, formation and behaviour services on the tracker's
  tracks, judging stamps by the simulated shop's timeline
  (:class:`~netrobot.clock.ServiceClock` at ``speed``);
* a :class:`~netrobot.demo.transcript.Transcript` of customer and robot actions.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import zenoh

from netrobot.clock import ServiceClock
from netrobot.demo.transcript import Transcript
from netrobot.learning.model import ShopkeeperModel
from netrobot.learning.services import BehaviourService, FormationService, SegmentationService
from netrobot.perception.cue_service import BodyCueService
from netrobot.perception.gestures import GestureRecognizer
from netrobot.perception.services import TrackerService
from netrobot.perception.stream import tracker_for
from netrobot.robot.client import RobotClient, RobotController
from netrobot.service import Service
from netrobot.shop.site import Site
from netrobot.sim.robot_customer import CustomerPlan
from netrobot.sim.robot_world import ROBOT_ID, RobotWorld
from netrobot.sim.scenario import Scenario


def make_robot(session: zenoh.Session, site: Site, model: ShopkeeperModel | None = None, *,
               robot_id: str = ROBOT_ID, speed: float = 1.0, **kwargs: object) -> RobotClient:
    """The robot client for ``site``; the model's learned shopkeeper stop locations are
    its named places."""
    stops = None if model is None else model.stops
    controller = RobotController.from_site(
        site, robot_id=robot_id, stop_centres=stops.centres_by_name() if stops else None)
    kwargs.setdefault("site", site)
    kwargs.setdefault("clock", ServiceClock(speed=speed))  # the simulated shop's timeline
    return RobotClient(session, controller, speed=speed, **kwargs)  # type: ignore[arg-type]


@dataclass
class ClosedLoop:
    world: RobotWorld
    robot: RobotClient
    services: list[Service]
    transcript: Transcript


@contextlib.contextmanager
def closed_loop(sessions: Sequence[zenoh.Session], scenario: Scenario,
                model: ShopkeeperModel | None, plans: Sequence[CustomerPlan], *,
                speed: float = 4.0, seed: int = 0, robot_id: str = ROBOT_ID,
                track_kind: str = "perception", site_source: str | Path | None = None,
                gestures: GestureRecognizer | None = None,
                **world_kwargs: object) -> Iterator[ClosedLoop]:
    """Every piece of the loop on ``sessions`` (one is enough; three spread them: world,
    robot, learned services), started; stopped on exit. ``site_source``: the site file the
    behaviour service reads its product table from while it runs (default: the
    scenario's site as given). With ``gestures``, the gesture service reads the simulated
    skeletons and the behaviour service hears nods and shakes."""
    s_world, s_robot, s_learn = (list(sessions) * 3)[:3]
    site = scenario.site
    timeline = {"site": site, "clock": ServiceClock(speed=speed)}  # the simulated shop's
    rate_hz = float(world_kwargs.get("rate_hz", 10.0))  # type: ignore[arg-type]
    services: list[Service] = [
        TrackerService(s_world, tracker_for(site, rate_hz), **timeline),
        SegmentationService(s_learn, model, track_kind=track_kind, **timeline),
        FormationService(s_learn, model, track_kind=track_kind, **timeline),
        BehaviourService(s_learn, model, robot_id=robot_id, track_kind=track_kind,
                         site_source=site_source, **timeline),
    ]
    if gestures is not None:
        services.append(BodyCueService(s_learn, gestures, track_kind=track_kind, **timeline))
    robot = make_robot(s_robot, site, model, robot_id=robot_id, speed=speed)
    world_kwargs.setdefault("detections", True)
    world = RobotWorld(s_world, scenario, plans, robot_id=robot_id, seed=seed, speed=speed,
                       **world_kwargs)  # type: ignore[arg-type]
    transcript = Transcript().attach(s_world, site.name)
    with contextlib.ExitStack() as stack:
        for service in [*services, robot]:
            stack.enter_context(service)
        time.sleep(0.3)
        stack.enter_context(world)
        try:
            yield ClosedLoop(world, robot, services, transcript)
        finally:
            transcript.detach()
