"""Phone ingestion benchmark: phones on WebSockets -> PhoneIngestService -> AsrUtterance on the bus.

The service (``PhoneIngestService``, docs/phones.md) runs in this process on one loopback
Zenoh peer; a subscriber on another peer of this process receives the ``AsrUtterance``
samples (it only copies them out of Zenoh with their receive time, ``subscribe_raw``; they
are decoded and checked after the run, so a consumer's decoding does not land on the
service's GIL: a real consumer is another process). The phones are a separate process (this
file with ``--client``): it registers ``--phones`` devices over HTTP, opens one WebSocket
each, answers the server's pings, and sends utterances of realistic shop text with unique
ids. On the 2-core target the service and the client get one core each.

The service's per-device rate limit is raised for the bench (``rate_per_s`` = 1e6, and the
registration burst to the number of phones): the limiter is not what is measured.

- Throughput: every phone sends as fast as acks allow with at most ``--window`` utterances
  in flight; after ``--warmup`` s, ``utterances_per_s`` = AsrUtterance samples received on
  the bus during the next ``--steady`` s / that time (``acked_per_s`` is the client's view
  of the same window).
- Latency, in a second phase at a moderate ``--latency-rate`` (default 200 utterances/s
  over all phones, paced, not waiting for acks), so that it is latency and not queueing
  under saturation: ``latency_p50_ms`` / ``latency_p99_ms`` = bus receive time - the time
  the client sent the WebSocket message. The client puts its ``time.time_ns()`` just before
  the send into the utterance id; the subscriber compares it with ``time.time_ns()`` at
  receipt, the same machine clock, so no cross-process clock offset enters.
- Baseline: ``bus_latency_p50_ms`` / ``bus_latency_p99_ms`` = a raw Zenoh ``put`` of an
  encoded AsrUtterance of the same size, from the service's peer to the subscriber's peer
  (same link, same process), at the same rate, same run: what the bus alone costs.
- Bookkeeping from the service counters: ``accepted``, ``rejected`` (all reasons),
  ``duplicates``; ``lost`` = utterances the client sent and got a non-duplicate ack for that
  never arrived on the bus (must be 0). ``service_cpu_cores`` / ``client_cpu_cores`` = CPU
  time / wall time of each process over the whole client run, ``service_window_cpu_cores`` /
  ``client_window_cpu_cores`` over the steady window (about 1.0 = that process is CPU-bound;
  the service process's figure includes Zenoh's threads and the subscriber).

Bar (the issue): ``utterances_per_s`` >= 1000 and ``latency_p99_ms`` <= 10.

``--profile`` instead runs a short throughput-only load with cProfile on the service's event
loop thread and prints the top functions to stderr.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import io
import json
import os
import pstats
import random
import subprocess
import sys
import threading
import time
from collections import Counter
from typing import Any

import aiohttp
import msgspec
import numpy as np
import zenoh

from netrobot import codec, keys
from netrobot.bus.local import local_peers
from netrobot.bus.pubsub import RawSample, subscribe_raw
from netrobot.errors import SampleError
from netrobot.messages import AsrUtterance
from netrobot.phones.config import PhoneIngestConfig
from netrobot.phones.service import PhoneIngestService

SITE = "bench-asr"
CODE = "bench-enrol-code"
RAW_KEY = f"netrobot/{SITE}/bench/raw/probe"
TIME_DIGITS = 19
"""time.time_ns() has 19 digits until the year 2286."""

PHRASES = [
    "do you have a cheaper one",
    "how much is this camera",
    "can I see the one in the window",
    "does it come with a memory card",
    "is this lens compatible with my canon",
    "I am just looking thanks",
    "what is the battery life like",
    "could you show me how the zoom works",
    "is there a warranty on second hand cameras",
    "do you take card payments",
    "I would like something for travel photography",
    "let me think about it and come back later",
    "that one please",
    "have you got this in black",
    "can I trade in my old camera",
    "how long does it take to charge",
]


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def ms_stats(ns: list[int] | np.ndarray, prefix: str) -> dict[str, float | None]:
    if len(ns) == 0:
        return {f"{prefix}_p50_ms": None, f"{prefix}_p99_ms": None, f"{prefix}_max_ms": None}
    a = np.asarray(ns, dtype=np.float64) / 1e6
    return {f"{prefix}_p50_ms": round(float(np.percentile(a, 50)), 3),
            f"{prefix}_p99_ms": round(float(np.percentile(a, 99)), 3),
            f"{prefix}_max_ms": round(float(a.max()), 3)}


def sent_ns_of(uid: str) -> int:
    """The client's send time, the last dash-separated field of the id."""
    return int(uid.rsplit("-", 1)[1])


