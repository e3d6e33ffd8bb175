"""Recorder throughput benchmark: how many samples per second reach the MCAP file, drop-free.

Part A (structured samples). A publisher *process* opens a Zenoh peer that connects to the
recorder's loopback listen endpoint (multicast off) and publishes pre-encoded ~1 KiB
``netrobot.AsrUtterance`` JSON samples as fast as it can, round-robin over 16 keys, with
``CongestionControl.BLOCK``. The recorder (:class:`netrobot.recording.recorder.Recorder`)
runs in this process. Measured: ``samples_per_s`` = benchmark samples recorded / time from
the first to the last receive (their MCAP log times), ``drops`` = ``counters["dropped"]``,
and the MCAP summary message count is checked against ``counters["recorded"]`` (which
includes the recorder's own health samples). ``samples_per_s_until_drained`` divides by the
time until the writer thread caught up instead, so a backlog left in the queue at the end
does not flatter the number; ``queue_peak`` shows how close the queue came to its bound.

The baseline, ``bare_writer_samples_per_s``, feeds the same pre-encoded payloads straight
into a bare ``mcap.writer.Writer`` (zstd, 4 MiB chunks, exactly as ``RecordingWriter``) in a
tight loop in one process. It is the ceiling of "Python mcap + zstd on this machine": the
ratio ``samples_per_s / bare_writer_samples_per_s`` is the share of that ceiling the whole
bus + queue + validation + mapping pipeline keeps.

Part B (depth). The publisher process sends 4 depth streams, 512x424 ``uint16`` at 30 fps
each, through :meth:`netrobot.bus.pubsub.SamplePublisher.put_depth`; frames are realistic
(a floor at ~3 m, a few moving blobs, sensor noise and invalid pixels; 30 distinct frames
precomputed and cycled) so zstd sees realistic data. Measured: ``depth_frames_per_s`` and
``depth_drops`` (frames the publisher reported as published but that are not in the file;
this includes the recorder's own queue drops, reported separately).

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

import numpy as np
import zenoh
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from netrobot import codec, schemas
from netrobot.bus.local import loopback_endpoint, wait_connected
from netrobot.bus.pubsub import SamplePublisher
from netrobot.bus.session import SessionSettings, open_session
from netrobot.messages import AsrUtterance, DepthFrame
from netrobot.recording.channels import META_ENCODING
from netrobot.recording.recorder import Recorder, RecorderConfig

SITE = "bench"
SCHEMA = AsrUtterance.schema_name
JSON_KEY = "netrobot/bench/speech/utterance/phone-{}"
DEPTH_KEY = "netrobot/bench/perception/depth/kinect-{}"
WIDTH, HEIGHT = 512, 424
CHUNK_SIZE = 4 << 20  # RecordingWriter's default

WORDS = tuple(
    " ".join(
        (
            "hello welcome could you show me the camera lens battery price discount this",
            "that one how much is it do you have a bigger size maybe later thanks sure over",
            "here please look at the shelf next to counter we also sell tripods bags memory",
            "cards warranty two years",
        )
    ).split(" ")
)


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


# -- workload --------------------------------------------------------------------------------
def make_payloads(count: int, keys: int, size: int, seed: int = 1) -> list[bytes]:
    """``count`` valid AsrUtterance JSON payloads of ~``size`` bytes; payload i is for key i % keys.

    Encoded once with :func:`netrobot.codec.encode` (so each one is schema-valid), with
    varying seq, stamps and text, so the publisher's loop does nothing but ``put``.
    """
    rng = random.Random(seed)
    base_ns = time.time_ns()

    def sample(i: int, text: str) -> AsrUtterance:
        stamp = base_ns + i * 1_000_000
        return AsrUtterance(
            stamp_ns=stamp,
            frame_id="world",
            source=f"phone-{i % keys}",
            seq=i // keys,
            utterance_id=f"utt-{i:08d}",
            device_id=f"phone-{i % keys}",
            speaker_role="customer" if i % 3 else "shopkeeper",
            tap_start_ns=stamp - 2_500_000_000,
            tap_end_ns=stamp - 100_000_000,
            text=text,
            confidence=round(rng.uniform(0.5, 1.0), 3),
            language="ja-JP",
        )

    overhead = len(codec.encode(sample(0, "")).payload)
    out: list[bytes] = []
    for i in range(count):
        words: list[str] = []
        length = 0
        while length < size - overhead:
            w = rng.choice(WORDS)
            words.append(w)
            length += len(w) + 1
        text = " ".join(words)[: max(0, size - overhead)]
        out.append(codec.encode(sample(i, text)).payload)
    return out


def make_depth_frames(count: int = 30, seed: int = 2) -> list[np.ndarray]:
    """Ceiling-sensor-like depth images: tilted floor ~3 m, moving people, noise, holes."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    floor = 3000.0 + 60.0 * (yy / HEIGHT - 0.5) + 25.0 * (xx / WIDTH - 0.5)
    # a shelf along one side (constant height, closer to the sensor)
    shelf = (xx > WIDTH * 0.85) & (yy > HEIGHT * 0.1) & (yy < HEIGHT * 0.9)
    blobs = [  # x0, y0, vx, vy (px/frame), head distance mm, radius px
        (80.0, 100.0, 4.0, 1.5, 1350.0, 38.0),
        (300.0, 320.0, -3.0, -2.0, 1500.0, 42.0),
        (420.0, 80.0, -1.0, 3.5, 1700.0, 35.0),
    ]
    frames: list[np.ndarray] = []
    for f in range(count):
        depth = floor.copy()
        depth[shelf] = 1900.0
        for x0, y0, vx, vy, head, r in blobs:
            cx, cy = x0 + vx * f, y0 + vy * f
            d2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (r * r)
            body = head + 450.0 * d2  # head on top, shoulders fall off towards the floor
            mask = d2 < 2.2
            depth[mask] = np.minimum(depth[mask], body[mask])
        noise_sigma = 1.5 + depth * 0.001  # ~ 3-5 mm, grows with distance
        depth += rng.normal(0.0, 1.0, depth.shape).astype(np.float32) * noise_sigma
        img = np.clip(depth, 0, 65535).astype(np.uint16)
        img[rng.random(img.shape) < 0.01] = 0  # invalid pixels
        img[:, :6] = 0  # dark border of the lens
        frames.append(img)
    return frames


