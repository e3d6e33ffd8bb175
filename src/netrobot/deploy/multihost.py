"""A shop on three "hosts" (network namespaces): sensor PC, compute PC (site router and
central recorder) and robot, every service started from a topology by ``netrobot up``;
one host's cable is pulled for a while and put back. What the multi-host test asserts and
``bench/faults.py`` measures.

Each non-compute host runs its own edge router and a buffer recorder, so its services keep
talking (and being recorded) while it is cut off. The observer (this process, on the
bridge) plays the behaviour service: it sends the robot a fresh :class:`RobotAction` every
``action_period_s`` through the site router and watches ``robot/state``. After the cut it
measures how long until the robot executes an action sent after the link came back; at
the end it merges the central and buffer recordings (``netrobot merge``) and counts, from
every publisher's ``seq``, what is missing from the merged file and from the central one
alone.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec.yaml

from netrobot import keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.bus.session import SessionSettings, open_session
from netrobot.deploy.netns import NetnsLab
from netrobot.messages import RobotAction, RobotState
from netrobot.recording.merge import merge_files, sequence_gaps
from netrobot.recording.reader import read_messages

HOSTS = ("compute", "sensors", "robot")
SITE = "camera-shop"  # its services (robot, simulator) read the shipped site
ROBOT_ID = "robot-1"


def lab_topology(lab: NetnsLab, recordings: Path, secure_dir: Path | None = None
                 ) -> dict[str, Any]:
    """The three-host shop as topology data (see ``deploy/shop.yaml`` for the real one);
    with ``secure_dir``, mutual TLS, passwords and the robot's ACL, material under it."""
    def host(name: str, *services: dict[str, Any]) -> dict[str, Any]:
        return {"address": lab.addresses[name], "port": 7447, "services": list(services)}

    def record(name: str) -> dict[str, Any]:
        return {"name": "buffer" if name != "compute" else "recorder", "command": "record",
                "args": ["-o", str(recordings / name), "--flush-interval-s", "0.2"]}

    router = {"name": "router", "command": "router"}
    secured: dict[str, Any] = {}
    if secure_dir is not None:
        secured = {
            "security": {"tls": True, "auth": True, "certs_dir": str(secure_dir / "certs"),
                         "secrets_dir": str(secure_dir / "secrets")},
            "acl": {"robot": {"put": [f"robot/state/{ROBOT_ID}", "robot/**"],
                              "subscribe": [f"behaviour/action/{ROBOT_ID}", "robot/**"]}},
        }
    return {
        **secured,
        "site": SITE, "router": "compute",
        "hosts": {
            "compute": host("compute", router, record("compute")),
            "sensors": host("sensors", router, record("sensors"),
                            {"name": "simulator", "command": "simulate",
                             "args": ["--live", "--no-depth", "-n", "1000"]}),
            "robot": host("robot", router, record("robot"),
                          {"name": "robot", "command": "robot",
                           "args": ["--id", ROBOT_ID, "--no-espeak"]}),
        },
    }


@dataclass
class CutResult:
    recovery_s: float | None
    """Link restored -> the robot's state names an action sent after that."""
    lost_samples: int
    """Samples published by a host's services that are in no recording (merged seq gaps)."""
    central_missing: int
    """The same count for the central recording alone: what the buffers saved."""
    exit_codes: dict[str, int]
    crashed: list[str]
    """Supervisor log lines of services that exited while the shop ran."""
    merged: Path
    actions_seen: int
    timings: dict[str, float] = field(default_factory=dict)


class _Observer:
    """The test's seat on the bridge: sends robot actions, watches the robot's state."""

    def __init__(self, lab: NetnsLab, period_s: float, secure_dir: Path | None = None) -> None:
        proto = "tcp" if secure_dir is None else "tls"
        config = None if secure_dir is None else secure_dir / "rendered/compute/client.json5"
        settings = SessionSettings(
            mode="client", connect=(f"{proto}/{lab.addresses['compute']}:7447",), site=SITE,
            config_file=config,
            # the site router may still be starting: keep trying for a minute, then fail
            overrides=("connect/timeout_ms:60000", "connect/exit_on_failure:false",
                       "connect/retry:{period_init_ms:250,period_max_ms:1000}"))
        self.session = open_session(settings)
        self.period_s = period_s
        self.sent: dict[str, float] = {}
        self.current: str | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._pub = SamplePublisher(self.session, keys.key("behaviour", "action", ROBOT_ID,
                                                           site=SITE),
                                    RobotAction.schema_name, source="observer")
        self._sub = subscribe_samples(self.session, keys.key("robot", "state", ROBOT_ID,
                                                              site=SITE), self._on_state)
        self._thread = threading.Thread(target=self._send, daemon=True)
        self._thread.start()

    def _on_state(self, key: str, state: object) -> None:
        if isinstance(state, RobotState):
            with self._lock:
                self.current = state.current_action_id

    def _send(self) -> None:
        n = 0
        while not self._stop.wait(self.period_s):
            action_id = f"lab-{n}"
            n += 1
            with self._lock:
                self.sent[action_id] = time.monotonic()
            self._pub.put(RobotAction(stamp_ns=0, frame_id="world", source="observer", seq=0,
                                      action_id=action_id, robot_id=ROBOT_ID,
                                      target_formation="waiting", target_location=None,
                                      model_version="lab", speech_text=f"action {n}"))

    def executing_since(self, t: float) -> bool:
        """Whether the robot executes an action sent at or after monotonic time ``t``."""
        with self._lock:
            sent = self.sent.get(self.current or "")
        return sent is not None and sent >= t

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._sub.undeclare()
        self.session.close()


