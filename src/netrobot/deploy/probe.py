"""Does the site's router keep out what it should? Count the samples an untrusted client gets
through: for the security tests and the fault benchmark.

:func:`probe_unauthorised` opens a client with a given (usually :func:`tamper`-ed) config,
puts marked samples on keys it should not reach and counts how many a trusted observer
session receives. It needs no fixed sleeps: the probe client first puts a *barrier* sample
on ``netrobot/<site>/system/probe/<nonce>`` (open to every authenticated host) until the
observer sees one, so the route exists, then the marked samples, then a second barrier;
Zenoh keeps one session's samples in order, so when the second barrier arrives every
marked sample that the router let through has arrived too. :func:`probe_token` does the
same for a liveliness token: does a token the client declares reach the observer?
"""

from __future__ import annotations

import copy
import json
import threading
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from netrobot import keys as keyspace

PROBE_MARK = b"netrobot-probe "
ALLOWED = "allowed put"
"""The key of :func:`attack_site`'s baseline probe."""


@dataclass(frozen=True)
class ProbeResult:
    """What one probe saw. ``accepted`` is the number that matters: marked samples that
    reached the observer (0 when the router keeps the probe client out)."""

    connected: bool
    """The probe client's session opened (authentication and TLS let it in)."""
    sent: int
    """Marked samples put (``len(keys) * count``; 0 when it could not connect)."""
    accepted: int
    """Marked samples the observer received."""
    routed: bool
    """A barrier sample reached the observer: the client could talk on ``system/**``."""
    error: str = ""
    """Why the session did not open."""


def tamper(config: Mapping[str, Any], *, user: str | None = None,
           password: str | None = None, ca: str | None = None, cert: str | None = None,
           key: str | None = None, no_client_cert: bool = False,
           plain_tcp: bool = False) -> dict[str, Any]:
    """A copy of a rendered client config with its credentials changed: another user or
    password, another CA / certificate / key, no client certificate, or plain TCP to the
    router's port (no TLS at all)."""
    out: dict[str, Any] = copy.deepcopy(dict(config))
    transport = out.setdefault("transport", {})
    if user is not None or password is not None:
        usrpwd = transport.setdefault("auth", {}).setdefault("usrpwd", {})
        if user is not None:
            usrpwd["user"] = user
        if password is not None:
            usrpwd["password"] = password
    tls = transport.setdefault("link", {}).setdefault("tls", {})
    for name, value in (("root_ca_certificate", ca), ("connect_certificate", cert),
                        ("connect_private_key", key)):
        if value is not None:
            tls[name] = value
    if no_client_cert:
        for name in ("connect_certificate", "connect_private_key", "enable_mtls"):
            tls.pop(name, None)
    if plain_tcp:
        transport.pop("link", None)
        out["connect"]["endpoints"] = [
            "tcp/" + e.split("/", 1)[1] for e in out["connect"]["endpoints"]]
    elif not tls:
        transport["link"].pop("tls")
    return out


def _config(attacker: zenoh.Config | Mapping[str, Any] | str | Path,
            connect_timeout_ms: int) -> zenoh.Config:
    if isinstance(attacker, zenoh.Config):
        conf = attacker
    elif isinstance(attacker, Mapping):
        conf = zenoh.Config.from_json5(json.dumps(attacker))
    else:
        conf = zenoh.Config.from_file(str(attacker))
    # fail instead of retrying forever (the rendered configs retry: services outlive routers)
    conf.insert_json5("connect/timeout_ms", json.dumps(connect_timeout_ms))
    conf.insert_json5("connect/exit_on_failure", "true")
    return conf


def _tokens_seen(observer: zenoh.Session, keys: Sequence[str], timeout_s: float) -> int:
    """How many of the liveliness tokens on ``keys`` the observer sees (asked until every
    one is seen or ``timeout_s`` passed: a refused token never shows up)."""
    deadline = time.monotonic() + timeout_s
    seen: set[str] = set()
    while keys and len(seen) < len(set(keys)) and time.monotonic() < deadline:
        for key in set(keys) - seen:
            replies = observer.liveliness().get(key, timeout=0.2)
            if any(r.ok is not None for r in replies):
                seen.add(key)
        time.sleep(0.05)
    return len(seen)