# -- the phones (the --client process) ------------------------------------------------------

_encode = msgspec.json.Encoder().encode
_decode = msgspec.json.Decoder().decode


class Phone:
    """One registered device on one WebSocket; acks and errors settle what it has in flight."""

    def __init__(self, index: int, ws: aiohttp.ClientWebSocketResponse, stats: ClientStats,
                 rng: random.Random) -> None:
        self.index = index
        self.ws = ws
        self.stats = stats
        self.rng = rng
        self.seq = 0
        self.pending: dict[str, int] = {}
        self.room = asyncio.Event()

    async def send(self, phase: str) -> None:
        self.seq += 1
        now_ms = time.time_ns() / 1e6
        text = PHRASES[(self.index + self.seq) % len(PHRASES)]
        t_ns = time.time_ns()
        uid = f"{phase}{self.index:03d}-{self.seq:08x}-{t_ns}"
        frame = _encode({
            "type": "utterance", "id": uid,
            "tap_start_ms": round(now_ms - 1500.0 - 1000.0 * self.rng.random(), 3),
            "tap_end_ms": round(now_ms - 250.0, 3), "text": text,
            "confidence": round(0.6 + 0.35 * self.rng.random(), 3),
            "alternatives": [text.replace(" one", " 1")], "language": "en-US"}).decode()
        self.pending[uid] = t_ns
        self.stats.sent[phase] += 1
        await self.ws.send_str(frame)

    async def read(self) -> None:
        """Acks, errors and pings until the socket closes."""
        async for msg in self.ws:
            if msg.type != aiohttp.WSMsgType.TEXT:
                continue
            now = time.time_ns()
            data = _decode(msg.data)
            kind = data.get("type")
            if kind == "ping":
                t1 = time.time_ns() / 1e6
                await self.ws.send_str(_encode({"type": "pong", "id": data["id"],
                                                "t0": data["t0"], "t1": t1,
                                                "t2": time.time_ns() / 1e6}).decode())
                self.stats.pongs += 1
                continue
            uid = data.get("id")
            sent = self.pending.pop(uid, None) if uid is not None else None
            if kind == "ack":
                if data.get("duplicate"):
                    self.stats.duplicate_acks += 1
                else:
                    self.stats.acked.append(uid)
                    if sent is not None and uid.startswith("L"):
                        self.stats.ack_rtt_ns.append(now - sent)
            else:
                self.stats.errors[str(data.get("reason"))] += 1
            self.room.set()

    async def flood(self, until: float, window: int) -> None:
        """Send while there is room in the window, until the monotonic deadline."""
        while time.monotonic() < until:
            while len(self.pending) >= window:
                self.room.clear()
                try:
                    await asyncio.wait_for(self.room.wait(), max(until - time.monotonic(), 0.001))
                except TimeoutError:
                    if time.monotonic() >= until:
                        return
            await self.send("T")


class ClientStats:
    def __init__(self) -> None:
        self.sent: Counter[str] = Counter()
        self.acked: list[str] = []
        self.errors: Counter[str] = Counter()
        self.duplicate_acks = 0
        self.pongs = 0
        self.ack_rtt_ns: list[int] = []


