"""The recorder service: every sample on the bus into MCAP, without ever blocking the bus.

Zenoh callbacks only copy the sample into a bounded in-memory queue (bounded by count and
bytes); one writer thread validates, maps and writes. When the queue is full the sample is
dropped, counted, reported in health and written into the file as a ``netrobot.drops``
metadata record: never silent.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import orjson
import zenoh

from netrobot import keys
from netrobot.bus.pubsub import RawSample, to_raw
from netrobot.recording.channels import to_entry
from netrobot.recording.writer import RecordingWriter, RotationPolicy
from netrobot.service import Service

log = logging.getLogger(__name__)
DROPS_META = "netrobot.drops"
TOTALS_META = "netrobot.recorder"


@dataclass(frozen=True)
class RecorderConfig:
    """Settings of one recorder; ``output`` is a ``.mcap`` path or a directory."""

    output: Path = Path("recordings")
    key_exprs: tuple[str, ...] = (f"{keys.ROOT}/**",)
    rotation: RotationPolicy = field(default_factory=RotationPolicy)
    flush_interval_s: float = 0.5
    max_queue: int = 200_000
    max_queue_bytes: int = 512 << 20
    validate: bool = True


class Recorder(Service):
    name = "recorder"

    def __init__(
        self, session: zenoh.Session, config: RecorderConfig = RecorderConfig(), **kwargs: object
    ) -> None:
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.config = config
        self._queue: collections.deque[RawSample] = collections.deque()
        self._queued_bytes = 0
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._idle = False
        self._dropped_unreported = 0
        self._received = 0
        self._dropped = 0
        self.counters.track("received", lambda: self._received)
        self.counters.track("dropped", lambda: self._dropped)
        self._unsubscribed = threading.Event()
        self._closed = False
        self._late = 0
        self.counters.track("late_after_stop", lambda: self._late)
        self._drop_window_start = 0
        self._subscribers: list[zenoh.Subscriber] = []
        self._thread: threading.Thread | None = None
        self._logged: set[tuple[str, str]] = set()
        self.writer = RecordingWriter(
            config.output,
            site=self.site,
            rotation=config.rotation,
            metadata={
                "recorder": self.instance,
                "key_exprs": ",".join(config.key_exprs),
                "config": orjson.dumps(config, default=str).decode(),
            },
        )

    # -- bus side: copy and enqueue, nothing else ----------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        raw = to_raw(sample)
        size = len(raw.payload)
        with self._lock:
            if self._closed:  # a callback still in flight after unsubscribing
                self._late += 1
                return
            if len(self._queue) >= self.config.max_queue or (
                self._queued_bytes + size > self.config.max_queue_bytes
            ):
                if not self._dropped_unreported:
                    self._drop_window_start = raw.receive_ns
                self._dropped_unreported += 1
                self._dropped += 1
                return
            self._queue.append(raw)
            self._queued_bytes += size
            self._received += 1
        if self._idle:
            self._idle = False
            self._wake.set()

    def setup(self) -> None:
        self._thread = threading.Thread(
            target=self._write_loop, name=f"{self.instance}-writer", daemon=True
        )
        self._thread.start()
        for expr in self.config.key_exprs:
            self._subscribers.append(self.session.declare_subscriber(expr, self._on_sample))

    def teardown(self) -> None:
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        with self._lock:  # after this no callback enqueues; the writer drains what is queued
            self._closed = True
        self._unsubscribed.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join()
        self._report_drops()
        self.writer.add_metadata(
            TOTALS_META, {k: str(v) for k, v in self.counters.snapshot().items()}
        )
        self.writer.close()

    def status(self) -> tuple[str, str]:
        dropped = self.counters["dropped"]
        path = self.writer.path
        message = f"writing {path}" if path else "waiting for samples"
        return ("degraded", f"{dropped} samples dropped; {message}") if dropped else ("ok", message)

    # -- writer thread -------------------------------------------------------------------
    def _write_loop(self) -> None:
        next_flush = time.monotonic() + self.config.flush_interval_s
        while True:
            batch = self._take_batch()
            for raw in batch:
                self._write(raw)
            if batch:
                self.counters.incr("recorded", len(batch))
            now = time.monotonic()
            if now >= next_flush:
                self._report_drops()
                self.writer.flush()
                self.writer.maybe_rotate()
                next_flush = now + self.config.flush_interval_s
            if not batch:
                if self._unsubscribed.is_set() and not self._queue:
                    return
                self._idle = True
                if not self._queue:
                    self._wake.wait(max(0.0, next_flush - time.monotonic()))
                self._wake.clear()
                self._idle = False

    def _take_batch(self, limit: int = 4096) -> list[RawSample]:
        batch: list[RawSample] = []
        queue = self._queue
        size = 0
        while queue and len(batch) < limit:
            raw = queue.popleft()
            size += len(raw.payload)
            batch.append(raw)
        if size:
            with self._lock:
                self._queued_bytes -= size
        return batch

    def _write(self, raw: RawSample) -> None:
        entry = to_entry(
            raw.key,
            raw.payload,
            raw.encoding,
            raw.attachment,
            raw.receive_ns,
            validate=self.config.validate,
        )
        reason = entry.channel.invalid
        if reason is not None:
            self.counters.incr(f"invalid.{reason}")
            if (raw.key, reason) not in self._logged:
                self._logged.add((raw.key, reason))
                log.warning(
                    "recording invalid sample raw (%s) on %s; further ones counted only",
                    reason,
                    raw.key,
                )
        self.writer.write(entry, raw.receive_ns)

    def _report_drops(self) -> None:
        with self._lock:
            count, self._dropped_unreported = self._dropped_unreported, 0
            since = self._drop_window_start
        if count:
            log.warning("recorder queue full: dropped %d samples", count)
            self.writer.add_metadata(
                DROPS_META,
                {
                    "count": str(count),
                    "since_ns": str(since),
                    "until_ns": str(time.time_ns()),
                    "total": str(self.counters["dropped"]),
                    "reason": "queue_full",
                },
            )
