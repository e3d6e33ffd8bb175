"""Read one or more recordings as a single time-ordered stream of messages."""

from __future__ import annotations

import functools
import heapq
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

import zenoh
from mcap.exceptions import McapError

from netrobot import codec
from netrobot.files import recording_problem
from netrobot.recording.channels import META_INVALID, to_wire
from netrobot.recording.chunk_reader import RawMessage, iter_messages


class RecordedMessage(RawMessage):
    """One MCAP message with what its channel says about it; times in ns since the epoch."""

    __slots__ = ()

    @property
    def topic(self) -> str:
        return self.channel.topic

    @property
    def message_encoding(self) -> str:
        return self.channel.message_encoding

    @property
    def schema_name(self) -> str:
        return self.channel.schema_name

    @property
    def schema_encoding(self) -> str:
        return self.channel.schema_encoding

    @property
    def metadata(self) -> dict[str, str]:
        return self.channel.metadata

    @property
    def invalid_reason(self) -> str | None:
        return self.channel.metadata.get(META_INVALID)

    def wire(self) -> codec.Wire:
        """The payload, encoding and attachment as they were on the bus."""
        return to_wire(
            self.channel.metadata,
            self.channel.message_encoding,
            self.publish_ns,
            self.sequence,
            self.data,
        )


@functools.lru_cache(maxsize=4096)
def _matches(key_expr: str, topic: str) -> bool:
    try:
        return zenoh.KeyExpr(key_expr).intersects(zenoh.KeyExpr(topic))
    except zenoh.ZError:
        return False


def topic_filter(key_exprs: Iterable[str] | None):
    """A predicate on topics: True when any of the key expressions matches (all when None)."""
    exprs = tuple(key_exprs or ())
    if not exprs:
        return lambda topic: True
    return lambda topic: any(_matches(e, topic) for e in exprs)


def _iter_file(
    path: Path, start_ns: int | None, end_ns: int | None, keep_topic
) -> Iterator[RecordedMessage]:
    try:
        with open(path, "rb") as stream:
            yield from iter_messages(
                stream,
                start_ns=start_ns,
                end_ns=end_ns,
                keep_topic=keep_topic,
                message_type=RecordedMessage,
            )
    except (McapError, EOFError, ValueError, OSError, struct.error) as exc:
        raise recording_problem(path, exc) from exc


def read_messages(
    paths: Iterable[str | Path],
    *,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    include_invalid: bool = True,
) -> Iterator[RecordedMessage]:
    """Messages of every file merged by log time, filtered by key expressions and time."""
    keep = topic_filter(topics)
    streams = [_iter_file(Path(p), start_ns, end_ns, keep) for p in paths]
    if not streams:
        return
    merged = streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda m: m.log_ns)
    for msg in merged:
        if include_invalid or msg.invalid_reason is None:
            yield msg
