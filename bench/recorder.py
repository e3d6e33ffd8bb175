"""Recorder benchmark: its capacity under load that is not the limit, and a full shop's traffic.

Part A (capacity). ``--publishers`` (default 2) publisher *processes* each open a Zenoh peer
that connects to the recorder's loopback listen endpoint (multicast off) and publish
pre-encoded ~1 KiB ``netrobot.AsrUtterance`` JSON samples as fast as they can, round-robin
over ``--keys`` keys of their own, with ``CongestionControl.BLOCK``. Together they offer more
than the recorder (:class:`netrobot.recording.recorder.Recorder`, in this process) can write,
so the queue fills and the recorder drops what it cannot take, counting it: that is the
point of this run, so its ``drops`` and ``lost`` are not zero. Measured:

- ``recorder_capacity_samples_per_s``: samples the writer thread recorded per second in the
  steady window (the middle 70 % of the publishing time, from the recorder's ``recorded``
  counter), i.e. while the queue was full and publishers were still sending;
- ``publisher_samples_per_s``: the publishers' summed send rate, each over its own sending
  time; above the capacity, which shows the publishers are not the limit
  (``capacity_saturated``: the recorder had to drop, so it was the limit);
- ``samples_per_s`` = benchmark samples in the file / time from the first to the last
  receive (their MCAP log times), and ``samples_per_s_until_drained`` up to the time the
  writer caught up instead; ``queue_peak``; the MCAP summary message count checked against
  ``counters["recorded"]`` (which includes the recorder's own health samples);
- ``recorder_cpu_cores`` / ``publisher_cpu_cores``: CPU time / wall time of this process and
  of all publishers over the publishing time (2 = both cores).

The baseline, ``bare_writer_samples_per_s``, feeds the same pre-encoded payloads straight
into a bare ``mcap.writer.Writer`` (zstd, 4 MiB chunks) in a tight loop in one process, with
the machine otherwise idle: the ceiling of "Python mcap + zstd on this machine".
``ratio_vs_bare_writer`` = ``recorder_capacity_samples_per_s / bare_writer_samples_per_s``:
the share of that ceiling the whole bus + queue + validation + mapping pipeline keeps while
its own publishers load the same two cores. Bar (issue 20): >= 0.8.

Part B (a full shop). One publisher process sends a shop's traffic (``shop_load.py``): twelve
depth streams of 512x424 ``uint16`` at 30 fps (360 frames/s, 156 MB/s raw; realistic frames:
a floor at ~3 m, moving people, noise, invalid pixels; 30 distinct frames cycled so zstd sees
realistic data), one ``PersonDetections`` per sensor frame, ten ``PersonTrack`` at 30 Hz,
utterances and twenty services' health, each stream paced to its rate, for
``--shop-duration`` seconds. Measured: ``shop_depth_frames_per_s`` and ``shop_depth_drops``
(depth frames the publisher sent that are not in the file; bar: 0), ``shop_samples_drops``
for the other streams, ``shop_raw_mb_per_s``, the recorder's CPU; the ``depth_*`` keys
report the depth part of the same run.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import shop_load
import zenoh
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from netrobot import codec, schemas
from netrobot.bus.local import loopback_endpoint, wait_connected
from netrobot.bus.session import SessionSettings, open_session
from netrobot.messages import AsrUtterance
from netrobot.recording.channels import META_ENCODING
from netrobot.recording.recorder import Recorder, RecorderConfig

SITE = "bench"
SCHEMA = AsrUtterance.schema_name
JSON_KEY = "netrobot/bench/speech/utterance/phone-{}"
DEPTH_PREFIX = "netrobot/bench/perception/depth/"
CHUNK_SIZE = 4 << 20  # RecordingWriter's default
STEADY_WINDOW = (0.2, 0.9)  # share of the publishing time over which capacity is measured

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
def make_payloads(
    count: int, keys: int, size: int, seed: int = 1, key_offset: int = 0
) -> list[bytes]:
    """``count`` valid AsrUtterance JSON payloads of ~``size`` bytes; payload i is for key
    ``key_offset + i % keys``.

    Encoded once with :func:`netrobot.codec.encode` (so each one is schema-valid), with
    varying seq, stamps and text, so the publisher's loop does nothing but ``put``.
    """
    rng = random.Random(seed + key_offset)
    base_ns = time.time_ns()

    def sample(i: int, text: str) -> AsrUtterance:
        stamp = base_ns + i * 1_000_000
        phone = f"phone-{key_offset + i % keys}"
        return AsrUtterance(
            stamp_ns=stamp,
            frame_id="world",
            source=phone,
            seq=i // keys,
            utterance_id=f"utt-{key_offset:04d}-{i:08d}",
            device_id=phone,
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


# -- publisher processes (hidden --role) -----------------------------------------------------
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


def _declare(session: zenoh.Session, key: str, encoding: str) -> zenoh.Publisher:
    return session.declare_publisher(
        key,
        encoding=zenoh.Encoding(encoding),
        congestion_control=zenoh.CongestionControl.BLOCK,
    )


def run_json_publisher(args: argparse.Namespace) -> dict[str, Any]:
    payloads = make_payloads(
        args.payload_count, args.keys, args.payload_bytes, key_offset=args.key_offset
    )
    encoding = codec.encoding_for(SCHEMA)
    with _publisher_session(args.connect) as session:
        pubs = [
            _declare(session, JSON_KEY.format(args.key_offset + i), encoding)
            for i in range(args.keys)
        ]
        _wait_matching(pubs)
        plan = [(pubs[i % args.keys].put, p) for i, p in enumerate(payloads)]
        log(f"publisher {args.key_offset}: {len(payloads)} payloads of ~{len(payloads[0])} B")
        published = 0
        cpu0 = time.process_time()
        start = time.monotonic()
        deadline = start + args.duration
        while True:
            for put, data in plan:
                put(data)
            published += len(plan)
            if time.monotonic() >= deadline:
                break
        elapsed = time.monotonic() - start
        cpu = time.process_time() - cpu0
        time.sleep(args.linger)  # let the tx queues drain before the session closes
        for p in pubs:
            p.undeclare()
    return {
        "published": published,
        "elapsed_s": elapsed,
        "rate": published / elapsed,
        "cpu_s": cpu,
    }


def run_shop_publisher(args: argparse.Namespace) -> dict[str, Any]:
    """A full shop on the bus (``shop_load``), each stream paced to its rate."""
    streams = shop_load.shop_streams(SITE, sensors=args.sensors, fps=args.fps)
    plan = shop_load.schedule(streams, args.duration)
    frames = shop_load.make_depth_frames()
    with _publisher_session(args.connect) as session:
        encodings = [codec.encoding_for(s.schema_name) for s in streams]
        pubs = [_declare(session, s.key, e) for s, e in zip(streams, encodings, strict=True)]
        _wait_matching(pubs)
        log(f"shop publisher: {len(streams)} streams, {shop_load.rates(streams)} samples/s")
        published: dict[str, int] = {"depth": 0, "other": 0}
        late = 0
        cpu0 = time.process_time()
        start = time.monotonic()
        for offset, i, n in plan:
            wait = start + offset - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            elif wait < -streams[i].period_s:
                late += 1
            wire = shop_load.wire(streams[i], n, time.time_ns(), frames)
            pubs[i].put(wire.payload, attachment=wire.attachment)
            published["depth" if streams[i].is_depth else "other"] += 1
        elapsed = time.monotonic() - start
        cpu = time.process_time() - cpu0
        time.sleep(args.linger)
        for p in pubs:
            p.undeclare()
    return {
        "published": published["depth"] + published["other"],
        "depth_published": published["depth"],
        "other_published": published["other"],
        "elapsed_s": elapsed,
        "rate": (published["depth"] + published["other"]) / elapsed,
        "late_over_one_period": late,
        "cpu_s": cpu,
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
def publisher_processes(
    role: str, endpoint: str, extras: list[list[str]]
) -> Iterator[list[subprocess.Popen]]:
    cmd = [sys.executable, os.path.abspath(__file__), "--role", role, "--connect", endpoint]
    procs = [subprocess.Popen([*cmd, *e], stdout=subprocess.PIPE, text=True) for e in extras]
    try:
        yield procs
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def publisher_result(proc: subprocess.Popen, timeout: float) -> dict[str, Any]:
    out, _ = proc.communicate(timeout=timeout)
    if proc.returncode != 0:
        raise SystemExit(f"publisher exited with {proc.returncode}")
    return json.loads(out.strip().splitlines()[-1])


def thread_cpu_s(native_ids: dict[str, int]) -> dict[str, float]:
    """CPU seconds so far of this process's threads by role (Linux ``/proc``; {} elsewhere)."""
    out: dict[str, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for role, tid in native_ids.items():
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[role] = (int(fields[11]) + int(fields[12])) / tick  # utime + stime
    return out


class Monitor:
    """Polls the recorder's counters: progress lines, peak queue, the recorded counter over
    time, time of the last bulk write, and the CPU time of this process and of the
    recorder's writer and intake threads."""

    def __init__(self, rec: Recorder, label: str, every: float = 2.0) -> None:
        self.rec, self.label, self.every = rec, label, every
        self.queue_peak = 0
        self.last_bulk_write_ns = 0  # last poll that saw more than a few new records
        self.history: list[tuple[float, int, float]] = []
        """(monotonic, recorded, process CPU s) at each poll."""
        self.thread_history: list[tuple[float, dict[str, float]]] = []
        """(monotonic, CPU s by recorder thread) every half second."""
        self._recorded = 0

    def _threads(self) -> dict[str, int]:
        threads = {"writer": self.rec._thread, **{
            f"intake_{i}": t for i, t in enumerate(self.rec._intakes)
        }}
        return {role: t.native_id for role, t in threads.items() if t and t.native_id}

    def _poll(self) -> None:
        self.queue_peak = max(self.queue_peak, len(self.rec._queue))
        recorded = self.rec.counters["recorded"]
        if recorded - self._recorded > 5:  # health samples trickle in at 1/s
            self.last_bulk_write_ns = time.time_ns()
        self._recorded = recorded
        now = time.monotonic()
        self.history.append((now, recorded, time.process_time()))
        if not self.thread_history or now - self.thread_history[-1][0] >= 0.5:
            self.thread_history.append((now, thread_cpu_s(self._threads())))

    def until_exit(self, procs: list[subprocess.Popen]) -> None:
        """Progress lines until every publisher process exits."""
        start = time.monotonic()
        next_report = start + self.every
        while any(proc.poll() is None for proc in procs):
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

    def window(self, start: float, end: float) -> dict[str, Any]:
        """Recorded samples per second, this process's CPU cores and each recorder thread's
        in [start, end]."""
        inside = [h for h in self.history if start <= h[0] <= end]
        threads = [h for h in self.thread_history if start <= h[0] <= end]
        if len(inside) < 2:
            return {"rate": 0.0, "cpu_cores": 0.0, "thread_cpu_cores": {}}
        (t0, n0, c0), (t1, n1, c1) = inside[0], inside[-1]
        by_thread: dict[str, float] = {}
        if len(threads) >= 2:
            (u0, th0), (u1, th1) = threads[0], threads[-1]
            by_thread = {r: round((th1[r] - th0.get(r, 0.0)) / (u1 - u0), 3) for r in th1}
        return {
            "rate": (n1 - n0) / (t1 - t0),
            "cpu_cores": (c1 - c0) / (t1 - t0),
            "thread_cpu_cores": by_thread,
        }


def analyse(path: Path, prefix: str) -> dict[str, Any]:
    """Counts per kind from the MCAP summary; first/last log time of the ``prefix`` topics."""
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
                if "/system/health/recorder" in topic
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
    out_dir: Path,
    role: str,
    extras: list[list[str]],
    prefix: str,
    label: str,
    timeout: float,
) -> dict[str, Any]:
    """One recorder in this process, publisher processes; returns counters and analysis."""
    endpoint = loopback_endpoint()
    settings = SessionSettings(listen=(endpoint,), site=SITE)
    config = RecorderConfig(output=out_dir, key_exprs=("netrobot/bench/**",))
    with open_session(settings) as session:
        rec = Recorder(session, config, site=SITE)
        mon = Monitor(rec, label)
        with rec, publisher_processes(role, endpoint, extras) as procs:
            mon.until_exit(procs)
            pubs = [publisher_result(proc, timeout=30) for proc in procs]
            log(f"{label} publishers: {pubs}")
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
    sending_s = max(p["elapsed_s"] for p in pubs)
    first_s = (info["first_ns"] - time.time_ns()) / 1e9 + time.monotonic()  # first receive
    steady = mon.window(
        first_s + STEADY_WINDOW[0] * sending_s, first_s + STEADY_WINDOW[1] * sending_s
    )
    return {
        "publishers": pubs,
        "counters": counters,
        "counters_at_drain": counters_before_stop,
        "drained_ns": max(mon.last_bulk_write_ns, info["last_ns"]),
        "stop_s": stop_s,
        "queue_peak": mon.queue_peak,
        "steady": steady,
        "file": info,
    }


