"""What ``netrobot info`` reports: channels, counts, duration, rates, drops and gaps."""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field
from pathlib import Path

from netrobot.recording.reader import FileDamageHandler, read_messages, read_metadata
from netrobot.recording.recorder import DROPS_META, TOTALS_META

GAP_FACTOR = 10.0
MIN_GAP_S = 1.0


@dataclass
class ChannelSummary:
    topic: str
    schema: str
    message_encoding: str
    schema_encoding: str = ""
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    rate_hz: float = 0.0
    invalid: str | None = None
    gaps: int = 0
    longest_gap_s: float = 0.0


@dataclass
class RecordingSummary:
    files: list[str]
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    duration_s: float = 0.0
    drops: int = 0
    invalid: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    channels: list[ChannelSummary] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def _gaps(times: list[int]) -> tuple[int, float]:
    """Intervals longer than max(1 s, 10x the median interval): count and longest (s)."""
    if len(times) < 3:
        return 0, 0.0
    steps = sorted(b - a for a, b in itertools.pairwise(times))
    threshold = max(MIN_GAP_S * 1e9, GAP_FACTOR * steps[len(steps) // 2])
    long = [s for s in steps if s > threshold]
    return len(long), (max(long) / 1e9 if long else 0.0)


def summarize(
    paths: list[str | Path], on_damage: FileDamageHandler | None = None
) -> RecordingSummary:
    """``on_damage``: skip damaged chunks and report them to it (else they raise)."""
    summary = RecordingSummary(files=[str(p) for p in paths])
    times: dict[tuple[str, str], list[int]] = {}
    channels: dict[tuple[str, str], ChannelSummary] = {}
    for msg in read_messages(paths, on_damage=on_damage):
        ident = (msg.topic, msg.invalid_reason or "")
        ch = channels.get(ident)
        if ch is None:
            ch = channels[ident] = ChannelSummary(
                msg.topic,
                msg.schema_name,
                msg.message_encoding,
                msg.schema_encoding,
                first_ns=msg.log_ns,
                invalid=msg.invalid_reason,
            )
            times[ident] = []
        ch.count += 1
        ch.last_ns = msg.log_ns
        times[ident].append(msg.log_ns)
    for ident, ch in channels.items():
        span = (ch.last_ns - ch.first_ns) / 1e9
        ch.rate_hz = (ch.count - 1) / span if span > 0 else 0.0
        ch.gaps, ch.longest_gap_s = _gaps(times[ident])
        summary.message_count += ch.count
        if ch.invalid:
            summary.invalid += ch.count
    if channels:
        summary.start_ns = min(c.first_ns for c in channels.values())
        summary.end_ns = max(c.last_ns for c in channels.values())
        summary.duration_s = (summary.end_ns - summary.start_ns) / 1e9
    summary.channels = sorted(channels.values(), key=lambda c: (c.topic, c.invalid or ""))
    for path in paths:
        for name, data in read_metadata(path, on_damage):
            if name == DROPS_META:
                summary.drops += int(data.get("count", 0))
            elif name == TOTALS_META or name == "netrobot":
                summary.metadata[f"{Path(path).name}:{name}"] = data
    return summary
