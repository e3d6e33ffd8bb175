"""Replay benchmark: how faithfully and how fast the Player puts a recording back on the bus.

Two recordings are written first, directly with ``RecordingWriter`` + ``channels.to_entry``
(no bus involved), into a temporary directory:

(a) ``--duration`` seconds (default 60) of small valid ``netrobot.PersonTrack`` samples on
    ``--keys`` keys at ``--hz`` each, every log time jittered by up to ``--jitter-ms``, so the
    inter-sample gaps are irregular but known exactly;
(b) ``--max-count`` (default 250k) small samples for the max-rate test.

Timing test: a :class:`~netrobot.recording.player.Player` with ``PlayOptions(rate=1.0)`` on
one in-process peer publishes (a) to a subscriber on a second in-process peer
(:func:`netrobot.bus.local.local_peers`); the subscriber stamps arrivals with
``time.monotonic_ns``. The timing error of sample i is
``|(arrival_i - arrival_0) - (log_i - log_0)|``; p50/p99/max are reported in ms. The same
error measured at the moment the player hands each sample to Zenoh (``on_message``) is
reported as ``publish_error_*`` to separate pacing from transport latency.

Max rate: ``PlayOptions(rate=0)`` replay of (b); ``max_rate_samples_per_s`` = samples received
by the subscriber / wall time from the start of ``Player.run`` to the last arrival.

Baseline: ``bare_reader_samples_per_s`` iterates (b) with mcap's
``make_reader(...).iter_messages()`` in a tight loop, with no decoding and no publishing. It
is the ceiling a Python player built on the ``mcap`` reader can reach, so
``ratio_vs_bare_reader`` is the share of it the player (reader merge + wire mapping + Zenoh
put + a subscriber in the same process) keeps. ``read_messages_samples_per_s`` (netrobot's
own reader, no publishing) is reported too, to split reader from bus costs.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import zenoh
from mcap.reader import make_reader

from netrobot import codec
from netrobot.bus.local import local_peers
from netrobot.messages import PersonTrack
from netrobot.recording.channels import to_entry
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.reader import read_messages
from netrobot.recording.writer import RecordingWriter

SITE = "bench"
KEY = "netrobot/bench/perception/track/{}"
ENCODING = codec.encoding_for(PersonTrack.schema_name)
SEQ_PATTERN = b'"seq":'


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def track(key_index: int, seq: int, stamp_ns: int, rng: random.Random) -> PersonTrack:
    vx, vy = rng.uniform(-1, 1), rng.uniform(-1, 1)
    return PersonTrack(
        stamp_ns=stamp_ns,
        frame_id="world",
        source="tracker-0",
        seq=seq,
        track_id=key_index,
        x=rng.uniform(0, 10),
        y=rng.uniform(0, 8),
        vx=vx,
        vy=vy,
        speed=(vx * vx + vy * vy) ** 0.5,
        motion_angle_rad=rng.uniform(-3.14, 3.14),
        height_m=rng.uniform(1.5, 1.9),
        state="confirmed",
    )


def timing_schedule(
    duration_s: float, keys: int, hz: float, jitter_ms: float, seed: int = 3
) -> list[tuple[int, int, int]]:
    """(offset_ns, key_index, seq) sorted by offset: ``hz`` per key, each time jittered."""
    rng = random.Random(seed)
    period_ns = 1e9 / hz
    out: list[tuple[int, int, int]] = []
    for k in range(keys):
        phase = rng.uniform(0, period_ns)
        for n in range(int(duration_s * hz)):
            t = phase + n * period_ns + rng.uniform(-jitter_ms, jitter_ms) * 1e6
            out.append((max(0, int(t)), k, n))
    out.sort()
    return out


def write_recording(
    path: Path, schedule: list[tuple[int, int, int]], base_ns: int, *, validate: bool
) -> dict[tuple[int, int], int]:
    """Write ``schedule`` to ``path``; returns {(key_index, seq): log_ns}.

    With ``validate`` every sample goes through :func:`codec.encode` and the validating
    :func:`to_entry`; without it the first 1000 are encoded that way and the rest with the
    same msgspec encoder, unvalidated (same shape, so just as valid; writing is faster).
    """
    rng = random.Random(4)
    log_times: dict[tuple[int, int], int] = {}
    with RecordingWriter(path, site=SITE) as writer:
        for i, (offset, k, seq) in enumerate(schedule):
            log_ns = base_ns + offset
            sample = track(k, seq, log_ns - 2_000_000, rng)
            checked = validate or i < 1000
            payload = codec.encode(sample).payload if checked else msgspec.json.encode(sample)
            entry = to_entry(KEY.format(k), payload, ENCODING, None, log_ns, validate=checked)
            writer.write(entry, log_ns)
            log_times[(k, seq)] = log_ns
    return log_times


def seq_of(payload: bytes) -> int:
    """The ``seq`` field of a JSON payload without a full parse (msgspec writes no spaces)."""
    start = payload.index(SEQ_PATTERN) + len(SEQ_PATTERN)
    end = start
    while payload[end : end + 1].isdigit():
        end += 1
    return int(payload[start:end])


def percentiles(values_ms: np.ndarray) -> dict[str, float]:
    return {
        "p50": round(float(np.percentile(values_ms, 50)), 4),
        "p99": round(float(np.percentile(values_ms, 99)), 4),
        "max": round(float(values_ms.max()), 4),
        "mean": round(float(values_ms.mean()), 4),
    }


def chunk_starts(path: Path) -> list[int]:
    """Log time at which each chunk of ``path`` starts (where the reader must load a chunk)."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return sorted(c.message_start_time for c in summary.chunk_indexes)