def capacity_run(args: argparse.Namespace, out_dir: Path, bare_rate: float) -> dict[str, Any]:
    base = [f"--duration={args.duration}", f"--keys={args.keys}"]
    base += [f"--payload-bytes={args.payload_bytes}", f"--payload-count={args.payload_count}"]
    extras = [[*base, f"--key-offset={j * args.keys}"] for j in range(args.publishers)]
    run = record_run(
        out_dir, "publisher-json", extras, "netrobot/bench/speech/", "capacity",
        timeout=args.duration * 3 + 60,
    )
    info, c, pubs = run["file"], run["counters"], run["publishers"]
    span_s = max((info["last_ns"] - info["first_ns"]) / 1e9, 1e-9)
    to_drain_s = max((run["drained_ns"] - info["first_ns"]) / 1e9, 1e-9)
    recorded = info["bench"]
    published = sum(p["published"] for p in pubs)
    capacity = run["steady"]["rate"]
    return {
        "publishers": args.publishers,
        "recorder_capacity_samples_per_s": round(capacity),
        "samples_per_s": round(recorded / span_s),
        "ratio_vs_bare_writer": round(capacity / bare_rate, 3),
        "drops": c.get("dropped", 0),
        "capacity_saturated": c.get("dropped", 0) > 0,  # the recorder, not the load, was the limit
        "queue_peak": run["queue_peak"],
        "published": published,
        "recorded": recorded,
        "lost": published - recorded,
        "publisher_samples_per_s": round(sum(p["rate"] for p in pubs)),
        "publisher_rates": [round(p["rate"]) for p in pubs],
        "publisher_cpu_cores": round(sum(p["cpu_s"] / p["elapsed_s"] for p in pubs), 3),
        "recorder_cpu_cores": round(run["steady"]["cpu_cores"], 3),
        "recorder_thread_cpu_cores": run["steady"]["thread_cpu_cores"],
        "receive_span_s": round(span_s, 3),
        "samples_per_s_until_drained": round(recorded / to_drain_s),
        "drain_after_last_receive_s": round((run["drained_ns"] - info["last_ns"]) / 1e9, 3),
        "recorder_counters": c,
        "mcap_messages": info["messages"],
        "mcap_health_messages": info["health"],
        "mcap_count_ok": info["messages"] == c.get("recorded", 0)
        and info["bench"] + info["health"] + info["other"] == info["messages"],
        "mcap_invalid_channels": len(info["invalid_channels"]),
        "mcap_bytes": info["bytes"],
        "recorder_stop_s": round(run["stop_s"], 3),
    }


