"""Merge the recordings several recorders made of one bus into one file, each sample once.

A shop runs a buffer recorder on each host beside the central one, so a sample the central
recorder missed (its link was down, its queue was full) is still in some host's file. A merge
interleaves the inputs by log time and drops the copies: two messages are one sample when
channel (key, encoding, channel metadata, which names a depth camera), sequence, publish
stamp and payload bytes are equal; a JSON payload carries its publisher's ``source`` and
``seq``, so equal bytes mean the same publisher and sequence number. Copies are looked for
within ``window_s`` of log time (hosts' clocks and links differ, but not by minutes), which
bounds memory. Samples recorded as invalid have no trustworthy header and are all kept.

:func:`merge_entries` is the pure core (time-ordered streams in, one stream out);
:func:`merge_files` does the I/O: schemas and channels registered once however many inputs
carry them, every input's metadata (drop reports, link gaps) copied, a ``netrobot.merge``
record saying what was merged, and the output written beside it and renamed only when
complete. :func:`sequence_gaps` counts what is still missing per publisher.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import heapq
import os
import socket
import struct
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import msgspec
from mcap.exceptions import McapError
from mcap.reader import make_reader

from netrobot import __version__
from netrobot.errors import RecordingError
from netrobot.files import mcap_state, recording_problem
from netrobot.recording.channels import META_INVALID, META_SOURCE, ChannelSpec, Entry
from netrobot.recording.chunk_reader import ChannelInfo, iter_messages
from netrobot.recording.chunked_writer import ChunkedWriter
from netrobot.recording.integrity import DamageError
from netrobot.recording.reader import (
    FileDamageHandler,
    RecordedMessage,
    damage_problem,
    read_metadata,
)
from netrobot.recording.writer import META_NAME, PROFILE

MERGE_META = "netrobot.merge"
INPUT_META = "netrobot.input"
"""An input's own ``netrobot`` record (site, host, recorder), renamed: the merged file has
its own."""
DEFAULT_WINDOW_S = 30.0


class Logged(NamedTuple):
    """One message and its log time (ns since the epoch): what a merge reads and writes."""

    log_ns: int
    entry: Entry


@dataclass
class MergeStats:
    read: int = 0
    written: int = 0
    duplicates: int = 0


def _identity(entry: Entry) -> tuple:
    channel = entry.channel
    digest = hashlib.blake2b(entry.data, digest_size=16).digest()
    return (channel.topic, channel.message_encoding, channel.metadata, entry.sequence,
            entry.publish_ns, digest)


def merge_entries(
    streams: Iterable[Iterable[Logged]],
    *,
    window_s: float = DEFAULT_WINDOW_S,
    stats: MergeStats | None = None,
) -> Iterator[Logged]:
    """Interleave log-time-ordered streams by log time, keeping the first copy of a sample.

    ``stats`` (optional) counts what was read, written and dropped as a duplicate.
    """
    stats = stats if stats is not None else MergeStats()
    window_ns = int(window_s * 1e9)
    seen: set[tuple] = set()
    recent: collections.deque[tuple[int, tuple]] = collections.deque()
    for item in heapq.merge(*streams, key=lambda logged: logged.log_ns):
        stats.read += 1
        if item.entry.channel.invalid is None:
            horizon = item.log_ns - window_ns
            while recent and recent[0][0] < horizon:
                seen.discard(recent.popleft()[1])
            ident = _identity(item.entry)
            if ident in seen:
                stats.duplicates += 1
                continue
            seen.add(ident)
            recent.append((item.log_ns, ident))
        stats.written += 1
        yield item


# -- per-publisher sequence gaps --------------------------------------------------------------
class _Source(msgspec.Struct):
    source: str = ""


_source_decoder = msgspec.json.Decoder(_Source)


@dataclass
class SequenceGaps:
    """Per key, over every publisher on it: what the ``seq`` header says is missing."""

    publishers: int = 0
    missing: int = 0
    """Sequence numbers skipped: samples that were published but are not in the file."""
    jumps: int = 0
    """Places where at least one was skipped."""
    restarts: int = 0
    """Places where the sequence went back or repeated (publisher restarted, or a copy)."""


def _source(msg: RecordedMessage) -> str | None:
    source = msg.channel.metadata.get(META_SOURCE)
    if source is not None:
        return source
    if msg.channel.message_encoding != "json":
        return None
    try:
        return _source_decoder.decode(msg.data).source
    except msgspec.DecodeError:
        return None


def sequence_gaps(messages: Iterable[RecordedMessage]) -> dict[str, SequenceGaps]:
    """Per topic, the sequence numbers each publisher (``source``) skipped, in log order."""
    last: dict[tuple[str, str], int] = {}
    out: dict[str, SequenceGaps] = {}
    for msg in messages:
        if msg.channel.metadata.get(META_INVALID) is not None:
            continue
        source = _source(msg)
        if source is None:
            continue
        topic = msg.channel.topic
        gaps = out.get(topic)
        if gaps is None:
            gaps = out[topic] = SequenceGaps()
        ident = (topic, source)
        previous = last.get(ident)
        if previous is None:
            gaps.publishers += 1
        elif msg.sequence > previous + 1:
            gaps.missing += msg.sequence - previous - 1
            gaps.jumps += 1
        elif msg.sequence <= previous:
            gaps.restarts += 1
        last[ident] = msg.sequence
    return out


# -- files ------------------------------------------------------------------------------------
@dataclass
class MergeReport:
    output: Path
    inputs: list[Path]
    stats: MergeStats = field(default_factory=MergeStats)
    channels: int = 0
    schemas: int = 0
    metadata: int = 0
    """Metadata records copied from the inputs (drop reports, link gaps, ...)."""


def check_input(path: Path) -> int | None:
    """Fail early and clearly on what cannot be merged; the message count when indexed."""
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    if mcap_state(path) != "complete":
        raise recording_problem(path)
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except (McapError, EOFError, ValueError, struct.error) as exc:
            raise recording_problem(path, exc) from exc
    if summary is None or summary.statistics is None:
        return None
    return summary.statistics.message_count


def _channel_specs(path: Path) -> dict[tuple, ChannelSpec]:
    """Each channel of a file as a ChannelSpec with its full schema, by what the reader
    tells of it (topic, encoding, schema name, metadata)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    specs: dict[tuple, ChannelSpec] = {}
    if summary is None:
        return specs
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id) if channel.schema_id else None
        meta = tuple(sorted(channel.metadata.items()))
        specs[(channel.topic, channel.message_encoding, schema.name if schema else "", meta)] = (
            ChannelSpec(
                channel.topic,
                channel.message_encoding,
                schema.name if schema else "",
                schema.encoding if schema else "",
                bytes(schema.data) if schema else b"",
                meta,
                invalid=channel.metadata.get(META_INVALID),
            )
        )
    return specs