def _wait(condition, timeout_s: float, poll_s: float = 0.05) -> float | None:
    start = time.monotonic()
    while time.monotonic() - start < timeout_s:
        if condition():
            return time.monotonic() - start
        time.sleep(poll_s)
    return None


def _secure(topology_path: Path, secure_dir: Path) -> Path:
    """Certificates, passwords and rendered configs, as an integrator makes them."""
    from netrobot.deploy import render, security
    from netrobot.deploy.topology import load_topology

    topology = load_topology(topology_path)
    security.write_certs(topology, secure_dir / "certs")
    security.write_secrets(topology, secure_dir / "secrets")
    secrets = security.read_secrets(topology, secure_dir / "secrets")
    rendered = secure_dir / "rendered"
    for rel, text in render.render(topology, secrets).items():
        path = rendered / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return rendered


def run_link_cut(workdir: Path, *, cut_host: str = "robot", cut_s: float = 30.0,
                 settle_s: float = 3.0, action_period_s: float = 0.25,
                 start_timeout_s: float = 90.0, secure: bool = False, log=None) -> CutResult:
    """Bring the lab up, cut ``cut_host`` for ``cut_s``, restore, stop, merge, count.

    ``secure``: the shop with mutual TLS, passwords and an ACL, configs rendered by
    ``netrobot deploy`` and run by ``netrobot up --config-dir``; the observer is the compute
    host (its certificate and password)."""
    say = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    recordings = workdir / "recordings"
    topology_path = workdir / "lab.yaml"
    timings: dict[str, float] = {}
    with NetnsLab(HOSTS) as lab:
        secure_dir = workdir / "secure" if secure else None
        topology_path.write_bytes(msgspec.yaml.encode(lab_topology(lab, recordings,
                                                                   secure_dir)))
        extra: list[str] = []
        if secure_dir is not None:
            extra = ["--config-dir", str(_secure(topology_path, secure_dir))]
        procs = {h: subprocess.Popen(
            lab.command(h, [sys.executable, "-m", "netrobot", "up", str(topology_path),
                            "--host", h, "--state-dir", str(workdir / "state" / h), *extra]),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for h in HOSTS}
        observer = None
        try:
            t0 = time.monotonic()
            say("lab: waiting for the robot to execute actions")
            observer = _Observer(lab, action_period_s, secure_dir)
            started = _wait(lambda: observer.executing_since(t0), start_timeout_s)
            if started is None:
                raise TimeoutError("the robot never executed an action from the compute host")
            timings["start_s"] = started
            time.sleep(settle_s)
            say(f"lab: cutting {cut_host}'s link for {cut_s:.0f} s")
            lab.cut(cut_host)
            time.sleep(cut_s)
            lab.restore(cut_host)
            restored = time.monotonic()
            recovery = _wait(lambda: observer.executing_since(restored), 60.0)
            say(f"lab: link back; robot acting again after {recovery} s")
            time.sleep(settle_s)
            actions_seen = len(observer.sent)
        finally:
            if observer is not None:
                observer.close()
            exit_codes = _stop_all(procs)
    crashed = _crashes(workdir / "state")
    merged = workdir / "merged.mcap"
    inputs = sorted((recordings).glob("*/*.mcap"))
    merge_files(inputs, merged)
    central = sorted((recordings / "compute").glob("*.mcap"))
    return CutResult(recovery_s=recovery, lost_samples=_missing(read_messages([merged])),
                     central_missing=_missing(read_messages(central)),
                     exit_codes=exit_codes, crashed=crashed, merged=merged,
                     actions_seen=actions_seen, timings=timings)


def _stop_all(procs: dict[str, subprocess.Popen]) -> dict[str, int]:
    """SIGINT every host's supervisor (reverse order: the compute host last)."""
    codes: dict[str, int] = {}
    for host in reversed(HOSTS[1:]):
        procs[host].send_signal(signal.SIGINT)
    for host in reversed(HOSTS[1:]):
        codes[host] = _reap(procs[host])
    procs[HOSTS[0]].send_signal(signal.SIGINT)
    codes[HOSTS[0]] = _reap(procs[HOSTS[0]])
    return codes


def _reap(proc: subprocess.Popen) -> int:
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    if proc.stderr is not None:
        proc.stderr.close()
    return proc.returncode


def _crashes(state: Path) -> list[str]:
    """Supervisor lines of services that exited before the shop was stopped."""
    out = []
    for log in sorted(state.glob("*/logs/*.log")):
        for line in log.read_text(errors="replace").splitlines():
            if "supervisor:" in line and ": exit" in line:
                out.append(f"{log.parent.parent.name}/{log.stem}: {line}")
    return out


def _missing(messages) -> int:
    return sum(g.missing for g in sequence_gaps(messages).values())
