"""Typed publish/subscribe over Zenoh, with every bad sample counted instead of raised.

Callbacks run on Zenoh's threads: they decode, hand the result on and return quickly; a
sample that fails to decode increments ``counters[<reason>]`` and is logged with its key.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any, NamedTuple

import msgspec
import zenoh

from netrobot import codec
from netrobot.clock import ServiceClock
from netrobot.errors import SampleError
from netrobot.messages import DepthFrame, Sample

log = logging.getLogger(__name__)


class Counters:
    """Thread-safe event counters, published in service health.

    A hot path that already holds a lock of its own can keep a plain integer and expose it
    with :meth:`track` instead of paying for :meth:`incr` per event.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._tracked: dict[str, Callable[[], int]] = {}

    def incr(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counts[name] += n

    def track(self, name: str, read: Callable[[], int]) -> None:
        """Report ``read()`` as counter ``name``."""
        self._tracked[name] = read

    def __getitem__(self, name: str) -> int:
        read = self._tracked.get(name)
        return read() if read is not None else self._counts[name]

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            counts = dict(self._counts)
        counts.update({name: read() for name, read in self._tracked.items()})
        return counts


class RawSample(NamedTuple):
    """A sample as received, before decoding: what the recorder stores.

    A named tuple, not a dataclass: it is built once per sample on the hot path.
    """

    key: str
    payload: bytes
    encoding: str
    attachment: bytes | None
    receive_ns: int

    @property
    def wire(self) -> codec.Wire:
        return codec.Wire(self.payload, self.encoding, self.attachment)


_new_tuple = tuple.__new__  # builds a named tuple without its Python-level __new__ (2x faster)


_encodings: dict[str, tuple[zenoh.Encoding, str]] = {}
"""key -> (last encoding seen on it, as a string): comparing two encodings costs half of
formatting one, and a key keeps its encoding."""
_MAX_ENCODINGS = 1 << 16


def _encoding_str(key: str, encoding: zenoh.Encoding) -> str:
    known = _encodings.get(key)
    if known is not None and known[0] == encoding:
        return known[1]
    if len(_encodings) >= _MAX_ENCODINGS:
        _encodings.clear()
    text = str(encoding)
    _encodings[key] = (encoding, text)
    return text


def to_raw(sample: zenoh.Sample, receive_ns: int | None = None) -> RawSample:
    """Copy a Zenoh sample into Python objects, stamped ``receive_ns`` (default: now)."""
    key = str(sample.key_expr)
    attachment = sample.attachment
    return _new_tuple(
        RawSample,
        (
            key,
            sample.payload.to_bytes(),
            _encoding_str(key, sample.encoding),
            attachment.to_bytes() if attachment is not None else None,
            time.time_ns() if receive_ns is None else receive_ns,
        ),
    )


class SamplePublisher:
    """Publishes one sample type on one key, filling ``source`` and ``seq`` of each sample.

    ``stamp_ns == 0`` means "now": the publisher stamps the sample with the wall clock.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        schema_name: str,
        *,
        source: str,
        congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.BLOCK,
        express: bool = False,
    ) -> None:
        self.key = key
        self.schema_name = schema_name
        self.source = source
        self._seq = 0
        self._pub = session.declare_publisher(
            key,
            encoding=zenoh.Encoding(codec.encoding_for(schema_name)),
            congestion_control=congestion_control,
            express=express,
        )

    def _stamp(self, sample: Any) -> Any:
        changes: dict[str, Any] = {"source": self.source, "seq": self._seq}
        if sample.stamp_ns == 0:
            changes["stamp_ns"] = time.time_ns()
        self._seq += 1
        return msgspec.structs.replace(sample, **changes)

    def put(self, sample: Sample) -> Sample:
        """Validate, stamp and publish a structured sample; returns what was sent."""
        if sample.schema_name != self.schema_name:
            raise SampleError(
                "schema", f"{self.key} carries {self.schema_name}, not {sample.schema_name}"
            )
        sample = self._stamp(sample)
        wire = codec.encode(sample)
        self._pub.put(wire.payload)
        return sample

    def put_depth(self, header: DepthFrame, pixels: Any) -> DepthFrame:
        """Publish a depth frame: raw pixel bytes with the JSON header as attachment."""
        header = self._stamp(header)
        wire = codec.encode_depth(header, pixels)
        self._pub.put(wire.payload, attachment=wire.attachment)
        return header

    def put_wire(self, wire: codec.Wire) -> None:
        """Publish already-encoded bytes unchanged (replay): no validation, no stamping."""
        self._pub.put(wire.payload, encoding=wire.encoding, attachment=wire.attachment)

    @property
    def has_subscribers(self) -> bool:
        """Whether any subscriber on the network matches this key right now."""
        status = self._pub.matching_status
        return bool(getattr(status, "matching", status))

    def wait_for_subscribers(self, timeout: float = 5.0) -> bool:
        """Block until a subscriber matches (samples before that reach no one)."""
        deadline = time.monotonic() + timeout
        while not self.has_subscribers:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.005)
        return True

    def undeclare(self) -> None:
        self._pub.undeclare()


def subscribe_raw(
    session: zenoh.Session, key_expr: str, on_sample: Callable[[RawSample], None]
) -> zenoh.Subscriber:
    """Subscribe to raw samples (copied out of Zenoh's buffers), for recorders and tools."""
    return session.declare_subscriber(key_expr, lambda s: on_sample(to_raw(s)))


def subscribe_samples(
    session: zenoh.Session,
    key_expr: str,
    on_sample: Callable[[str, Any], None],
    *,
    counters: Counters | None = None,
    clock: ServiceClock | None = None,
) -> zenoh.Subscriber:
    """Subscribe to decoded samples: ``on_sample(key, sample)`` with a typed struct, or
    ``(DepthFrame, pixels)`` for depth. Bad samples are counted and logged, never raised;
    with a ``clock``, so are samples it does not believe the stamp of (``invalid.clock``)."""
    counters = counters if counters is not None else Counters()

    def callback(zsample: zenoh.Sample) -> None:
        raw = to_raw(zsample)
        try:
            decoded = codec.decode(raw.wire, key=raw.key)
        except SampleError as exc:
            counters.incr(f"invalid.{exc.reason}")
            log.warning("dropped bad sample: %s", exc)
            return
        if clock is not None:
            stamp = decoded[0].stamp_ns if isinstance(decoded, tuple) else decoded.stamp_ns
            if not clock.admits(stamp):
                counters.incr("invalid.clock")
                log.warning("dropped a sample on %s stamped %d, %s ns from this clock",
                            raw.key, stamp, stamp - (clock.now_ns() or stamp))
                return
        counters.incr("received")
        try:
            on_sample(raw.key, decoded)
        except Exception:
            counters.incr("handler_errors")
            log.exception("handler failed on %s", raw.key)

    return session.declare_subscriber(key_expr, callback)


class PublisherCache:
    """One :class:`SamplePublisher` per key, declared on first use: the keys a service
    publishes on (one per track, sensor, phone) are known only as samples come.

    Not thread-safe: one thread publishes through a cache (a service's worker, a simulator's
    loop, a tracker under its lock)."""

    def __init__(self, session: zenoh.Session, *, source: str, express: bool = False) -> None:
        self.session = session
        self.source = source
        self.express = express
        self._publishers: dict[str, SamplePublisher] = {}

    def get(self, key: str, schema_name: str, *, source: str | None = None) -> SamplePublisher:
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = SamplePublisher(
                self.session, key, schema_name, source=source or self.source,
                express=self.express)
        return pub

    def put(self, key: str, sample: Sample, pixels: Any = None) -> Sample:
        """Publish ``sample`` on ``key`` (a depth frame when ``pixels`` is given), stamped
        with the cache's source unless the sample names its own."""
        pub = self.get(key, sample.schema_name, source=sample.source or None)
        return pub.put_depth(sample, pixels) if pixels is not None else pub.put(sample)

    def close(self) -> None:
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()