def timing_test(path: Path, log_times: dict[tuple[int, int], int]) -> dict[str, Any]:
    arrivals: list[tuple[int, str, bytes]] = []
    published: list[tuple[int, int]] = []  # (monotonic ns at hand-off, log ns)

    def on_sample(sample: zenoh.Sample) -> None:
        arrivals.append((time.monotonic_ns(), str(sample.key_expr), sample.payload.to_bytes()))

    def on_message(msg: Any) -> None:
        published.append((time.monotonic_ns(), msg.log_ns))

    with local_peers(2, site=SITE) as (play_session, sub_session):
        sub = sub_session.declare_subscriber("netrobot/bench/**", on_sample)
        time.sleep(0.5)  # let the subscription reach the player's session
        player = Player(play_session, [path], PlayOptions(rate=1.0))
        log(f"timing: playing {path.name} at rate 1.0")
        stats = player.run(on_message=on_message)
        time.sleep(0.5)
        sub.undeclare()
    log(f"timing: published {stats.published} in {stats.wall_s:.2f} s, got {len(arrivals)}")

    key_index = {KEY.format(k): k for k in {k for k, _ in log_times}}
    matched = [(arr, log_times[(key_index[key], seq_of(p))]) for arr, key, p in arrivals]
    arr = np.array([a for a, _ in matched], dtype=np.int64)
    lt = np.array([b for _, b in matched], dtype=np.int64)
    first = int(np.argmin(lt))
    err_ms = np.abs((arr - arr[first]) - (lt - lt[first])) / 1e6
    pub_arr = np.array(published, dtype=np.int64)
    pub_err_ms = np.abs((pub_arr[:, 0] - pub_arr[0, 0]) - (pub_arr[:, 1] - pub_arr[0, 1])) / 1e6
    latency_ns = (arr - arr[first]) - (lt - lt[first])  # signed: >0 late
    jitter_ms = np.abs(latency_ns - np.median(latency_ns)) / 1e6
    late = latency_ns > 2_000_000
    starts = chunk_starts(path)[1:]  # the first chunk is loaded before the clock starts
    near_chunk = np.zeros(len(lt), dtype=bool)
    for start in starts:
        near_chunk |= (lt >= start) & (lt < start + 500_000_000)
    order_ok = bool(np.all(np.diff(lt) >= 0))
    e, pe = percentiles(err_ms), percentiles(pub_err_ms)
    worst = np.argsort(err_ms)[-5:][::-1]
    return {
        "timing_samples": len(lt),
        "timing_published": stats.published,
        "timing_lost": len(log_times) - len(lt),
        "timing_wall_s": round(stats.wall_s, 3),
        "timing_error_p50_ms": e["p50"],
        "timing_error_p99_ms": e["p99"],
        "timing_error_max_ms": e["max"],
        "timing_error_mean_ms": e["mean"],
        "timing_jitter_p99_ms": round(float(np.percentile(jitter_ms, 99)), 4),
        "timing_median_offset_ms": round(float(np.median(latency_ns)) / 1e6, 4),
        "timing_late_over_2ms": int(np.sum(late)),
        "timing_late_over_2ms_within_500ms_after_chunk_load": int(np.sum(late & near_chunk)),
        "timing_chunk_loads": len(starts),
        "timing_early_over_2ms": int(np.sum(latency_ns < -2_000_000)),
        "publish_error_p50_ms": pe["p50"],
        "publish_error_p99_ms": pe["p99"],
        "publish_error_max_ms": pe["max"],
        "timing_arrival_order_matches_log_order": order_ok,
        "timing_worst_at_s": [round(float((lt[i] - lt[first]) / 1e9), 3) for i in worst],
    }


