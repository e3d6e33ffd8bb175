"""The recorder service: every sample on the bus into MCAP, without ever blocking the bus.

Zenoh hands samples to a channel of its own (no Python, so its receive threads never wait
for the GIL); one intake thread per subscription takes them, in bursts, stamps their receive
time and queues them in memory (bounded by count and payload bytes), nothing more, so it keeps
up with far more than the recorder can write; one writer thread copies them out of Zenoh's
buffers, validates, maps and writes.
When the queue is full the sample is dropped, counted, reported in health and written into
the file as a ``netrobot.drops`` metadata record: never silent.

No sample stops the recorder: one the writer cannot write (a value that fits no field of
the file) is recorded raw on a ``netrobot.invalid`` channel (``unwritable``), and one
stamped further ahead of this host's clock than any clock is wrong (``max_ahead_s``, a day)
raw as ``clock``. Only when even raw bytes cannot be written is the writer itself broken:
it stops, counts the sample ``dropped.unwritable``, health says ``error`` at once, and
``netrobot record`` exits non-zero so its supervisor starts a fresh one. A recorder whose
health says ``ok`` is writing.

A recorder also says where its file may be missing data for another reason: while its
session has no link to the rest of the bus (router killed, network down, or not linked yet
when it started; :class:`netrobot.bus.link.LinkWatcher`), nothing arrives. Each such
interval is written as ``netrobot.gap`` metadata, once when the link is lost (``state``
open, so a recorder killed mid-gap still says so) and again when it is back (closed);
:func:`link_gaps` pairs them and ``netrobot info`` lists them.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import orjson
import zenoh

from netrobot import keys
from netrobot.bus.link import LinkChange, LinkWatcher
from netrobot.bus.pubsub import RawSample, to_raw
from netrobot.clock import ServiceClock
from netrobot.files import os_reason
from netrobot.recording.channels import Entry, invalid_entry, to_entry
from netrobot.recording.reader import FileDamageHandler, read_metadata
from netrobot.recording.writer import RecordingWriter, RotationPolicy
from netrobot.service import Service

log = logging.getLogger(__name__)
DROPS_META = "netrobot.drops"
TOTALS_META = "netrobot.recorder"
GAP_META = "netrobot.gap"
ZENOH_BUFFER = 4096
"""Samples Zenoh keeps for an intake thread between two of its turns on the GIL (the writer
yields it every few ms): 40 ms at 100k samples/s. Only a recorder stalled longer than that
makes the bus wait, as any subscriber that takes the GIL per sample does at every turn."""
_BURST = 1024  # samples an intake thread takes before it queues them
_Taken = tuple[zenoh.Sample, int, int]  # a sample, its receive time (ns), its payload bytes


@dataclass(frozen=True)
class LinkGap:
    """An interval in which a recorder had no link to the bus: its file may miss samples."""

    recorder: str
    since_ns: int
    until_ns: int | None
    """None: the recording ends inside the gap (the recorder was killed while unlinked)."""
    reason: str
    """``link_lost``, or ``not_linked_at_start`` (nobody to record from yet)."""
    remote: str = ""
    """The transport whose loss opened the gap (``router/<zid>``)."""
    ended_by: str = ""
    """``link_restored`` or ``recorder_stopped``; empty while open."""

    @property
    def duration_s(self) -> float | None:
        return None if self.until_ns is None else (self.until_ns - self.since_ns) / 1e9


def link_gaps(records: Iterable[tuple[str, dict[str, str]]]) -> list[LinkGap]:
    """The gaps that ``(name, metadata)`` records describe, by start time.

    An open and a closed record of one gap become one (closed) gap; records copied twice
    (a merge of overlapping inputs) count once.
    """
    found: dict[tuple[str, str], LinkGap] = {}
    for name, data in records:
        if name != GAP_META:
            continue
        try:
            until = data.get("until_ns") or None
            gap = LinkGap(
                data.get("recorder", ""),
                int(data["since_ns"]),
                int(until) if until is not None else None,
                data.get("reason", ""),
                data.get("remote", ""),
                data.get("ended_by", ""),
            )
        except (KeyError, ValueError):
            log.warning("ignoring a malformed %s record: %s", GAP_META, data)
            continue
        ident = (gap.recorder, data.get("gap", str(gap.since_ns)))
        if ident not in found or found[ident].until_ns is None:
            found[ident] = gap
    return sorted(found.values(), key=lambda g: (g.since_ns, g.recorder))


def read_link_gaps(
    paths: Iterable[str | Path], on_damage: FileDamageHandler | None = None
) -> list[LinkGap]:
    """The link gaps recorded in these files (rotated files of one recording, or several)."""
    records: list[tuple[str, dict[str, str]]] = []
    for path in paths:
        records += read_metadata(path, on_damage)
    return link_gaps(records)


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
    max_ahead_s: float = 86_400.0
    """A sample stamped further ahead of this host's clock is recorded raw as ``clock``: no
    real clock is a day wrong, and no accelerated simulation runs a day ahead."""


class Recorder(Service):
    name = "recorder"

    def __init__(
        self,
        session: zenoh.Session,
        config: RecorderConfig = RecorderConfig(),
        *,
        on_failure: Callable[[BaseException], object] | None = None,
        **kwargs: object,
    ) -> None:
        """``on_failure(exc)``: called (on the writer thread) once the writer has stopped for
        good, after health said so: ``netrobot record`` then exits non-zero."""
        kwargs.setdefault("clock", ServiceClock(ahead_s=config.max_ahead_s, behind_s=None))
        super().__init__(session, **kwargs)  # type: ignore[arg-type]
        self.config = config
        self.failure: BaseException | None = None
        """What stopped the writer thread (the disk is full, the directory went away, ...)."""
        self._on_failure = on_failure
        self._queue: collections.deque[_Taken] = collections.deque()
        self._bytes_in = 0  # payload bytes queued so far (intake side, under _lock)
        self._bytes_out = 0  # payload bytes taken so far (writer thread only)
        self._lock = threading.Lock()
        """Intake threads hold it while they queue; the writer only to report drops."""
        self._wake = threading.Event()
        self._idle = False
        self._dropped_unreported = 0
        self._received = 0
        self._dropped = 0
        self.counters.track("received", lambda: self._received)
        self.counters.track("dropped", lambda: self._dropped)
        self._unsubscribed = threading.Event()
        self._closed = False  # the writer is gone: nothing more is queued
        self._late = 0
        self.counters.track("late_after_stop", lambda: self._late)
        self._drop_window_start = 0
        self._subscribers: list[zenoh.Subscriber] = []
        self._intakes: list[threading.Thread] = []
        self._thread: threading.Thread | None = None
        self._logged: set[tuple[str, str]] = set()
        self._admitted_ns = 0  # the latest stamp the clock admitted (writer thread)
        self._link_events: collections.deque[LinkChange] = collections.deque()
        self._link: LinkWatcher | None = None
        self._gap: dict[str, str] | None = None  # the open gap record, written by the writer
        self._gaps = 0
        self.counters.track("link_gaps", lambda: self._gaps)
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
    def _intake(self, handler: zenoh.handlers.Handler) -> None:
        """Take samples out of Zenoh's channel into the queue until it is closed and empty.

        Each turn on the GIL takes every sample waiting (up to a burst) and queues them under
        one hold of the lock, never held across a Zenoh call: the writer thread is
        interrupted once per burst instead of once per sample, and never waits for a lock.
        """
        recv, try_recv, now = handler.recv, handler.try_recv, time.time_ns
        while True:
            try:
                sample = recv()
                burst = [(sample, now(), len(sample.payload))]
            except zenoh.ZError:  # undeclared and drained: the recorder is stopping
                return
            try:
                while len(burst) < _BURST and (sample := try_recv()) is not None:
                    burst.append((sample, now(), len(sample.payload)))
            except zenoh.ZError:  # closed while this burst was taken
                self._enqueue(burst)
                return
            self._enqueue(burst)

    def _enqueue(self, burst: list[_Taken]) -> None:
        """Queue a burst, or drop (and count) what does not fit."""
        queue, config = self._queue, self.config
        max_count, max_bytes = config.max_queue, config.max_queue_bytes
        with self._lock:
            if self._closed:  # taken after the writer stopped: counted, never queued
                self._late += len(burst)
                return
            for taken in burst:
                size = taken[2]
                if len(queue) >= max_count or self._bytes_in - self._bytes_out + size > max_bytes:
                    if not self._dropped_unreported:
                        self._drop_window_start = taken[1]
                    self._dropped_unreported += 1
                    self._dropped += 1
                else:
                    queue.append(taken)
                    self._bytes_in += size
                    self._received += 1
        if self._idle:
            self._idle = False
            self._wake.set()

    def setup(self) -> None:
        self._thread = threading.Thread(
            target=self._write_loop, name=f"{self.instance}-writer", daemon=True
        )
        self._thread.start()
        for i, expr in enumerate(self.config.key_exprs):
            sub = self.session.declare_subscriber(expr, zenoh.handlers.FifoChannel(ZENOH_BUFFER))
            intake = threading.Thread(
                target=self._intake, args=(sub.handler,), name=f"{self.instance}-intake-{i}",
                daemon=True,
            )
            intake.start()
            self._subscribers.append(sub)
            self._intakes.append(intake)
        self._watch_link()

    def _watch_link(self) -> None:
        try:
            self._link = LinkWatcher(self.session, self._on_link_change)
        except (AttributeError, zenoh.ZError) as exc:  # a Zenoh without transport events
            log.warning("cannot watch the bus link, gaps will not be marked: %s", exc)

    def _on_link_change(self, change: LinkChange) -> None:
        """On a Zenoh thread: hand the change to the writer thread, which owns the file."""
        self._link_events.append(change)
        self._wake.set()

    def teardown(self) -> None:
        for sub in self._subscribers:
            sub.undeclare()  # closes the channel; its intake thread queues what is left in it
        self._subscribers.clear()
        if self._link is not None:
            self._link.close()
        for intake in self._intakes:
            intake.join()
        self._unsubscribed.set()  # nothing enqueues any more; the writer drains what is queued
        self._wake.set()
        if self._thread is not None:
            self._thread.join()
        if self.failure is not None:
            with contextlib.suppress(Exception):  # the file is as good as the failure left it
                self.writer.close()
            return
        self._report_drops()
        self._report_links()
        if self._gap is not None:  # stopped while unlinked: the gap lasts to the end
            self._close_gap(time.time_ns(), "recorder_stopped")
        self.writer.add_metadata(
            TOTALS_META, {k: str(v) for k, v in self.counters.snapshot().items()}
        )
        self.writer.close()

    def status(self) -> tuple[str, str]:
        if self.failure is not None:
            return "error", f"stopped recording: {self.failure_reason}"
        if self._thread is not None and not self._thread.is_alive() and not self.stopping:
            return "error", "not recording: the writer thread is gone"
        dropped = self.counters["dropped"]
        path = self.writer.path
        message = f"writing {path}" if path else "waiting for samples"
        if self._link is not None and not self._link.linked:
            return "degraded", f"no link to the bus, samples may be missing; {message}"
        return ("degraded", f"{dropped} samples dropped; {message}") if dropped else ("ok", message)

    # -- writer thread -------------------------------------------------------------------
    @property
    def failure_reason(self) -> str:
        """What went wrong with the writer, naming the file, in one line ("" while fine)."""
        exc = self.failure
        if exc is None:
            return ""
        where = self.writer.path or self.config.output
        if isinstance(exc, OSError):
            return f"cannot write {exc.filename or where}: {os_reason(exc)}"
        return f"cannot write {where}: {exc or type(exc).__name__}"

    def _write_loop(self) -> None:
        try:
            self._write_until_stopped()
        except Exception as exc:  # the file cannot be written: stop loudly, not silently
            self.failure = exc
            with self._lock:  # nothing more is queued for a writer that is gone
                self._closed = True
                self._queue.clear()
                self._bytes_out = self._bytes_in
            log.error("recorder %s stopped: %s", self.instance, self.failure_reason)
            self.publish_health()  # at once, not at the next period: it records nothing now
            if self._on_failure is not None:
                self._on_failure(exc)

    def _write_until_stopped(self) -> None:
        next_flush = time.monotonic() + self.config.flush_interval_s
        while True:
            batch = self._take_batch()
            if batch:
                self._write_batch(batch)
                self.counters.incr("recorded", len(batch))
            if self._link_events:
                self._report_links()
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

    def _take_batch(self, limit: int = 4096) -> list[_Taken]:
        queue = self._queue
        batch = [queue.popleft() for _ in range(min(limit, len(queue)))]
        self._bytes_out += sum(taken[2] for taken in batch)
        return batch

    def _write_batch(self, batch: list[_Taken]) -> None:
        write = self._write
        for sample, receive_ns, _ in batch:
            write(to_raw(sample, receive_ns))

    def _write(self, raw: RawSample) -> None:
        try:
            entry = to_entry(
                raw.key,
                raw.payload,
                raw.encoding,
                raw.attachment,
                raw.receive_ns,
                validate=self.config.validate,
            )
            if entry.channel.invalid is None and entry.publish_ns > self._admitted_ns:
                entry = self._judge_stamp(raw, entry)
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
        except Exception as exc:  # one sample must never stop the recorder: keep it raw
            self._write_unwritable(raw, exc)

    def _judge_stamp(self, raw: RawSample, entry: Entry) -> Entry:
        """The entry, or the sample raw as ``clock`` when it is stamped too far ahead (a stamp
        no later than one admitted before is admitted without asking: the clock moves on)."""
        if self.clock.admits(entry.publish_ns):
            self._admitted_ns = entry.publish_ns
            return entry
        return invalid_entry(raw.key, raw.payload, raw.encoding, raw.attachment,
                             raw.receive_ns, "clock")

    def _write_unwritable(self, raw: RawSample, exc: Exception) -> None:
        reason = "unwritable"
        if (raw.key, reason) not in self._logged:
            self._logged.add((raw.key, reason))
            log.warning("recorder %s: cannot write a sample on %s as it is (%s: %s); "
                        "recording it raw, further ones counted only", self.instance,
                        raw.key, type(exc).__name__, exc)
        entry = invalid_entry(raw.key, raw.payload, raw.encoding, raw.attachment,
                              raw.receive_ns, reason)
        try:
            self.writer.write(entry, raw.receive_ns)
        except BaseException:  # not even raw bytes: the writer itself is broken
            self.counters.incr(f"dropped.{reason}")
            raise
        self.counters.incr(f"invalid.{reason}")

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

    # -- link gaps (writer thread, or teardown after it ended) -----------------------------
    def _report_links(self) -> None:
        while self._link_events:
            change = self._link_events.popleft()
            if not change.linked and self._gap is None:
                self._open_gap(change, "not_linked_at_start" if change.initial else "link_lost")
            elif change.linked and self._gap is not None:
                self._close_gap(change.at_ns, "link_restored")

    def _open_gap(self, change: LinkChange, reason: str) -> None:
        self._gaps += 1
        self._gap = {
            "recorder": self.instance,
            "gap": str(self._gaps),
            "since_ns": str(change.at_ns),
            "reason": reason,
            "remote": change.remote,
        }
        log.warning("recorder %s: no link to the bus (%s); marking a gap", self.instance, reason)
        self.writer.add_metadata(GAP_META, {**self._gap, "state": "open", "until_ns": ""})
        self.writer.flush()

    def _close_gap(self, until_ns: int, ended_by: str) -> None:
        assert self._gap is not None
        record = {**self._gap, "state": "closed", "until_ns": str(until_ns), "ended_by": ended_by}
        self._gap = None
        seconds = (until_ns - int(record["since_ns"])) / 1e9
        log.warning("recorder %s: bus link back after %.2f s", self.instance, seconds)
        self.writer.add_metadata(GAP_META, record)