def probe_unauthorised(attacker: zenoh.Config | Mapping[str, Any] | str | Path,
                       observer: zenoh.Session, keys: Sequence[str], *, site: str,
                       count: int = 5, timeout_s: float = 5.0,
                       connect_timeout_ms: int = 2000,
                       liveliness: Sequence[str] = ()) -> ProbeResult:
    """Put ``count`` marked samples on each of ``keys`` (concrete keys) from a client opened
    with ``attacker`` (a dict such as :func:`tamper` returns, a JSON5 file, or a
    ``zenoh.Config``, which gets a finite ``connect/timeout_ms`` inserted)
    and count how many reach ``observer``, a session allowed to subscribe to them (an
    unrestricted host's client, or a session in the router process).

    ``timeout_s`` bounds each wait for a barrier; the probe takes about the connection time
    when the router refuses the client, a few round trips when it admits it, and at most
    ``2 * timeout_s`` when it admits it but routes nothing from it. ``liveliness``: keys the
    client also declares a liveliness token on, each counted in ``sent`` and, when the
    observer sees it, in ``accepted`` (a refused token costs ``timeout_s``).
    """
    nonce = uuid.uuid4().hex
    mark = PROBE_MARK + nonce.encode() + b" "
    barrier_key = f"{keyspace.ROOT}/{site}/system/probe/{nonce}"
    lock = threading.Lock()
    accepted = 0
    barriers: set[bytes] = set()

    def on_marked(sample: zenoh.Sample) -> None:
        nonlocal accepted
        if sample.payload.to_bytes().startswith(mark):
            with lock:
                accepted += 1

    def on_barrier(sample: zenoh.Sample) -> None:
        with lock:
            barriers.add(sample.payload.to_bytes())

    def wait_barrier(tag: bytes, session: zenoh.Session) -> bool:
        deadline = time.monotonic() + timeout_s
        next_put = 0.0
        while time.monotonic() < deadline:
            with lock:
                if tag in barriers:
                    return True
            if time.monotonic() >= next_put:
                session.put(barrier_key, tag)
                next_put = time.monotonic() + 0.1
            time.sleep(0.01)
        return False

    subscribers = [observer.declare_subscriber(k, on_marked) for k in dict.fromkeys(keys)]
    subscribers.append(observer.declare_subscriber(barrier_key, on_barrier))
    try:
        try:
            session = zenoh.open(_config(attacker, connect_timeout_ms))
        except zenoh.ZError as exc:
            return ProbeResult(False, 0, 0, False, str(exc).split(" at /")[0])
        try:
            tokens = [session.liveliness().declare_token(k) for k in liveliness]
            routed = wait_barrier(b"before", session)
            if routed:  # the declarations went ahead of the barrier
                with lock:
                    accepted += _tokens_seen(observer, liveliness, timeout_s)
            for key in keys:
                for i in range(count):
                    session.put(key, mark + str(i).encode())
            if routed:
                wait_barrier(b"after", session)
            else:  # nothing routed from it at all: give stragglers a moment
                time.sleep(min(0.5, timeout_s))
            for token in tokens:
                token.undeclare()
        finally:
            session.close()
        with lock:
            return ProbeResult(True, len(keys) * count + len(liveliness), accepted, routed)
    finally:
        for sub in subscribers:
            sub.undeclare()


