"""The simulator as a live service: sensors, phones and ground truth on the bus in real time.

Publishes exactly what the batch simulator records, paced against the wall clock (``speed``
times real time; 0 = as fast as possible), stamped with wall-clock time from the start.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import zenoh

from netrobot.bus.pubsub import Counters, SamplePublisher
from netrobot.messages import DepthFrame, Sample
from netrobot.recording.player import Pacer
from netrobot.service import Service
from netrobot.sim.behaviour import shop_day
from netrobot.sim.samples import FrameEncoder, Keyed
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Simulation


class KeyedPublishers:
    """One publisher per key, declared on first use: a simulated shop's keys (one per person
    track, sensor, phone) are known only as its frames come."""

    def __init__(self, session: zenoh.Session, counters: Counters) -> None:
        self.session = session
        self.counters = counters
        self._publishers: dict[str, SamplePublisher] = {}

    def put(self, key: str, sample: Sample, pixels: np.ndarray | None = None) -> None:
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = SamplePublisher(
                self.session, key, sample.schema_name, source=sample.source)
        if pixels is not None:
            assert isinstance(sample, DepthFrame)
            pub.put_depth(sample, pixels)
        else:
            pub.put(sample)
        self.counters.incr("published")

    def close(self) -> None:
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()


def pace(service: Service, pacer: Pacer, t_s: float) -> bool:
    """Wait until simulated time ``t_s`` is due on the wall clock; True if stopping."""
    delay = pacer.delay(int(t_s * 1e9), time.monotonic())
    return delay > 0 and service.wait(delay)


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
            scenario, site=scenario.site, depth=depth, seed=seed, epoch_ns=time.time_ns()
        )
        self.publishers = KeyedPublishers(session, self.counters)
        self.finished = threading.Event()

    def setup(self) -> None:
        self.start_worker(self._run, "sim")

    def teardown(self) -> None:
        self.publishers.close()

    def _publish(self, keyed: Keyed) -> None:
        self.publishers.put(keyed.key, keyed.sample, keyed.pixels)

    def _run(self) -> None:
        pacer = Pacer(self.speed)
        try:
            for frame in self.sim.frames():
                if self.stopping or pace(self, pacer, frame.t_s):
                    return
                for keyed in self.encoder.encode(frame):
                    self._publish(keyed)
                self.counters.incr("frames")
            for keyed in self.encoder.flush(self.sim.t):
                self._publish(keyed)
        finally:
            self.finished.set()
