"""Fault injection for the deployed bus: kill -9 the site's router, restart it, time recovery.

Services run as Zenoh clients of one router (``render.client_config``). Zenoh 1.x keeps
retrying a lost router (``connect/timeout_ms`` -1, ``exit_on_failure`` false, retry period
250 ms doubling to 1 s) and re-declares subscribers, publishers and liveliness tokens on
the new link by itself, so no service code reacts to a restart; what remains to know is how
long the bus is deaf. :func:`router_restart_recovery` answers that with a real
router process and two real client sessions. A client opened before any router exists
blocks in ``zenoh.open`` until one is there (timeout -1); a peer opens at once and links
when the router appears.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

import zenoh

from netrobot import keys
from netrobot.bus.local import loopback_endpoint
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.bus.session import SessionSettings, open_session
from netrobot.deploy import render
from netrobot.deploy.topology import HostSpec, Topology
from netrobot.errors import ConfigError
from netrobot.messages import RobotState


class RouterProcess:
    """``netrobot router -l ENDPOINT`` as a subprocess that can be killed and started again.

    The same endpoint every time, as systemd restarts the site's router; :meth:`start`
    returns once the router says it is running (it listens a little before it says so, so
    clients may already be back by then).
    """

    def __init__(self, endpoint: str, *, startup_timeout_s: float = 30.0) -> None:
        self.endpoint = endpoint
        self.startup_timeout_s = startup_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.zid = ""
        self.started_at = self.running_at = 0.0
        """``time.monotonic()`` of the last start, and of its "running" line."""

    def start(self) -> float:
        """Start the router and wait until it runs; returns ``time.monotonic()`` of the start."""
        if self.running:
            raise ConfigError(f"a router already runs on {self.endpoint}")
        self.started_at = time.monotonic()
        proc = subprocess.Popen(
            [sys.executable, "-m", "netrobot", "router", "-l", self.endpoint],
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            text=True,
        )
        self.proc = proc
        assert proc.stderr is not None
        first: list[str] = []
        reader = threading.Thread(target=lambda: first.append(proc.stderr.readline()))
        reader.start()
        reader.join(self.startup_timeout_s)
        line = first[0] if first else ""
        if "running" not in line:
            self.kill()
            raise ConfigError(f"router on {self.endpoint} did not start: {line.strip()!r}")
        self.running_at = time.monotonic()
        self.zid = line.split()[1] if len(line.split()) > 1 else ""
        # keep draining stderr so a chatty router never blocks on a full pipe
        threading.Thread(target=proc.stderr.read, daemon=True).start()
        return self.started_at

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """kill -9: no goodbye to the clients, as a crash or power loss."""
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)

    def stop(self) -> None:
        """Ctrl-C, then kill if it does not exit."""
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.kill()

    def __enter__(self) -> RouterProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def client_settings(endpoint: str, *, site: str = "faults") -> SessionSettings:
    """Session settings of a service host, rendered by ``render.client_config`` as deployed.

    ``endpoint`` is the router's ``tcp/<address>:<port>``; a one-router topology around it
    yields the same ``connect`` block (retry, timeout, exit_on_failure) a shop host gets.
    """
    proto, _, rest = endpoint.partition("/")
    address, _, port = rest.rpartition(":")
    if proto != "tcp" or not address or not port.isdigit():
        raise ConfigError(f"expected tcp/<address>:<port>, got {endpoint!r}")
    topology = Topology(
        site=site,
        router="router",
        hosts={
            "router": HostSpec(address=address, port=int(port)),
            "service": HostSpec(address=address),
        },
    )
    config = render.client_config(topology, "service")
    overrides = tuple(f"{name}:{json.dumps(value)}" for name, value in config.items())
    return SessionSettings(mode="client", site=site, overrides=overrides)


@dataclass(frozen=True)
class RestartRecovery:
    """Seconds from the restart of the killed router (its process start, as systemd would)."""

    sample_s: float
    """Until a sample published by one client reaches the other."""
    liveliness_s: float
    """Until the publisher's liveliness token is seen again (what ``netrobot status`` uses)."""
    router_start_s: float
    """Until the router printed that it runs: an upper bound of its start-up (it listens
    earlier, and clients are often back before the line is read)."""


class Probe:
    """A publisher client that puts a sample every ``period_s`` (from a thread, through the
    outage too) and a subscriber client that stamps the first sample and the first token
    announcement after each :meth:`reset`."""

    def __init__(
        self, publisher: zenoh.Session, subscriber: zenoh.Session, site: str,
        period_s: float = 0.005,
    ) -> None:
        self.key = keys.key("robot", "state", "fault-probe", site=site)
        token_key = keys.liveliness_key("probe", "fault-probe", site=site)
        self._arrived = threading.Event()
        self._token_seen = threading.Event()
        self._stop = threading.Event()
        self.sample_at = self.token_at = 0.0
        self.sub = subscribe_samples(subscriber, self.key, self._on_sample)
        self.token_sub = subscriber.liveliness().declare_subscriber(
            token_key, self._on_token, history=True
        )
        self.token = publisher.liveliness().declare_token(token_key)
        self.pub = SamplePublisher(publisher, self.key, RobotState.schema_name, source="probe")
        self._thread = threading.Thread(target=self._publish, args=(period_s,), daemon=True)
        self._thread.start()

    def _publish(self, period_s: float) -> None:
        state = RobotState(stamp_ns=0, frame_id="world", source="probe", seq=0,
                           robot_id="probe", x=0.0, y=0.0, theta_rad=0.0, speaking=False,
                           moving=False)
        while not self._stop.wait(period_s):
            self.pub.put(state)

    def _on_sample(self, key: str, sample: object) -> None:
        if not self._arrived.is_set():
            self.sample_at = time.monotonic()
            self._arrived.set()

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT and not self._token_seen.is_set():
            self.token_at = time.monotonic()
            self._token_seen.set()

    def reset(self) -> None:
        self._arrived.clear()
        self._token_seen.clear()

    def wait_sample(self, timeout_s: float) -> float:
        """``time.monotonic()`` when the first sample since :meth:`reset` arrived."""
        if not self._arrived.wait(timeout_s):
            raise TimeoutError(f"no sample through the router within {timeout_s} s")
        return self.sample_at

    def wait_token(self, timeout_s: float) -> float:
        """``time.monotonic()`` when the publisher's token was first (re)announced."""
        if not self._token_seen.wait(timeout_s):
            raise TimeoutError(f"liveliness token not seen again within {timeout_s} s")
        return self.token_at

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def router_restart_recovery(
    endpoint: str | None = None,
    *,
    site: str = "faults",
    down_s: float = 0.5,
    timeout_s: float = 10.0,
) -> RestartRecovery:
    """Kill -9 a router between two connected clients, restart it, time the recovery.

    ``endpoint``: where the router listens (default a free loopback port); ``down_s``: how
    long it stays dead; ``timeout_s``: the most to wait for each step.
    """
    endpoint = endpoint or loopback_endpoint()
    settings = client_settings(endpoint, site=site)
    with RouterProcess(endpoint) as router:
        router.start()
        with open_session(settings) as pub_session, open_session(settings) as sub_session:
            probe = Probe(pub_session, sub_session, site)
            try:
                probe.wait_sample(timeout_s)
                probe.wait_token(timeout_s)
                router.kill()
                time.sleep(down_s)
                probe.reset()  # nothing arrives with the router dead
                started = router.start()
                arrived = probe.wait_sample(timeout_s)
                token = probe.wait_token(timeout_s)
            finally:
                probe.close()
    return RestartRecovery(arrived - started, token - started, router.running_at - started)