def attack_site(workdir: str | Path, *, timeout_s: float = 2.0) -> dict[str, ProbeResult]:
    """A secured site on loopback (site CA, passwords, mutual TLS, default-deny ACL, the
    router as its own process), attacked every way the security tests try: wrong password,
    unknown user, another host's password, plain TCP, no client certificate, a certificate
    of another CA, the robot putting on the tracker's keys, and the robot passing for the
    hub's recorder (its liveliness token, its health). Name -> what got through;
    ``ALLOWED`` is the baseline: the robot's put on its own state and its own service's
    token and health, which must arrive."""
    import signal
    import subprocess

    from netrobot.bus.local import free_port
    from netrobot.bus.session import SessionSettings, open_session
    from netrobot.deploy import render, security
    from netrobot.deploy.commands import service_argv
    from netrobot.deploy.topology import (
        AclSpec,
        HostSpec,
        SecuritySpec,
        ServiceSpec,
        Topology,
        check,
    )

    workdir = Path(workdir)
    site = "attacked"
    topology = check(Topology(
        site=site, router="hub",
        security=SecuritySpec(tls=True, auth=True, certs_dir=str(workdir / "certs"),
                                       secrets_dir=str(workdir / "secrets")),
        hosts={"hub": HostSpec(address="127.0.0.1", port=free_port(), services=[
                   ServiceSpec(name="router", command="router"),
                   ServiceSpec(name="recorder", command="record"),
                   ServiceSpec(name="tracker", command="track")]),
               "robot": HostSpec(address="127.0.0.1", services=[
                   ServiceSpec(name="robot", command="robot", args=["--id", "robot-1"])])},
        acl={"robot": AclSpec(subscribe=["behaviour/action/robot-1"])}))
    security.write_certs(topology, workdir / "certs")
    security.write_secrets(topology, workdir / "secrets")
    elsewhere = Topology(site="elsewhere", router="hub", hosts=dict(topology.hosts))
    security.write_certs(elsewhere, workdir / "other-ca")
    passwords = security.read_secrets(topology, workdir / "secrets")
    configs = {host: workdir / f"{host}.json5" for host in ("hub", "robot")}
    configs["router"] = workdir / "router.json5"
    configs["hub"].write_text(json.dumps(render.client_config(topology, "hub", passwords)))
    configs["router"].write_text(json.dumps(render.router_config(topology)))
    robot = render.client_config(topology, "robot", passwords)
    other = workdir / "other-ca"
    attacks = {
        "wrong password": tamper(robot, password="not-the-password"),
        "unknown user": tamper(robot, user="intruder"),
        "another host's password": tamper(robot, password=passwords["hub"]),
        "plain tcp": tamper(robot, plain_tcp=True),
        "no client certificate": tamper(robot, no_client_cert=True),
        "certificate of another CA": tamper(robot, cert=str(other / "robot.pem"),
                                            key=str(other / "robot.key")),
        "put on the tracker's keys": robot,
    }
    root = f"{keyspace.ROOT}/{site}"
    spoofs = {  # the robot passing for the hub's recorder
        "liveliness token as another host's service": (
            [], [f"{root}/system/alive/recorder/hub.recorder",
                 f"{root}/system/alive/recorder/central"]),
        "health as another host's service": ([f"{root}/system/health/hub.recorder"], []),
    }
    argv = service_argv(topology, "hub", topology.hosts["hub"].services[0], configs["router"])
    router = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                              text=True)
    try:
        line = router.stderr.readline() if router.stderr else ""
        if "running" not in line:
            raise RuntimeError(f"the secured router did not start: {line}")
        observer_settings = SessionSettings(
            mode="client", config_file=configs["hub"], site=site,
            overrides=("connect/timeout_ms:10000", "connect/exit_on_failure:true"))
        forbidden = [f"{root}/perception/track/1"]
        with open_session(observer_settings) as observer:
            out = {name: probe_unauthorised(config, observer, forbidden, site=site,
                                            timeout_s=timeout_s, connect_timeout_ms=1000)
                   for name, config in attacks.items()}
            for name, (puts, tokens) in spoofs.items():
                out[name] = probe_unauthorised(robot, observer, puts, site=site,
                                               timeout_s=timeout_s, connect_timeout_ms=1000,
                                               liveliness=tokens)
            out[ALLOWED] = probe_unauthorised(
                robot, observer, [f"{root}/robot/state/robot-1",
                                  f"{root}/system/health/robot.robot"], site=site,
                timeout_s=timeout_s, connect_timeout_ms=1000,
                liveliness=[f"{root}/system/alive/robot/robot.robot"])
            return out
    finally:
        router.send_signal(signal.SIGINT)
        try:
            router.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            router.kill()
