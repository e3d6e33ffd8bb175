"""Whether a session is linked to the rest of the bus, from Zenoh's transport events.

Zenoh 1.x re-declares subscribers, publishers and liveliness tokens by itself when a link
comes back, so services need not react to a lost router; but while it is gone nothing
arrives, and a recorder must say so in its file. :class:`LinkWatcher` follows
``session.info.declare_transport_events_listener`` and reports each change of state:

* linked = at least one router transport is open, or (a session that has never seen a
  router, e.g. peers meshed without one) at least one transport of any kind.

Losing the router while a few peers remain counts as unlinked: whatever clients publish
goes through the router.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LinkChange:
    """One change of link state; ``at_ns`` is the wall clock when Zenoh reported it."""

    linked: bool
    at_ns: int
    remote: str
    """The transport whose opening or closing changed the state, as ``<whatami>/<zid>``."""
    routers: int
    peers: int
    initial: bool = False
    """The state when watching began (only reported when unlinked)."""


class LinkWatcher:
    """Tracks a session's open transports and reports every change of link state, in order.

    ``on_change`` runs on a Zenoh thread with the watcher's lock held (so changes arrive in
    the order they happened, the unlinked initial state included): keep it short.
    """

    def __init__(
        self, session: zenoh.Session, on_change: Callable[[LinkChange], None] | None = None
    ) -> None:
        self._on_change = on_change
        self._lock = threading.RLock()
        self._open: dict[str, str] = {}  # zid -> "router" | "peer" | "client"
        self._seen_router = False
        self._linked = False
        self._listener = session.info.declare_transport_events_listener(
            self._on_event, history=True
        )
        with self._lock:
            # the history comes on Zenoh's callback thread: do not rely on its timing
            for transport in session.info.transports():
                self._add(str(transport.zid), _kind(transport))
            linked = self._is_linked()
            if linked != self._linked:
                self._linked = linked
                self._emit(linked, "", initial=True)
            elif not linked:
                self._emit(False, "", initial=True)

    @property
    def linked(self) -> bool:
        with self._lock:
            return self._linked

    @property
    def transports(self) -> dict[str, str]:
        """Open transports: remote zid -> what it is (router, peer, client)."""
        with self._lock:
            return dict(self._open)

    def _is_linked(self) -> bool:
        kinds = self._open.values()
        if self._seen_router:
            return "router" in kinds
        return bool(self._open)

    def _add(self, zid: str, kind: str) -> None:
        self._open[zid] = kind
        self._seen_router |= kind == "router"

    def _on_event(self, event: zenoh.TransportEvent) -> None:
        transport = event.transport
        zid, kind = str(transport.zid), _kind(transport)
        with self._lock:
            if event.kind == zenoh.SampleKind.PUT:
                self._add(zid, kind)
            else:
                self._open.pop(zid, None)
            linked = self._is_linked()
            if linked != self._linked:
                self._linked = linked
                self._emit(linked, f"{kind}/{zid}")

    def _emit(self, linked: bool, remote: str, *, initial: bool = False) -> None:
        kinds = list(self._open.values())
        routers = kinds.count("router")
        change = LinkChange(linked, time.time_ns(), remote, routers, len(kinds) - routers, initial)
        log.info("bus link %s (%s)", "up" if linked else "lost", remote or "initial state")
        if self._on_change is not None:
            try:
                self._on_change(change)
            except Exception:
                log.exception("link change handler failed")

    def close(self) -> None:
        self._listener.undeclare()


def _kind(transport: zenoh.Transport) -> str:
    return str(transport.whatami).lower()