async def _drain(phones: list[Phone], timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(p.pending for p in phones):
            return 0
        await asyncio.sleep(0.01)
    return sum(len(p.pending) for p in phones)


async def run_client(args: argparse.Namespace) -> dict[str, Any]:
    stats = ClientStats()
    rng = random.Random(args.seed)
    cpu0, wall0 = time.process_time(), time.monotonic()
    connector = aiohttp.TCPConnector(limit=0)
    async with aiohttp.ClientSession(connector=connector) as http:
        tokens = []
        for i in range(args.phones):
            role = "shopkeeper" if i == 0 else "customer"
            body = {"device_id": f"bench-phone-{i}", "role": role,
                    "display_name": f"Bench {i}", "code": args.code,
                    "spot": [2.0, 0.6] if i == 0 else None}
            async with http.post(f"{args.url}/api/register", json=body) as r:
                data = await r.json()
                if r.status != 200:
                    raise SystemExit(f"registration of phone {i} failed: {r.status} {data}")
                tokens.append(data["token"])
        phones: list[Phone] = []
        for i, token in enumerate(tokens):
            ws = await http.ws_connect(f"{args.url}/api/ws?token={token}", autoping=True,
                                       max_msg_size=1 << 20)
            ping = _decode((await ws.receive()).data)  # at connect: the first clock sample
            assert ping["type"] == "ping", ping
            t1 = time.time_ns() / 1e6
            await ws.send_str(_encode({"type": "pong", "id": ping["id"], "t0": ping["t0"],
                                       "t1": t1, "t2": time.time_ns() / 1e6}).decode())
            phones.append(Phone(i, ws, stats, rng))
        readers = [asyncio.create_task(p.read()) for p in phones]
        await asyncio.sleep(0.2)  # the pongs are in: no utterance waits for a clock offset
        log(f"client: {len(phones)} phones connected; flooding for "
            f"{args.warmup:g} + {args.steady:g} s (window {args.window} per phone) ...")

        # -- phase 1: throughput
        start = time.monotonic()
        until = start + args.warmup + args.steady
        floods = [asyncio.create_task(p.flood(until, args.window)) for p in phones]
        await asyncio.sleep(max(start + args.warmup - time.monotonic(), 0))
        win_start, acked_start = time.time_ns(), len(stats.acked)
        cpu_w0 = time.process_time()
        await asyncio.sleep(max(until - time.monotonic(), 0))
        win_end, acked_end = time.time_ns(), len(stats.acked)
        cpu_w1 = time.process_time()
        await asyncio.gather(*floods)
        unacked = await _drain(phones, 10.0)
        window_s = (win_end - win_start) / 1e9
        log(f"client: {acked_end - acked_start} acks in the {window_s:.2f} s window "
            f"({(acked_end - acked_start) / window_s:.0f}/s), {unacked} unacked after drain")

        # -- phase 2: latency at a moderate, paced rate
        lat_start = lat_end = time.time_ns()
        if args.latency_s > 0:
            await asyncio.sleep(1.0)
            n = int(args.latency_rate * args.latency_s)
            log(f"client: latency phase, {n} utterances at {args.latency_rate:g}/s ...")
            t0 = time.monotonic()
            lat_start = time.time_ns()
            for k in range(n):
                delay = t0 + k / args.latency_rate - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
                await phones[k % len(phones)].send("L")
            lat_end = time.time_ns()
            unacked += await _drain(phones, 10.0)
        for p in phones:
            await p.ws.close()
        await asyncio.gather(*readers, return_exceptions=True)
    wall = time.monotonic() - wall0
    cpu = time.process_time() - cpu0
    lat_s = (lat_end - lat_start) / 1e9
    return {
        "sent": dict(stats.sent), "acked": stats.acked, "errors": dict(stats.errors),
        "duplicate_acks": stats.duplicate_acks, "unacked": unacked, "pongs": stats.pongs,
        "window_ns": [win_start, win_end], "acked_in_window": acked_end - acked_start,
        "latency_ns": [lat_start, lat_end],
        "latency_sent_per_s": round(stats.sent["L"] / lat_s, 1) if lat_s > 0 else None,
        "client_cpu_cores": round(cpu / wall, 3),
        "client_window_cpu_cores": round((cpu_w1 - cpu_w0) / window_s, 3),
        **ms_stats(stats.ack_rtt_ns, "ack_rtt"),
    }


def client_main(args: argparse.Namespace) -> None:
    result = asyncio.run(run_client(args))
    print(json.dumps(result), flush=True)


# -- the service side -------------------------------------------------------------------------

def raw_bus_latency(session: Any, received: list[RawSample], payload_size: int, rate: float,
                    duration_s: float) -> list[int]:
    """Raw puts of a payload of ``payload_size`` bytes carrying their send time."""
    template = codec.encode(AsrUtterance(
        stamp_ns=1, frame_id="world", source="bench-phone-1", seq=1,
        utterance_id="0" * TIME_DIGITS, device_id="bench-phone-1", speaker_role="customer",
        tap_start_ns=1, tap_end_ns=1, text="", confidence=0.8, language="en-US",
        alternatives=[], received_ns=1)).payload
    pad = max(payload_size - len(template), 0)
    template = template.replace(b'"text":""', b'"text":"' + b"x" * pad + b'"')
    marker = b'"' + b"0" * TIME_DIGITS + b'"'
    pub = session.declare_publisher(
        RAW_KEY, encoding=zenoh.Encoding(codec.encoding_for(AsrUtterance.schema_name)),
        congestion_control=zenoh.CongestionControl.BLOCK)  # as SamplePublisher
    time.sleep(0.3)  # let the subscriber match
    n = int(rate * duration_s)
    t0 = time.monotonic()
    for k in range(n):
        delay = t0 + k / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        t_ns = time.time_ns()
        pub.put(template.replace(marker, b'"' + str(t_ns).encode() + b'"', 1))
    time.sleep(0.3)
    pub.undeclare()
    lat = []
    for raw in received:
        sent = _decode(raw.payload)["utterance_id"]
        lat.append(raw.receive_ns - int(sent))
    return lat


class CpuSampler:
    """This process's CPU time (every thread: the event loop, Zenoh's, the subscriber's),
    sampled against the wall clock, to read the CPU used over the client's steady window."""

    def __init__(self, period_s: float = 0.05) -> None:
        self.samples: list[tuple[int, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)
        self._thread.start()

    def _run(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            self.samples.append((time.time_ns(), time.process_time()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def cores(self, start_ns: int, end_ns: int) -> float | None:
        inside = [s for s in self.samples if start_ns <= s[0] <= end_ns]
        if len(inside) < 2:
            return None
        (w0, c0), (w1, c1) = inside[0], inside[-1]
        return round((c1 - c0) / ((w1 - w0) / 1e9), 3)


def run_bench(args: argparse.Namespace) -> dict[str, Any]:
    config = PhoneIngestConfig(host="127.0.0.1", port=0, enrol_code=CODE, rate_per_s=1e6,
                               register_burst=max(10.0, args.phones + 5.0))
    bus: list[RawSample] = []
    raw: list[RawSample] = []
    profiler = cProfile.Profile() if args.profile else None
    result: dict[str, Any] = {"phones": args.phones, "window_per_phone": args.window}
    with local_peers(3, site=SITE) as (_hub, service_peer, viewer):
        subscribe_raw(viewer, keys.kind_expr("speech", "utterance", site=SITE), bus.append)
        subscribe_raw(viewer, RAW_KEY, raw.append)
        with PhoneIngestService(service_peer, config, site=SITE) as svc:
            loop = svc._loop
            assert loop is not None
            cmd = [sys.executable, os.path.abspath(__file__), "--client", "--url", svc.url,
                   "--code", CODE, "--phones", str(args.phones), "--window", str(args.window),
                   "--warmup", str(args.warmup), "--steady", str(args.steady),
                   "--latency-rate", str(args.latency_rate),
                   "--latency-s", str(0 if args.profile else args.latency_s),
                   "--seed", str(args.seed)]
            log(f"service at {svc.url}; starting the client process ...")
            if profiler is not None:
                loop.call_soon_threadsafe(profiler.enable)  # on the event loop's thread
            cpu0, wall0 = time.process_time(), time.monotonic()
            sampler = CpuSampler()
            proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=False,
                                  timeout=args.warmup + args.steady + args.latency_s + 120)
            cpu1, wall1 = time.process_time(), time.monotonic()
            sampler.stop()
            if profiler is not None:
                done = threading.Event()
                loop.call_soon_threadsafe(lambda: (profiler.disable(), done.set()))
                done.wait(5)
            if proc.returncode != 0 or not proc.stdout.strip():
                raise SystemExit(f"the client failed (exit {proc.returncode})")
            client = json.loads(proc.stdout.strip().splitlines()[-1])
            acked = set(client.pop("acked"))
            deadline = time.monotonic() + 5.0  # the last samples may still be on their way
            while len(bus) < len(acked) and time.monotonic() < deadline:
                time.sleep(0.05)
            counters = svc.counters.snapshot()
            result["service_cpu_cores"] = round((cpu1 - cpu0) / (wall1 - wall0), 3)
            seen: dict[str, int] = {}
            invalid = bus_dupes = 0
            sizes = []
            for sample in list(bus):
                try:
                    u = codec.decode(sample.wire, key=sample.key)
                except SampleError:
                    invalid += 1
                    continue
                if u.utterance_id in seen:
                    bus_dupes += 1
                seen[u.utterance_id] = sample.receive_ns
                sizes.append(len(sample.payload))
            raw_lat: list[int] = []
            if not args.profile and args.latency_s > 0:
                log(f"raw bus latency: {int(args.latency_rate * args.latency_s)} puts at "
                    f"{args.latency_rate:g}/s ...")
                raw_lat = raw_bus_latency(service_peer, raw, int(np.median(sizes)),
                                          args.latency_rate, args.latency_s)
    win_start, win_end = client["window_ns"]
    window_s = (win_end - win_start) / 1e9
    in_window = sum(1 for t in seen.values() if win_start <= t <= win_end)
    latency = [t - sent_ns_of(uid) for uid, t in seen.items() if uid.startswith("L")]
    rejected = sum(v for k, v in counters.items() if k.startswith("rejected."))
    result.update({
        "utterances_per_s": round(in_window / window_s, 1),
        "acked_per_s": round(client["acked_in_window"] / window_s, 1),
        "window_s": round(window_s, 3),
        **ms_stats(latency, "latency"),
        "latency_samples": len(latency),
        "latency_rate_per_s": client["latency_sent_per_s"],
        **ms_stats(raw_lat, "bus_latency"),
        "bus_latency_samples": len(raw_lat),
        "ack_rtt_p50_ms": client["ack_rtt_p50_ms"], "ack_rtt_p99_ms": client["ack_rtt_p99_ms"],
        "accepted": counters.get("accepted", 0), "rejected": rejected,
        "rejected_by_reason": {k.removeprefix("rejected."): v for k, v in counters.items()
                               if k.startswith("rejected.")},
        "duplicates": counters.get("duplicates", 0), "errors": counters.get("errors", 0),
        "sent": sum(client["sent"].values()), "acked": len(acked),
        "client_errors": client["errors"], "unacked": client["unacked"],
        "on_bus": len(seen), "bus_duplicates": bus_dupes, "invalid_on_bus": invalid,
        "lost": len(acked - seen.keys()),
        "payload_bytes": int(np.median(sizes)) if sizes else None,
        "service_window_cpu_cores": sampler.cores(win_start, win_end),
        "client_cpu_cores": client["client_cpu_cores"],
        "client_window_cpu_cores": client["client_window_cpu_cores"],
    })
    result["bar_met"] = bool(result["utterances_per_s"] >= 1000
                             and result["latency_p99_ms"] is not None
                             and result["latency_p99_ms"] <= 10)
    if profiler is not None:
        out = io.StringIO()
        st = pstats.Stats(profiler, stream=out).strip_dirs()
        st.sort_stats("tottime").print_stats(35)
        st.sort_stats("cumulative").print_stats(45)
        log(out.getvalue())
        result["profiled"] = True
    return result


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--phones", type=int, default=20)
    p.add_argument("--window", type=int, default=4, help="utterances in flight per phone")
    p.add_argument("--warmup", type=float, default=3.0, help="s before the steady window")
    p.add_argument("--steady", type=float, default=10.0, help="throughput window, s")
    p.add_argument("--latency-rate", type=float, default=200.0, help="utterances/s, all phones")
    p.add_argument("--latency-s", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--profile", action="store_true",
                   help="cProfile the service's event loop on a throughput-only run")
    p.add_argument("--client", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--url", help=argparse.SUPPRESS)
    p.add_argument("--code", default=CODE, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.client:
        client_main(args)
        return
    t0 = time.monotonic()
    result = run_bench(args)
    result["wall_s"] = round(time.monotonic() - t0, 1)
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
