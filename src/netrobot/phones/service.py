"""The phone ingestion service: the phones' web server, on the bus (docs/phones.md).

:class:`PhoneIngestService` runs the aiohttp application of :mod:`netrobot.phones.server`
on its own thread and event loop, publishes every accepted utterance as an ``AsrUtterance``
at ``speech/utterance/<device_id>`` with the speaker's track, publishes speaker-track
associations at ``speech/association/<device_id>`` whenever they change, and feeds the
associator with the person tracks on the bus.

In a test::

    with PhoneIngestService(session, PhoneIngestConfig(host="127.0.0.1", port=0,
                                                       enrol_code="c0de"), site=SITE) as svc:
        url = svc.url          # http://127.0.0.1:<free port>
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import resource
import ssl
import threading
import time
from typing import Any

import msgspec
import zenoh
from aiohttp import web

from netrobot import keys
from netrobot.bus.pubsub import Counters, SamplePublisher, subscribe_samples
from netrobot.errors import ConfigError
from netrobot.messages import AsrUtterance, PersonTrack
from netrobot.phones.config import PhoneIngestConfig
from netrobot.phones.registry import Device
from netrobot.phones.server import PhoneServer
from netrobot.service import Service

log = logging.getLogger(__name__)
START_TIMEOUT_S = 10.0
REFRESH_PERIOD_S = 1.0


def _allow_open_files(wanted: int) -> None:
    """Every connected phone holds a socket: let this process open that many files."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY or soft >= wanted:
        return
    target = wanted if hard == resource.RLIM_INFINITY else min(wanted, hard)
    if target > soft:
        resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    if target < wanted:
        log.warning("only %d open files allowed (hard limit): fewer phones can connect", hard)


