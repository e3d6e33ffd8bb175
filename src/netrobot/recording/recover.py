"""Turn a truncated recording (recorder killed, disk full) into a valid indexed MCAP file.

Reads the damaged file record by record until the first unreadable byte and writes every
complete record again through a fresh writer, which adds the summary and indexes.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from netrobot.errors import RecordingError
from netrobot.files import mcap_state, not_mcap_message, output_file


@dataclass(frozen=True)
class RecoveryReport:
    messages: int
    channels: int
    schemas: int
    stopped_at: str
    """Why reading stopped: 'end of file' or the error met in the damaged tail."""


def recover(src: str | Path, dst: str | Path) -> RecoveryReport:
    """Copy every complete record of ``src`` into a new, indexed ``dst``.

    Raises :class:`RecordingError` for a source that is not MCAP at all (nothing to recover
    from) and :class:`~netrobot.errors.PathError` for an output that exists or cannot be made.
    """
    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise RecordingError(f"{src}: no such file")
    state = mcap_state(src)
    if state in ("empty", "not_mcap"):
        raise RecordingError(f"{not_mcap_message(src, state)}: nothing to recover")
    output_file(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        return _copy_records(src, dst)
    except BaseException:
        dst.unlink(missing_ok=True)
        raise


def _copy_records(src: Path, dst: Path) -> RecoveryReport:
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    messages = 0
    stopped_at = "end of file"
    with open(src, "rb") as inp, open(dst, "wb") as out:
        writer = Writer(out)
        header_seen = False
        try:
            for record in StreamReader(inp, validate_crcs=True).records:
                if not header_seen:
                    profile = getattr(record, "profile", "")
                    library = getattr(record, "library", "")
                    writer.start(profile=profile, library=library or "netrobot recover")
                    header_seen = True
                    continue
                if isinstance(record, Schema) and record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data
                    )
                elif isinstance(record, Channel) and record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schema_ids.get(record.schema_id, 0),
                        record.metadata,
                    )
                elif isinstance(record, Message) and record.channel_id in channel_ids:
                    writer.add_message(
                        channel_ids[record.channel_id],
                        record.log_time,
                        record.data,
                        record.publish_time,
                        record.sequence,
                    )
                    messages += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, record.metadata)
                elif isinstance(record, Attachment):
                    writer.add_attachment(
                        record.create_time,
                        record.log_time,
                        record.name,
                        record.media_type,
                        record.data,
                    )
        except (McapError, EOFError, struct.error, ValueError, IndexError) as exc:
            stopped_at = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        if not header_seen:
            writer.start(profile="", library="netrobot recover")
        writer.finish()
    return RecoveryReport(messages, len(channel_ids), len(schema_ids), stopped_at)