def _spec_for(info: ChannelInfo, specs: dict[tuple, ChannelSpec]) -> ChannelSpec:
    meta = tuple(sorted(info.metadata.items()))
    key = (info.topic, info.message_encoding, info.schema_name, meta)
    spec = specs.get(key)
    if spec is None:  # a file with no summary: the schema's name is all the reader gives
        spec = specs[key] = ChannelSpec(
            info.topic, info.message_encoding, info.schema_name, "", b"", meta,
            invalid=info.metadata.get(META_INVALID),
        )
    return spec


def read_entries(path: str | Path, on_damage: FileDamageHandler | None = None) -> Iterator[Logged]:
    """A file's messages in log-time order, with channels and schemas as the file has them.

    ``on_damage``: skip damaged chunks and report them to it (else they raise)."""
    path = Path(path)
    specs = _channel_specs(path)
    cache: dict[int, ChannelSpec] = {}  # the reader keeps one ChannelInfo per channel alive
    handler = None if on_damage is None else functools.partial(on_damage, path)
    try:
        with open(path, "rb") as stream:
            for raw in iter_messages(stream, on_damage=handler):
                spec = cache.get(id(raw.channel))
                if spec is None:
                    spec = cache[id(raw.channel)] = _spec_for(raw.channel, specs)
                yield Logged(raw.log_ns, Entry(spec, raw.publish_ns, raw.sequence, raw.data))
    except DamageError as exc:
        raise damage_problem(path, exc.damage) from exc
    except (McapError, EOFError, ValueError, OSError, struct.error) as exc:
        raise recording_problem(path, exc) from exc