# -- publisher process (hidden --role) -------------------------------------------------------
def _publisher_session(connect: str) -> zenoh.Session:
    session = open_session(
        SessionSettings(connect=(connect,), listen=("tcp/127.0.0.1:0",), site=SITE)
    )
    wait_connected(session, 1, timeout=10)
    return session


def _wait_matching(pubs: list[Any], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not all(p.matching_status.matching for p in pubs):
        if time.monotonic() > deadline:
            raise SystemExit("publisher: recorder subscription not seen")
        time.sleep(0.01)


def run_json_publisher(args: argparse.Namespace) -> dict[str, Any]:
    payloads = make_payloads(args.payload_count, args.keys, args.payload_bytes)
    with _publisher_session(args.connect) as session:
        pubs = [
            session.declare_publisher(
                JSON_KEY.format(i),
                encoding=zenoh.Encoding(codec.encoding_for(SCHEMA)),
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            for i in range(args.keys)
        ]
        _wait_matching(pubs)
        plan = [(pubs[i % args.keys].put, p) for i, p in enumerate(payloads)]
        log(f"publisher: {len(payloads)} payloads of ~{len(payloads[0])} B; publishing")
        published = 0
        start = time.monotonic()
        deadline = start + args.duration
        next_report = start + 5
        while True:
            for put, data in plan:
                put(data)
            published += len(plan)
            now = time.monotonic()
            if now >= next_report:
                log(f"publisher: {published} sent, {published / (now - start):,.0f}/s")
                next_report = now + 5
            if now >= deadline:
                break
        elapsed = time.monotonic() - start
        time.sleep(args.linger)  # let the tx queues drain before the session closes
        for p in pubs:
            p.undeclare()
    return {"published": published, "elapsed_s": elapsed, "rate": published / elapsed}


def run_depth_publisher(args: argparse.Namespace) -> dict[str, Any]:
    frames = make_depth_frames()
    with _publisher_session(args.connect) as session:
        pubs = [
            SamplePublisher(
                session, DEPTH_KEY.format(i), DepthFrame.schema_name, source=f"kinect-{i}"
            )
            for i in range(args.streams)
        ]
        _wait_matching([p._pub for p in pubs])
        header = DepthFrame(
            stamp_ns=0, frame_id="kinect", source="", seq=0, width=WIDTH, height=HEIGHT
        )
        period = 1.0 / args.fps
        log(f"publisher: {args.streams} depth streams at {args.fps} fps")
        published = late = 0
        start = time.monotonic()
        n = 0
        while True:
            for i, pub in enumerate(pubs):  # streams staggered within each period
                due = start + n * period + i * period / len(pubs)
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                elif wait < -period:
                    late += 1
                pub.put_depth(header, frames[(n + 7 * i) % len(frames)])
                published += 1
            n += 1
            if start + n * period >= start + args.duration:
                break
        elapsed = time.monotonic() - start
        time.sleep(args.linger)
        for p in pubs:
            p.undeclare()
    return {
        "published": published,
        "elapsed_s": elapsed,
        "rate": published / elapsed,
        "late_over_one_period": late,
    }


# -- recorder side ---------------------------------------------------------------------------
def bare_writer(path: Path, payloads: list[bytes], keys: int, count: int) -> dict[str, Any]:
    """The same payloads through a bare mcap Writer (zstd, 4 MiB chunks) in a tight loop."""
    encoding = codec.encoding_for(SCHEMA)
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile="netrobot", library="bench")
        sid = writer.register_schema(SCHEMA, "jsonschema", schemas.schema_bytes(SCHEMA))
        cids = [
            writer.register_channel(JSON_KEY.format(i), "json", sid, {META_ENCODING: encoding})
            for i in range(keys)
        ]
        plan = [(cids[i % keys], p) for i, p in enumerate(payloads)]
        add = writer.add_message
        t0_ns = time.time_ns()
        n = 0
        start = time.perf_counter()
        while n < count:
            for cid, data in plan:
                add(cid, t0_ns + n, data, t0_ns + n, n & 0xFFFFFFFF)
                n += 1
        writer.finish()
        elapsed = time.perf_counter() - start
    return {"count": n, "elapsed_s": elapsed, "rate": n / elapsed, "bytes": path.stat().st_size}


@contextlib.contextmanager
def publisher_process(role: str, endpoint: str, extra: list[str]) -> Iterator[subprocess.Popen]:
    cmd = [sys.executable, os.path.abspath(__file__), "--role", role, "--connect", endpoint]
    proc = subprocess.Popen([*cmd, *extra], stdout=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def publisher_result(proc: subprocess.Popen, timeout: float) -> dict[str, Any]:
    out, _ = proc.communicate(timeout=timeout)
    if proc.returncode != 0:
        raise SystemExit(f"publisher exited with {proc.returncode}")
    return json.loads(out.strip().splitlines()[-1])


class Monitor:
    """Polls the recorder's counters: progress lines, peak queue, time of the last bulk write."""

    def __init__(self, rec: Recorder, label: str, every: float = 2.0) -> None:
        self.rec, self.label, self.every = rec, label, every
        self.queue_peak = 0
        self.last_bulk_write_ns = 0  # last poll that saw more than a few new records
        self._recorded = 0

    def _poll(self) -> None:
        self.queue_peak = max(self.queue_peak, len(self.rec._queue))
        recorded = self.rec.counters["recorded"]
        if recorded - self._recorded > 5:  # health samples trickle in at 1/s
            self.last_bulk_write_ns = time.time_ns()
        self._recorded = recorded

    def until_exit(self, proc: subprocess.Popen) -> None:
        """Progress lines until the publisher process exits."""
        start = time.monotonic()
        next_report = start + self.every
        while proc.poll() is None:
            time.sleep(0.02)
            self._poll()
            if time.monotonic() >= next_report:
                c = self.rec.counters.snapshot()
                log(
                    f"{self.label} t={time.monotonic() - start:5.1f}s "
                    f"received={c.get('received', 0)} recorded={c.get('recorded', 0)} "
                    f"dropped={c.get('dropped', 0)} queue={len(self.rec._queue)}"
                )
                next_report += self.every

    def until_drained(self, timeout: float) -> None:
        """Wait until the writer thread has written everything queued."""
        deadline = time.monotonic() + timeout
        rec = self.rec
        while time.monotonic() < deadline:
            self._poll()
            if rec.counters["recorded"] >= rec.counters["received"] and not rec._queue:
                return
            time.sleep(0.02)
        log("warning: recorder queue did not drain in time")


def analyse(path: Path, prefix: str) -> dict[str, Any]:
    """Counts per kind from the MCAP summary; first/last log time of the benchmark topics."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        topics = {cid: ch.topic for cid, ch in summary.channels.items()}
        bench_topics = sorted({t for t in topics.values() if t.startswith(prefix)})
        counts: dict[str, int] = {"bench": 0, "health": 0, "other": 0}
        for cid, n in stats.channel_message_counts.items():
            topic = topics[cid]
            kind = (
                "bench"
                if topic.startswith(prefix)
                else "health"
                if "/system/health/" in topic
                else "other"
            )
            counts[kind] += n
        first = last = 0
        for _, _, msg in reader.iter_messages(topics=bench_topics):
            first = msg.log_time
            break
        for _, _, msg in reader.iter_messages(topics=bench_topics, reverse=True):
            last = msg.log_time
            break
        invalid = [
            ch.topic for ch in summary.channels.values() if "netrobot.invalid" in ch.metadata
        ]
    return {
        "messages": stats.message_count,
        "chunks": stats.chunk_count,
        "bench": counts["bench"],
        "health": counts["health"],
        "other": counts["other"],
        "first_ns": first,
        "last_ns": last,
        "invalid_channels": invalid,
        "bytes": path.stat().st_size,
    }


def record_run(
    out_dir: Path, role: str, extra: list[str], prefix: str, label: str, timeout: float
) -> dict[str, Any]:
    """One recorder in this process, one publisher process; returns counters and analysis."""
    endpoint = loopback_endpoint()
    settings = SessionSettings(listen=(endpoint,), site=SITE)
    config = RecorderConfig(output=out_dir, key_exprs=("netrobot/bench/**",))
    with open_session(settings) as session:
        rec = Recorder(session, config, site=SITE)
        mon = Monitor(rec, label)
        with rec, publisher_process(role, endpoint, extra) as proc:
            mon.until_exit(proc)
            pub = publisher_result(proc, timeout=30)
            log(f"{label} publisher: {pub}")
            mon.until_drained(timeout)
            counters_before_stop = rec.counters.snapshot()
            stop_start = time.monotonic()
        stop_s = time.monotonic() - stop_start
        counters = rec.counters.snapshot()
        paths = list(rec.writer.paths)
    if len(paths) != 1:
        raise SystemExit(f"expected one recording file, got {paths}")
    info = analyse(paths[0], prefix)
    log(f"{label} file: {info}")
    return {
        "publisher": pub,
        "counters": counters,
        "counters_at_drain": counters_before_stop,
        "drained_ns": max(mon.last_bulk_write_ns, info["last_ns"]),
        "stop_s": stop_s,
        "queue_peak": mon.queue_peak,
        "file": info,
    }


def main_bench(args: argparse.Namespace) -> dict[str, Any]:
    result: dict[str, Any] = {
        "duration_s": args.duration,
        "depth_duration_s": args.depth_duration,
        "loadavg_1m_at_start": round(os.getloadavg()[0], 2),
    }
    with tempfile.TemporaryDirectory(prefix="netrobot-bench-") as tmp:
        tmpdir = Path(tmp)
        # -- baseline ------------------------------------------------------------------------
        payloads = make_payloads(args.payload_count, args.keys, args.payload_bytes)
        log(f"bare writer: {args.bare_count} x {len(payloads[0])} B")
        bare = bare_writer(tmpdir / "bare.mcap", payloads, args.keys, args.bare_count)
        log(f"bare writer: {bare['rate']:,.0f} samples/s ({bare['elapsed_s']:.2f} s)")
        result["payload_bytes"] = len(payloads[0])
        result["bare_writer_samples_per_s"] = round(bare["rate"])
        result["bare_writer_mb_per_s"] = round(bare["rate"] * len(payloads[0]) / 1e6, 1)

        # -- part A: structured samples ------------------------------------------------------
        if not args.skip_json:
            extra = [f"--duration={args.duration}", f"--keys={args.keys}"]
            extra += [f"--payload-bytes={args.payload_bytes}"]
            extra += [f"--payload-count={args.payload_count}"]
            run = record_run(
                tmpdir / "json",
                "publisher-json",
                extra,
                "netrobot/bench/speech/",
                "json",
                timeout=args.duration * 3 + 60,
            )
            info, c = run["file"], run["counters"]
            span_s = max((info["last_ns"] - info["first_ns"]) / 1e9, 1e-9)
            to_drain_s = max((run["drained_ns"] - info["first_ns"]) / 1e9, 1e-9)
            recorded = info["bench"]
            published = run["publisher"]["published"]
            result.update(
                samples_per_s=round(recorded / span_s),
                ratio_vs_bare_writer=round(recorded / span_s / bare["rate"], 3),
                drops=c.get("dropped", 0),
                queue_peak=run["queue_peak"],
                published=published,
                recorded=recorded,
                lost=published - recorded,
                publisher_samples_per_s=round(run["publisher"]["rate"]),
                receive_span_s=round(span_s, 3),
                samples_per_s_until_drained=round(recorded / to_drain_s),
                drain_after_last_receive_s=round((run["drained_ns"] - info["last_ns"]) / 1e9, 3),
                recorder_counters=c,
                mcap_messages=info["messages"],
                mcap_health_messages=info["health"],
                mcap_count_ok=info["messages"] == c.get("recorded", 0)
                and info["bench"] + info["health"] + info["other"] == info["messages"],
                mcap_invalid_channels=len(info["invalid_channels"]),
                mcap_bytes=info["bytes"],
                recorder_stop_s=round(run["stop_s"], 3),
            )
            log(
                f"json: {result['samples_per_s']:,}/s recorded, ratio "
                f"{result['ratio_vs_bare_writer']}, drops {result['drops']}, lost {result['lost']}"
            )

        # -- part B: depth -------------------------------------------------------------------
        if not args.skip_depth:
            extra = [f"--duration={args.depth_duration}"]
            extra += [f"--streams={args.streams}", f"--fps={args.fps}"]
            run = record_run(
                tmpdir / "depth",
                "publisher-depth",
                extra,
                "netrobot/bench/perception/depth/",
                "depth",
                timeout=args.depth_duration * 3 + 60,
            )
            info, c = run["file"], run["counters"]
            span_s = max((info["last_ns"] - info["first_ns"]) / 1e9, 1e-9)
            published = run["publisher"]["published"]
            recorded = info["bench"]
            raw_mb = recorded * WIDTH * HEIGHT * 2 / 1e6
            result.update(
                depth_frames_per_s=round(recorded / span_s, 2),
                depth_target_frames_per_s=args.streams * args.fps,
                depth_published=published,
                depth_recorded=recorded,
                depth_drops=published - recorded,
                depth_recorder_dropped=c.get("dropped", 0),
                depth_queue_peak=run["queue_peak"],
                depth_publisher_late=run["publisher"]["late_over_one_period"],
                depth_mcap_count_ok=info["messages"] == c.get("recorded", 0),
                depth_mcap_invalid_channels=len(info["invalid_channels"]),
                depth_compression_ratio=round(raw_mb * 1e6 / max(info["bytes"], 1), 2),
                depth_raw_mb_per_s=round(raw_mb / span_s, 1),
            )
            log(f"depth: {result['depth_frames_per_s']} frames/s, drops {result['depth_drops']}")
    return result


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="part A publish time, s")
    p.add_argument("--depth-duration", type=float, default=20.0, help="part B publish time, s")
    p.add_argument("--keys", type=int, default=16, help="number of keys in part A")
    p.add_argument("--payload-bytes", type=int, default=1024, help="JSON sample size")
    p.add_argument("--payload-count", type=int, default=4096, help="distinct payloads")
    p.add_argument("--bare-count", type=int, default=500_000, help="samples for the baseline")
    p.add_argument("--streams", type=int, default=4, help="depth streams in part B")
    p.add_argument("--fps", type=float, default=30.0, help="frames/s per depth stream")
    p.add_argument("--skip-json", action="store_true", help="skip part A")
    p.add_argument("--skip-depth", action="store_true", help="skip part B")
    p.add_argument("--role", default="bench", help=argparse.SUPPRESS)
    p.add_argument("--connect", default="", help=argparse.SUPPRESS)
    p.add_argument("--linger", type=float, default=1.0, help=argparse.SUPPRESS)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.role == "publisher-json":
        result = run_json_publisher(args)
    elif args.role == "publisher-depth":
        result = run_depth_publisher(args)
    else:
        result = main_bench(args)
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
