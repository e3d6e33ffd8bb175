"""What the phone server is told: where it listens, who may use it, and its limits."""

from __future__ import annotations

import secrets
import ssl
from dataclasses import dataclass, field
from pathlib import Path

from netrobot.errors import ConfigError


def generate_code() -> str:
    """A fresh enrolment code: short enough to type, long enough not to guess."""
    return secrets.token_urlsafe(9)


@dataclass(frozen=True)
class PhoneIngestConfig:
    """Where the server listens, who may use it, and its limits."""

    host: str = "127.0.0.1"
    """Loopback unless told: ``0.0.0.0`` serves the phones on the shop's network."""
    port: int = 8080
    """0 picks a free port (see :attr:`PhoneIngestService.port`)."""
    enrol_code: str = field(default_factory=generate_code)
    admin_token: str | None = None
    """Bearer token of ``/api/assign``; None disables operator assignments."""
    tls_cert: Path | None = None
    tls_key: Path | None = None
    max_message_bytes: int = 16384
    rate_per_s: float = 20.0
    """Messages per second per device (burst twice that)."""
    max_audio_bytes: int = 2 * 1024 * 1024
    ping_period_s: float = 2.0
    register_rate_per_s: float = 1.0
    """Registrations (and operator requests) per second per client address ..."""
    register_burst: float = 10.0
    """... with this many at once."""
    max_devices: int = 1024
    """Registered phones; each has one WebSocket slot (a new connection replaces its old)."""
    web_dir: Path | None = None
    """The phone page's files (default: ``netrobot/phones/web``)."""

    def __post_init__(self) -> None:
        if not self.enrol_code:
            raise ConfigError("the enrolment code must not be empty")
        if (self.tls_cert is None) != (self.tls_key is None):
            raise ConfigError("give both --tls-cert and --tls-key, or neither")
        for path in (self.tls_cert, self.tls_key):
            if path is not None and not Path(path).is_file():
                raise ConfigError(f"TLS file {path} does not exist")
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"port {self.port} is not a TCP port")
        for name in ("max_message_bytes", "rate_per_s", "max_audio_bytes", "ping_period_s",
                     "register_rate_per_s", "max_devices"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be positive")
        if self.register_burst < 1:
            raise ConfigError("register_burst must be at least 1")

    @property
    def tls(self) -> bool:
        return self.tls_cert is not None

    def ssl_context(self) -> ssl.SSLContext | None:
        if self.tls_cert is None or self.tls_key is None:
            return None
        context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
        context.minimum_version = ssl.TLSVersion.TLSv1_2
        try:
            context.load_cert_chain(str(self.tls_cert), str(self.tls_key))
        except (ssl.SSLError, OSError) as exc:
            raise ConfigError(f"cannot load TLS certificate {self.tls_cert} / key "
                              f"{self.tls_key}: {exc}") from None
        return context
