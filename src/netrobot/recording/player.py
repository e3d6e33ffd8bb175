"""Replay recordings onto the bus with their original keys, encodings and timing."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import zenoh

from netrobot.recording.reader import RecordedMessage, read_messages


class Pacer:
    """Maps recorded log times to wall-clock deadlines; rate 0 means as fast as possible.

    Pure timing, no I/O: ``delay()`` says how long to wait before sending a message.
    """

    def __init__(self, rate: float) -> None:
        if rate < 0:
            raise ValueError(f"rate must be >= 0, got {rate}")
        self.rate = rate
        self._origin: tuple[int, float] | None = None

    def restart(self) -> None:
        self._origin = None

    def deadline(self, log_ns: int, now: float) -> float:
        """Monotonic time at which the message logged at ``log_ns`` is due."""
        if self._origin is None:
            self._origin = (log_ns, now)
        if self.rate == 0:
            return now
        first_log, first_wall = self._origin
        return first_wall + (log_ns - first_log) / 1e9 / self.rate

    def delay(self, log_ns: int, now: float) -> float:
        return max(0.0, self.deadline(log_ns, now) - now)


@dataclass
class PlayStats:
    published: int = 0
    skipped_invalid: int = 0
    loops: int = 0
    wall_s: float = 0.0


@dataclass(frozen=True)
class PlayOptions:
    rate: float = 1.0
    topics: tuple[str, ...] = ()
    start_ns: int | None = None
    end_ns: int | None = None
    loop: bool = False
    include_invalid: bool = False


class Player:
    """Publishes the messages of one or more files, merged by time, on a Zenoh session."""

    def __init__(
        self,
        session: zenoh.Session,
        paths: Iterable[str | Path],
        options: PlayOptions = PlayOptions(),
    ) -> None:
        self.session = session
        self.paths = [Path(p) for p in paths]
        self.options = options
        self._publishers: dict[tuple[str, str], zenoh.Publisher] = {}
        self.stats = PlayStats()

    def _publisher(self, topic: str, encoding: str) -> zenoh.Publisher:
        """One publisher per key and encoding: a put that names no encoding is cheaper."""
        pub = self._publishers.get((topic, encoding))
        if pub is None:
            pub = self.session.declare_publisher(
                topic,
                encoding=zenoh.Encoding(encoding),
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            self._publishers[(topic, encoding)] = pub
        return pub

    def messages(self) -> Iterable[RecordedMessage]:
        o = self.options
        return read_messages(
            self.paths, topics=o.topics, start_ns=o.start_ns, end_ns=o.end_ns, include_invalid=True
        )

    def run(
        self,
        *,
        should_stop: Callable[[], bool] = lambda: False,
        on_message: Callable[[RecordedMessage], None] | None = None,
    ) -> PlayStats:
        """Play until the files end (or forever with ``loop``) or ``should_stop()`` is true."""
        pacer = Pacer(self.options.rate)
        started = time.monotonic()
        while True:
            pacer.restart()
            for msg in self.messages():
                if should_stop():
                    return self._finish(started)
                if msg.invalid_reason is not None and not self.options.include_invalid:
                    self.stats.skipped_invalid += 1
                    continue
                wire = msg.wire()  # all the work before the deadline, only the put after it
                publisher = self._publisher(msg.topic, wire.encoding)
                wait = pacer.delay(msg.log_ns, time.monotonic())
                if wait > 0:
                    time.sleep(wait)
                if wire.attachment is None:
                    publisher.put(wire.payload)
                else:
                    publisher.put(wire.payload, attachment=wire.attachment)
                self.stats.published += 1
                if on_message is not None:
                    on_message(msg)
            self.stats.loops += 1
            if not self.options.loop or self.stats.published == 0:
                return self._finish(started)

    def _finish(self, started: float) -> PlayStats:
        self.stats.wall_s = time.monotonic() - started
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()
        return self.stats
