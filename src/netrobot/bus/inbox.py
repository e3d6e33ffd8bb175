"""Hand-offs from Zenoh's callback threads to a service's worker thread.

Heavy work never runs in a Zenoh callback: the callback puts the sample into one of these and
returns. Which one says what the service does under load:

* :class:`Inbox`: every sample, in arrival order, up to a bound (a full inbox refuses the
  sample and the service counts it); for decisions that need every event (segments, formations,
  the robot's next action).
* :class:`Mailbox`: only the newest sample (a newer one replaces an unprocessed one); for
  heavy streams where only the latest matters (depth frames): a slow consumer sheds load
  instead of queueing latency.
"""

from __future__ import annotations

import queue
import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class Mailbox(Generic[T]):
    """One slot: ``put`` replaces what is there (returns True when it replaced something)."""

    def __init__(self) -> None:
        self._item: T | None = None
        self._cond = threading.Condition()

    def put(self, item: T) -> bool:
        with self._cond:
            replaced = self._item is not None
            self._item = item
            self._cond.notify()
            return replaced

    def take(self, timeout: float) -> T | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item


class Inbox(Generic[T]):
    """A bounded FIFO that knows whether anything is still waiting or being worked on."""

    def __init__(self, maxsize: int) -> None:
        self._queue: queue.Queue[T] = queue.Queue(maxsize)
        self._pending = 0
        self._lock = threading.Lock()

    def put(self, item: T) -> bool:
        """Queue ``item``; False (nothing queued) when the inbox is full."""
        with self._lock:
            self._pending += 1
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.done()
            return False
        return True

    def take(self, timeout: float) -> T | None:
        """The oldest item, or None after ``timeout``; call :meth:`done` when it is handled."""
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def done(self) -> None:
        with self._lock:
            self._pending -= 1

    @property
    def idle(self) -> bool:
        """Nothing received is still waiting or being handled."""
        with self._lock:
            return self._pending == 0
