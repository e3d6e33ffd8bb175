"""The simulator as a live service: sensors, phones and ground truth on the bus in real time.

Publishes exactly what the batch simulator records, paced against the wall clock (``speed``
times real time; 0 = as fast as possible), stamped with wall-clock time from the start.
"""

from __future__ import annotations

import threading
import time

import zenoh

from netrobot.bus.pubsub import SamplePublisher
from netrobot.messages import DepthFrame
from netrobot.service import Service
from netrobot.sim.behaviour import shop_day
from netrobot.sim.samples import FrameEncoder, Keyed
from netrobot.sim.scenario import Scenario
from netrobot.sim.world import Simulation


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
        self._publishers: dict[str, SamplePublisher] = {}
        self._thread: threading.Thread | None = None
        self.finished = threading.Event()

    def setup(self) -> None:
        self._thread = threading.Thread(target=self._run, name=f"{self.instance}-sim", daemon=True)
        self._thread.start()

    def teardown(self) -> None:
        if self._thread is not None:
            self._thread.join(timeout=5)
        for pub in self._publishers.values():
            pub.undeclare()

    def _publish(self, keyed: Keyed) -> None:
        pub = self._publishers.get(keyed.key)
        if pub is None:
            pub = self._publishers[keyed.key] = SamplePublisher(
                self.session, keyed.key, keyed.sample.schema_name, source=keyed.sample.source
            )
        if keyed.pixels is not None:
            assert isinstance(keyed.sample, DepthFrame)
            pub.put_depth(keyed.sample, keyed.pixels)
        else:
            pub.put(keyed.sample)
        self.counters.incr("published")

    def _run(self) -> None:
        start = time.monotonic()
        try:
            for frame in self.sim.frames():
                if self.stopping:
                    return
                if self.speed > 0:
                    delay = start + frame.t_s / self.speed - time.monotonic()
                    if delay > 0 and self.wait(delay):
                        return
                for keyed in self.encoder.encode(frame):
                    self._publish(keyed)
                self.counters.incr("frames")
            for keyed in self.encoder.flush(self.sim.t):
                self._publish(keyed)
        finally:
            self.finished.set()
