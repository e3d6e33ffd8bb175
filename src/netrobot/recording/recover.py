"""Turn a damaged recording (recorder killed, disk full, bytes damaged by a disk or a copy)
into a valid indexed MCAP file with every record that is still whole.

The file is read record by record. A chunk whose CRC, size or decompression fails is
skipped and counted; where a record's framing itself is broken, reading resynchronises on
the next offset where a whole record begins (a known opcode, a length that fits, a record
that parses and checks, and a plausible record after it), so the chunks after a damaged one
are kept. What was skipped (messages, log-time ranges) goes into the output's
``netrobot.recover`` metadata record and into the :class:`RecoveryReport`.
"""

from __future__ import annotations

import io
import mmap
import re
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import Writer

from netrobot.errors import RecordingError
from netrobot.files import mcap_state, not_mcap_message, output_file
from netrobot.recording.chunked_writer import MAGIC
from netrobot.recording.integrity import (
    Damage,
    DamageHandler,
    check_summary,
    chunk_records,
    parse_chunk,
    plural,
)

RECOVER_META = "netrobot.recover"
_HEAD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MAX_OPCODE = int(Opcode.DATA_END)
_CANDIDATE = re.compile(rb"(?=[\x01-\x0f].{5}\x00\x00\x00)", re.S)
"""Where a record may begin: a known opcode and a length under 2**40 (overlapping matches)."""
_SUMMARY_OPCODES = {Opcode.CHUNK_INDEX, Opcode.STATISTICS, Opcode.METADATA_INDEX,
                    Opcode.ATTACHMENT_INDEX, Opcode.SUMMARY_OFFSET, Opcode.FOOTER}


@dataclass(frozen=True)
class RecoveryReport:
    messages: int
    channels: int
    schemas: int
    stopped_at: str
    """Why reading stopped: 'end of file' or what ended the damaged tail."""
    lost: tuple[Damage, ...] = ()
    """The damaged parts skipped, in file order."""
    messages_lost: int | None = 0
    """Messages of the source not recovered; None when the source cannot say."""

    def describe_loss(self) -> str:
        """One clause: what was lost, or that nothing was."""
        if not self.lost and not self.messages_lost:
            return "nothing lost"
        chunks = sum(d.part == "chunk" for d in self.lost)
        count = ("an unknown number of messages" if self.messages_lost is None
                 else plural(self.messages_lost, "message"))
        ranges = ", ".join(d.times() for d in self.lost if d.times())
        parts = [plural(chunks, "damaged chunk")] if chunks else []
        if len(self.lost) > chunks:
            parts.append(plural(len(self.lost) - chunks, "unreadable stretch").replace(
                "stretchs", "stretches"))
        where = f" in {' and '.join(parts)}" if parts else ""
        return f"lost {count}{where}" + (f" (log time {ranges})" if ranges else "")