class PhoneIngestService(Service):
    """Phones in (HTTP/WebSocket), utterances and speaker associations out."""

    name = "phones"

    def __init__(
        self,
        session: zenoh.Session,
        config: PhoneIngestConfig | None = None,
        *,
        associator: Any = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(session, **kwargs)
        self.config = config or PhoneIngestConfig()
        self.associator = associator
        self.server: PhoneServer | None = None
        self.port: int | None = None
        self._lock = threading.Lock()
        self._utterance_pubs: dict[str, SamplePublisher] = {}
        self._association_pubs: dict[str, SamplePublisher] = {}
        self._track_counters = Counters()
        self._subscriber: zenoh.Subscriber | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.counters.track("tracks_received", lambda: self._track_counters["received"])

    # -- where --------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The server's base URL (``localhost`` when it listens on every interface)."""
        if self.port is None:
            raise RuntimeError("the phone service is not started")
        host = self.config.host
        if host in ("", "0.0.0.0", "::"):
            host = "localhost"
        elif ":" in host:
            host = f"[{host}]"
        return f"{'https' if self.config.tls else 'http'}://{host}:{self.port}"

    @property
    def enrol_url(self) -> str:
        return f"{self.url}/?code={self.config.enrol_code}"

    # -- life cycle -----------------------------------------------------------------------
    def setup(self) -> None:
        _allow_open_files(self.config.max_devices + 256)
        if self.associator is None:
            from netrobot.phones.association import SpeakerAssociator

            self.associator = SpeakerAssociator()
        context = self.config.ssl_context()
        self.server = PhoneServer(self.config, self, self.counters)
        self._thread = threading.Thread(target=self._run, args=(context,),
                                        name=f"{self.instance}-http", daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            raise ConfigError(f"the phone server did not start within {START_TIMEOUT_S} s")
        if self._error is not None:
            self._thread.join(timeout=5)
            raise ConfigError(f"the phone server cannot listen on {self.config.host}:"
                              f"{self.config.port}: {self._error}") from self._error
        self._subscriber = subscribe_samples(
            self.session, keys.kind_expr("perception", "track", site=self.site),
            self._on_track, counters=self._track_counters, clock=self.clock)
        log.info("%s serving phones at %s", self.instance, self.url)

    def teardown(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=15)
        for pub in [*self._utterance_pubs.values(), *self._association_pubs.values()]:
            with contextlib.suppress(zenoh.ZError):
                pub.undeclare()

    def status(self) -> tuple[str, str]:
        if self._thread is not None and not self._thread.is_alive() and not self.stopping:
            return "error", "the phone web server stopped"
        return "ok", ""

    def _run(self, context: ssl.SSLContext | None) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        self._loop = loop
        try:
            loop.run_until_complete(self._start_site(context))
        except BaseException as exc:  # the port is taken, the address is wrong, ...
            self._error = exc
            self._ready.set()
            if self._runner is not None:
                loop.run_until_complete(self._runner.cleanup())
            loop.close()
            return
        self._ready.set()
        refresher = loop.create_task(self._refresh_loop())
        try:
            loop.run_forever()
        finally:
            refresher.cancel()
            try:
                loop.run_until_complete(self._runner.cleanup())  # type: ignore[union-attr]
            except Exception:
                log.exception("%s: phone server cleanup failed", self.instance)
            loop.close()

    async def _start_site(self, context: ssl.SSLContext | None) -> None:
        assert self.server is not None
        self._runner = web.AppRunner(self.server.app(), access_log=None,
                                     handle_signals=False, shutdown_timeout=2.0,
                                     logger=self.server.http_log)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.config.host, self.config.port,
                           ssl_context=context)
        await site.start()
        self.port = self._runner.addresses[0][1]

    async def _refresh_loop(self) -> None:
        """Now and then, let the associator drop tracks that stopped arriving."""
        while True:
            await asyncio.sleep(REFRESH_PERIOD_S)
            try:
                with self._lock:
                    self.associator.refresh(time.time_ns())
                    self._publish_changes()
            except Exception:
                self.counters.incr("errors")
                log.exception("%s: association refresh failed", self.instance)

    # -- the server's backend (called on the event loop's thread) ------------------------
    def device_registered(self, device: Device) -> None:
        with self._lock:
            self.associator.register(device.device_id, device.role, spot=device.spot,
                                     display_name=device.display_name)
            self._publish_changes()

    def publish_utterance(self, utterance: AsrUtterance) -> AsrUtterance:
        with self._lock:
            # The server's receive time, not the tap: a phone clock gone wrong must not move
            # the associator's clock (it drops tracks older than that by a second).
            now_ns = utterance.received_ns or time.time_ns()
            association = self.associator.associate(utterance.device_id, now_ns)
            self._publish_changes()
            utterance = msgspec.structs.replace(utterance, track_id=association.track_id)
            pub = self._utterance_pubs.get(utterance.device_id)
            if pub is None:
                pub = SamplePublisher(
                    self.session, keys.key("speech", "utterance", utterance.device_id,
                                           site=self.site),
                    AsrUtterance.schema_name, source=utterance.device_id)
                self._utterance_pubs[utterance.device_id] = pub
            return pub.put(utterance)

    def assign(self, device_id: str, track_id: int | None) -> None:
        with self._lock:
            self.associator.assign(device_id, track_id)
            self._publish_changes()

    # -- associations -----------------------------------------------------------------------
    def _on_track(self, _key: str, track: PersonTrack) -> None:
        with self._lock:
            self.associator.update_tracks([track])
            self._publish_changes()

    def _publish_changes(self) -> None:
        """Publish every association that changed (the caller holds the lock)."""
        for association in self.associator.changed():
            pub = self._association_pubs.get(association.device_id)
            if pub is None:
                pub = SamplePublisher(
                    self.session, keys.key("speech", "association", association.device_id,
                                           site=self.site),
                    association.schema_name, source=self.instance)
                self._association_pubs[association.device_id] = pub
            try:
                pub.put(association)
                self.counters.incr("associations")
            except zenoh.ZError as exc:
                self.counters.incr("errors")
                log.warning("%s: association of %s not published: %s", self.instance,
                            association.device_id, exc)
