"""A service's own clock, and which sample stamps it believes.

A sample's ``stamp_ns`` is a claim made by whoever published it. A service that took the
newest stamp it had seen as "now" could be silenced by one sample stamped in 2065: every
real track would look decades stale. So each service judges stamps against its *own* clock:

* a **live** site (the default): the host's wall clock, which NTP keeps within milliseconds
  of the other hosts' clocks;
* a **replayed or simulated** shop (``netrobot play``, ``netrobot simulate --live --speed``):
  the samples' timeline, anchored at the first stamp this clock admits and advancing at
  ``speed`` times this host's monotonic clock, so that a replay at any rate behaves as the
  live shop did.

A stamp more than ``ahead_s`` ahead of that clock, or more than ``behind_s`` behind it, is
refused (services count it ``invalid.clock``). Tolerances are in the host's seconds (network
delay, queueing, clock skew), so a replay at 25x tolerates 25 times as much sample time. An
admitted stamp may still be a little ahead; :meth:`ServiceClock.latest` keeps such a stamp
from running a service's "now" ahead of its clock.

Pure apart from reading the host's clocks (injectable for tests), and thread-safe.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

AHEAD_S = 2.0
"""Default: how far ahead of this host a stamp may be (another host's clock, a phone's
estimated offset)."""
BEHIND_S = 10.0
"""Default: how old a sample may be on arrival; older, it describes a moment long gone."""


class ServiceClock:
    """``now_ns()``, ``admits(stamp_ns)`` and ``latest(newest_ns, stamp_ns)`` for one service.

    ``speed=None`` (default): the wall clock. ``speed > 0``: follow the samples' timeline at
    that rate from the first admitted stamp. ``speed == 0``: an unpaced replay (``netrobot
    play --rate 0``) has no timeline to judge by; every stamp is admitted. ``behind_s=None``
    admits any past stamp (a recorder keeps old samples replayed to it).
    """

    def __init__(self, *, speed: float | None = None, ahead_s: float = AHEAD_S,
                 behind_s: float | None = BEHIND_S,
                 wall_ns: Callable[[], int] = time.time_ns,
                 monotonic_ns: Callable[[], int] = time.monotonic_ns) -> None:
        if speed is not None and speed < 0:
            raise ValueError(f"speed must be None (live) or >= 0, got {speed}")
        if ahead_s < 0 or (behind_s is not None and behind_s < 0):
            raise ValueError("ahead_s and behind_s must be >= 0")
        self.speed = speed
        scale = speed or 1.0
        self._ahead_ns = round(ahead_s * 1e9 * scale)
        self._behind_ns = None if behind_s is None else round(behind_s * 1e9 * scale)
        self._wall_ns = wall_ns
        self._monotonic_ns = monotonic_ns
        self._anchor: tuple[int, int] | None = None  # (stamp, monotonic) when following
        self._lock = threading.Lock()

    @property
    def live(self) -> bool:
        return self.speed is None

    def now_ns(self) -> int | None:
        """This clock's time in the samples' timeline; None while a follower has no anchor
        (or for an unpaced replay, which has no timeline)."""
        if self.speed is None:
            return self._wall_ns()
        anchor = self._anchor
        if anchor is None or self.speed == 0:
            return None
        stamp, mono = anchor
        return stamp + round((self._monotonic_ns() - mono) * self.speed)

    def admits(self, stamp_ns: int) -> bool:
        """Whether a sample stamped ``stamp_ns`` arriving now is believable (a follower's
        first stamp is, and anchors it)."""
        if self.speed == 0:
            return True
        now = self.now_ns()
        if now is None:
            with self._lock:
                if self._anchor is None:
                    self._anchor = (stamp_ns, self._monotonic_ns())
                    return True
            now = self.now_ns()
            assert now is not None
        if stamp_ns > now + self._ahead_ns:
            return False
        return self._behind_ns is None or stamp_ns >= now - self._behind_ns

    def capped(self, stamp_ns: int) -> int:
        """``stamp_ns``, or this clock's now when that is earlier: what an admitted stamp
        slightly ahead counts as when samples are ordered or aged by their stamps."""
        now = self.now_ns()
        return stamp_ns if now is None else min(stamp_ns, now)

    def latest(self, newest_ns: int, stamp_ns: int) -> int:
        """A service's "now" after an admitted ``stamp_ns``: the newest stamp seen, but never
        later than this clock (a stamp slightly ahead does not age everything else)."""
        return max(newest_ns, self.capped(stamp_ns))