def recover(src: str | Path, dst: str | Path) -> RecoveryReport:
    """Copy every whole record of ``src`` into a new, indexed ``dst``.

    Raises :class:`RecordingError` for a source that is not MCAP at all (nothing to recover
    from) and :class:`~netrobot.errors.PathError` for an output that exists or cannot be made.
    """
    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise RecordingError(f"{src}: no such file")
    state = mcap_state(src)
    if state == "empty" or (state == "not_mcap" and not _ends_like_mcap(src)):
        raise RecordingError(f"{not_mcap_message(src, state)}: nothing to recover")
    output_file(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(src, "rb") as inp, mmap.mmap(inp.fileno(), 0, access=mmap.ACCESS_READ) as data:
            summary = _trusted_summary(inp)
            with open(dst, "wb") as out:
                return _Salvage(memoryview(data), summary, src.name).into(out)
    except BaseException:
        dst.unlink(missing_ok=True)
        raise


def _ends_like_mcap(path: Path) -> bool:
    """An MCAP file whose first bytes are damaged still ends with the closing magic."""
    with open(path, "rb") as f:
        size = f.seek(0, 2)
        if size < 16:
            return False
        f.seek(size - 8)
        return f.read(8) == MAGIC


@dataclass
class _Summary:
    """What a source's summary says, when its CRC checks: message count and chunk indexes."""

    message_count: int | None
    chunks: dict[int, tuple[int, int, int | None]] = field(default_factory=dict)
    """chunk start offset -> (first log time, last log time, messages)."""


def _trusted_summary(stream) -> _Summary | None:
    try:
        footer = check_summary(stream)
        if footer is None or not footer.summary_crc:
            return None  # no summary, or none whose bytes can be believed
        stream.seek(0)
        summary = make_reader(stream).get_summary()
    except Exception:  # any damage (mcap raises many types): salvage without the summary
        return None
    if summary is None:
        return None
    out = _Summary(summary.statistics.message_count if summary.statistics else None)
    for index in summary.chunk_indexes:
        count = None
        if index.message_index_offsets:
            count = (index.message_index_length - 15 * len(index.message_index_offsets)) // 16
        out.chunks[index.chunk_start_offset] = (
            index.message_start_time, index.message_end_time, count)
    return out


class _Bad(ValueError):
    """A record that does not parse or check."""


def _parse(opcode: int, body: memoryview):
    """The record, parsed and checked; raises :class:`_Bad`. Message indexes and summary
    records come back as ``(opcode, body)``: recover only counts or skips them."""
    try:
        if opcode == Opcode.CHUNK:
            return parse_chunk(body)
        if opcode in (Opcode.MESSAGE_INDEX, *_SUMMARY_OPCODES, Opcode.DATA_END):
            if opcode == Opcode.MESSAGE_INDEX:
                if len(body) < 6:
                    raise _Bad("message index too short")
                (size,) = struct.unpack_from("<I", body, 2)
                if size % 16 or 6 + size != len(body):
                    raise _Bad("message index length does not match")
            return opcode, body
        if opcode == Opcode.ATTACHMENT:
            (crc,) = struct.unpack_from("<I", body, len(body) - 4)
            if crc and zlib.crc32(body[:-4]) != crc:
                raise _Bad("attachment CRC mismatch")
        stream = io.BytesIO(body)
        reader = ReadDataStream(stream)
        if opcode == Opcode.MESSAGE:
            return Message.read(reader, len(body))
        record = {
            Opcode.HEADER: Header.read,
            Opcode.SCHEMA: Schema.read,
            Opcode.CHANNEL: Channel.read,
            Opcode.METADATA: Metadata.read,
            Opcode.ATTACHMENT: Attachment.read,
        }[opcode](reader)
        if reader.count != len(body):
            raise _Bad("record length does not match its fields")
        return record
    except _Bad:
        raise
    except Exception as exc:  # the mcap library raises many types on bad bytes
        raise _Bad(f"{type(exc).__name__}: {exc}") from None


def _inner_records(raw: bytes) -> list[tuple[int, object]]:
    """A checked chunk's records (schemas, channels, messages); raises :class:`_Bad`."""
    out = []
    pos = 0
    view = memoryview(raw)
    while pos < len(raw):
        if pos + 9 > len(raw):
            raise _Bad("chunk records end inside a record header")
        opcode, length = _HEAD.unpack_from(raw, pos)
        if pos + 9 + length > len(raw):
            raise _Bad("a record runs past the end of its chunk")
        if opcode == Opcode.MESSAGE:  # the hot path: one struct call, no stream object
            if length < _MESSAGE.size:
                raise _Bad("message record too short")
            channel_id, sequence, log_time, publish_time = _MESSAGE.unpack_from(raw, pos + 9)
            out.append((opcode, Message(channel_id=channel_id, sequence=sequence,
                                        log_time=log_time, publish_time=publish_time,
                                        data=raw[pos + 9 + _MESSAGE.size : pos + 9 + length])))
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            out.append((opcode, _parse(opcode, view[pos + 9 : pos + 9 + length])))
        pos += 9 + length
    return out


class _Salvage:
    """One pass over a damaged file: its whole records (``records``), what was lost
    (``lost``; each also told to ``on_lost`` as it is met), and, for ``recover``, the whole
    records written into a fresh writer (``into``)."""

    def __init__(self, data: memoryview, summary: _Summary | None, name: str) -> None:
        self.data = data
        self.end = len(data)
        self.summary = summary
        self.name = name
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.schema_ids: dict[int, int] = {}
        self.channel_ids: dict[int, int] = {}
        self.pending: list[Message] = []  # messages whose channel record is yet to come
        self.kept = 0
        self.lost: list[Damage] = []
        self.lost_counts: list[int | None] = []
        self.last_log: int | None = None
        self.open_gaps: list[int] = []  # lost entries waiting for the next kept log time
        self.writer: Writer | None = None
        self.header: Header | None = None
        self.stopped_at = "end of file"
        self.on_lost: DamageHandler | None = None

    # -- the scan --------------------------------------------------------------------------
    def _plausible_head(self, pos: int) -> bool:
        """A record header could start at ``pos`` (or the file ends there)."""
        if pos in (self.end, self.end - 8):
            return True
        if pos + 9 > self.end:
            return False
        opcode, length = _HEAD.unpack_from(self.data, pos)
        return 1 <= opcode <= _MAX_OPCODE and pos + 9 + length <= self.end

    def _whole(self, pos: int):
        """The record at ``pos`` if it is whole and checks: (opcode, next offset, parsed)."""
        opcode, length = _HEAD.unpack_from(self.data, pos)
        nxt = pos + 9 + length
        if not 1 <= opcode <= _MAX_OPCODE or nxt > self.end:
            return None
        try:
            parsed = _parse(opcode, self.data[pos + 9 : nxt])
            if opcode == Opcode.CHUNK:
                parsed = (parsed, _inner_records(chunk_records(parsed)))
        except (_Bad, ValueError):
            return None
        return opcode, nxt, parsed

    def _resync(self, pos: int) -> int | None:
        """The next offset after ``pos`` where a whole record starts, followed by a
        plausible one; None if there is none before the end."""
        known = sorted(o for o in (self.summary.chunks if self.summary else ()) if o > pos)
        for match in _CANDIDATE.finditer(self.data, pos + 1):
            at = match.start()
            if known and known[0] <= at:
                at = known[0]  # the chunk index says a chunk starts here: try it first
                known.pop(0)
                whole = self._whole(at)
                if whole is not None:
                    return at
                continue
            whole = self._whole(at)
            if (whole is not None and self._plausible_head(whole[1])
                    and (whole[0] != Opcode.MESSAGE or whole[2].channel_id in self.channels)):
                return at
        for at in known:
            if self._whole(at) is not None:
                return at
        return None

    def records(self) -> Iterator[tuple[int, int, object]]:
        """(offset, opcode, parsed) of every whole record, skipping (and noting) the rest."""
        pos = 8
        while pos < self.end:
            if self.end - pos == 8 and bytes(self.data[pos:]) == bytes(self.data[:8]):
                return  # the closing magic
            if pos + 9 > self.end:
                self.stopped_at = f"the file ends inside a record header at byte {pos}"
                return
            opcode, length = _HEAD.unpack_from(self.data, pos)
            nxt = pos + 9 + length
            if 1 <= opcode <= _MAX_OPCODE and nxt <= self.end:
                whole = self._whole(pos)
                if whole is not None:
                    yield pos, opcode, whole[2]
                    if opcode == Opcode.FOOTER:
                        return
                    pos = nxt
                    continue
                if opcode == Opcode.CHUNK and self._plausible_head(nxt):
                    self._lose_chunk(pos, nxt)  # framing whole, contents damaged: skip it
                    pos = nxt
                    continue
            resume = self._resync(pos)
            if resume is None:
                cut = 1 <= opcode <= _MAX_OPCODE and nxt > self.end
                why = "the file ends inside a record" if cut else "no whole record after it"
                self._lose_stretch(pos, self.end, why)
                self.stopped_at = f"{why} at byte {pos}"
                return
            self._lose_stretch(pos, resume, "unreadable records")
            pos = resume

    # -- what was lost ---------------------------------------------------------------------
    def _note(self, damage: Damage, count: int | None) -> None:
        if self.on_lost is not None:
            self.on_lost(damage)
        self.lost.append(damage)
        self.lost_counts.append(count)
        if damage.end_ns is None:
            self.open_gaps.append(len(self.lost) - 1)

    def _lose_chunk(self, pos: int, nxt: int) -> None:
        known = self.summary.chunks.get(pos) if self.summary else None
        reason = "damaged"
        try:
            chunk = parse_chunk(self.data[pos + 9 : nxt])
            try:
                _inner_records(chunk_records(chunk))
            except ValueError as exc:
                reason = str(exc)
            start, end = chunk.message_start_time, chunk.message_end_time
        except ValueError as exc:
            reason, start, end = str(exc), None, None
        count = None
        if known is not None:
            start, end, count = known
        else:
            count = self._index_count(nxt)
        if start is not None and end is not None and start > end:
            start = end = None
        self._note(Damage("chunk", pos, reason, start, end, count), count)

    def _index_count(self, pos: int) -> int | None:
        """Messages listed by the message index records right after a chunk ending at pos."""
        total, seen = 0, False
        while pos + 15 <= self.end:
            opcode, length = _HEAD.unpack_from(self.data, pos)
            if opcode != Opcode.MESSAGE_INDEX or pos + 9 + length > self.end:
                break
            try:
                _parse(opcode, self.data[pos + 9 : pos + 9 + length])
            except _Bad:
                break
            total += (length - 6) // 16
            seen = True
            pos += 9 + length
        return total if seen else None

    def _lose_stretch(self, pos: int, end: int, reason: str) -> None:
        chunks = [v for o, v in (self.summary.chunks.items() if self.summary else ())
                  if pos <= o < end]
        if chunks:
            count = None if any(c is None for _, _, c in chunks) else sum(c for *_, c in chunks)
            start, stop = min(c[0] for c in chunks), max(c[1] for c in chunks)
            self._note(Damage("records", pos, f"{reason} ({end - pos} bytes)", start, stop,
                              count), count)
            return
        self._note(Damage("records", pos, f"{reason} ({end - pos} bytes)", self.last_log),
                   None)

    # -- writing ---------------------------------------------------------------------------
    def _writer(self, out) -> Writer:
        if self.writer is None:
            self.writer = Writer(out, enable_data_crcs=True)
            header = self.header
            self.writer.start(profile=header.profile if header else "",
                              library=(header.library if header else "") or "netrobot recover")
        return self.writer

    def _channel_id(self, channel_id: int) -> int | None:
        cid = self.channel_ids.get(channel_id)
        if cid is not None:
            return cid
        channel = self.channels.get(channel_id)
        if channel is None or (channel.schema_id and channel.schema_id not in self.schemas):
            return None
        writer = self.writer
        assert writer is not None
        schema_id = 0
        if channel.schema_id:
            schema_id = self.schema_ids.get(channel.schema_id, 0)
            if not schema_id:
                schema = self.schemas[channel.schema_id]
                schema_id = self.schema_ids[channel.schema_id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data)
        cid = self.channel_ids[channel_id] = writer.register_channel(
            channel.topic, channel.message_encoding, schema_id, channel.metadata)
        return cid

    def _message(self, message: Message) -> None:
        cid = self._channel_id(message.channel_id)
        if cid is None:
            self.pending.append(message)
            return
        assert self.writer is not None
        self.writer.add_message(cid, message.log_time, message.data, message.publish_time,
                                message.sequence)
        self.kept += 1
        self.last_log = message.log_time
        for i in self.open_gaps:
            d = self.lost[i]
            self.lost[i] = Damage(d.part, d.offset, d.reason, d.start_ns, message.log_time,
                                  d.messages)
        self.open_gaps.clear()

    def _take(self, opcode: int, record: object) -> None:
        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            self._message(record)

    def into(self, out) -> RecoveryReport:
        metadata: list[Metadata] = []
        for _, opcode, record in self.records():
            if isinstance(record, Header):
                self.header = self.header or record
                continue
            self._writer(out)
            if opcode == Opcode.CHUNK:
                for inner_opcode, inner in record[1]:
                    self._take(inner_opcode, inner)
            elif isinstance(record, Metadata):
                metadata.append(record)
            elif isinstance(record, Attachment):
                self.writer.add_attachment(record.create_time, record.log_time, record.name,
                                           record.media_type, record.data)
            else:
                self._take(opcode, record)
        writer = self._writer(out)
        waiting, self.pending = self.pending, []
        for message in waiting:  # channels found later (in the summary) or never
            if self._channel_id(message.channel_id) is not None:
                self._message(message)
        orphans = len(self.pending)
        for record in metadata:
            writer.add_metadata(record.name, record.metadata)
        report = self._report(orphans)
        writer.add_metadata(RECOVER_META, {
            "source": self.name,
            "messages_kept": str(report.messages),
            "messages_lost": "unknown" if report.messages_lost is None
            else str(report.messages_lost),
            "damaged_parts": str(len(report.lost)),
            "lost": "; ".join(d.describe() for d in report.lost),
            "stopped_at": report.stopped_at,
        })
        writer.finish()
        return report

    def _report(self, orphans: int) -> RecoveryReport:
        lost: int | None
        if self.summary is not None and self.summary.message_count is not None:
            lost = max(0, self.summary.message_count - self.kept)
        elif any(c is None for c in self.lost_counts):
            lost = None
        else:
            lost = sum(c or 0 for c in self.lost_counts) + orphans
        if lost is None and not self.lost and self.stopped_at == "end of file":
            lost = orphans
        return RecoveryReport(self.kept, len(self.channel_ids), len(self.schema_ids),
                              self.stopped_at, tuple(self.lost), lost)


def salvage_messages(
    data: bytes | memoryview, on_damage: DamageHandler
) -> Iterator[tuple[Channel, Schema | None, Message]]:
    """Every message of a whole chunk (or outside chunks) in file order, each chunk's in
    log-time order, for a file whose summary is missing or damaged; every damaged part is
    handed to ``on_damage`` as it is met (``--skip-damaged`` readers of such files)."""
    salvage = _Salvage(memoryview(data), None, "")
    salvage.on_lost = on_damage
    unknown = 0
    for _, opcode, record in salvage.records():
        if opcode == Opcode.CHUNK:
            inner = record[1]
        elif isinstance(record, Schema | Channel | Message):
            inner = [(opcode, record)]
        else:
            continue
        messages = []
        for _, item in inner:
            if isinstance(item, Message):
                messages.append(item)
            else:
                salvage._take(0, item)
        messages.sort(key=lambda m: m.log_time)
        for message in messages:
            channel = salvage.channels.get(message.channel_id)
            if channel is None:
                unknown += 1
                continue
            yield channel, salvage.schemas.get(channel.schema_id), message
    if unknown:
        on_damage(Damage("records", len(data), "messages on channels whose records are lost",
                         messages=unknown))


def salvage_metadata(
    data: bytes | memoryview, on_damage: DamageHandler
) -> list[tuple[str, dict[str, str]]]:
    """The whole metadata records of a file whose summary is missing or damaged."""
    salvage = _Salvage(memoryview(data), None, "")
    salvage.on_lost = on_damage
    return [(r.name, dict(r.metadata)) for _, _, r in salvage.records()
            if isinstance(r, Metadata)]

