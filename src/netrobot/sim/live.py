"""The simulator as a live service: sensors, phones and ground truth on the bus in real time.

Publishes exactly what the batch simulator records, paced against the wall clock (``speed``
times real time; 0 = as fast as possible), stamped with wall-clock time from the start.
:func:`publish_paced` is the one loop every live simulation runs (the human-human shop here,
the robot-served shop in :mod:`netrobot.sim.robot_world`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable

import zenoh

from netrobot.recording.player import Pacer
from netrobot.service import Service
from netrobot.sim.behaviour import shop_day
from netrobot.sim.samples import FrameEncoder, Keyed
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Frame, Simulation


def publish_keyed(service: Service, keyed: Keyed) -> None:
    """One simulated sample on its key, through the service's publishers (counted)."""
    service.publishers.put(keyed.key, keyed.sample, keyed.pixels)
    service.counters.incr("published")


def publish_paced(service: Service, frames: Iterable[Frame], encoder: FrameEncoder,
                  speed: float, publish: Callable[[Keyed], None] | None = None) -> None:
    """Publish every frame's samples when its simulated time is due on the wall clock (at
    ``speed`` times real time), then the encoder's last held samples; returns early when the
    service stops. ``publish(keyed)`` defaults to :func:`publish_keyed`."""
    publish = publish or (lambda keyed: publish_keyed(service, keyed))
    pacer = Pacer(speed)
    last_t = 0.0
    for frame in frames:
        delay = pacer.delay(int(frame.t_s * 1e9), time.monotonic())
        if service.stopping or (delay > 0 and service.wait(delay)):
            return
        for keyed in encoder.encode(frame):
            publish(keyed)
        service.counters.incr("frames")
        last_t = frame.t_s
    for keyed in encoder.flush(last_t):
        publish(keyed)


class LiveSimulator(Service):
    name = "simulator"

    def __init__(
        self,
        session: zenoh.Session,
        scenario: Scenario,
        *,
        interactions: int,
        seed: int = 0,
        depth: bool = True,
        skeletons: bool = True,
        speed: float = 1.0,
        rate_hz: float | None = None,
        **kwargs: object,
    ) -> None:
        super().__init__(session, site=scenario.site, **kwargs)  # type: ignore[arg-type]
        self.scenario = scenario
        self.speed = speed
        self.sim = Simulation(scenario, seed=seed, dt=1.0 / (rate_hz or (30.0 if depth else 10.0)))
        self.sim.run_script(shop_day(self.sim, interactions))
        self.encoder = FrameEncoder(
            scenario, site=self.site, depth=depth, seed=seed, epoch_ns=time.time_ns(),
            skeletons=skeletons)
        self.finished = threading.Event()

    def setup(self) -> None:
        self.start_worker(self._run, "sim")

    def _run(self) -> None:
        try:
            publish_paced(self, self.sim.frames(), self.encoder, self.speed)
        finally:
            self.finished.set()
