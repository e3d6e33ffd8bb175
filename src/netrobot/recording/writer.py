"""An MCAP file set that rotates by size and duration and flushes on a schedule.

Wraps :class:`ChunkedWriter` (the fixed start/register/add/finish sequence) with what a
long-running recorder needs: schema and channel registration on first use in each file,
zstd chunks closed at least every ``flush_interval_s`` so a kill -9 loses at most that much,
and files that are never overwritten.
"""

from __future__ import annotations

import datetime as dt
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from netrobot import __version__
from netrobot.errors import RecordingError
from netrobot.files import output_dir, output_file, path_problem
from netrobot.recording.channels import ChannelSpec, Entry
from netrobot.recording.chunked_writer import ChunkedWriter, Compression

PROFILE = "netrobot"
META_NAME = "netrobot"
_MAX_REMEMBERED_SPECS = 1 << 17


@dataclass(frozen=True)
class RotationPolicy:
    """Start a new file when the current one reaches either bound (None = unbounded)."""

    max_bytes: int | None = None
    max_duration_s: float | None = None


def check_output(output: str | Path) -> Path:
    """Check a recording's output before anything starts: a ``.mcap`` file that must not
    exist yet, or a directory for timestamped files. Raises :class:`PathError`."""
    output = Path(output)
    return output_file(output) if output.suffix == ".mcap" else output_dir(output)


def _utc_stamp() -> str:
    return dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")


class RecordingWriter:
    """Writes :class:`Entry` objects to ``output`` (a ``.mcap`` path or a directory)."""

    def __init__(
        self,
        output: str | Path,
        *,
        site: str,
        metadata: dict[str, str] | None = None,
        rotation: RotationPolicy = RotationPolicy(),
        chunk_size: int = 4 << 20,
        compression: Compression = "zstd",
        background: bool = True,
    ) -> None:
        output = check_output(output)
        if output.suffix == ".mcap":
            self._dir, self._stem = output.parent, output.stem
        else:
            self._dir, self._stem = output, f"netrobot_{site}_{_utc_stamp()}"
        try:
            self._dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise path_problem(self._dir, exc) from None
        self._meta = {
            "site": site,
            "netrobot_version": __version__,
            "host": socket.gethostname(),
            **(metadata or {}),
        }
        self.rotation = rotation
        self._chunk_size = chunk_size
        self._compression = compression
        self._background = background
        self.paths: list[Path] = []
        self._stream: BinaryIO | None = None
        self._writer: ChunkedWriter | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple, int] = {}
        self._by_spec: dict[int, tuple[ChannelSpec, int]] = {}
        """id(spec) -> (spec, channel id): the hot path skips hashing ``spec.ident``; holding
        the spec keeps its id from being reused by another object."""
        self._opened_at = 0.0
        self.messages_written = 0

    @property
    def path(self) -> Path | None:
        """The file being written, or None before the first message."""
        return self.paths[-1] if self._writer is not None else None

    def _next_path(self) -> Path:
        index = len(self.paths)
        name = self._stem if index == 0 else f"{self._stem}_{index:03d}"
        path = self._dir / f"{name}.mcap"
        if path.exists():
            raise RecordingError(f"{path} exists; refusing to overwrite a recording")
        return path

    def _open(self) -> ChunkedWriter:
        path = self._next_path()
        self._stream = open(path, "wb")  # noqa: SIM115 - closed in _close()
        writer = ChunkedWriter(
            self._stream,
            chunk_size=self._chunk_size,
            compression=self._compression,
            background=self._background,
        )
        writer.start(profile=PROFILE, library=f"netrobot {__version__}")
        writer.add_metadata(
            META_NAME,
            {**self._meta, "file_index": str(len(self.paths)), "opened_ns": str(time.time_ns())},
        )
        self.paths.append(path)
        self._writer, self._opened_at = writer, time.monotonic()
        self._schemas.clear()
        self._channels.clear()
        self._by_spec.clear()
        return writer

    def _channel_id(self, writer: ChunkedWriter, spec: ChannelSpec) -> int:
        cid = self._channels.get(spec.ident)
        if cid is not None:
            self._remember(spec, cid)
            return cid
        schema_id = 0
        if spec.schema_name:
            schema_id = self._schemas.get(spec.schema_name, 0)
            if not schema_id:
                schema_id = writer.register_schema(
                    spec.schema_name, spec.schema_encoding, spec.schema_data
                )
                self._schemas[spec.schema_name] = schema_id
        cid = writer.register_channel(
            spec.topic, spec.message_encoding, schema_id, dict(spec.metadata)
        )
        self._channels[spec.ident] = cid
        self._remember(spec, cid)
        return cid

    def _remember(self, spec: ChannelSpec, cid: int) -> None:
        if spec.invalid is None:  # valid specs come from bounded caches; invalid ones do not
            if len(self._by_spec) >= _MAX_REMEMBERED_SPECS:
                self._by_spec.clear()
            self._by_spec[id(spec)] = (spec, cid)

    def write(self, entry: Entry, log_ns: int) -> None:
        """Add one message; ``log_ns`` is the receive time, ns since the Unix epoch."""
        writer = self._writer or self._open()
        channel, publish_ns, sequence, data = entry
        known = self._by_spec.get(id(channel))
        if known is not None and known[0] is channel:
            cid = known[1]
        else:
            cid = self._channel_id(writer, channel)
        writer.add_message(cid, log_ns, data, publish_ns, sequence)
        self.messages_written += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record in the current file (drop reports, gap marks)."""
        (self._writer or self._open()).add_metadata(name, data)

    def flush(self) -> None:
        """Close the open chunk and push it to the OS, so it survives a crash of this process."""
        if self._writer is not None and self._stream is not None:
            self._writer.flush()
            self._stream.flush()

    def maybe_rotate(self) -> bool:
        """Finish the current file and let the next write open a new one, when a bound is hit."""
        if self._writer is None or self._stream is None:
            return False
        too_big = (
            self.rotation.max_bytes is not None and self._stream.tell() >= self.rotation.max_bytes
        )
        too_old = (
            self.rotation.max_duration_s is not None
            and time.monotonic() - self._opened_at >= self.rotation.max_duration_s
        )
        if too_big or too_old:
            self._close()
            return True
        return False

    def _close(self) -> None:
        if self._writer is not None and self._stream is not None:
            self._writer.finish()
            self._stream.close()
        self._writer, self._stream = None, None

    def close(self) -> None:
        """Finish the file: summary, indexes and footer, so every reader can seek in it."""
        self._close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
