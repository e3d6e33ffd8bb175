"""Read one or more recordings as a single time-ordered stream of messages."""

from __future__ import annotations

import functools
import heapq
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import zenoh
from mcap.exceptions import McapError
from mcap.reader import make_reader

from netrobot import codec
from netrobot.errors import RecordingError
from netrobot.recording.channels import META_INVALID, to_wire


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    """One MCAP message with what its channel says about it; times in ns since the epoch."""

    topic: str
    message_encoding: str
    schema_name: str
    metadata: dict[str, str]
    log_ns: int
    publish_ns: int
    sequence: int
    data: bytes

    @property
    def invalid_reason(self) -> str | None:
        return self.metadata.get(META_INVALID)

    def wire(self) -> codec.Wire:
        """The payload, encoding and attachment as they were on the bus."""
        return to_wire(
            self.metadata, self.message_encoding, self.publish_ns, self.sequence, self.data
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


def _iter_file(path: Path, start_ns: int | None, end_ns: int | None) -> Iterator[RecordedMessage]:
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            for schema, channel, message in reader.iter_messages(
                starting_at=start_ns, ending_before=end_ns, log_time_order=True
            ):
                yield RecordedMessage(
                    channel.topic,
                    channel.message_encoding,
                    schema.name if schema is not None else "",
                    channel.metadata,
                    message.log_time,
                    message.publish_time,
                    message.sequence,
                    message.data,
                )
    except (McapError, EOFError, ValueError, OSError) as exc:
        raise RecordingError(
            f"cannot read {path}: {exc}; if the recorder was killed, run "
            f"'netrobot recover {path} -o FIXED.mcap'"
        ) from exc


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
    streams = [_iter_file(Path(p), start_ns, end_ns) for p in paths]
    for msg in heapq.merge(*streams, key=lambda m: m.log_ns):
        if keep(msg.topic) and (include_invalid or msg.invalid_reason is None):
            yield msg
