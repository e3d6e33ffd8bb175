"""Build Zenoh sessions from one settings object shared by every command and service.

The embedded default is a peer on loopback with multicast scouting off: it listens on an
ephemeral loopback port and connects to the site's local meeting point
``tcp/127.0.0.1:7447`` (``netrobot router``), so services on one machine find each other
with no configuration and nothing leaves the host.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import zenoh

from netrobot.errors import ConfigError
from netrobot.keys import DEFAULT_SITE

Mode = Literal["peer", "client", "router"]
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_PEER_LISTEN = "tcp/127.0.0.1:0"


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

    def zenoh_config(self) -> zenoh.Config:
        """The Zenoh config these settings describe; raises :class:`ConfigError` early."""
        if self.mode not in ("peer", "client", "router"):
            raise ConfigError(f"--mode must be peer, client or router, not {self.mode!r}")
        if self.config_file is not None:
            if not Path(self.config_file).is_file():
                raise ConfigError(f"Zenoh config file {self.config_file} does not exist")
            try:
                conf = zenoh.Config.from_file(str(self.config_file))
            except zenoh.ZError as exc:
                raise ConfigError(f"cannot load Zenoh config {self.config_file}: {exc}") from None
        else:
            conf = zenoh.Config()
        listen, connect = self._endpoints()
        _insert(conf, "mode", self.mode)
        if self.config_file is None or not self.multicast_scouting:
            _insert(conf, "scouting/multicast/enabled", self.multicast_scouting)
        if listen:
            _insert(conf, "listen/endpoints", list(listen))
        if connect:
            _insert(conf, "connect/endpoints", list(connect))
        for item in self.overrides:
            key, sep, value = item.partition(":")
            if not sep:
                raise ConfigError(f"--cfg takes KEY:VALUE, got {item!r}")
            try:
                conf.insert_json5(key, value)
            except zenoh.ZError as exc:
                raise ConfigError(f"--cfg {item!r}: {exc}") from None
        return conf

    def _endpoints(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        if self.listen or self.connect or self.config_file is not None:
            return self.listen, self.connect
        if self.mode == "router":
            return (DEFAULT_ROUTER_ENDPOINT,), ()
        if self.mode == "client":
            return (), (DEFAULT_ROUTER_ENDPOINT,)
        return (DEFAULT_PEER_LISTEN,), (DEFAULT_ROUTER_ENDPOINT,)


def _insert(conf: zenoh.Config, key: str, value: object) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise ConfigError(f"invalid Zenoh setting {key}={value!r}: {exc}") from None


def open_session(settings: SessionSettings | None = None) -> zenoh.Session:
    """Open a Zenoh session; use it as a context manager so it always closes."""
    conf = (settings or SessionSettings()).zenoh_config()
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise ConfigError(f"cannot open Zenoh session: {exc}") from None
