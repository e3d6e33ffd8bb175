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
import struct
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import BinaryIO, NamedTuple, TypeVar

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex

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


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    if chunk.compression == "lz4":
        return lz4.frame.decompress(chunk.data)
    return chunk.data


def _chunk_messages(
    raw: bytes, channels: dict[int, ChannelInfo], keep: Callable[[int], bool]
) -> list[tuple[int, int, RawMessage]]:
    out = []
    pos, end = 0, len(raw)
    view = memoryview(raw)
    while pos < end:
        opcode, length = _RECORD.unpack_from(raw, pos)
        body = pos + 9
        if opcode == Opcode.MESSAGE:
            cid, seq, log_ns, pub_ns = _MESSAGE.unpack_from(raw, body)
            if keep(cid):
                data = bytes(view[body + 22 : body + length])
                out.append((log_ns, pos, RawMessage(channels[cid], log_ns, pub_ns, seq, data)))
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


def _message_positions(block: bytes, kept: set[int], lo: int, hi: int) -> list[int] | None:
    """Offsets in log-time order (file order among equal times) of the kept messages with
    ``lo <= log time < hi``, from a chunk's message index records; None if there are none."""
    times, offsets = [], []
    pos = 0
    while pos + _MESSAGE_INDEX.size <= len(block):
        opcode, length, channel_id, size = _MESSAGE_INDEX.unpack_from(block, pos)
        if opcode != Opcode.MESSAGE_INDEX:
            break
        if channel_id in kept:
            entries = np.frombuffer(
                block, dtype="<u8", count=size // 8, offset=pos + _MESSAGE_INDEX.size
            ).reshape(-1, 2)
            times.append(entries[:, 0])
            offsets.append(entries[:, 1])
        pos += 9 + length
    if pos == 0:
        return None
    if not times:
        return []
    time = np.concatenate(times)
    offset = np.concatenate(offsets)
    inside = (time >= lo) & (time < hi)
    if not inside.all():
        time, offset = time[inside], offset[inside]
    by_offset = np.argsort(offset, kind="stable")
    time, offset = time[by_offset], offset[by_offset]
    if len(time) > 1 and not (time[1:] >= time[:-1]).all():  # rare: out of order in file
        offset = offset[np.argsort(time, kind="stable")]
    return offset.tolist()


def _load_chunk(
    stream: BinaryIO, index: ChunkIndex, kept: set[int], lo: int, hi: int
) -> _LoadedChunk:
    """Read and decompress one chunk and order it from its message index (loader thread)."""
    stream.seek(index.chunk_start_offset + 9)
    chunk = Chunk.read(ReadDataStream(stream))
    positions = None
    if index.message_index_offsets and index.message_index_length:
        stream.seek(index.chunk_start_offset + index.chunk_length)
        positions = _message_positions(stream.read(index.message_index_length), kept, lo, hi)
    return _LoadedChunk(_decompress(chunk), positions)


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
) -> Iterator[M]:
    """Messages with ``start_ns <= log time < end_ns`` on kept topics, in log-time order.

    ``message_type`` (``RawMessage`` or a subclass with the same fields) is built for each.
    The stream belongs to this iterator until it is exhausted or closed.
    """
    reader = make_reader(stream)
    summary = reader.get_summary()
    lo = start_ns if start_ns is not None else 0
    hi = end_ns if end_ns is not None else 1 << 64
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
            loaded = future.result()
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