def shop_run(args: argparse.Namespace, out_dir: Path) -> dict[str, Any]:
    extra = [f"--duration={args.shop_duration}", f"--sensors={args.sensors}", f"--fps={args.fps}"]
    run = record_run(
        out_dir, "publisher-shop", [extra], DEPTH_PREFIX, "shop",
        timeout=args.shop_duration * 3 + 60,
    )
    info, c, [pub] = run["file"], run["counters"], run["publishers"]
    span_s = max((info["last_ns"] - info["first_ns"]) / 1e9, 1e-9)
    depth = info["bench"]
    other = info["other"]  # every shop stream but depth, and the recorder's own health
    depth_mb = depth * shop_load.WIDTH * shop_load.HEIGHT * 2 / 1e6
    drops = pub["depth_published"] - depth
    return {
        "shop_depth_sensors": args.sensors,
        "shop_depth_frames_per_s": round(depth / span_s, 2),
        "shop_depth_drops": drops,
        "shop_samples_published": pub["published"],
        "shop_samples_drops": pub["other_published"] - other,
        "shop_raw_mb_per_s": round(depth_mb / span_s, 1),
        "shop_recorder_dropped": c.get("dropped", 0),
        "shop_recorder_cpu_cores": round(run["steady"]["cpu_cores"], 3),
        "shop_recorder_thread_cpu_cores": run["steady"]["thread_cpu_cores"],
        "shop_publisher_cpu_cores": round(pub["cpu_s"] / pub["elapsed_s"], 3),
        "shop_mcap_count_ok": info["messages"] == c.get("recorded", 0),
        "shop_mcap_bytes": info["bytes"],
        "depth_frames_per_s": round(depth / span_s, 2),
        "depth_target_frames_per_s": args.sensors * args.fps,
        "depth_published": pub["depth_published"],
        "depth_recorded": depth,
        "depth_drops": drops,
        "depth_recorder_dropped": c.get("dropped", 0),
        "depth_queue_peak": run["queue_peak"],
        "depth_publisher_late": pub["late_over_one_period"],
        "depth_mcap_count_ok": info["messages"] == c.get("recorded", 0),
        "depth_mcap_invalid_channels": len(info["invalid_channels"]),
        "depth_compression_ratio": round(depth_mb * 1e6 / max(info["bytes"], 1), 2),
        "depth_raw_mb_per_s": round(depth_mb / span_s, 1),
    }


