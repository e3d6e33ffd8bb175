"""End-to-end latency benchmark: customer utterance on the bus -> robot action on the bus.

A small shopkeeper model is trained once (``simulate_to_mcap`` of ``--interactions``
camera-shop interactions into a temporary directory, then ``netrobot train``; or
``--model DIR`` reuses one). Then every service runs as its own process on loopback, each
connected with explicit endpoints (this process's peer listens on a free ``tcp/127.0.0.1``
port, every child listens on its own free port and connects to it; no multicast):

* ``netrobot behave --model M`` (the decision loop being measured),
* ``netrobot segments --model M`` and ``netrobot formations --model M`` (what ``behave``
  needs beside it in a shop; ``--only-behave`` leaves them out),
* an echo process (this file with ``--echo``): raw Zenoh, a subscriber that re-publishes
  every ``ping`` sample on ``pong``.

This process plays the shop: ``perception/track`` samples at 10 Hz for a shopkeeper and a
customer, standing at the model's stop locations (``BehaviourService`` opens an interaction
for a customer track and answers only customer utterances it can give to one), and, paced
at ``--rate``, customer ``speech/utterance`` samples (``AsrUtterance``, realistic shop text,
``speaker_role`` customer, ``track_id`` the customer's). Every ``--per-customer`` utterances
the customer leaves (a ``lost`` track) and a new one arrives, so an interaction's history
stays as long as a real one (the service scores the whole history per utterance).

- ``e2e_p50_ms`` / ``e2e_p99_ms``: receive time of the ``RobotAction`` on
  ``behaviour/action/<robot>`` - the time just before the utterance's ``put``, both
  ``time.perf_counter_ns()`` of this process. An action is matched to its utterance through
  ``in_reply_to`` -> the ``CustomerAction`` (``behaviour/customer_action``) with that
  ``action_id``, whose ``stamp_ns`` is the utterance's (unique per utterance).
- ``raw_rtt_p50_ms`` / ``raw_rtt_p99_ms``: ``ping`` put -> ``pong`` received through the
  echo process, a payload of the utterance's size, paced at the same rate, interleaved half
  a period after each utterance (same run, same links, same load).
- ``ratio_p99`` = ``e2e_p99_ms / raw_rtt_p99_ms``. Bar (issue 7): ``ratio_p99`` <= 3.
- Counts: ``samples`` sent, ``actions`` matched, ``lost`` (utterances without an action),
  ``pings``/``pongs``, the behaviour service's health counters (``errors``, ``dropped``,
  ``speech_without_customer``), and ``behave_cpu_cores`` (its CPU time / wall time over the
  measured phase).

``--profile`` instead drives a ``BehaviourService`` in this process, calling its handlers
directly (no bus wait), and reports the per-utterance handler time against the interaction's
history length plus the top functions (cProfile) on stderr: where the decision loop's time
goes.

The last stdout line is one JSON object; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import math
import os
import pstats
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import msgspec

SITE = "bench-latency"
ROBOT = "robot-1"
PING_KEY = f"netrobot/{SITE}/bench/raw/ping"
PONG_KEY = f"netrobot/{SITE}/bench/raw/pong"
SHOPKEEPER_TID = 1

PHRASES = [
    "hello can you show me a camera",
    "how much is this camera",
    "do you have a cheaper one",
    "what is the battery life like",
    "how many megapixels does it have",
    "is it good for travel",
    "does it have optical zoom",
    "what colours does it come in",
    "how heavy is it",
    "can I see the other one",
    "I am just looking thanks",
    "that one please",
]


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def ms_stats(ns: list[int], prefix: str) -> dict[str, float | None]:
    import numpy as np

    if not ns:
        return {f"{prefix}_p50_ms": None, f"{prefix}_p99_ms": None, f"{prefix}_max_ms": None}
    a = np.asarray(ns, dtype=np.float64) / 1e6
    return {f"{prefix}_p50_ms": round(float(np.percentile(a, 50)), 3),
            f"{prefix}_p99_ms": round(float(np.percentile(a, 99)), 3),
            f"{prefix}_max_ms": round(float(a.max()), 3)}


# -- the echo process (--echo): raw zenoh only -----------------------------------------------
def run_echo(connect: str, listen: str) -> None:
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    conf.insert_json5("listen/endpoints", json.dumps([listen]))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(conf) as session:
        pong = session.declare_publisher(PONG_KEY, express=False)
        sub = session.declare_subscriber(PING_KEY, lambda s: pong.put(s.payload.to_bytes()))
        stop.wait()
        sub.undeclare()
        pong.undeclare()


# -- training ----------------------------------------------------------------------------------
def train_model(tmp: Path, interactions: int, predictor: str) -> Path:
    from netrobot.sim.batch import simulate_to_mcap
    from netrobot.sim.scenario import load_scenario

    t0 = time.perf_counter()
    recording = simulate_to_mcap(load_scenario("camera-shop"), tmp / "train.mcap",
                                 interactions=interactions, seed=11, progress=False).paths
    log(f"simulated {interactions} interactions in {time.perf_counter() - t0:.1f} s")
    t1 = time.perf_counter()
    model_dir = tmp / "model"
    subprocess.run([_netrobot(), "train", *map(str, recording), "-o", str(model_dir),
                    "--predictor", predictor, "--no-progress"], check=True,
                   stdout=subprocess.DEVNULL)
    log(f"trained {predictor} model in {time.perf_counter() - t1:.1f} s -> {model_dir}")
    return model_dir


def _netrobot() -> str:
    exe = Path(sys.executable).with_name("netrobot")
    return str(exe) if exe.exists() else (shutil.which("netrobot") or "netrobot")


def shop_positions(model_dir: Path) -> tuple[tuple[float, float], tuple[float, float]]:
    """(customer, shopkeeper) standing places: the model's first customer stop and the
    shopkeeper stop nearest it."""
    from netrobot.learning.model import ShopkeeperModel

    stops = ShopkeeperModel.load(model_dir).stops
    if stops is None or "customer" not in stops.centres_:
        return (4.0, 3.0), (5.0, 3.0)
    names = stops.names_["customer"]
    i = next((k for k, n in enumerate(names) if n != "NONE"), 0)
    cx, cy = map(float, stops.centres_["customer"][i])
    sk = stops.centres_.get("shopkeeper")
    if sk is None or not len(sk):
        return (cx, cy), (cx + 1.0, cy)
    j = min(range(len(sk)), key=lambda k: math.hypot(sk[k][0] - cx, sk[k][1] - cy))
    return (cx, cy), (float(sk[j][0]), float(sk[j][1]))


# -- processes ---------------------------------------------------------------------------------
class Children:
    def __init__(self) -> None:
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self.procs[name] = proc
        threading.Thread(target=self._drain, args=(name, proc), daemon=True).start()
        return proc

    def _drain(self, name: str, proc: subprocess.Popen[bytes]) -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            text = line.decode(errors="replace").rstrip()
            if text:
                log(f"[{name}] {text}")

    def check(self) -> None:
        dead = {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}
        if dead:
            raise SystemExit(f"child processes exited early: {dead}")

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# -- the shop this process plays ---------------------------------------------------------------
class Shop:
    def __init__(self, session: Any, customer_xy: tuple[float, float],
                 shopkeeper_xy: tuple[float, float]) -> None:
        from netrobot import keys
        from netrobot.bus.pubsub import SamplePublisher
        from netrobot.messages import AsrUtterance, PersonTrack

        self._PersonTrack, self._AsrUtterance = PersonTrack, AsrUtterance
        self.session, self.keys, self.SamplePublisher = session, keys, SamplePublisher
        self.customer_xy, self.shopkeeper_xy = customer_xy, shopkeeper_xy
        self.customer_tid = 100
        self._track_pubs: dict[int, Any] = {}
        self._lock = threading.Lock()
        self.speech = SamplePublisher(
            session, keys.key("speech", "utterance", "phone-customer", site=SITE),
            AsrUtterance.schema_name, source="bench-phones")
        self.n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._tracks, name="tracks", daemon=True)

    def _track_pub(self, tid: int) -> Any:
        pub = self._track_pubs.get(tid)
        if pub is None:
            pub = self._track_pubs[tid] = self.SamplePublisher(
                self.session, self.keys.key("perception", "track", tid, site=SITE),
                self._PersonTrack.schema_name, source="bench-tracker")
        return pub

    def _track(self, tid: int, xy: tuple[float, float], role: str, state: str = "confirmed",
               facing: float = 0.0) -> None:
        self._track_pub(tid).put(self._PersonTrack(
            stamp_ns=time.time_ns(), frame_id="world", source="bench-tracker", seq=0,
            track_id=tid, x=xy[0], y=xy[1], vx=0.0, vy=0.0, speed=0.0, motion_angle_rad=0.0,
            height_m=1.7, state=state, facing_angle_rad=facing, role=role))  # type: ignore

    def frame(self) -> None:
        cx, cy = self.customer_xy
        sx, sy = self.shopkeeper_xy
        with self._lock:
            self._track(SHOPKEEPER_TID, self.shopkeeper_xy, "shopkeeper",
                        facing=math.atan2(cy - sy, cx - sx))
            self._track(self.customer_tid, self.customer_xy, "customer",
                        facing=math.atan2(sy - cy, sx - cx))

    def _tracks(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.frame()
            next_t += 0.1
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def start(self) -> None:
        self.frame()
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def new_customer(self) -> None:
        """The customer leaves (a lost track) and another one steps up."""
        with self._lock:
            self._track(self.customer_tid, self.customer_xy, "customer", state="lost")
            self.customer_tid += 1
        self.frame()

    def utterance(self, stamp_ns: int) -> Any:
        self.n += 1
        return self._AsrUtterance(
            stamp_ns=stamp_ns, frame_id="world", source="bench-phones", seq=0,
            utterance_id=f"u{self.n}", device_id="phone-customer", speaker_role="customer",
            tap_start_ns=stamp_ns - 1_500_000_000, tap_end_ns=stamp_ns - 300_000_000,
            text=PHRASES[self.n % len(PHRASES)], confidence=0.9, language="en-US",
            track_id=self.customer_tid)


# -- the measured run --------------------------------------------------------------------------
def run(args: argparse.Namespace) -> dict[str, Any]:
    from netrobot import codec, keys
    from netrobot.bus.local import free_port, loopback_endpoint, wait_connected
    from netrobot.bus.pubsub import subscribe_samples
    from netrobot.bus.session import SessionSettings, open_session
    from netrobot.messages import CustomerAction, RobotAction, ServiceHealth
    from netrobot.shop.site import load_site, write_site

    wall0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="netrobot-latency-"))
    children = Children()
    try:
        model_dir = args.model or train_model(tmp, args.interactions, args.predictor)
        customer_xy, shopkeeper_xy = shop_positions(model_dir)
        hub = loopback_endpoint()
        settings = SessionSettings(listen=(hub,), site=SITE)
        site_file = write_site(msgspec.structs.replace(load_site("camera-shop"), name=SITE),
                               tmp / "site.yaml")

        def net(extra: list[str]) -> list[str]:
            return [*extra, "-e", hub, "-l", f"tcp/127.0.0.1:{free_port()}",
                    "--site", str(site_file)]

        nr = _netrobot()
        with open_session(settings) as session:
            behave = children.start("behave", net(
                [nr, "behave", "--model", str(model_dir), "--robot-id", ROBOT]))
            services = 1
            if not args.only_behave:
                children.start("segments", net([nr, "segments", "--model", str(model_dir)]))
                children.start("formations", net([nr, "formations", "--model", str(model_dir)]))
                services += 2
            children.start("echo", [sys.executable, __file__, "--echo", "-e", hub, "-l",
                                    f"tcp/127.0.0.1:{free_port()}"])
            wait_connected(session, services + 1, timeout=30)
            log(f"{services} service process(es) and the echo process connected to {hub}")

            # receive side: timestamps first, decoding after the run
            received: list[tuple[int, bytes, str, str]] = []
            pongs: dict[int, int] = {}
            health: dict[str, ServiceHealth] = {}

            def on_reply(sample: Any) -> None:
                t = time.perf_counter_ns()
                received.append((t, sample.payload.to_bytes(), str(sample.encoding),
                                 str(sample.key_expr)))

            def on_pong(sample: Any) -> None:
                t = time.perf_counter_ns()
                pongs[int.from_bytes(sample.payload.to_bytes()[:8], "little")] = t

            subs = [
                session.declare_subscriber(keys.key("behaviour", "action", ROBOT, site=SITE),
                                           on_reply),
                session.declare_subscriber(keys.kind_expr("behaviour", "customer_action",
                                                          site=SITE), on_reply),
                session.declare_subscriber(PONG_KEY, on_pong),
                subscribe_samples(session, keys.kind_expr("system", "health", site=SITE),
                                  lambda k, s: health.__setitem__(s.service, s)),
            ]
            ping = session.declare_publisher(PING_KEY)
            shop = Shop(session, customer_xy, shopkeeper_xy)
            shop.start()
            for pub in (shop.speech, shop._track_pub(SHOPKEEPER_TID)):
                if not pub.wait_for_subscribers(30):
                    raise SystemExit(f"nobody subscribes {pub.key}")
            deadline = time.monotonic() + 30
            while not _matching(ping):
                if time.monotonic() > deadline:
                    raise SystemExit("the echo process never subscribed")
                time.sleep(0.01)
            time.sleep(0.5)  # a few track frames: the customer's interaction is open
            children.check()

            payload_size = len(codec.encode(shop.utterance(time.time_ns())).payload)
            sent: dict[int, int] = {}  # utterance stamp_ns -> perf_counter_ns before put
            pinged: dict[int, int] = {}
            period = 1.0 / args.rate

            def actions_so_far() -> int:
                return sum(1 for r in received if r[3].endswith(f"/action/{ROBOT}"))

            # warm-up: the first predictions pay for imports and caches
            for _ in range(args.warmup):
                shop.speech.put(shop.utterance(time.time_ns()))
                time.sleep(period)
            deadline = time.monotonic() + 30
            while actions_so_far() < args.warmup and time.monotonic() < deadline:
                time.sleep(0.05)
            if actions_so_far() < args.warmup:
                raise SystemExit(f"warm-up: {actions_so_far()} of {args.warmup} robot actions")
            log(f"warm-up: {args.warmup} utterances answered; measuring {args.samples} "
                f"at {args.rate:g}/s, a new customer every {args.per_customer}")
            shop.new_customer()
            time.sleep(period)
            received.clear()

            cpu0, t_cpu0 = cpu_s(behave.pid), time.perf_counter()
            start = time.perf_counter() + period
            slot, n, since_new = 0, 0, 0
            while n < args.samples:
                slot_t = start + slot * period
                _sleep_until(slot_t)
                if since_new == args.per_customer:
                    shop.new_customer()  # this slot: the new track gets there first
                    since_new = 0
                else:
                    stamp = time.time_ns()
                    utt = shop.utterance(stamp)
                    sent[stamp] = time.perf_counter_ns()
                    shop.speech.put(utt)
                    n += 1
                    since_new += 1
                _sleep_until(slot_t + period / 2)
                body = slot.to_bytes(8, "little") + b"x" * max(0, payload_size - 8)
                pinged[slot] = time.perf_counter_ns()
                ping.put(body)
                slot += 1
                if slot % 50 == 0:
                    log(f"  {n}/{args.samples} utterances, {actions_so_far()} actions")
            t_sent = time.perf_counter()
            deadline = time.monotonic() + 5
            while actions_so_far() < n and time.monotonic() < deadline:
                time.sleep(0.05)
            behave_cpu = (cpu_s(behave.pid) - cpu0) / (t_sent - t_cpu0)
            time.sleep(1.2)  # one more health period
            shop.stop()
            children.check()
            for sub in subs:
                sub.undeclare()
            ping.undeclare()
            snapshot = list(received)
        children.stop()

        stamp_of: dict[str, int] = {}
        replies: list[tuple[int, RobotAction]] = []
        bad = 0
        for t, payload, encoding, _key in snapshot:
            sample = codec.decode(codec.Wire(payload, encoding))
            if isinstance(sample, CustomerAction):
                stamp_of[sample.action_id] = sample.stamp_ns
            elif isinstance(sample, RobotAction):
                replies.append((t, sample))
            else:
                bad += 1
        e2e: list[int] = []
        unmatched = 0
        for t, action in replies:
            stamp = stamp_of.get(action.in_reply_to or "")
            if stamp is None or stamp not in sent:
                unmatched += 1
                continue
            if stamp != action.stamp_ns:
                unmatched += 1
                continue
            e2e.append(t - sent[stamp])
        rtt = [pongs[s] - t for s, t in pinged.items() if s in pongs]
        out: dict[str, Any] = {}
        out.update(ms_stats(e2e, "e2e"))
        out.update(ms_stats(rtt, "raw_rtt"))
        out["ratio_p99"] = (round(out["e2e_p99_ms"] / out["raw_rtt_p99_ms"], 2)
                            if e2e and rtt and out["raw_rtt_p99_ms"] else None)
        counters = health["behaviour"].counters if "behaviour" in health else {}
        out.update({
            "bar_ratio_p99": 3.0,
            "samples": n,
            "actions": len(e2e),
            "lost": n - len(e2e),
            "unmatched_actions": unmatched,
            "pings": len(pinged),
            "pongs": len(rtt),
            "rate_per_s": args.rate,
            "per_customer": args.per_customer,
            "payload_bytes": payload_size,
            "services": ["behave"] + ([] if args.only_behave else ["segments", "formations"]),
            "behave_cpu_cores": round(behave_cpu, 3),
            "behave_errors": counters.get("errors", 0),
            "behave_dropped": counters.get("dropped", 0),
            "speech_without_customer": counters.get("speech_without_customer", 0),
            "behave_interactions": counters.get("interactions", 0),
            "wall_s": round(time.perf_counter() - wall0, 1),
        })
        return out
    finally:
        children.stop()
        shutil.rmtree(tmp, ignore_errors=True)


def _matching(pub: Any) -> bool:
    status = pub.matching_status
    return bool(getattr(status, "matching", status))


def _sleep_until(t: float) -> None:
    delay = t - time.perf_counter()
    if delay > 0:
        time.sleep(delay)


# -- --profile: where the decision loop's time goes -------------------------------------------
def profile(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from netrobot import keys
    from netrobot.bus.local import local_peers
    from netrobot.learning.features import TrialHistory
    from netrobot.learning.model import ShopkeeperModel
    from netrobot.learning.services import BehaviourService
    from netrobot.shop.site import load_site

    tmp = Path(tempfile.mkdtemp(prefix="netrobot-latency-"))
    try:
        model_dir = args.model or train_model(tmp, args.interactions, args.predictor)
        model = ShopkeeperModel.load(model_dir)
        customer_xy, shopkeeper_xy = shop_positions(model_dir)
        with local_peers(1, site=SITE) as (session,):
            service = BehaviourService(session, model, robot_id=ROBOT, site=SITE,
                                       products=load_site().product_positions())
            shop = Shop(session, customer_xy, shopkeeper_xy)
            track_key = keys.key("perception", "track", 1, site=SITE)
            utt_key = keys.key("speech", "utterance", "phone-customer", site=SITE)

            def see_tracks() -> None:
                now = time.time_ns()
                for tid, xy, role in ((SHOPKEEPER_TID, shopkeeper_xy, "shopkeeper"),
                                      (shop.customer_tid, customer_xy, "customer")):
                    service._on_track(track_key, shop._PersonTrack(
                        stamp_ns=now, frame_id="world", source="p", seq=0, track_id=tid,
                        x=xy[0], y=xy[1], vx=0.0, vy=0.0, speed=0.0, motion_angle_rad=0.0,
                        height_m=1.7, state="confirmed", role=role))

            by_len: dict[int, list[float]] = {}
            prof = cProfile.Profile()
            history = args.profile_history
            for k in range(2 * args.samples):  # first half timed, second half profiled
                inter = service._interactions.get(shop.customer_tid)
                if inter is not None and len(inter.history) >= history:
                    shop.customer_tid += 1
                see_tracks()
                length = len(service._interactions[shop.customer_tid].history)
                utt = shop.utterance(time.time_ns())
                profiled = k >= args.samples
                t0 = time.perf_counter()
                if profiled:
                    prof.enable()
                service._on_utterance(utt_key, utt)
                if profiled:
                    prof.disable()
                else:
                    by_len.setdefault(length, []).append((time.perf_counter() - t0) * 1e3)
            # the same rows through the model's online path: one TrialHistory per
            # interaction, updated after each turn (O(1) in the history's length)
            online: list[float] = []
            batch_same: list[bool] = []
            for inter in service._interactions.values():
                th = TrialHistory()
                for i, row in enumerate(inter.history):
                    t0 = time.perf_counter()
                    p_online = model.predict_next(th, row)
                    online.append((time.perf_counter() - t0) * 1e3)
                    th.update(row)
                    if i < 3:
                        p_batch = model.predict_trial(inter.history[:i + 1])[-1]
                        batch_same.append(p_batch == p_online)
            for pub in service._publishers.values():
                pub.undeclare()
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(25)
        log(s.getvalue())
        curve = {str(k): round(float(np.median(v)), 3) for k, v in sorted(by_len.items())}
        everything = [x for v in by_len.values() for x in v]
        return {"mode": "profile", "handler_p50_ms": round(float(np.median(everything)), 3),
                "handler_p99_ms": round(float(np.percentile(everything, 99)), 3),
                "handler_ms_by_history_len": curve, "samples": len(everything),
                "predict_next_p50_ms": round(float(np.median(online)), 3) if online else None,
                "predict_next_p99_ms": (round(float(np.percentile(online, 99)), 3)
                                        if online else None),
                "predict_next_rows": len(online),
                "predict_next_equals_batch": all(batch_same) if batch_same else None}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--samples", type=int, default=300, help="Measured utterances (>= 200).")
    p.add_argument("--rate", type=float, default=10.0, help="Utterances (and pings) per s.")
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--per-customer", type=int, default=10,
                   help="Utterances per customer before the next one steps up.")
    p.add_argument("--interactions", type=int, default=6, help="Simulated for training.")
    p.add_argument("--predictor", default="improved",
                   choices=("improved", "faithful", "majority"))
    p.add_argument("--model", type=Path, help="Reuse a trained model directory.")
    p.add_argument("--only-behave", action="store_true",
                   help="Run only 'netrobot behave' (not segments/formations).")
    p.add_argument("--profile", action="store_true",
                   help="Profile the behaviour service's per-utterance work in-process.")
    p.add_argument("--profile-history", type=int, default=40,
                   help="--profile: longest interaction history before a new customer.")
    p.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("-e", "--connect", help=argparse.SUPPRESS)
    p.add_argument("-l", "--listen", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.echo:
        run_echo(args.connect, args.listen)
        return
    with contextlib.suppress(KeyboardInterrupt):
        result = profile(args) if args.profile else run(args)
        print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
