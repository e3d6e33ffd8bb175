"""Replay benchmark: how faithfully and how fast the Player puts a recording back on the bus.

Three recordings are written first, directly with ``RecordingWriter`` + ``channels.to_entry``
(no bus involved), into a temporary directory:

(a) ``--duration`` seconds (default 60) of small valid ``netrobot.PersonTrack`` samples on
    ``--keys`` keys at ``--hz`` each, every log time jittered by up to ``--jitter-ms``, so the
    inter-sample gaps are irregular but known exactly;
(b) ``--max-count`` (default 250k) small samples for the max-rate test;
(c) ``--shop-duration`` seconds (default 20) of a full shop (``shop_load.py``): twelve
    512x424 depth streams at 30 fps (360 frames/s, 156 MB/s raw, stored as
    ``sensor_msgs/Image``), detections, tracks, utterances and health, log times jittered
    by up to ``--jitter-ms``.

The player (this process, one peer listening on loopback) publishes to a subscriber in its
own process (this file with ``--role subscriber``, a peer connected to it), as the services
a replay feeds are: a subscriber in the player's interpreter would charge the player with
that consumer's share of the GIL. The subscriber stamps arrivals with
``time.monotonic_ns`` (one clock for every process on the machine).

Timing test: ``PlayOptions(rate=1.0)`` replay of (a). The timing error of sample i is
``|(arrival_i - arrival_0) - (log_i - log_0)|``; p50/p99/max are reported in ms. The same
error measured at the moment the player hands each sample to Zenoh (``on_message``) is
reported as ``publish_error_*`` to separate pacing from transport latency. Bars (issue 20):
``timing_error_p99_ms`` <= 2 and ``timing_error_max_ms`` <= 20: chunk loads, read ahead on a
thread of the reader, must not stall the replay.

Shop replay: ``PlayOptions(rate=1.0)`` replay of (c), in real time; the same error over every
sample, ``replay_shop_timing_error_p99_ms`` and ``replay_shop_timing_error_max_ms``.

Max rate: ``PlayOptions(rate=0)`` replay of (b); ``max_rate_samples_per_s`` = samples received
by the subscriber / wall time from the start of ``Player.run`` to the last arrival.

Baseline: ``bare_reader_samples_per_s`` iterates (b) with mcap's
``make_reader(...).iter_messages()`` in a tight loop, with no decoding and no publishing. It
is the ceiling a Python player built on the ``mcap`` reader can reach, so
``ratio_vs_bare_reader`` is the share of it the player (reader merge + wire mapping + Zenoh
put) keeps. Bar (issue 20): >= 0.9. ``read_messages_samples_per_s`` (netrobot's own reader,
no publishing) is reported too, to split reader from bus costs.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import shop_load
import zenoh
from mcap.reader import make_reader

from netrobot import codec
from netrobot.bus.local import loopback_endpoint, wait_connected
from netrobot.bus.session import SessionSettings, open_session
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
) -> dict[tuple[str, int], int]:
    """Write ``schedule`` to ``path``; returns {(key, seq): log_ns}.

    With ``validate`` every sample goes through :func:`codec.encode` and the validating
    :func:`to_entry`; without it the first 1000 are encoded that way and the rest with the
    same msgspec encoder, unvalidated (same shape, so just as valid; writing is faster).
    """
    rng = random.Random(4)
    log_times: dict[tuple[str, int], int] = {}
    with RecordingWriter(path, site=SITE) as writer:
        for i, (offset, k, seq) in enumerate(schedule):
            log_ns = base_ns + offset
            sample = track(k, seq, log_ns - 2_000_000, rng)
            checked = validate or i < 1000
            payload = codec.encode(sample).payload if checked else msgspec.json.encode(sample)
            entry = to_entry(KEY.format(k), payload, ENCODING, None, log_ns, validate=checked)
            writer.write(entry, log_ns)
            log_times[(KEY.format(k), seq)] = log_ns
    return log_times


def write_shop_recording(
    path: Path, duration_s: float, base_ns: int, jitter_ms: float, sensors: int
) -> dict[tuple[str, int], int]:
    """A full shop (``shop_load``) for ``duration_s``, validated as the recorder stores it;
    log times jittered by up to ``jitter_ms``. Returns {(key, seq): log_ns}."""
    streams = shop_load.shop_streams(SITE, sensors=sensors)
    frames = shop_load.make_depth_frames()
    rng = random.Random(5)
    timed = sorted(
        (base_ns + int((offset + rng.uniform(-jitter_ms, jitter_ms) / 1e3) * 1e9), i, n)
        for offset, i, n in shop_load.schedule(streams, duration_s)
    )
    log_times: dict[tuple[str, int], int] = {}
    with RecordingWriter(path, site=SITE) as writer:
        for log_ns, i, n in timed:
            stream = streams[i]
            wire = shop_load.wire(stream, n, log_ns - 1_000_000, frames)
            entry = to_entry(stream.key, wire.payload, wire.encoding, wire.attachment, log_ns)
            writer.write(entry, log_ns)
            log_times[(stream.key, n)] = log_ns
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


# -- subscriber process (hidden --role subscriber) -------------------------------------------
def run_subscriber(args: argparse.Namespace) -> dict[str, Any]:
    """Count (``--mode count``) or stamp (``timing``: arrival, key, seq) every sample on
    ``netrobot/bench/**`` until stdin closes; stamps go to ``--output`` (.npz)."""
    settings = SessionSettings(connect=(args.connect,), listen=("tcp/127.0.0.1:0",), site=SITE)
    count = last_ns = 0
    arrivals: list[tuple[int, str, int]] = []

    def count_sample(sample: zenoh.Sample) -> None:
        nonlocal count, last_ns
        count += 1
        last_ns = time.monotonic_ns()

    def stamp_sample(sample: zenoh.Sample) -> None:
        now = time.monotonic_ns()
        header = sample.attachment  # depth: the JSON header; structured: the payload
        data = (header if header is not None else sample.payload).to_bytes()
        arrivals.append((now, str(sample.key_expr), seq_of(data)))

    with open_session(settings) as session:
        wait_connected(session, 1, timeout=10)
        handler = count_sample if args.mode == "count" else stamp_sample
        sub = session.declare_subscriber("netrobot/bench/**", handler)
        print("ready", flush=True)
        sys.stdin.read()  # until the player's side closes it
        sub.undeclare()
    if args.mode == "count":
        return {"count": count, "last_ns": last_ns}
    keys = sorted({key for _, key, _ in arrivals})
    index = {key: i for i, key in enumerate(keys)}
    np.savez(
        args.output,
        arrival_ns=np.array([a for a, _, _ in arrivals], dtype=np.int64),
        key=np.array([index[k] for _, k, _ in arrivals], dtype=np.int32),
        seq=np.array([q for _, _, q in arrivals], dtype=np.int64),
    )
    return {"count": len(arrivals), "keys": keys}


class Subscriber:
    """The subscriber process, connected to ``session`` and matched before a replay starts."""

    def __init__(self, session: zenoh.Session, endpoint: str, mode: str, output: Path) -> None:
        cmd = [sys.executable, os.path.abspath(__file__), "--role", "subscriber"]
        cmd += ["--connect", endpoint, "--mode", mode, "--output", str(output)]
        self.output = output
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            raise SystemExit("replay subscriber did not start")
        probe = session.declare_publisher("netrobot/bench/probe")  # matches once it is seen
        deadline = time.monotonic() + 10
        while not probe.matching_status.matching:
            if time.monotonic() > deadline:
                raise SystemExit("replay subscriber not seen by the player's session")
            time.sleep(0.01)
        probe.undeclare()

    def finish(self, settle_s: float = 1.0) -> dict[str, Any]:
        """Let the last samples arrive, then stop the subscriber and take its result."""
        time.sleep(settle_s)
        out, _ = self.proc.communicate(input="", timeout=60)
        if self.proc.returncode != 0:
            raise SystemExit(f"replay subscriber exited with {self.proc.returncode}")
        return json.loads(out.strip().splitlines()[-1])

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@contextlib.contextmanager
def player_session() -> Iterator[tuple[zenoh.Session, str]]:
    endpoint = loopback_endpoint()
    with open_session(SessionSettings(listen=(endpoint,), site=SITE)) as session:
        yield session, endpoint


@contextlib.contextmanager
def subscriber(
    session: zenoh.Session, endpoint: str, mode: str, output: Path
) -> Iterator[Subscriber]:
    sub = Subscriber(session, endpoint, mode, output)
    try:
        yield sub
    finally:
        sub.kill()


# -- tests -----------------------------------------------------------------------------------
def play_paced(
    path: Path, log_times: dict[tuple[str, int], int], tmpdir: Path, label: str
) -> dict[str, Any]:
    """Replay ``path`` at rate 1 to the subscriber process; arrival and hand-off errors."""
    published: list[tuple[int, int]] = []  # (monotonic ns at hand-off, log ns)

    def on_message(msg: Any) -> None:
        published.append((time.monotonic_ns(), msg.log_ns))

    output = tmpdir / f"{label}-arrivals.npz"
    with player_session() as (session, endpoint), subscriber(
        session, endpoint, "timing", output
    ) as sub:
        player = Player(session, [path], PlayOptions(rate=1.0))
        log(f"{label}: playing {path.name} at rate 1.0")
        stats = player.run(on_message=on_message)
        result = sub.finish()
    got = np.load(output)
    keys = result["keys"]
    arr = got["arrival_ns"]
    lt = np.array(
        [log_times[(keys[k], q)] for k, q in zip(got["key"], got["seq"], strict=True)],
        dtype=np.int64,
    )
    log(f"{label}: published {stats.published} in {stats.wall_s:.2f} s, got {len(arr)}")
    first = int(np.argmin(lt))
    latency_ns = (arr - arr[first]) - (lt - lt[first])  # signed: >0 late
    pub = np.array(published, dtype=np.int64)
    return {
        "samples": len(lt),
        "published": stats.published,
        "lost": len(log_times) - len(lt),
        "wall_s": stats.wall_s,
        "log_ns": lt,
        "latency_ns": latency_ns,
        "error_ms": np.abs(latency_ns) / 1e6,
        "publish_error_ms": np.abs((pub[:, 0] - pub[0, 0]) - (pub[:, 1] - pub[0, 1])) / 1e6,
    }


def timing_test(path: Path, log_times: dict[tuple[str, int], int], tmpdir: Path) -> dict[str, Any]:
    run = play_paced(path, log_times, tmpdir, "timing")
    lt, latency_ns, err_ms = run["log_ns"], run["latency_ns"], run["error_ms"]
    first = int(np.argmin(lt))
    jitter_ms = np.abs(latency_ns - np.median(latency_ns)) / 1e6
    late = latency_ns > 2_000_000
    starts = chunk_starts(path)[1:]  # the first chunk is loaded before the clock starts
    near_chunk = np.zeros(len(lt), dtype=bool)
    for start in starts:
        near_chunk |= (lt >= start) & (lt < start + 500_000_000)
    order_ok = bool(np.all(np.diff(lt) >= 0))
    e, pe = percentiles(err_ms), percentiles(run["publish_error_ms"])
    worst = np.argsort(err_ms)[-5:][::-1]
    return {
        "timing_samples": run["samples"],
        "timing_published": run["published"],
        "timing_lost": run["lost"],
        "timing_wall_s": round(run["wall_s"], 3),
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


def shop_replay_test(
    path: Path, log_times: dict[tuple[str, int], int], tmpdir: Path, duration_s: float
) -> dict[str, Any]:
    run = play_paced(path, log_times, tmpdir, "shop")
    e, pe = percentiles(run["error_ms"]), percentiles(run["publish_error_ms"])
    depth = sum(1 for key, _ in log_times if "/perception/depth/" in key)
    return {
        "replay_shop_samples": run["samples"],
        "replay_shop_lost": run["lost"],
        "replay_shop_depth_frames_per_s": round(depth / duration_s, 1),
        "replay_shop_raw_mb_per_s": round(
            depth * shop_load.WIDTH * shop_load.HEIGHT * 2 / 1e6 / duration_s, 1
        ),
        "replay_shop_file_bytes": path.stat().st_size,
        "replay_shop_wall_s": round(run["wall_s"], 3),
        "replay_shop_timing_error_p50_ms": e["p50"],
        "replay_shop_timing_error_p99_ms": e["p99"],
        "replay_shop_timing_error_max_ms": e["max"],
        "replay_shop_publish_error_p99_ms": pe["p99"],
        "replay_shop_publish_error_max_ms": pe["max"],
    }


def max_rate_test(path: Path, expected: int, tmpdir: Path) -> dict[str, Any]:
    with player_session() as (session, endpoint), subscriber(
        session, endpoint, "count", tmpdir / "count.npz"
    ) as sub:
        player = Player(session, [path], PlayOptions(rate=0))
        log(f"max rate: playing {expected} samples at rate 0")
        start_ns = time.monotonic_ns()
        stats = player.run()
        got = sub.finish()
    count = got["count"]
    wall_s = max(got["last_ns"] - start_ns, 1) / 1e9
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
        "shop_duration_s": args.shop_duration,
        "loadavg_1m_at_start": round(os.getloadavg()[0], 2),
    }
    with tempfile.TemporaryDirectory(prefix="netrobot-replay-") as tmp:
        tmpdir = Path(tmp)
        base_ns = time.time_ns()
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
        result.update(max_rate_test(big_path, len(big), tmpdir))
        result["ratio_vs_bare_reader"] = round(
            result["max_rate_samples_per_s"] / result["bare_reader_samples_per_s"], 3
        )
        log(
            f"max rate: {result['max_rate_samples_per_s']:,}/s, ratio vs bare reader "
            f"{result['ratio_vs_bare_reader']}"
        )

        if not args.skip_timing:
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
            result.update(timing_test(timing_path, log_times, tmpdir))
            log(
                f"timing: error p50 {result['timing_error_p50_ms']} ms, p99 "
                f"{result['timing_error_p99_ms']} ms, max {result['timing_error_max_ms']} ms"
            )
        if not args.skip_shop:
            log(f"writing shop recording: {args.shop_duration} s of {args.sensors} sensors")
            shop_path = tmpdir / "shop.mcap"
            shop_times = write_shop_recording(
                shop_path, args.shop_duration, base_ns, args.jitter_ms, args.sensors
            )
            result.update(shop_replay_test(shop_path, shop_times, tmpdir, args.shop_duration))
            log(
                f"shop: error p99 {result['replay_shop_timing_error_p99_ms']} ms, max "
                f"{result['replay_shop_timing_error_max_ms']} ms"
            )
        result["loadavg_1m_at_end"] = round(os.getloadavg()[0], 2)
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
    p.add_argument("--shop-duration", type=float, default=20.0, help="shop recording, s")
    p.add_argument("--sensors", type=int, default=shop_load.SENSORS, help="shop depth sensors")
    p.add_argument("--skip-timing", action="store_true", help="skip the 1x timing test")
    p.add_argument("--skip-shop", action="store_true", help="skip the shop replay")
    p.add_argument("--role", default="bench", help=argparse.SUPPRESS)
    p.add_argument("--connect", default="", help=argparse.SUPPRESS)
    p.add_argument("--mode", default="count", help=argparse.SUPPRESS)
    p.add_argument("--output", default="", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    result = run_subscriber(args) if args.role == "subscriber" else run(args)
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