def _input_metadata(
    path: Path, on_damage: FileDamageHandler | None
) -> list[tuple[str, dict[str, str]]]:
    records = read_metadata(path, on_damage)
    out = []
    for name, data in records:
        if name == META_NAME:
            name, data = INPUT_META, {**data, "file": path.name}
        out.append((name, data))
    return out


class _Output:
    """Registers each distinct schema and channel once in the merged file."""

    def __init__(self, writer: ChunkedWriter) -> None:
        self.writer = writer
        self.schemas: dict[tuple[str, str, bytes], int] = {}
        self.channels: dict[ChannelSpec, int] = {}

    def channel_id(self, spec: ChannelSpec) -> int:
        cid = self.channels.get(spec)
        if cid is not None:
            return cid
        sid = 0
        if spec.schema_name:
            skey = (spec.schema_name, spec.schema_encoding, spec.schema_data)
            sid = self.schemas.get(skey, 0)
            if not sid:
                sid = self.schemas[skey] = self.writer.register_schema(*skey)
        cid = self.channels[spec] = self.writer.register_channel(
            spec.topic, spec.message_encoding, sid, dict(spec.metadata)
        )
        return cid


def merge_files(
    inputs: Iterable[str | Path],
    output: str | Path,
    *,
    window_s: float = DEFAULT_WINDOW_S,
    progress: Callable[[int], None] | bool = False,
    on_damage: FileDamageHandler | None = None,
) -> MergeReport:
    """Merge recordings into ``output`` (never overwritten; written whole or not at all).

    A damaged input raises :class:`RecordingError`; with ``on_damage``, its damaged chunks
    are skipped and reported to it instead.

    ``progress``: True for a tqdm bar on stderr, or a callable given the count of messages
    read since its last call.
    """
    paths = [Path(p) for p in inputs]
    output = Path(output)
    if not paths:
        raise RecordingError("nothing to merge: no input recordings")
    if output.exists():
        raise RecordingError(f"{output} exists; refusing to overwrite")
    if any(p.resolve() == output.resolve() for p in paths):
        raise RecordingError(f"{output} is one of the inputs")
    counts = [check_input(p) for p in paths]
    total = None if None in counts else sum(c or 0 for c in counts)
    report = MergeReport(output, paths)
    output.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=output.parent, prefix=f".{output.name}.", suffix=".part")
    tmp = Path(tmp_name)
    bar = None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="msg", unit_scale=True, desc=f"merge -> {output.name}")
        tick: Callable[[int], None] = bar.update
    elif callable(progress):
        tick = progress
    else:
        tick = lambda n: None  # noqa: E731
    try:
        with os.fdopen(fd, "wb") as stream:
            writer = ChunkedWriter(stream, compression="zstd", background=True)
            writer.start(profile=PROFILE, library=f"netrobot {__version__} merge")
            copied = [_input_metadata(p, on_damage) for p in paths]
            sites = sorted({d.get("site", "") for rs in copied for n, d in rs if n == INPUT_META})
            writer.add_metadata(META_NAME, {
                "site": ",".join(s for s in sites if s),
                "netrobot_version": __version__,
                "host": socket.gethostname(),
                "merged_from": ",".join(p.name for p in paths),
            })
            for records in copied:
                for name, data in records:
                    writer.add_metadata(name, data)
                    report.metadata += 1
            out = _Output(writer)
            stats, ticked = report.stats, 0
            for item in merge_entries(
                (read_entries(p, on_damage) for p in paths), window_s=window_s, stats=stats
            ):
                entry = item.entry
                writer.add_message(out.channel_id(entry.channel), item.log_ns, entry.data,
                                   entry.publish_ns, entry.sequence)
                if stats.read - ticked >= 4096:
                    tick(stats.read - ticked)
                    ticked = stats.read
            tick(stats.read - ticked)
            writer.add_metadata(MERGE_META, {
                "inputs": ",".join(str(p) for p in paths),
                "read": str(report.stats.read),
                "written": str(report.stats.written),
                "duplicates": str(report.stats.duplicates),
                "window_s": str(window_s),
            })
            writer.finish()
        report.channels, report.schemas = len(out.channels), len(out.schemas)
        if output.exists():
            raise RecordingError(f"{output} appeared while merging; refusing to overwrite")
        tmp.replace(output)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    return report
