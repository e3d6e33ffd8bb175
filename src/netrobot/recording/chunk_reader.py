"""Read a recording's messages in log-time order, one chunk in memory at a time.

``mcap``'s seeking reader pushes every message of a chunk through a Python heap to merge
overlapping chunks (13 comparisons a message, and a 100 ms stall on each 4 MiB chunk). A
recorder's chunks never overlap in time, so this reader walks them in start-time order, parses
each chunk's message records with one ``struct`` call each and only sorts within a chunk; a
file whose chunks do overlap, or that has no index, is read by ``mcap`` itself.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator
from typing import BinaryIO, NamedTuple

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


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


def iter_messages(
    stream: BinaryIO,
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    keep_topic: Callable[[str], bool] = lambda _: True,
) -> Iterator[RawMessage]:
    """Messages with ``start_ns <= log time < end_ns`` on kept topics, in log-time order."""
    reader = make_reader(stream)
    summary = reader.get_summary()
    lo = start_ns if start_ns is not None else 0
    hi = end_ns if end_ns is not None else 1 << 64
    ordered = _ordered_chunks(summary.chunk_indexes) if summary is not None else None
    if summary is None or ordered is None:
        yield from _heap_ordered(reader, lo, hi, keep_topic)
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
    for index in ordered:
        if index.message_end_time < lo or index.message_start_time >= hi:
            continue
        if not kept.intersection(index.message_index_offsets or kept):
            continue
        stream.seek(index.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(stream))
        for log_ns, _, message in _chunk_messages(_decompress(chunk), channels, kept.__contains__):
            if lo <= log_ns < hi:
                yield message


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
