"""The phone-minus-server clock offset, NTP style, from ping/pong exchanges (pure).

The server sends ``t0`` (server ms), the phone stamps ``t1`` (phone ms when the ping arrived)
and ``t2`` (phone ms when it answered), the server stamps ``t3`` (server ms when the pong
arrived). One exchange gives

    offset = ((t1 - t0) + (t2 - t3)) / 2      (phone minus server)
    delay  = (t3 - t0) - (t2 - t1)             (round trip on the network)

and the offset's error is at most ``delay / 2``, so of the last ``window`` exchanges the
estimator keeps the one with the least delay (docs/phones.md).

Phones lie, or their clocks are broken, so neither an offset nor a tap time is taken on
trust: an exchange whose offset is more than :data:`MAX_OFFSET_MS` is refused (a phone
clock is set by the network; one that far off is wrong, and correcting by it would put
samples years away on the bus), and :func:`tap_refusal` says why a tap, once on the server
clock, cannot be real.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

WINDOW = 16
"""Exchanges the estimator remembers (the doc's "last 16")."""

MAX_NEGATIVE_DELAY_MS = 50.0
"""A delay below zero is possible only by clock granularity; far below, the pong lies."""

MAX_OFFSET_MS = 60_000.0
"""A phone clock more than a minute from the server's is not believed."""

MAX_TAP_MS = 60_000.0
"""The longest utterance: a tap held longer is not someone speaking."""

MAX_TAP_AHEAD_MS = MAX_OFFSET_MS
"""How far after its arrival a tap may end on the server clock (an offset error, at most)."""

MAX_TAP_AGE_MS = 24 * 3600 * 1000.0
"""How long before its arrival a tap may start: a day of a phone's queue across reloads."""

INCONSISTENT = "inconsistent"
IMPLAUSIBLE = "implausible"


def refusal(t0: float, t1: float, t2: float, t3: float) -> str | None:
    """Why an exchange is not believed, or None: :data:`INCONSISTENT` times (not finite,
    the phone answered before it received (``t2 < t1``), the pong came back before the ping
    left (``t3 < t0``), a delay far below zero) or an :data:`IMPLAUSIBLE` offset."""
    if not all(math.isfinite(t) for t in (t0, t1, t2, t3)):
        return INCONSISTENT
    if t2 < t1 or t3 < t0 or (t3 - t0) - (t2 - t1) < -MAX_NEGATIVE_DELAY_MS:
        return INCONSISTENT
    if abs(((t1 - t0) + (t2 - t3)) / 2) > MAX_OFFSET_MS:
        return IMPLAUSIBLE
    return None


def tap_refusal(start_ns: int, end_ns: int, received_ns: int) -> str | None:
    """Why a tap (on the server clock, ns) that arrived at ``received_ns`` cannot be real."""
    held_ms = (end_ns - start_ns) / 1e6
    if held_ms > MAX_TAP_MS:
        return (f"a tap of {held_ms / 1000:.0f} s is longer than the longest utterance "
                f"({MAX_TAP_MS / 1000:.0f} s)")
    ahead_ms = (end_ns - received_ns) / 1e6
    if ahead_ms > MAX_TAP_AHEAD_MS:
        return (f"the tap ends {ahead_ms / 1000:.0f} s after it arrived (server clock): "
                "the phone's clock is wrong")
    age_ms = (received_ns - start_ns) / 1e6
    if age_ms > MAX_TAP_AGE_MS:
        return (f"the tap started {age_ms / 3.6e6:.0f} h before it arrived (server clock): "
                "too old, or the phone's clock is wrong")
    return None


@dataclass(frozen=True, slots=True)
class ClockExchange:
    """One ping/pong: its offset and delay (ms) and when it ended (server ms)."""

    offset_ms: float
    delay_ms: float
    t3_ms: float


class ClockOffsetEstimator:
    """Least-delay offset over the last ``window`` exchanges; None before the first one."""

    def __init__(self, window: int = WINDOW) -> None:
        if window < 1:
            raise ValueError("window must be at least 1")
        self._exchanges: deque[ClockExchange] = deque(maxlen=window)
        self._best: ClockExchange | None = None

    def add(self, t0: float, t1: float, t2: float, t3: float) -> ClockExchange | None:
        """Add one exchange; returns it, or None (ignored) when :func:`refusal` says why."""
        if refusal(t0, t1, t2, t3) is not None:
            return None
        delay = (t3 - t0) - (t2 - t1)
        exchange = ClockExchange(((t1 - t0) + (t2 - t3)) / 2, max(delay, 0.0), t3)
        self._exchanges.append(exchange)
        self._best = min(self._exchanges, key=lambda e: e.delay_ms)
        return exchange

    @property
    def best(self) -> ClockExchange | None:
        return self._best

    @property
    def offset_ms(self) -> float | None:
        """Phone clock minus server clock (ms), or None before any exchange."""
        return self._best.offset_ms if self._best is not None else None

    @property
    def delay_ms(self) -> float | None:
        return self._best.delay_ms if self._best is not None else None

    def __len__(self) -> int:
        return len(self._exchanges)

    def to_server_ms(self, phone_ms: float) -> float:
        """A phone time on the server clock (unchanged before any exchange)."""
        return phone_ms - (self.offset_ms or 0.0)
