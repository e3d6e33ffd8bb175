"""The checks MCAP defines against damaged bytes, and one description of a damaged part.

MCAP carries three CRC-32s: each chunk's ``uncompressed_crc`` (its records), the Data End
record's ``data_section_crc`` (every byte before it, the magic included) and the Footer's
``summary_crc`` (the summary section and the Footer's fields before it). A value of 0 means
"not computed". Readers check all three where present, and a chunk's framing against the
chunk index besides, so damaged bytes are reported (:class:`Damage`: where, which log times,
how many messages) instead of served.
"""

from __future__ import annotations

import datetime as dt
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import BinaryIO, NamedTuple

import lz4.frame
import zstandard
from mcap.opcode import Opcode
from mcap.records import Chunk, ChunkIndex

MAGIC_SIZE = 8
FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, crc
DATA_END = struct.Struct("<BQI")  # opcode, length, data section crc
_CRC_BLOCK = 1 << 20


def plural(n: int, what: str) -> str:
    """``1 chunk``, ``2 chunks``."""
    return f"{n} {what}" if n == 1 else f"{n} {what}s"


def utc_text(ns: int) -> str:
    """A log time (ns since the Unix epoch) as ISO-8601 UTC to the hundredth of a second."""
    return dt.datetime.fromtimestamp(ns / 1e9, dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")[:-4]


@dataclass(frozen=True)
class Damage:
    """One damaged part of a recording, as a reader met it."""

    part: str
    """``chunk``, ``summary``, ``data section`` or ``records`` (unframed bytes recover skipped)."""
    offset: int
    """Byte offset in the file where the damaged part starts."""
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None
    """Log times (ns since the epoch) of the messages the part held, when known."""
    messages: int | None = None
    """Messages lost with it, when known."""

    def times(self) -> str:
        """The log-time range as text ("" when unknown)."""
        if self.start_ns is not None and self.end_ns is not None:
            return f"{utc_text(self.start_ns)} to {utc_text(self.end_ns)}"
        if self.start_ns is not None:
            return f"after {utc_text(self.start_ns)}"
        if self.end_ns is not None:
            return f"before {utc_text(self.end_ns)}"
        return ""

    def describe(self) -> str:
        times = f", log time {self.times()}" if self.times() else ""
        lost = "" if self.messages is None else f", {self.messages} messages"
        where = "" if self.part == "data section" else f" at byte {self.offset}"
        return f"damaged {self.part}{where}{times}{lost}: {self.reason}"


class DamageError(ValueError):
    """Damaged bytes a reader will not serve; a ValueError, as the mcap library's own are."""

    def __init__(self, damage: Damage) -> None:
        self.damage = damage
        super().__init__(damage.describe())


DamageHandler = Callable[[Damage], None]
"""Told of each damaged part a reader skips (given to readers as ``on_damage``)."""


def chunk_damage(index: ChunkIndex, reason: str) -> DamageError:
    """A damaged chunk, with the times and message count its (checked) index gives."""
    messages = None
    if index.message_index_offsets:  # each index record: 15 bytes, then 16 per message
        messages = (index.message_index_length - 15 * len(index.message_index_offsets)) // 16
    return DamageError(
        Damage("chunk", index.chunk_start_offset, reason, index.message_start_time,
               index.message_end_time, messages)
    )


_CHUNK_FIXED = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression len


class ChunkFields(NamedTuple):
    """A Chunk record's fields; ``data`` a view into the record, not a copy."""

    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data: memoryview


def parse_chunk(body: bytes | memoryview) -> ChunkFields:
    """A Chunk record's body (after opcode and length) whose fields all fit in it.

    Raises ``ValueError`` saying which does not."""
    view = memoryview(body)
    if len(view) < _CHUNK_FIXED.size + 8:
        raise ValueError("chunk record too short")
    start, end, usize, crc, name_len = _CHUNK_FIXED.unpack_from(view, 0)
    pos = _CHUNK_FIXED.size + name_len
    if pos + 8 > len(view):
        raise ValueError("chunk compression name runs past the record")
    compression = bytes(view[_CHUNK_FIXED.size : pos]).decode("utf-8", "replace")
    (length,) = struct.unpack_from("<Q", view, pos)
    if pos + 8 + length != len(view):
        raise ValueError("chunk data length does not match its record length")
    return ChunkFields(start, end, usize, crc, compression, view[pos + 8 :])


def chunk_records(chunk: ChunkFields | Chunk) -> bytes:
    """A chunk's records, decompressed and checked against its size and CRC.

    Raises ``ValueError`` saying what does not agree (a zstd or lz4 error included)."""
    try:
        if chunk.compression == "zstd":
            raw = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size
            )
        elif chunk.compression == "lz4":
            raw = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            raw = bytes(chunk.data)
        else:
            raise ValueError(f"unknown compression {chunk.compression!r}")
    except (zstandard.ZstdError, RuntimeError, MemoryError) as exc:
        raise ValueError(f"{chunk.compression} decompression failed ({exc})") from None
    if len(raw) != chunk.uncompressed_size:
        raise ValueError(
            f"decompressed to {len(raw)} bytes, the chunk says {chunk.uncompressed_size}"
        )
    if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return raw


