"""The frame every netrobot service shares: liveliness, periodic health, inputs handed to
one worker thread, a publisher per key, clean stop.

A service is a plain object around an open session, so a test runs it in-process on an
in-process peer and ``services/<name>.py`` runs the same class as its own process.

Inputs (:meth:`Service.follow` and :meth:`Service.follow_latest`) never run the service's
work in a Zenoh callback: the callback decodes or copies the sample into an
:class:`~netrobot.bus.inbox.Inbox` (every sample, in order) or a
:class:`~netrobot.bus.inbox.Mailbox` (only the newest), and the service's one worker thread
handles them. Bad samples never stop a service: undecodable ones are counted
``invalid.<reason>``, a full inbox ``dropped``, a handler that raises ``errors``, and a
sample whose stamp the service's own clock (:class:`~netrobot.clock.ServiceClock`) does not
believe ``invalid.clock``.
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
from netrobot.bus.inbox import Inbox, Mailbox
from netrobot.bus.pubsub import (
    Counters,
    PublisherCache,
    RawSample,
    SamplePublisher,
    subscribe_samples,
    to_raw,
)
from netrobot.clock import ServiceClock
from netrobot.errors import SampleError
from netrobot.messages import ServiceHealth
from netrobot.shop.site import Site

log = logging.getLogger(__name__)
INBOX_SIZE = 20_000
"""Samples a service's inbox holds before it refuses more (counted ``dropped``)."""


class Service:
    """Base class: subclasses set ``name`` and override :meth:`setup` / :meth:`teardown`."""

    name: ClassVar[str] = "service"
    express: ClassVar[bool] = False
    """Whether :meth:`publish` sends each sample at once rather than batching (latency
    over throughput: tracks and detections)."""

    def __init__(
        self,
        session: zenoh.Session,
        *,
        site: str | Site = keys.DEFAULT_SITE,
        instance: str | None = None,
        health_period_s: float = 1.0,
        clock: ServiceClock | None = None,
    ) -> None:
        self.session = session
        self.site = site.name if isinstance(site, Site) else site
        """The site's name: the ``<site>`` chunk of every key the service uses."""
        self.site_description = site if isinstance(site, Site) else None
        """The site itself, when the service was given it (services that reason about the
        shop's layout need it; the others only need its name)."""
        self.instance = instance or f"{self.name}-{uuid.uuid4().hex[:6]}"
        self.health_period_s = health_period_s
        self.counters = Counters()
        self.clock = clock or ServiceClock()
        """What this service believes of sample stamps (the wall clock of a live site)."""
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
        self.publishers = PublisherCache(session, source=self.instance, express=self.express)
        """The service's publishers, one per key; undeclared by :meth:`stop`."""
        self._inbox: Inbox[tuple[Callable[[str, Any], None], str, Any]] | None = None
        self._mailbox: Mailbox[tuple[Callable[[RawSample], None], RawSample]] | None = None

    # -- inputs ----------------------------------------------------------------------------
    def follow(self, key_expr: str, handler: Callable[[str, Any], None]) -> None:
        """Decoded samples of ``key_expr``, every one in arrival order (across every
        :meth:`follow` of this service), to ``handler(key, sample)`` on the worker thread;
        those whose stamp the service's :attr:`clock` does not believe are counted
        ``invalid.clock`` instead."""
        if self._inbox is None:
            self._inbox = Inbox(INBOX_SIZE)
            self.start_worker(self._drain_inbox, "inbox")
        inbox = self._inbox

        def enqueue(key: str, sample: Any) -> None:
            if not inbox.put((handler, key, sample)):
                self.counters.incr("dropped")

        self.subscribers.append(subscribe_samples(
            self.session, key_expr, enqueue, counters=self.counters, clock=self.clock))

    def follow_latest(self, key_expr: str, process: Callable[[RawSample], None]) -> None:
        """Only the newest raw sample of ``key_expr`` to ``process`` on the worker thread;
        one replaced before it was processed counts ``dropped``. ``process`` decodes, and a
        :class:`~netrobot.errors.SampleError` it raises counts ``invalid.<reason>``."""
        if self._mailbox is None:
            self._mailbox = Mailbox()
            self.start_worker(self._drain_mailbox, "mailbox")
        mailbox = self._mailbox

        def enqueue(sample: zenoh.Sample) -> None:
            if mailbox.put((process, to_raw(sample))):
                self.counters.incr("dropped")

        self.subscribers.append(self.session.declare_subscriber(key_expr, enqueue))

    @property
    def idle(self) -> bool:
        """Nothing followed is still waiting or being handled (for tests and tools)."""
        return self._inbox is None or self._inbox.idle

    def _drain_inbox(self) -> None:
        assert self._inbox is not None
        inbox = self._inbox
        while not self.stopping:
            item = inbox.take(timeout=0.2)
            if item is None:
                continue
            handler, key, sample = item
            try:
                handler(key, sample)
            except Exception:
                self.counters.incr("errors")
                log.exception("%s failed on %s", self.instance, key)
            finally:
                inbox.done()

    def _drain_mailbox(self) -> None:
        assert self._mailbox is not None
        while not self.stopping:
            item = self._mailbox.take(timeout=0.2)
            if item is None:
                continue
            process, raw = item
            try:
                process(raw)
            except SampleError as exc:
                self.counters.incr(f"invalid.{exc.reason}")
                log.warning("%s: %s", self.instance, exc)
            except Exception:
                self.counters.incr("errors")
                log.exception("%s failed on %s", self.instance, raw.key)

    def expect(self, sample: Any, kind: type) -> bool:
        """Whether ``sample`` is a ``kind``; counts ``invalid.wrong_schema`` if not."""
        if isinstance(sample, kind):
            return True
        self.counters.incr("invalid.wrong_schema")
        return False

    def publish(self, domain: str, kind: str, entity: str | int, sample: Any) -> Any:
        """Publish ``sample`` on this site's ``<domain>/<kind>/<entity>`` key."""
        key = keys.key(domain, kind, entity, site=self.site)
        return self.publishers.get(key, keys.KINDS[(domain, kind)]).put(sample)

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
        self.publishers.close()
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
