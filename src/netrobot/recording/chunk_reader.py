"""Read a recording's messages in log-time order, a few chunks in memory at a time.

``mcap``'s seeking reader pushes every message of a chunk through a Python heap to merge
overlapping chunks (13 comparisons a message, and a 100 ms stall on each 4 MiB chunk). A
recorder's chunks never overlap in time, so this reader walks them in start-time order. A
background thread reads and decompresses the next chunks while the current one is consumed
(zstd and file reads release the GIL), and orders each chunk from its message index with
numpy; messages are then unpacked one ``struct`` call each as they are taken, so loading a
chunk never stalls a real-time replay. A chunk without a message index is parsed whole and
sorted; a file whose chunks overlap, or that has no index, is read by ``mcap`` itself.
"""

from __future__ import annotations

import collections
import io
import mmap
import struct
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import BinaryIO, NamedTuple, TypeVar

import numpy as np
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import ChunkIndex

from netrobot.recording.integrity import (
    Damage,
    DamageError,
    DamageHandler,
    check_summary,
    chunk_damage,
    chunk_records,
    parse_chunk,
)
from netrobot.recording.recover import salvage_messages

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MESSAGE_RECORD = struct.Struct("<BQHIQQ")  # opcode, length, then the fields above
_MESSAGE_INDEX = struct.Struct("<BQHI")  # opcode, length, channel id, entries byte length
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
READ_AHEAD_BYTES = 64 << 20
"""Uncompressed chunk bytes loaded beyond the chunk being consumed (at least one chunk): 16
chunks of JSON samples (minutes of a shop), or 0.4 s of a full shop's depth."""


class ChannelInfo(NamedTuple):
    topic: str
    message_encoding: str
    schema_name: str
    metadata: dict[str, str]
    schema_encoding: str = ""
    """How the schema is written (``jsonschema``, ``ros2msg``); "" without a schema."""


class RawMessage(NamedTuple):
    channel: ChannelInfo
    log_ns: int
    publish_ns: int
    sequence: int
    data: bytes


M = TypeVar("M", bound=RawMessage)
_new_tuple = tuple.__new__  # builds a named tuple without its Python-level __new__


def _chunk_messages(
    raw: bytes, channels: dict[int, ChannelInfo], keep: Callable[[int], bool]
) -> list[tuple[int, int, RawMessage]]:
    out = []
    pos, end = 0, len(raw)
    view = memoryview(raw)
    while pos < end:
        if pos + 9 > end:
            raise ValueError(f"chunk records end inside a record header (chunk offset {pos})")
        opcode, length = _RECORD.unpack_from(raw, pos)
        body = pos + 9
        if body + length > end:
            raise ValueError(f"record runs past the end of its chunk (chunk offset {pos})")
        if opcode == Opcode.MESSAGE:
            if length < 22:
                raise ValueError(f"message record too short (chunk offset {pos})")
            cid, seq, log_ns, pub_ns = _MESSAGE.unpack_from(raw, body)
            if keep(cid):
                channel = channels.get(cid)
                if channel is None:
                    raise ValueError(f"message on unknown channel {cid} (chunk offset {pos})")
                data = bytes(view[body + 22 : body + length])
                out.append((log_ns, pos, RawMessage(channel, log_ns, pub_ns, seq, data)))
        pos = body + length
    out.sort(key=lambda item: (item[0], item[1]))
    return out


