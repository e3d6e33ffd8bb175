"""Read one or more recordings as a single time-ordered stream of messages."""

from __future__ import annotations

import functools
import heapq
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
from mcap.exceptions import McapError
from mcap.reader import make_reader

from netrobot import codec
from netrobot.errors import RecordingError
from netrobot.files import recording_problem, recover_hint
from netrobot.recording.channels import META_INVALID, to_wire
from netrobot.recording.chunk_reader import RawMessage, iter_messages
from netrobot.recording.integrity import Damage, DamageError, check_data_section, plural
from netrobot.recording.recover import salvage_metadata

FileDamageHandler = Callable[[Path, Damage], None]
"""Told of each damaged part a reader skips, with the file it is in."""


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


def damage_problem(path: str | Path, damage: Damage) -> RecordingError:
    """A damaged part of ``path`` as one line, saying what can still be done."""
    return RecordingError(f"{path}: {damage.describe()}; --skip-damaged reads the rest, or "
                          f"{recover_hint(path)}")


@dataclass
class DamageLog:
    """What readers skipped (``--skip-damaged``): one warning per damaged part as it is met,
    however many readers meet it, and the total lost."""

    warn: Callable[[str], None] | None = None
    skipped: dict[tuple[Path, int, str], Damage] = field(default_factory=dict)

    def __call__(self, path: Path, damage: Damage) -> None:
        ident = (Path(path), damage.offset, damage.part)
        if ident in self.skipped:
            return
        self.skipped[ident] = damage
        if self.warn is not None:
            self.warn(f"warning: {path}: skipped {damage.describe()}")

    @property
    def messages_lost(self) -> int:
        """Messages in the skipped parts (those whose count is known)."""
        return sum(d.messages or 0 for d in self.skipped.values())

    @property
    def count_known(self) -> bool:
        """Whether every skipped part that held messages says how many."""
        return all(d.messages is not None for d in self.skipped.values()
                   if d.part in ("chunk", "records"))

    def summary(self) -> str | None:
        """One line: what was skipped and lost; None when nothing was."""
        if not self.skipped:
            return None
        damaged = list(self.skipped.values())
        chunks = sum(d.part == "chunk" for d in damaged)
        parts = [plural(chunks, "damaged chunk")] if chunks else []
        if len(damaged) > chunks:
            parts.append(plural(len(damaged) - chunks, "other damaged part"))
        ranges = ", ".join(d.times() for d in sorted(damaged, key=lambda d: d.start_ns or 0)
                           if d.times())
        return (f"warning: skipped {' and '.join(parts)}: "
                f"{plural(self.messages_lost, 'message')} lost"
                + ("" if self.count_known else " and an unknown number more")
                + (f" (log time {ranges})" if ranges else ""))


def _iter_file(
    path: Path, start_ns: int | None, end_ns: int | None, keep_topic,
    on_damage: FileDamageHandler | None = None,
) -> Iterator[RecordedMessage]:
    handler = None if on_damage is None else functools.partial(on_damage, path)
    try:
        with open(path, "rb") as stream:
            yield from iter_messages(
                stream,
                start_ns=start_ns,
                end_ns=end_ns,
                keep_topic=keep_topic,
                message_type=RecordedMessage,
                on_damage=handler,
            )
    except DamageError as exc:
        raise damage_problem(path, exc.damage) from exc
    except (McapError, EOFError, ValueError, OSError, struct.error) as exc:
        raise recording_problem(path, exc) from exc


def read_metadata(
    path: str | Path, on_damage: FileDamageHandler | None = None
) -> list[tuple[str, dict[str, str]]]:
    """A file's metadata records ``(name, values)``, once its summary and data-section CRCs
    check (metadata records lie between chunks, where only the data-section CRC guards
    them). With ``on_damage``, a data section that does not check is reported to it and
    the records are read anyway; a file with no summary to believe is read record by
    record."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            try:
                check_data_section(f)
                f.seek(0)
                return [(m.name, dict(m.metadata)) for m in make_reader(f).iter_metadata()]
            except DamageError as exc:
                if on_damage is None:
                    raise
                on_damage(path, exc.damage)
                if exc.damage.part != "summary":
                    f.seek(0)
                    return [(m.name, dict(m.metadata)) for m in make_reader(f).iter_metadata()]
            except (McapError, EOFError, ValueError, struct.error):
                if on_damage is None:
                    raise
            f.seek(0)  # no summary to believe: read it record by record
            return salvage_metadata(f.read(), functools.partial(on_damage, path))
    except DamageError as exc:
        raise damage_problem(path, exc.damage) from exc
    except Exception as exc:  # mcap raises several unrelated types on damaged files
        raise recording_problem(path, exc) from exc


def read_messages(
    paths: Iterable[str | Path],
    *,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    include_invalid: bool = True,
    on_damage: FileDamageHandler | None = None,
) -> Iterator[RecordedMessage]:
    """Messages of every file merged by log time, filtered by key expressions and time.

    A damaged part of a file raises :class:`RecordingError` naming it; with ``on_damage``
    (a :class:`DamageLog`, say) damaged chunks are skipped and reported to it instead."""
    keep = topic_filter(topics)
    streams = [_iter_file(Path(p), start_ns, end_ns, keep, on_damage) for p in paths]
    if not streams:
        return
    merged = streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda m: m.log_ns)
    for msg in merged:
        if include_invalid or msg.invalid_reason is None:
            yield msg