def max_rate_test(path: Path, expected: int, settle_s: float = 2.0) -> dict[str, Any]:
    count = 0
    last_ns = 0
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        nonlocal count, last_ns
        with lock:
            count += 1
            last_ns = time.monotonic_ns()

    with local_peers(2, site=SITE) as (play_session, sub_session):
        sub = sub_session.declare_subscriber("netrobot/bench/**", on_sample)
        time.sleep(0.5)
        player = Player(play_session, [path], PlayOptions(rate=0))
        log(f"max rate: playing {expected} samples at rate 0")
        start_ns = time.monotonic_ns()
        stats = player.run()
        deadline = time.monotonic() + settle_s
        seen = -1
        while time.monotonic() < deadline and seen != count:  # until arrivals stop
            seen = count
            time.sleep(0.2)
        sub.undeclare()
    wall_s = max(last_ns - start_ns, 1) / 1e9
    log(f"max rate: published {stats.published} in {stats.wall_s:.2f} s, received {count}")
    return {
        "max_rate_samples_per_s": round(count / wall_s),
        "max_rate_received": count,
        "max_rate_published": stats.published,
        "max_rate_lost": expected - count,
        "max_rate_wall_s": round(wall_s, 3),
        "player_publish_samples_per_s": round(stats.published / stats.wall_s),
    }


def bare_reader(path: Path, repeat: int, log_time_order: bool = True) -> dict[str, Any]:
    best = 0.0
    n = 0
    for _ in range(repeat):
        n = 0
        start = time.perf_counter()
        with open(path, "rb") as stream:
            for _ in make_reader(stream).iter_messages(log_time_order=log_time_order):
                n += 1
        best = max(best, n / (time.perf_counter() - start))
    return {"count": n, "rate": best}


def netrobot_reader(path: Path) -> float:
    start = time.perf_counter()
    n = sum(1 for _ in read_messages([path]))
    return n / (time.perf_counter() - start)


def run(args: argparse.Namespace) -> dict[str, Any]:
    result: dict[str, Any] = {
        "duration_s": args.duration,
        "keys": args.keys,
        "hz_per_key": args.hz,
        "jitter_ms": args.jitter_ms,
        "loadavg_1m_at_start": round(os.getloadavg()[0], 2),
    }
    with tempfile.TemporaryDirectory(prefix="netrobot-replay-") as tmp:
        tmpdir = Path(tmp)
        base_ns = time.time_ns()
        schedule = timing_schedule(args.duration, args.keys, args.hz, args.jitter_ms)
        gaps = np.diff([s[0] for s in schedule]) / 1e6
        log(f"writing timing recording: {len(schedule)} samples")
        timing_path = tmpdir / "timing.mcap"
        log_times = write_recording(timing_path, schedule, base_ns, validate=True)
        result["timing_gap_ms_min_median_max"] = [
            round(float(gaps.min()), 3),
            round(float(np.median(gaps)), 3),
            round(float(gaps.max()), 3),
        ]

        big = [(i * 10_000, i % args.max_keys, i // args.max_keys) for i in range(args.max_count)]
        log(f"writing max-rate recording: {len(big)} samples")
        big_path = tmpdir / "big.mcap"
        write_recording(big_path, big, base_ns, validate=False)
        result["max_rate_file_bytes"] = big_path.stat().st_size

        bare = bare_reader(big_path, args.bare_repeat)
        log(f"bare reader: {bare['rate']:,.0f} samples/s over {bare['count']}")
        result["bare_reader_samples_per_s"] = round(bare["rate"])
        file_order = bare_reader(big_path, 1, log_time_order=False)
        result["bare_reader_file_order_samples_per_s"] = round(file_order["rate"])
        result["read_messages_samples_per_s"] = round(netrobot_reader(big_path))
        log(f"netrobot read_messages: {result['read_messages_samples_per_s']:,} samples/s")

        if not args.skip_timing:
            result.update(timing_test(timing_path, log_times))
            log(
                f"timing: error p50 {result['timing_error_p50_ms']} ms, p99 "
                f"{result['timing_error_p99_ms']} ms, max {result['timing_error_max_ms']} ms"
            )
        result.update(max_rate_test(big_path, len(big)))
        result["ratio_vs_bare_reader"] = round(
            result["max_rate_samples_per_s"] / result["bare_reader_samples_per_s"], 3
        )
        log(
            f"max rate: {result['max_rate_samples_per_s']:,}/s, ratio vs bare reader "
            f"{result['ratio_vs_bare_reader']}"
        )
    return result


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="timing recording length, s")
    p.add_argument("--keys", type=int, default=4, help="keys in the timing recording")
    p.add_argument("--hz", type=float, default=200.0, help="samples/s per key (timing)")
    p.add_argument("--jitter-ms", type=float, default=1.5, help="log time jitter, +- ms")
    p.add_argument("--max-count", type=int, default=250_000, help="samples in max-rate file")
    p.add_argument("--max-keys", type=int, default=16, help="keys in the max-rate file")
    p.add_argument("--bare-repeat", type=int, default=2, help="bare reader passes (best)")
    p.add_argument("--skip-timing", action="store_true", help="only the max-rate test")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    print(json.dumps(run(parse_args(argv))), flush=True)


if __name__ == "__main__":
    main()