def _crc_of(stream: BinaryIO, start: int, end: int, crc: int = 0) -> int:
    stream.seek(start)
    left = end - start
    while left > 0:
        block = stream.read(min(_CRC_BLOCK, left))
        if not block:
            raise DamageError(Damage("data section", start, "file ends inside it"))
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


@dataclass(frozen=True)
class FooterInfo:
    size: int
    """File size in bytes."""
    summary_start: int
    summary_offset_start: int
    summary_crc: int

    @property
    def footer_offset(self) -> int:
        return self.size - MAGIC_SIZE - FOOTER.size


def read_footer(stream: BinaryIO) -> FooterInfo | None:
    """The Footer record before the closing magic, or None when there is none to read."""
    size = stream.seek(0, 2)
    if size < 2 * MAGIC_SIZE + FOOTER.size:
        return None
    stream.seek(size - MAGIC_SIZE - FOOTER.size)
    raw = stream.read(FOOTER.size)
    opcode, length, start, offset_start, crc = FOOTER.unpack(raw)
    if opcode != Opcode.FOOTER or length != FOOTER.size - 9:
        return None
    return FooterInfo(size, start, offset_start, crc)


def check_summary(stream: BinaryIO) -> FooterInfo | None:
    """Check the summary CRC (when the file has one); raises :class:`DamageError`."""
    footer = read_footer(stream)
    if footer is None:
        return None
    if footer.summary_start and not (
        MAGIC_SIZE < footer.summary_start <= footer.footer_offset
        and (footer.summary_offset_start == 0
             or footer.summary_start <= footer.summary_offset_start <= footer.footer_offset)
    ):
        raise DamageError(Damage("summary", footer.footer_offset, "footer offsets out of range"))
    if footer.summary_start and footer.summary_crc:
        crc = _crc_of(stream, footer.summary_start, footer.footer_offset)
        stream.seek(footer.footer_offset)
        crc = zlib.crc32(stream.read(FOOTER.size - 4), crc)
        if crc != footer.summary_crc:
            raise DamageError(Damage("summary", footer.summary_start, "summary CRC mismatch"))
    return footer


def check_data_section(stream: BinaryIO) -> None:
    """Check the data section CRC (when the file has one); raises :class:`DamageError`.

    Reads the whole data section: chunks carry CRCs of their own, so readers of messages
    need not; this guards what lies between chunks (metadata, message indexes)."""
    footer = check_summary(stream)
    if footer is None:
        return
    data_end = (footer.summary_start or footer.footer_offset) - DATA_END.size
    if data_end < MAGIC_SIZE:
        raise DamageError(Damage("data section", footer.footer_offset, "no data end record"))
    stream.seek(data_end)
    opcode, length, expected = DATA_END.unpack(stream.read(DATA_END.size))
    if opcode != Opcode.DATA_END or length != 4:
        raise DamageError(Damage("data section", data_end, "no data end record before the summary"))
    if expected and _crc_of(stream, 0, data_end) != expected:
        raise DamageError(Damage("data section", 0, "data section CRC mismatch (bytes between "
                                 "chunks: metadata, message indexes)"))
