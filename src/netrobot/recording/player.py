"""Replay recordings onto the bus with their original keys, encodings and timing.

Per channel the player decides once how its messages go back on the bus (which publisher,
whether the stored bytes are the payload as it was), so a message costs a dictionary look-up
and a put; only depth frames and attachment-framed samples are rebuilt one by one.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import zenoh
from mcap.reader import make_reader

from netrobot.recording.channels import META_INVALID, is_verbatim, wire_encoding
from netrobot.recording.chunk_reader import ChannelInfo
from netrobot.recording.reader import (
    FileDamageHandler,
    RecordedMessage,
    read_messages,
    topic_filter,
)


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
    on_damage: FileDamageHandler | None = None
    """Skip damaged chunks and report them to it (None: a damaged chunk stops the replay)."""


class _Route(NamedTuple):
    """How one channel's messages are published: None publisher = skipped (invalid)."""

    channel: ChannelInfo  # held so its id() stays this channel's
    publisher: zenoh.Publisher | None
    verbatim: bool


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

    def _declare_publishers(self) -> None:
        """Every publisher the files will need, before the clock starts: declaring one on a
        topic's first message would make that message late by the declaration."""
        keep = topic_filter(self.options.topics)
        for path in self.paths:
            try:
                with open(path, "rb") as stream:
                    summary = make_reader(stream).get_summary()
            except Exception:  # mcap raises several types; reading the file later says why
                continue
            for channel in summary.channels.values() if summary is not None else ():
                invalid = channel.metadata.get(META_INVALID) is not None
                if keep(channel.topic) and (self.options.include_invalid or not invalid):
                    self._publisher(channel.topic, wire_encoding(channel.metadata))

    def messages(self) -> Iterable[RecordedMessage]:
        o = self.options
        return read_messages(
            self.paths, topics=o.topics, start_ns=o.start_ns, end_ns=o.end_ns,
            include_invalid=True, on_damage=o.on_damage,
        )

    def _route(self, channel: ChannelInfo) -> _Route:
        skip = channel.metadata.get(META_INVALID) is not None and not self.options.include_invalid
        if skip:
            return _Route(channel, None, False)
        publisher = self._publisher(channel.topic, wire_encoding(channel.metadata))
        return _Route(channel, publisher, is_verbatim(channel.metadata, channel.message_encoding))

    def run(
        self,
        *,
        should_stop: Callable[[], bool] = lambda: False,
        on_message: Callable[[RecordedMessage], None] | None = None,
    ) -> PlayStats:
        """Play until the files end (or forever with ``loop``) or ``should_stop()`` is true."""
        self._declare_publishers()
        pacer = Pacer(self.options.rate)
        paced = self.options.rate > 0
        monotonic, sleep = time.monotonic, time.sleep
        stats = self.stats
        started = monotonic()
        while True:
            pacer.restart()
            routes: dict[int, _Route] = {}  # by id(channel): each pass reads channels anew
            for msg in self.messages():
                if should_stop():
                    return self._finish(started)
                route = routes.get(id(msg.channel))
                if route is None or route.channel is not msg.channel:
                    route = routes[id(msg.channel)] = self._route(msg.channel)
                publisher = route.publisher
                if publisher is None:
                    stats.skipped_invalid += 1
                    continue
                if route.verbatim:
                    payload, attachment = msg.data, None
                else:  # all the work before the deadline, only the put after it
                    wire = msg.wire()
                    payload, attachment = wire.payload, wire.attachment
                if paced:
                    wait = pacer.delay(msg.log_ns, monotonic())
                    if wait > 0:
                        sleep(wait)
                if attachment is None:
                    publisher.put(payload)
                else:
                    publisher.put(payload, attachment=attachment)
                stats.published += 1
                if on_message is not None:
                    on_message(msg)
            stats.loops += 1
            if not self.options.loop or stats.published == 0:
                return self._finish(started)

    def _finish(self, started: float) -> PlayStats:
        self.stats.wall_s = time.monotonic() - started
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()
        return self.stats