def _ordered_chunks(indexes: list[ChunkIndex]) -> list[ChunkIndex] | None:
    """Chunks by start time, or None when two overlap (then only a heap gives log order)."""
    ordered = sorted(indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
    latest_end = -1
    for chunk in ordered:
        if chunk.message_start_time < latest_end:
            return None
        latest_end = max(latest_end, chunk.message_end_time)
    return ordered


class _LoadedChunk(NamedTuple):
    records: bytes
    """The chunk's records, decompressed."""
    positions: list[int] | None
    """Offsets of the kept messages in log-time order, or None: no message index to use."""


class _BadIndex(ValueError):
    """Message index records that do not agree with their chunk index or chunk."""


def _index_entries(
    block: bytes, index: ChunkIndex, kept: set[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(log times, offsets, channel ids) of the kept channels' message index entries.

    The records' framing is checked against the chunk index (one record per channel, at the
    offsets it gives, filling ``message_index_length``): message indexes lie outside the
    chunk, so its CRC does not cover them. Raises :class:`_BadIndex`."""
    expected = index.message_index_offsets
    base = index.chunk_start_offset + index.chunk_length
    times, offsets, cids = [], [], []
    seen = 0
    pos = 0
    while pos < len(block):
        if pos + _MESSAGE_INDEX.size > len(block):
            raise _BadIndex("message index ends inside a record")
        opcode, length, channel_id, size = _MESSAGE_INDEX.unpack_from(block, pos)
        if (opcode != Opcode.MESSAGE_INDEX or length != 6 + size or size % 16
                or pos + 9 + length > len(block) or expected.get(channel_id) != base + pos):
            raise _BadIndex(f"message index record at chunk index offset {pos} is damaged")
        seen += 1
        if channel_id in kept:
            entries = np.frombuffer(
                block, dtype="<u8", count=size // 8, offset=pos + _MESSAGE_INDEX.size
            ).reshape(-1, 2)
            times.append(entries[:, 0])
            offsets.append(entries[:, 1])
            cids.append(np.full(len(entries), channel_id, dtype=np.uint16))
        pos += 9 + length
    if seen != len(expected):
        raise _BadIndex("message index records missing")
    if not times:
        empty = np.zeros(0, dtype=np.uint64)
        return empty, empty, np.zeros(0, dtype=np.uint16)
    return np.concatenate(times), np.concatenate(offsets), np.concatenate(cids)


def _check_entries(records: bytes, time: np.ndarray, offset: np.ndarray, cid: np.ndarray) -> None:
    """Every entry points at a whole message record of its channel and log time."""
    if not len(offset):
        return
    if int(offset.max()) + _MESSAGE_RECORD.size > len(records):
        raise _BadIndex("message index points past the end of its chunk")
    raw = np.frombuffer(records, dtype=np.uint8)
    at = offset.astype(np.int64)[:, None]
    fields = raw[at + np.arange(_MESSAGE_RECORD.size)]  # one row per entry: the record head
    opcode = fields[:, 0]
    length = np.ascontiguousarray(fields[:, 1:9]).view("<u8").ravel()
    channel = np.ascontiguousarray(fields[:, 9:11]).view("<u2").ravel()
    log_ns = np.ascontiguousarray(fields[:, 15:23]).view("<u8").ravel()
    if not ((opcode == _MESSAGE_OPCODE).all() and (channel == cid).all()
            and (log_ns == time).all() and (length >= 22).all()
            and (offset + 9 + length <= len(records)).all()):
        raise _BadIndex("message index entries do not match their chunk's messages")


def _message_positions(
    time: np.ndarray, offset: np.ndarray, lo: int, hi: int
) -> list[int]:
    """Offsets in log-time order (file order among equal times) of the entries with
    ``lo <= log time < hi``."""
    inside = (time >= lo) & (time < hi)
    if not inside.all():
        time, offset = time[inside], offset[inside]
    by_offset = np.argsort(offset, kind="stable")
    time, offset = time[by_offset], offset[by_offset]
    if len(offset) > 1 and not (offset[1:] > offset[:-1]).all():
        raise _BadIndex("two message index entries point at one message")
    if len(time) > 1 and not (time[1:] >= time[:-1]).all():  # rare: out of order in file
        offset = offset[np.argsort(time, kind="stable")]
    return offset.tolist()


def _load_chunk(
    stream: BinaryIO, index: ChunkIndex, kept: set[int], lo: int, hi: int
) -> _LoadedChunk:
    """Read, check and decompress one chunk and order it from its message index (loader
    thread). A chunk whose record disagrees with its index, whose data does not decompress
    to its size or whose CRC does not match raises :class:`DamageError`; a damaged message
    index only costs the chunk a whole parse."""
    stream.seek(index.chunk_start_offset)
    record = stream.read(index.chunk_length)
    if len(record) != index.chunk_length:
        raise chunk_damage(index, "the file ends inside the chunk")
    opcode, length = _RECORD.unpack_from(record, 0)
    if opcode != Opcode.CHUNK or length != index.chunk_length - 9:
        raise chunk_damage(index, "no chunk record where the chunk index says")
    try:
        chunk = parse_chunk(memoryview(record)[9:])
        if (chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size,
                chunk.compression, len(chunk.data)) != (
                index.message_start_time, index.message_end_time, index.uncompressed_size,
                index.compression, index.compressed_size):
            raise ValueError("chunk record does not match its chunk index")
        records = chunk_records(chunk)
    except ValueError as exc:
        raise chunk_damage(index, str(exc)) from None
    positions = None
    if index.message_index_offsets and index.message_index_length:
        stream.seek(index.chunk_start_offset + index.chunk_length)
        block = stream.read(index.message_index_length)
        try:
            time, offset, cid = _index_entries(block, index, kept)
            _check_entries(records, time, offset, cid)
            positions = _message_positions(time, offset, lo, hi)
        except _BadIndex:
            positions = None  # the chunk's own records are checked: parse them instead
    return _LoadedChunk(records, positions)


def _indexed_messages(
    loaded: _LoadedChunk, channels: dict[int, ChannelInfo], message_type: type[M]
) -> Iterator[M]:
    records = loaded.records
    assert loaded.positions is not None
    for pos in loaded.positions:
        opcode, length, cid, seq, log_ns, pub_ns = _MESSAGE_RECORD.unpack_from(records, pos)
        if opcode != _MESSAGE_OPCODE or pos + 9 + length > len(records):
            raise ValueError(f"message index points at no message (chunk offset {pos})")
        channel = channels.get(cid)
        if channel is None:
            raise ValueError(f"message on unknown channel {cid} (chunk offset {pos})")
        data = records[pos + _MESSAGE_RECORD.size : pos + 9 + length]
        yield _new_tuple(message_type, (channel, log_ns, pub_ns, seq, data))


def iter_messages(
    stream: BinaryIO,
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    keep_topic: Callable[[str], bool] = lambda _: True,
    message_type: type[M] = RawMessage,  # type: ignore[assignment]
    read_ahead_bytes: int = READ_AHEAD_BYTES,
    on_damage: DamageHandler | None = None,
) -> Iterator[M]:
    """Messages with ``start_ns <= log time < end_ns`` on kept topics, in log-time order.

    ``message_type`` (``RawMessage`` or a subclass with the same fields) is built for each.
    The stream belongs to this iterator until it is exhausted or closed. Damaged bytes
    (:mod:`netrobot.recording.integrity`) raise :class:`DamageError`; with ``on_damage``, a
    damaged chunk is handed to it and skipped instead, and a file whose summary is damaged
    or missing (cut short) is read record by record as ``netrobot recover`` reads it.
    """
    lo = start_ns if start_ns is not None else 0
    hi = end_ns if end_ns is not None else 1 << 64
    start = stream.tell()
    try:
        check_summary(stream)
        stream.seek(start)
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
    except (DamageError, McapError, EOFError, ValueError, struct.error) as exc:
        if on_damage is None:
            raise
        damage = exc.damage if isinstance(exc, DamageError) else Damage(
            "summary", stream.seek(0, 2), "none to read: the file is cut short or its end is "
            f"damaged ({type(exc).__name__})")
        on_damage(damage)
        yield from _salvaged(stream, lo, hi, keep_topic, message_type, on_damage)
        return
    ordered = _ordered_chunks(summary.chunk_indexes) if summary is not None else None
    if summary is None or ordered is None:
        for raw in _heap_ordered(reader, lo, hi, keep_topic):
            yield _new_tuple(message_type, raw)
        return
    channels = {
        cid: ChannelInfo(
            c.topic,
            c.message_encoding,
            summary.schemas[c.schema_id].name if c.schema_id else "",
            c.metadata,
            summary.schemas[c.schema_id].encoding if c.schema_id else "",
        )
        for cid, c in summary.channels.items()
    }
    kept = {cid for cid, info in channels.items() if keep_topic(info.topic)}
    plan = [
        index
        for index in ordered
        if index.message_end_time >= lo
        and index.message_start_time < hi
        and kept.intersection(index.message_index_offsets or kept)
    ]
    loader = ThreadPoolExecutor(1, "mcap-read-ahead")
    pending: collections.deque[tuple[int, Future[_LoadedChunk]]] = collections.deque()
    ahead_bytes = 0  # uncompressed bytes of the pending chunks after the current one
    submitted = 0
    try:
        for _ in range(len(plan)):
            while submitted < len(plan) and (len(pending) < 2 or ahead_bytes < read_ahead_bytes):
                ahead = plan[submitted]
                future = loader.submit(_load_chunk, stream, ahead, kept, lo, hi)
                pending.append((ahead.uncompressed_size, future))
                ahead_bytes += ahead.uncompressed_size
                submitted += 1
            size, future = pending.popleft()
            ahead_bytes -= size
            try:
                loaded = future.result()
            except DamageError as damaged:
                if on_damage is None:
                    raise
                on_damage(damaged.damage)
                continue
            if loaded.positions is not None:
                yield from _indexed_messages(loaded, channels, message_type)
                continue
            for log_ns, _, message in _chunk_messages(loaded.records, channels, kept.__contains__):
                if lo <= log_ns < hi:
                    yield _new_tuple(message_type, message)
    finally:
        for _, future in pending:
            future.cancel()
        loader.shutdown(wait=True)


def _salvaged(
    stream: BinaryIO, lo: int, hi: int, keep_topic: Callable[[str], bool],
    message_type: type[M], on_damage: DamageHandler,
) -> Iterator[M]:
    """A file with no summary to believe, read record by record as ``recover`` reads it:
    whole chunks in file order (a recorder writes them in time order), each in log-time
    order; damaged parts go to ``on_damage``."""
    stream.seek(0)
    try:
        data: bytes | mmap.mmap = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        data = stream.read()
    infos: dict[int, ChannelInfo] = {}
    for channel, schema, message in salvage_messages(data, on_damage):
        if not lo <= message.log_time < hi:
            continue
        info = infos.get(channel.id)
        if info is None:
            info = infos[channel.id] = ChannelInfo(
                channel.topic, channel.message_encoding, schema.name if schema else "",
                channel.metadata, schema.encoding if schema else "")
        if keep_topic(info.topic):
            yield _new_tuple(message_type, (info, message.log_time, message.publish_time,
                                            message.sequence, bytes(message.data)))


def _heap_ordered(
    reader, lo: int, hi: int, keep_topic: Callable[[str], bool]
) -> Iterator[RawMessage]:
    infos: dict[int, ChannelInfo] = {}
    for schema, channel, message in reader.iter_messages(
        starting_at=lo, ending_before=hi, log_time_order=True
    ):
        info = infos.get(channel.id)
        if info is None:
            info = infos[channel.id] = ChannelInfo(
                channel.topic,
                channel.message_encoding,
                schema.name if schema else "",
                channel.metadata,
                schema.encoding if schema else "",
            )
        if keep_topic(info.topic):
            yield RawMessage(
                info, message.log_time, message.publish_time, message.sequence, message.data
            )
