"""A lean MCAP writer for the recorder's hot path.

``mcap.writer.Writer`` builds a record object and walks a Python byte builder for every
message: about 7 µs per 1 KiB sample here, more than everything else in the recorder put
together. This writer packs each message record with one precompiled ``struct`` call into the
open chunk and keeps message indexes as flat integer arrays (about 1 µs per message); every
other record (header, schemas, channels, chunks, indexes, statistics, summary, footer) is
still serialised by the ``mcap`` library's own record classes, so the layout follows the
library. With ``background=True`` chunks are compressed and written by one worker thread
(zstd and lz4 release the GIL), so a recorder keeps taking samples while a chunk compresses.
The output is checked against the ``mcap`` Python reader and the TypeScript reader
``@mcap/core`` in ``tests/test_chunked_writer.py``.
"""

from __future__ import annotations

import os
import struct
import threading
import zlib
from array import array
from collections import defaultdict
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import BinaryIO, Literal

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
Compression = Literal["zstd", "lz4", ""]
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, seq, log, publish
_PACK_MESSAGE_HEADER = _MESSAGE_HEADER.pack
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
_MESSAGE_FIXED = 22  # channel id + sequence + log time + publish time
_MESSAGE_OVERHEAD = _MESSAGE_HEADER.size  # 31: opcode + record length + the fixed fields
_INDEX_HEADER = struct.Struct("<BQHI")  # opcode, record length, channel id, array byte length


