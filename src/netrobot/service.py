"""The life cycle every netrobot service shares: liveliness, periodic health, clean stop.

A service is a plain object around an open session, so a test runs it in-process on an
in-process peer and ``services/<name>.py`` runs the same class as its own process.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any, ClassVar

import zenoh

from netrobot import keys
from netrobot.bus.pubsub import Counters, SamplePublisher
from netrobot.messages import ServiceHealth

log = logging.getLogger(__name__)


class Service:
    """Base class: subclasses set ``name`` and override :meth:`setup` / :meth:`teardown`."""

    name: ClassVar[str] = "service"

    def __init__(
        self,
        session: zenoh.Session,
        *,
        site: str = keys.DEFAULT_SITE,
        instance: str | None = None,
        health_period_s: float = 1.0,
    ) -> None:
        self.session = session
        self.site = site
        self.instance = instance or f"{self.name}-{uuid.uuid4().hex[:6]}"
        self.health_period_s = health_period_s
        self.counters = Counters()
        self.model_version: str | None = None
        self._stop = threading.Event()
        self._started_at = time.monotonic()
        self._token: zenoh.LivelinessToken | None = None
        self._health_thread: threading.Thread | None = None
        self._health_pub: SamplePublisher | None = None
        self._last_counts: dict[str, int] = {}
        self._last_health = time.monotonic()
        self.subscribers: list[Any] = []
        """Declared in :meth:`setup`; undeclared by :meth:`stop` before :meth:`teardown`."""
        self._workers: list[threading.Thread] = []

    def start_worker(self, target: Callable[[], None], name: str = "work") -> threading.Thread:
        """A daemon thread running ``target`` (which returns once :attr:`stopping`); joined
        by :meth:`stop`, after the subscribers that feed it are gone."""
        thread = threading.Thread(target=target, name=f"{self.instance}-{name}", daemon=True)
        self._workers.append(thread)
        thread.start()
        return thread

    # -- hooks -----------------------------------------------------------------------------
    def setup(self) -> None:
        """Declare subscribers and publishers; called once by :meth:`start`."""

    def teardown(self) -> None:
        """Release what :meth:`setup` made beyond :attr:`subscribers` and the workers (those
        :meth:`stop` releases first); called once by :meth:`stop`."""

    def status(self) -> tuple[str, str]:
        """(``ok`` | ``degraded`` | ``error``, message) for the health sample."""
        return "ok", ""

    # -- life cycle ------------------------------------------------------------------------
    def start(self) -> Service:
        self.setup()
        self._token = self.session.liveliness().declare_token(
            keys.liveliness_key(self.name, self.instance, site=self.site)
        )
        self._health_pub = SamplePublisher(
            self.session,
            keys.key("system", "health", self.instance, site=self.site),
            ServiceHealth.schema_name,
            source=self.instance,
        )
        self._health_thread = threading.Thread(
            target=self._health_loop, name=f"{self.instance}-health", daemon=True
        )
        self._health_thread.start()
        log.info("%s started", self.instance)
        return self

    def stop(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        if self._health_thread is not None:
            self._health_thread.join(timeout=5)
        for sub in self.subscribers:
            sub.undeclare()
        self.subscribers.clear()
        for thread in self._workers:
            thread.join(timeout=5)
        self.teardown()
        self.publish_health()
        if self._token is not None:
            self._token.undeclare()
        log.info("%s stopped", self.instance)

    def __enter__(self) -> Service:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until :meth:`stop` is called (or the timeout passes); True when stopping."""
        return self._stop.wait(timeout)

    # -- health ----------------------------------------------------------------------------
    def health(self) -> ServiceHealth:
        now = time.monotonic()
        counts = self.counters.snapshot()
        dt = max(now - self._last_health, 1e-9)
        rates = {k: (v - self._last_counts.get(k, 0)) / dt for k, v in counts.items()}
        self._last_counts, self._last_health = counts, now
        status, message = self.status()
        return ServiceHealth(
            stamp_ns=0,
            frame_id="world",
            source=self.instance,
            seq=0,
            service=self.name,
            instance=self.instance,
            host=socket.gethostname(),
            pid=os.getpid(),
            uptime_s=now - self._started_at,
            status=status,
            counters=counts,
            rates=rates,
            model_version=self.model_version,
            message=message,
        )

    def publish_health(self) -> None:
        if self._health_pub is None:
            return
        try:
            self._health_pub.put(self.health())
        except zenoh.ZError as exc:
            log.warning("%s could not publish health: %s", self.instance, exc)

    def _health_loop(self) -> None:
        while not self._stop.wait(self.health_period_s):
            self.publish_health()
