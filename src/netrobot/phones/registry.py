"""Registered phones, their tokens, rate limits and idempotency memory (pure, no I/O).

A phone registers once with the enrolment code and gets a random token; the token is its
identity from then on. Tokens are kept only as SHA-256 digests: a lookup by digest finds the
device, and :func:`hmac.compare_digest` confirms it. Re-registering a device (with the code)
rotates its token: the old one stops working at once.

Not thread-safe on purpose: the ingestion server uses it from its one event loop.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import re
import secrets
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from netrobot.phones.rejection import RejectError

DEVICE_ID = re.compile(r"[A-Za-z0-9_.\-]{1,64}")
ROLES = ("customer", "shopkeeper")
MAX_TOKEN_CHARS = 256
MEMORY_IDS = 4096
"""Utterance ids remembered per device for duplicate detection."""


class TokenBucket:
    """``rate_per_s`` tokens a second, at most ``burst`` saved up; the clock is injectable."""

    def __init__(
        self, rate_per_s: float, burst: float, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if rate_per_s <= 0 or burst < 1:
            raise ValueError("a token bucket needs rate_per_s > 0 and burst >= 1")
        self.rate_per_s = float(rate_per_s)
        self.burst = float(burst)
        self._clock = clock
        self._tokens = self.burst
        self._last = clock()

    def _refill(self) -> None:
        now = self._clock()
        elapsed = max(now - self._last, 0.0)
        self._last = now
        self._tokens = min(self.burst, self._tokens + elapsed * self.rate_per_s)

    def allow(self, cost: float = 1.0) -> bool:
        """Take ``cost`` tokens if there are that many; False (nothing taken) otherwise."""
        self._refill()
        if self._tokens >= cost:
            self._tokens -= cost
            return True
        return False

    @property
    def tokens(self) -> float:
        self._refill()
        return self._tokens


class IdMemory:
    """The last ``capacity`` accepted ids, each with a small value (an LRU)."""

    def __init__(self, capacity: int = MEMORY_IDS) -> None:
        self.capacity = capacity
        self._ids: OrderedDict[str, Any] = OrderedDict()

    def __contains__(self, item: str) -> bool:
        return item in self._ids

    def get(self, item: str, default: Any = None) -> Any:
        if item in self._ids:
            self._ids.move_to_end(item)
            return self._ids[item]
        return default

    def remember(self, item: str, value: Any = None) -> None:
        self._ids[item] = value
        self._ids.move_to_end(item)
        while len(self._ids) > self.capacity:
            self._ids.popitem(last=False)

    def __len__(self) -> int:
        return len(self._ids)


def _digest(token: str) -> bytes:
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).digest()


@dataclass(eq=False)
class Device:
    """One registered phone and what the server keeps about it."""

    device_id: str
    role: str
    display_name: str | None
    spot: tuple[float, float] | None
    registered_ns: int
    token_digest: bytes = field(repr=False)
    bucket: TokenBucket = field(repr=False)
    accepted: IdMemory = field(repr=False)
    offset_ms: float | None = None
    """Clock offset (phone minus server, ms) of the device's last WebSocket session."""
    delay_ms: float | None = None
    connections: int = 0
    last_seen_ns: int | None = None


class DeviceRegistry:
    """Devices by id and by token digest, with the enrolment-code check."""

    def __init__(
        self,
        enrol_code: str,
        *,
        rate_per_s: float = 20.0,
        burst: float | None = None,
        max_devices: int = 1024,
        memory: int = MEMORY_IDS,
        clock: Callable[[], float] = time.monotonic,
        wall_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        if not enrol_code:
            raise ValueError("the enrolment code must not be empty")
        self._code = enrol_code.encode("utf-8")
        self.rate_per_s = rate_per_s
        self.burst = burst if burst is not None else 2 * rate_per_s
        self.max_devices = max_devices
        self.memory = memory
        self._clock = clock
        self._wall_ns = wall_ns
        self._devices: dict[str, Device] = {}
        self._by_digest: dict[bytes, str] = {}

    def check_code(self, code: object) -> bool:
        """Whether ``code`` is the enrolment code (constant-time comparison)."""
        if not isinstance(code, str) or len(code) > MAX_TOKEN_CHARS:
            return False
        return hmac.compare_digest(code.encode("utf-8", "surrogatepass"), self._code)

    def register(
        self,
        device_id: str,
        role: str,
        *,
        code: object,
        display_name: str | None = None,
        spot: tuple[float, float] | None = None,
    ) -> tuple[Device, str]:
        """Register (or re-register) a device; returns it with its new token.

        Raises :class:`RejectError`: ``unauthorised`` for a wrong code, ``malformed`` for a
        bad id, role or spot, ``rate_limited`` when the registry is full.
        """
        if not self.check_code(code):
            raise RejectError("unauthorised", "wrong enrolment code: open the link the shop shows")
        if not isinstance(device_id, str) or not DEVICE_ID.fullmatch(device_id):
            raise RejectError("malformed", "device_id must be 1-64 of A-Z a-z 0-9 _ . -")
        if role not in ROLES:
            raise RejectError("malformed", f"role must be one of {', '.join(ROLES)}")
        if spot is not None:
            if len(spot) != 2 or not all(math.isfinite(v) for v in spot):
                raise RejectError("malformed", "spot must be [x, y] in metres, finite")
            spot = (float(spot[0]), float(spot[1]))
        token = secrets.token_urlsafe(32)
        digest = _digest(token)
        device = self._devices.get(device_id)
        if device is None:
            if len(self._devices) >= self.max_devices:
                raise RejectError("rate_limited", f"no room for more than {self.max_devices} "
                                  "devices")
            device = Device(
                device_id, role, display_name, spot, self._wall_ns(), digest,
                TokenBucket(self.rate_per_s, self.burst, clock=self._clock),
                IdMemory(self.memory))
            self._devices[device_id] = device
        else:
            self._by_digest.pop(device.token_digest, None)
            device.role, device.display_name, device.spot = role, display_name, spot
            device.token_digest = digest
            device.registered_ns = self._wall_ns()
        self._by_digest[digest] = device_id
        return device, token

    def authenticate(self, token: object, device_id: str | None = None) -> Device:
        """The device a token belongs to; ``device_id``, when given, must be that device.

        Raises ``unauthorised`` (missing or unknown token) or ``forbidden`` (another device's).
        """
        if not isinstance(token, str) or not token or len(token) > MAX_TOKEN_CHARS:
            raise RejectError("unauthorised", "missing token: register first")
        digest = _digest(token)
        owner = self._by_digest.get(digest)
        device = self._devices.get(owner) if owner is not None else None
        if device is None or not hmac.compare_digest(device.token_digest, digest):
            raise RejectError("unauthorised", "unknown or outdated token: register again")
        if device_id is not None and device_id != device.device_id:
            raise RejectError("forbidden", f"this token belongs to {device.device_id!r}, "
                              f"not {device_id!r}")
        return device

    def get(self, device_id: str) -> Device | None:
        return self._devices.get(device_id)

    def devices(self) -> list[Device]:
        return list(self._devices.values())

    def __len__(self) -> int:
        return len(self._devices)

    def __contains__(self, device_id: object) -> bool:
        return device_id in self._devices
