"""One sample against the shop: issue 23's attacks, each beside the same run without it.

Runs against any checkout, so the same attacks give the "before" and "after" of issue 23::

    python bench/attacks.py                                  # this checkout
    git archive main | tar -x -C /tmp/main                   # another one
    PYTHONPATH=/tmp/main/src python bench/attacks.py

Every attack is one or a few samples on real in-process Zenoh peers (the identity attacks on
a secured site: site CA, mutual TLS, passwords, the rendered ACL, the router as a process):

- ``recorder``: a track stamped 2^64 ns, a depth frame stamped in 2065, then 200 marker
  samples: markers recorded (baseline: the same run without the bad sample), the recorder's
  health status and invalid counts, whether its writer thread lives.
- ``services``: a replayed shop (2 simulated interactions at 25x) into segmentation,
  formation and behaviour, one track stamped 2^63 - 1 or in 2065 mid-replay: their outputs
  (baseline: the clean replay).
- ``robot``: an action stamped 2^63 - 1 or in 2065, then 5 real actions: how many the robot
  takes (baseline: 5).
- ``nonsense``: schema-valid nonsense into the recorder: how each is recorded (``valid`` or
  the invalid channel's reason).
- ``identity``: the robot host declaring ``recorder/central`` and its health, the sensors
  host putting on the tracker's and another sensor's keys: what got through.
- ``phone``: a phone whose pongs claim its clock is 40 years slow or 30 years fast: the year
  of what reached the bus, or that nothing did.

The last stdout line is one JSON object with every figure.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import msgspec
import numpy as np

from netrobot import codec, keys
from netrobot import messages as m
from netrobot.bus.local import free_port, local_peers
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.reader import read_messages
from netrobot.recording.recorder import Recorder, RecorderConfig

SITE = "attacks"
YEAR_2065_NS = 3_000_000_000 * 10**9
YEAR_MS = 365.25 * 86_400_000
NOW_NS = time.time_ns()
HEADER = {"stamp_ns": NOW_NS, "frame_id": "world", "source": "attacker", "seq": 0}

try:  # this checkout's services judge stamps by a clock of their own
    from netrobot.clock import ServiceClock
except ImportError:  # an older checkout: there is none
    ServiceClock = None  # type: ignore[assignment,misc]


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _wait(condition, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def _put(session, key: str, body: dict, schema: str, attachment: bytes | None = None,
         payload: bytes | None = None, encoding: str | None = None) -> None:
    data = msgspec.json.encode(body)
    if attachment is None and payload is None:
        session.put(key, data, encoding=encoding or codec.encoding_for(schema))
    else:
        session.put(key, payload, encoding=encoding or codec.encoding_for(schema),
                    attachment=attachment)


def _track(**changes) -> dict:
    return {**HEADER, "track_id": 7, "x": 1.0, "y": 2.0, "vx": 0.0, "vy": 0.0, "speed": 0.0,
            "motion_angle_rad": 0.0, "height_m": 1.7, "state": "confirmed", **changes}


def _depth_header(**changes) -> dict:
    return {**HEADER, "width": 8, "height": 8, **changes}


def _utterance(**changes) -> dict:
    return {**HEADER, "utterance_id": "u-1", "device_id": "phone-1", "speaker_role": "customer",
            "tap_start_ns": NOW_NS - 10**9, "tap_end_ns": NOW_NS, "text": "how much is it",
            "confidence": 0.8, "language": "en-US", **changes}


# -- the recorder -----------------------------------------------------------------------------
def _markers(session, n: int) -> None:
    pub = SamplePublisher(session, keys.key("robot", "state", "marker", site=SITE),
                          m.RobotState.schema_name, source="marker")
    pub.wait_for_subscribers()
    for _ in range(n):
        pub.put(m.RobotState(**{**HEADER, "stamp_ns": 0}, robot_id="marker", x=0.0, y=0.0,
                             theta_rad=0.0, speaking=False, moving=False))
        time.sleep(0.001)


def recorder_attack(tmp: Path, poison: str | None) -> dict:
    with local_peers(2, site=SITE) as (rec_peer, pub_peer):
        recorder = Recorder(rec_peer, RecorderConfig(output=tmp / f"rec-{poison}.mcap",
                                                     key_exprs=(keys.site_root(SITE),)),
                            site=SITE)
        with recorder:
            _markers(pub_peer, 1)
            if poison == "track stamped 2^64":
                _put(pub_peer, keys.key("perception", "track", 7, site=SITE),
                     _track(stamp_ns=2**64), m.PersonTrack.schema_name)
            elif poison == "depth frame stamped 2065":
                _put(pub_peer, keys.key("perception", "depth", "k1", site=SITE), {},
                     codec.DEPTH_SCHEMA, payload=bytes(128),
                     attachment=msgspec.json.encode(_depth_header(stamp_ns=YEAR_2065_NS)))
            time.sleep(0.2)
            _markers(pub_peer, 200)
            time.sleep(1.5)
            status = recorder.status()[0]
            alive = recorder._thread is not None and recorder._thread.is_alive()
            dropped = recorder.counters["dropped"]
            refused = {k: v for k, v in recorder.counters.snapshot().items()
                       if k.startswith("invalid.")}
        markers = sum(1 for msg in read_messages(recorder.writer.paths)
                      if msg.topic.endswith("/robot/state/marker"))
    return {"markers_recorded": markers - 1, "of": 200, "health": status,
            "health_counts": refused, "writer_alive": alive, "dropped_counted": dropped}


# -- the learning services ------------------------------------------------------------------
def services_attack(replay: list[Path], poison: str | None) -> dict:
    from netrobot.learning.services import BehaviourService, FormationService, SegmentationService
    from netrobot.shop.site import load_site

    first = next(msg for msg in read_messages(replay, topics=["netrobot/*/truth/track/*"]))
    site = keys.parse(first.topic).site
    kwargs = {"track_kind": "truth", "site": load_site(site)}
    if ServiceClock is not None:  # follow the replay's timeline, as a replay is run
        kwargs["clock"] = ServiceClock(speed=25.0)
    with local_peers(2, site=site) as (player_peer, service_peer):
        services = [SegmentationService(service_peer, None, **kwargs),
                    FormationService(service_peer, None, **kwargs),
                    BehaviourService(service_peer, None, **kwargs)]
        for s in services:
            s.start()
        try:
            time.sleep(0.5)

            def inject() -> None:
                _wait(lambda: services[0].counters["received"] > 20)
                stamp = 2**63 - 1 if poison == "track stamped 2^63-1" else YEAR_2065_NS
                body = msgspec.to_builtins(codec.decode_json(first.data, first.schema_name))
                _put(player_peer, first.topic, {**body, "stamp_ns": stamp},
                     m.PersonTrack.schema_name)

            injector = threading.Thread(target=inject) if poison else None
            if injector:
                injector.start()
            Player(player_peer, replay, PlayOptions(rate=25.0)).run()
            if injector:
                injector.join()
            time.sleep(1.0)
        finally:
            for s in services:
                s.stop()
    seg, form, behave = services
    return {"segments": seg.counters["segments_published"],
            "formations": form.counters["formations_published"],
            "customer_actions": sum(v for k, v in behave.counters.snapshot().items()
                                    if k.startswith("customer_actions."))}


# -- the robot --------------------------------------------------------------------------------
def robot_attack(poison: str | None) -> dict:
    from netrobot.robot.client import RobotClient, RobotController
    from netrobot.shop.site import load_site

    controller = RobotController.from_site(load_site("camera-shop"), robot_id="robot")
    with local_peers(2, site=SITE) as (robot_peer, peer), \
            RobotClient(robot_peer, controller, site=SITE) as client:
        key = keys.key("behaviour", "action", "robot", site=SITE)
        pub = SamplePublisher(peer, key, m.RobotAction.schema_name, source="behaviour")
        pub.wait_for_subscribers()

        def action(n: int, **changes) -> dict:
            return {**HEADER, "action_id": f"a{n}", "robot_id": "robot",
                    "target_formation": "waiting", "target_location": None,
                    "model_version": "v", **changes}

        if poison:
            stamp = 2**63 - 1 if poison == "action stamped 2^63-1" else YEAR_2065_NS
            _put(peer, key, action(0, stamp_ns=stamp), m.RobotAction.schema_name)
            time.sleep(0.3)
        taken_before = client.counters["actions"]
        for n in range(1, 6):
            pub.put(m.RobotAction(**{**action(n), "stamp_ns": 0}))
            time.sleep(0.2)
        time.sleep(0.3)
        last = client.last_status.action_id if client.last_status else None
        return {"real_actions_taken": client.counters["actions"] - taken_before, "of": 5,
                "acting_on": last}


# -- schema-valid nonsense ------------------------------------------------------------------
def nonsense_attack(tmp: Path) -> dict:
    track_key = keys.key("perception", "track", 7, site=SITE)
    depth_key = keys.key("perception", "depth", "k1", site=SITE)
    utt_key = keys.key("speech", "utterance", "phone-1", site=SITE)
    state = {**HEADER, "robot_id": "r", "x": 0.0, "y": 0.0, "theta_rad": 0.0,
             "speaking": False, "moving": False}
    raw = codec.DEPTH_SCHEMA
    cases = {
        "600 RobotStates on a track key": [(track_key, state, m.RobotState.schema_name, None,
                                            None)] * 600,
        "x = 1e308": [(track_key, _track(x=1e308), m.PersonTrack.schema_name, None, None)],
        "x = -1e308": [(track_key, _track(x=-1e308), m.PersonTrack.schema_name, None, None)],
        "track id 2^70": [(track_key, _track(track_id=2**70), m.PersonTrack.schema_name, None,
                           None)],
        "2x2 depth frame": [(depth_key, _depth_header(width=2, height=2), raw, bytes(8), None)],
        "depth under an unknown encoding string": [
            (depth_key, _depth_header(), raw, bytes(128), "text/plain;netrobot.DepthFrame")],
        "key ending in a newline": [(track_key + "\n", _track(), m.PersonTrack.schema_name,
                                     None, None)],
        "language ending in a newline": [(utt_key, _utterance(language="en-US\n"),
                                          m.AsrUtterance.schema_name, None, None)],
    }
    with local_peers(2, site=SITE) as (rec_peer, pub_peer):
        recorder = Recorder(rec_peer, RecorderConfig(output=tmp / "nonsense.mcap",
                                                     key_exprs=(keys.site_root(SITE),)),
                            site=SITE)
        order = []
        with recorder:
            _markers(pub_peer, 1)
            for name, samples in cases.items():
                for key, body, schema, pixels, encoding in samples:
                    if pixels is None:
                        _put(pub_peer, key, body, schema, encoding=encoding)
                    else:
                        _put(pub_peer, key, body, schema, payload=pixels, encoding=encoding,
                             attachment=msgspec.json.encode(body))
                    order.append(name)
            time.sleep(1.5)
        recorded = [msg for msg in read_messages(recorder.writer.paths, include_invalid=True)
                    if "/robot/state/marker" not in msg.topic
                    and "/system/health/" not in msg.topic]
    out: dict[str, dict[str, int]] = {}
    for name, msg in zip(order, recorded, strict=False):
        how = out.setdefault(name, {})
        reason = msg.invalid_reason or "valid"
        how[reason] = how.get(reason, 0) + 1
    for name in cases:
        out.setdefault(name, {"not recorded": len(cases[name])})
    return out


# -- identity on a secured site ---------------------------------------------------------------
def identity_attack(tmp: Path) -> dict:
    from click.testing import CliRunner

    from netrobot.bus.session import SessionSettings, open_session
    from netrobot.cli import cli
    from netrobot.cli.live import live_services
    from netrobot.deploy.commands import service_argv
    from netrobot.deploy.probe import probe_unauthorised
    from netrobot.deploy.topology import Topology, check

    try:
        import netrobot.deploy.manifest  # noqa: F401  # put rights follow the services
        acl = {"sensors": {"subscribe": ["perception/**"]},
               "robot": {"subscribe": ["behaviour/action/robot-1"]}}
    except ImportError:  # an older checkout: put rights as its deploy/shop.yaml gives them
        acl = {"sensors": {"put": ["perception/**"], "subscribe": ["perception/**"]},
               "robot": {"put": ["robot/state/robot-1"],
                         "subscribe": ["behaviour/action/robot-1"]}}
    port = free_port()
    topology = check(msgspec.convert({
        "site": SITE, "router": "hub",
        "security": {"tls": True, "auth": True, "certs_dir": str(tmp / "certs"),
                     "secrets_dir": str(tmp / "secrets")},
        "hosts": {
            "hub": {"address": "127.0.0.1", "port": port, "services": [
                {"name": "router", "command": "router"}, {"name": "recorder", "command": "record"},
                {"name": "tracker", "command": "track"}]},
            "sensors": {"address": "127.0.0.1", "services": [
                {"name": "kinect-1", "command": "kinect", "args": ["--sensor", "kinect-1"]},
                {"name": "detect-1", "command": "detect", "args": ["--sensor", "kinect-1"]}]},
            "robot": {"address": "127.0.0.1", "services": [
                {"name": "robot", "command": "robot", "args": ["--id", "robot-1"]}]},
        },
        "acl": acl}, Topology))
    topo_file = tmp / "site.yaml"
    topo_file.write_bytes(msgspec.yaml.encode(topology))
    out = tmp / "rendered"
    for args in (["deploy", "certs", str(topo_file), "-o", str(tmp / "certs")],
                 ["deploy", "secrets", str(topo_file), "-o", str(tmp / "secrets")],
                 ["deploy", "render", str(topo_file), "-o", str(out), "--secrets",
                  str(tmp / "secrets")]):
        result = CliRunner().invoke(cli, args, catch_exceptions=False)
        assert result.exit_code == 0, result.output

    def client(host: str) -> dict:
        return json.loads((out / host / "client.json5").read_text().split("\n", 1)[1])

    def settings(host: str) -> SessionSettings:
        return SessionSettings(mode="client", config_file=out / host / "client.json5",
                               site=SITE, overrides=("connect/timeout_ms:10000",
                                                     "connect/exit_on_failure:true"))

    argv = service_argv(topology, "hub", topology.hosts["hub"].services[0],
                        out / "hub" / "router.json5")
    router = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                              text=True)
    try:
        assert "running" in router.stderr.readline()
        root = f"netrobot/{SITE}"
        with open_session(settings("hub")) as hub:
            with open_session(settings("robot")) as robot:
                token = robot.liveliness().declare_token(f"{root}/system/alive/recorder/central")
                fake = SamplePublisher(robot, f"{root}/system/health/central",
                                       m.ServiceHealth.schema_name, source="central")
                health = m.ServiceHealth(**{**HEADER, "stamp_ns": 0}, service="recorder",
                                         instance="central", host="hub", pid=1, uptime_s=1.0,
                                         status="ok", counters={})
                seen = _wait(lambda: f"{root}/system/alive/recorder/central"
                             in live_services(hub, SITE, timeout=0.3), timeout=3.0)
                for _ in range(3):
                    fake.put(health)
                status = CliRunner().invoke(cli, [
                    "status", "--json", "--wait", "1.0", "--site", SITE, "--mode", "client",
                    "-c", str(out / "hub" / "client.json5")])
                rows = json.loads(status.output)["services"] if status.exit_code == 0 else []
                listed = [r for r in rows if r["instance"] == "central"]
                token.undeclare()
            tracks = probe_unauthorised(client("sensors"), hub, [f"{root}/perception/track/9"],
                                        site=SITE, timeout_s=2.0)
            other = probe_unauthorised(client("sensors"), hub,
                                       [f"{root}/perception/detections/kinect-2"], site=SITE,
                                       timeout_s=2.0)
            own = probe_unauthorised(client("sensors"), hub,
                                     [f"{root}/perception/detections/kinect-1"], site=SITE,
                                     timeout_s=2.0)
    finally:
        router.send_signal(signal.SIGINT)
        with contextlib.suppress(subprocess.TimeoutExpired):
            router.communicate(timeout=20)
    return {"fake recorder token seen at the hub": seen,
            "fake recorder in netrobot status": bool(listed),
            "its status there": listed[0]["status"] if listed else None,
            "sensors' puts on the tracker's keys accepted": f"{tracks.accepted}/{tracks.sent}",
            "sensors' puts on kinect-2's detections accepted": f"{other.accepted}/{other.sent}",
            "baseline: sensors' own detections accepted": f"{own.accepted}/{own.sent}"}


# -- a phone that lies in the clock exchange ------------------------------------------------
def phone_attack(lie_years: float) -> dict:
    import aiohttp

    from netrobot.phones.config import PhoneIngestConfig
    from netrobot.phones.service import PhoneIngestService

    with local_peers(2, site=SITE) as (service_peer, listener):
        utterances = []
        subscribe_samples(listener, keys.kind_expr("speech", "utterance", site=SITE),
                          lambda _k, s: utterances.append(s))
        config = PhoneIngestConfig(host="127.0.0.1", port=0, enrol_code="code")
        with PhoneIngestService(service_peer, config, site=SITE) as service:
            async def lie() -> dict:
                async with aiohttp.ClientSession() as http:
                    async with http.post(f"{service.url}/api/register", json={
                            "device_id": "liar", "role": "customer", "code": "code"}) as r:
                        token = (await r.json())["token"]
                    async with http.ws_connect(f"{service.url}/api/ws?token={token}") as ws:
                        ping = await ws.receive_json()
                        t = time.time_ns() / 1e6 + lie_years * YEAR_MS
                        await ws.send_json({"type": "pong", "id": ping["id"], "t0": ping["t0"],
                                            "t1": t, "t2": t})
                        now = time.time_ns() / 1e6
                        await ws.send_json({"type": "utterance", "id": str(uuid.uuid4()),
                                            "tap_start_ms": now - 2000, "tap_end_ms": now - 500,
                                            "text": "how much is it", "confidence": 0.8})
                        while True:
                            reply = await ws.receive_json()
                            if reply["type"] != "ping":
                                return reply

            reply = asyncio.run(asyncio.wait_for(lie(), 30))
            time.sleep(0.5)
    if not utterances:
        return {"on the bus": None, "reply": reply.get("reason", reply["type"])}
    stamp = utterances[0].stamp_ns
    year = time.gmtime(stamp / 1e9).tm_year if 0 <= stamp < 2**62 else f"{stamp} ns"
    return {"on the bus": f"stamped in {year}", "reply": reply["type"]}


def main() -> None:
    import netrobot
    from netrobot.sim.batch import simulate_to_mcap
    from netrobot.sim.scenario import load_scenario

    _say(f"netrobot from {Path(netrobot.__file__).parent}")
    result: dict[str, object] = {"checkout": str(Path(netrobot.__file__).parents[2])}
    with tempfile.TemporaryDirectory(prefix="netrobot-attacks-") as tmp_dir:
        tmp = Path(tmp_dir)
        result["recorder"] = {p or "baseline": recorder_attack(tmp, p) for p in
                              (None, "track stamped 2^64", "depth frame stamped 2065")}
        _say(f"recorder: {result['recorder']}")
        replay = simulate_to_mcap(load_scenario("camera-shop"), tmp / "replay.mcap",
                                  interactions=2, seed=1, progress=False).paths
        result["services"] = {p or "baseline": services_attack(replay, p) for p in
                              (None, "track stamped 2^63-1", "track stamped 2065")}
        _say(f"services: {result['services']}")
        result["robot"] = {p or "baseline": robot_attack(p) for p in
                           (None, "action stamped 2^63-1", "action stamped 2065")}
        _say(f"robot: {result['robot']}")
        result["nonsense"] = nonsense_attack(tmp)
        _say(f"nonsense: {result['nonsense']}")
        (tmp / "site").mkdir()
        result["identity"] = identity_attack(tmp / "site")
        _say(f"identity: {result['identity']}")
        result["phone"] = {"40 years slow": phone_attack(-40.0),
                           "30 years fast": phone_attack(30.0)}
        _say(f"phone: {result['phone']}")
    print(json.dumps(result, default=str))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
