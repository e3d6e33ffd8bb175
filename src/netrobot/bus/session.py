"""Build Zenoh sessions from one settings object shared by every command and service.

The embedded default is **one bus per machine**, on loopback, multicast scouting off: a
session opened with no endpoints hosts the local bus on :data:`LOCAL_BUS`
(``tcp/127.0.0.1:7447``) when that port is free, and otherwise joins it as a member
(listening on a free loopback port, connecting to :data:`LOCAL_BUS`). Gossip scouting
(Zenoh's default) tells every member about the others and they link directly, so any
process may leave first: the members keep their links, retry :data:`LOCAL_BUS` about
once a second, and the next process to start takes the free port and hosts again.

Nothing listens on another address unless an explicit ``listen`` endpoint (``-l``) or a
config file names it: ``connect`` endpoints alone (``-e``) add a loopback listener, never
Zenoh's wildcard default.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import zenoh

from netrobot.errors import ConfigError
from netrobot.keys import DEFAULT_SITE

log = logging.getLogger(__name__)

Mode = Literal["peer", "client", "router"]
LOCAL_BUS = "tcp/127.0.0.1:7447"
"""Where the machine's local bus meets: foreign clients connect here (``mode: client``)."""
LOOPBACK_ANY_PORT = "tcp/127.0.0.1:0"
MEMBER_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
"""A member retries :data:`LOCAL_BUS` at least once a second after its host left."""
_DEFAULT_LISTEN = zenoh.Config().get_json("listen/endpoints")
_RUST_LOCATION = re.compile(r"\s+at \S+\.rs:\d+\.?")


@dataclass(frozen=True)
class SessionSettings:
    """Where a session listens and connects; ``config_file`` is a real Zenoh JSON5 config.

    Explicit ``listen``/``connect`` endpoints replace the embedded defaults; ``overrides``
    are ``KEY:VALUE`` pairs (JSON5 values) applied last, as ``--cfg`` in the zenoh examples.
    """

    mode: Mode = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: Path | None = None
    site: str = DEFAULT_SITE
    multicast_scouting: bool = False
    overrides: tuple[str, ...] = field(default=())

    @property
    def uses_local_bus(self) -> bool:
        """No endpoints and no config file: a peer that hosts or joins the local bus."""
        return self.mode == "peer" and not (self.listen or self.connect or self.config_file)

    def zenoh_config(self, *, host_local_bus: bool = False) -> zenoh.Config:
        """The Zenoh config these settings describe; raises :class:`ConfigError` early.

        For the local bus (:attr:`uses_local_bus`) this is a member's config, or the host's
        with ``host_local_bus``; :func:`open_session` tries the host's first.
        """
        if self.mode not in ("peer", "client", "router"):
            raise ConfigError(f"--mode must be peer, client or router, not {self.mode!r}")
        if self.config_file is not None:
            if not Path(self.config_file).is_file():
                raise ConfigError(f"Zenoh config file {self.config_file} does not exist")
            try:
                conf = zenoh.Config.from_file(str(self.config_file))
            except zenoh.ZError as exc:
                raise ConfigError(
                    f"cannot load Zenoh config {self.config_file}: {_reason(exc)}"
                ) from None
        else:
            conf = zenoh.Config()
        _insert(conf, "mode", self.mode)
        if self.config_file is None or not self.multicast_scouting:
            _insert(conf, "scouting/multicast/enabled", self.multicast_scouting)
        listen, connect = self._endpoints(host_local_bus)
        file_sets_no_listener = conf.get_json("listen/endpoints") == _DEFAULT_LISTEN
        if self.config_file is not None and not listen and file_sets_no_listener:
            listen = self._loopback_listen()
        if listen:
            _insert(conf, "listen/endpoints", list(listen))
        if connect:
            _insert(conf, "connect/endpoints", list(connect))
        if self.uses_local_bus and not host_local_bus:
            _insert(conf, "connect/retry", MEMBER_RETRY)
        for item in self.overrides:
            key, sep, value = item.partition(":")
            if not sep:
                raise ConfigError(f"--cfg takes KEY:VALUE, got {item!r}")
            try:
                conf.insert_json5(key, value)
            except zenoh.ZError as exc:
                raise ConfigError(f"--cfg {item!r}: {_reason(exc)}") from None
        return conf

    def _loopback_listen(self) -> tuple[str, ...]:
        """What a session listens on when nothing names an address: loopback only."""
        return {"peer": (LOOPBACK_ANY_PORT,), "router": (LOCAL_BUS,)}.get(self.mode, ())

    def _endpoints(self, host_local_bus: bool) -> tuple[tuple[str, ...], tuple[str, ...]]:
        if self.config_file is not None:
            return self.listen, self.connect
        if self.listen:
            return self.listen, self.connect
        if self.connect:
            return self._loopback_listen(), self.connect
        if self.mode == "router":
            return (LOCAL_BUS,), ()
        if self.mode == "client":
            return (), (LOCAL_BUS,)
        return ((LOCAL_BUS,), ()) if host_local_bus else ((LOOPBACK_ANY_PORT,), (LOCAL_BUS,))


def _reason(exc: BaseException) -> str:
    """A Zenoh error without the Rust source locations it carries."""
    return _RUST_LOCATION.sub("", str(exc)).strip() or type(exc).__name__


def _insert(conf: zenoh.Config, key: str, value: object) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise ConfigError(f"invalid Zenoh setting {key}={value!r}: {_reason(exc)}") from None


def open_session(settings: SessionSettings | None = None) -> zenoh.Session:
    """Open a Zenoh session; use it as a context manager so it always closes.

    On the local bus, host it if :data:`LOCAL_BUS` is free, else join it (see the module
    docstring); binding the port is what decides, so two processes starting at once agree.
    """
    settings = settings or SessionSettings()
    if settings.uses_local_bus:
        try:
            session = zenoh.open(settings.zenoh_config(host_local_bus=True))
        except zenoh.ZError as exc:
            log.debug("not hosting the local bus (%s): joining it", _reason(exc))
        else:
            log.info("hosting the local bus on %s", LOCAL_BUS)
            return session
    conf = settings.zenoh_config()
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        reason = _reason(exc)
        hint = ""
        if "in use" in reason:
            hint = ("; another process listens there (netrobot commands share the local bus "
                    f"{LOCAL_BUS} with no session flags): choose another -l ENDPOINT")
        raise ConfigError(f"cannot open Zenoh session: {reason}{hint}") from None