def default_compress_workers() -> int:
    """One compression thread per core, at least one: chunks compress in parallel."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


class _Checksummed:
    """A stream that keeps the CRC-32 of what is written through it: MCAP's data-section
    CRC (every byte before the Data End record, the magic included)."""

    def __init__(self, stream: BinaryIO) -> None:
        self.stream = stream
        self.crc = 0

    def write(self, data: bytes) -> int:
        self.crc = zlib.crc32(data, self.crc)
        return self.stream.write(data)

    def tell(self) -> int:
        return self.stream.tell()

    def flush(self) -> None:
        self.stream.flush()


class ChunkedWriter:
    """Write an indexed, chunked MCAP file: start, register, add, flush, finish."""

    def __init__(
        self,
        stream: BinaryIO,
        *,
        chunk_size: int = 4 << 20,
        compression: Compression = "zstd",
        zstd_level: int = 3,
        fast_zstd_level: int = 1,
        background: bool = False,
        compress_workers: int | None = None,
        max_pending_chunks: int | None = None,
    ) -> None:
        """``compress_workers`` (default: one per core) and ``max_pending_chunks`` (default:
        two per worker, plus one) apply with ``background``; a caller that closes a chunk
        while that many are pending waits (a slow disk slows the caller, not memory)."""
        self._stream = _Checksummed(stream)
        self._chunk_size = chunk_size
        self._compression = compression
        self._zstd_levels = (zstd_level, fast_zstd_level)
        self._compressors = threading.local()  # a zstd context is not thread-safe
        self._waiting = 0  # chunks handed to the pool that have not started compressing
        self._waiting_lock = threading.Lock()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: defaultdict[int, int] = defaultdict(int)
        self._message_count = 0
        self._start = 0
        self._end = 0
        workers = compress_workers or default_compress_workers()
        self._workers = workers
        self._worker = ThreadPoolExecutor(1, "mcap-writes") if background else None
        self._pool = ThreadPoolExecutor(workers, "mcap-compress") if background else None
        self._pending: list[Future] = []
        self._slots = threading.Semaphore(max_pending_chunks or 2 * workers + 1)
        self._new_chunk()

    # -- file order: every stream write goes through _emit ---------------------------------
    def _emit(self, write: Callable[[], None]) -> None:
        """Run a stream write in file order: inline, or queued on the one worker thread."""
        if self._worker is None:
            write()
            return
        done = [f for f in self._pending if f.done()]
        self._pending = [f for f in self._pending if not f.done()]
        for future in done:  # a write that failed stops the writer here, not silently later
            future.result()
        self._slots.acquire()  # bounded backlog: a slow disk slows the caller, not memory

        def run() -> None:
            try:
                write()
            finally:
                self._slots.release()

        self._pending.append(self._worker.submit(run))

    def _drain(self) -> None:
        """Wait for queued writes; re-raises the first error one of them met."""
        pending, self._pending = self._pending, []
        for future in pending:
            future.result()

    def _write_record(self, record: object) -> None:
        builder = RecordBuilder()
        record.write(builder)  # type: ignore[attr-defined]
        blob = builder.end()
        self._emit(lambda: self._stream.write(blob))

    # -- chunk in progress -------------------------------------------------------------------
    def _new_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._chunk_bytes = 0
        self._indexes: dict[int, array] = {}

    def _chunk_record(self, record: Schema | Channel) -> None:
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._parts.append(data)
        self._chunk_bytes += len(data)

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """Append one message record to the open chunk; ``*_time`` in ns since the epoch.

        A value that does not fit its field raises ``struct.error`` before anything changes,
        so the chunk and its index stay consistent and the caller may go on writing.
        """
        size = len(data)
        header = _PACK_MESSAGE_HEADER(
            _MESSAGE_OPCODE, _MESSAGE_FIXED + size, channel_id, sequence, log_time, publish_time
        )
        index = self._indexes.get(channel_id)
        if index is None:
            index = self._indexes[channel_id] = array("Q")
        offset = self._chunk_bytes
        index.append(log_time)
        index.append(offset)
        parts = self._parts
        parts.append(header)
        parts.append(data)
        offset += _MESSAGE_OVERHEAD + size
        self._chunk_bytes = offset
        if offset >= self._chunk_size:
            self._finish_chunk()

    def _compress(self, data: bytes, fast: bool = False) -> bytes:
        if self._compression == "zstd":
            compressors = getattr(self._compressors, "zstd", None)
            if compressors is None:
                compressors = self._compressors.zstd = [
                    zstandard.ZstdCompressor(level=level) for level in self._zstd_levels
                ]
            return compressors[fast].compress(data)
        if self._compression == "lz4":
            return lz4.frame.compress(data)
        return data

    def _pack_chunk(self, parts: list[bytes], queued: bool = False) -> tuple[bytes, int, int]:
        """(compressed bytes, uncompressed size, uncompressed crc) of one chunk's records."""
        fast = False
        if queued:
            with self._waiting_lock:
                self._waiting -= 1
                fast = self._waiting >= self._workers  # behind: keep up, not compress hard
        raw = b"".join(parts)
        return self._compress(raw, fast), len(raw), zlib.crc32(raw)

    def _finish_chunk(self) -> None:
        if not self._parts or not self._indexes:
            return
        parts, indexes = self._parts, self._indexes
        start = end = -1
        messages = 0
        for channel_id, entries in indexes.items():
            times = np.frombuffer(entries, dtype=np.uint64)[::2]
            low, high = int(times.min()), int(times.max())
            start = low if start < 0 else min(start, low)
            end = max(end, high)
            self._channel_counts[channel_id] += len(times)
            messages += len(times)
        if self._message_count == 0:
            self._start, self._end = start, end
        else:
            self._start, self._end = min(self._start, start), max(self._end, end)
        self._message_count += messages
        self._new_chunk()
        if self._pool is None:
            packed: Future | tuple[bytes, int, int] = self._pack_chunk(parts)
        else:
            with self._waiting_lock:
                self._waiting += 1
            packed = self._pool.submit(self._pack_chunk, parts, True)
        self._emit(lambda: self._write_chunk(packed, indexes, start, end))

    def _write_chunk(
        self,
        packed: Future | tuple[bytes, int, int],
        indexes: dict[int, array],
        start: int,
        end: int,
    ) -> None:
        """Write one compressed chunk and its message indexes (runs in file order)."""
        compressed, raw_size, crc = packed.result() if isinstance(packed, Future) else packed
        builder = RecordBuilder()
        Chunk(
            message_start_time=start,
            message_end_time=end,
            uncompressed_size=raw_size,
            uncompressed_crc=crc,
            compression=self._compression,
            data=compressed,
        ).write(builder)
        chunk_offset = self._stream.tell()
        pieces = [builder.end()]
        index_offset = position = chunk_offset + len(pieces[0])
        offsets: dict[int, int] = {}
        for channel_id, entries in indexes.items():
            body = entries.tobytes()
            offsets[channel_id] = position
            piece = _INDEX_HEADER.pack(Opcode.MESSAGE_INDEX, 6 + len(body), channel_id, len(body))
            pieces += [piece, body]
            position += len(piece) + len(body)
        self._stream.write(b"".join(pieces))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_offset,
                chunk_length=index_offset - chunk_offset,
                message_index_offsets=offsets,
                message_index_length=position - index_offset,
                compression=self._compression,
                compressed_size=len(compressed),
                uncompressed_size=raw_size,
            )
        )

    # -- the fixed call sequence ------------------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        self._emit(lambda: self._stream.write(MAGIC))
        self._write_record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._chunk_record(schema)
        return schema.id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            schema_id=schema_id,
            message_encoding=message_encoding,
            metadata=dict(metadata or {}),
        )
        self._channels[channel.id] = channel
        self._channel_counts[channel.id] += 0
        self._chunk_record(channel)
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        builder = RecordBuilder()
        Metadata(name=name, metadata=dict(data)).write(builder)
        blob = builder.end()

        def write() -> None:
            index = MetadataIndex(offset=self._stream.tell(), length=len(blob), name=name)
            self._metadata_indexes.append(index)
            self._stream.write(blob)

        self._emit(write)

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (no fsync)."""
        self._finish_chunk()
        self._drain()
        self._stream.flush()

    def _write_data_end(self) -> None:
        builder = RecordBuilder()
        DataEnd(data_section_crc=self._stream.crc).write(builder)
        self._stream.write(builder.end())

    def finish(self) -> None:
        """Last chunk, summary (schemas, channels, statistics, indexes), footer, magic."""
        self._finish_chunk()
        self._emit(self._write_data_end)
        self._drain()
        if self._worker is not None and self._pool is not None:
            self._worker.shutdown()
            self._pool.shutdown()
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: list) -> None:
            begin = summary.count
            for record in records:
                record.write(summary)
            if records:
                offsets.append(
                    SummaryOffset(
                        group_opcode=opcode,
                        group_start=summary_start + begin,
                        group_length=summary.count - begin,
                    )
                )

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(
            Opcode.STATISTICS,
            [
                Statistics(
                    message_count=self._message_count,
                    schema_count=len(self._schemas),
                    channel_count=len(self._channels),
                    attachment_count=0,
                    metadata_count=len(self._metadata_indexes),
                    chunk_count=len(self._chunk_indexes),
                    message_start_time=self._start,
                    message_end_time=self._end,
                    channel_message_counts=dict(self._channel_counts),
                )
            ],
        )
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        crc = zlib.crc32(data)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc
        )
        footer = RecordBuilder()
        Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        ).write(footer)
        self._stream.write(data + footer.end() + MAGIC)