def main_bench(args: argparse.Namespace) -> dict[str, Any]:
    result: dict[str, Any] = {
        "duration_s": args.duration,
        "shop_duration_s": args.shop_duration,
        "loadavg_1m_at_start": round(os.getloadavg()[0], 2),
    }
    with tempfile.TemporaryDirectory(prefix="netrobot-bench-") as tmp:
        tmpdir = Path(tmp)
        payloads = make_payloads(args.payload_count, args.keys, args.payload_bytes)
        log(f"bare writer: {args.bare_count} x {len(payloads[0])} B")
        bare = bare_writer(tmpdir / "bare.mcap", payloads, args.keys, args.bare_count)
        log(f"bare writer: {bare['rate']:,.0f} samples/s ({bare['elapsed_s']:.2f} s)")
        result["payload_bytes"] = len(payloads[0])
        result["bare_writer_samples_per_s"] = round(bare["rate"])
        result["bare_writer_mb_per_s"] = round(bare["rate"] * len(payloads[0]) / 1e6, 1)
        if not args.skip_json:
            result.update(capacity_run(args, tmpdir / "capacity", bare["rate"]))
            log(
                f"capacity: {result['recorder_capacity_samples_per_s']:,}/s recorded while "
                f"publishers sent {result['publisher_samples_per_s']:,}/s, ratio "
                f"{result['ratio_vs_bare_writer']}"
            )
        if not args.skip_depth:
            result.update(shop_run(args, tmpdir / "shop"))
            log(
                f"shop: {result['shop_depth_frames_per_s']} depth frames/s, drops "
                f"{result['shop_depth_drops']} (other samples {result['shop_samples_drops']})"
            )
        result["loadavg_1m_at_end"] = round(os.getloadavg()[0], 2)
        result["max_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return result


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="part A publish time, s")
    p.add_argument("--publishers", type=int, default=2, help="publisher processes in part A")
    p.add_argument("--shop-duration", type=float, default=30.0, help="part B publish time, s")
    p.add_argument("--keys", type=int, default=16, help="keys per publisher in part A")
    p.add_argument("--payload-bytes", type=int, default=1024, help="JSON sample size")
    p.add_argument("--payload-count", type=int, default=4096, help="distinct payloads")
    p.add_argument("--bare-count", type=int, default=500_000, help="samples for the baseline")
    p.add_argument("--sensors", type=int, default=shop_load.SENSORS, help="depth sensors, B")
    p.add_argument("--fps", type=float, default=shop_load.FPS, help="frames/s per sensor, B")
    p.add_argument("--skip-json", action="store_true", help="skip part A")
    p.add_argument("--skip-depth", action="store_true", help="skip part B")
    p.add_argument("--role", default="bench", help=argparse.SUPPRESS)
    p.add_argument("--connect", default="", help=argparse.SUPPRESS)
    p.add_argument("--key-offset", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--linger", type=float, default=1.0, help=argparse.SUPPRESS)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.role == "publisher-json":
        result = run_json_publisher(args)
    elif args.role == "publisher-shop":
        result = run_shop_publisher(args)
    else:
        result = main_bench(args)
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
