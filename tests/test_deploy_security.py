"""TLS, passwords and access control as rendered, end to end: a real ``netrobot router``
process with the rendered router config, in-process clients with the rendered client
configs, certificates and passwords from ``netrobot deploy certs`` / ``secrets``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import msgspec
import pytest
from click.testing import CliRunner
from cryptography import x509
from helpers import wait_until
from samples import EXAMPLES

from netrobot import keys
from netrobot.bus.local import free_port
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.bus.session import SessionSettings, open_session
from netrobot.cli import cli
from netrobot.cli.live import live_services
from netrobot.deploy import render, security
from netrobot.deploy.commands import service_argv
from netrobot.deploy.probe import probe_unauthorised, tamper
from netrobot.deploy.topology import Topology, check
from netrobot.errors import ConfigError
from netrobot.service import Service

SITE = "sec"


def topology_for(tmp: Path, port: int) -> Topology:
    """Three hosts on loopback: hub (router, recorder, tracker; unrestricted), sensors (a
    Kinect and its detector) and robot (the robot client), restricted to their services'
    keys."""
    return check(msgspec.convert({
        "site": SITE, "router": "hub",
        "security": {"tls": True, "auth": True, "certs_dir": str(tmp / "certs"),
                     "secrets_dir": str(tmp / "secrets")},
        "hosts": {
            "hub": {"address": "127.0.0.1", "port": port,
                    "services": [{"name": "router", "command": "router"},
                                 {"name": "recorder", "command": "record"},
                                 {"name": "tracker", "command": "track"}]},
            "sensors": {"address": "127.0.0.1",
                        "services": [{"name": "kinect-1", "command": "kinect",
                                      "args": ["--sensor", "kinect-1"]},
                                     {"name": "detect-1", "command": "detect",
                                      "args": ["--sensor", "kinect-1"]}]},
            "robot": {"address": "127.0.0.1",
                      "services": [{"name": "robot", "command": "robot",
                                    "args": ["--id", "robot-1"]}]},
        },
        "acl": {
            "sensors": {"subscribe": ["perception/**"]},
            "robot": {"subscribe": ["behaviour/action/robot-1", "perception/**"]},
        },
    }, Topology))


class Site:
    def __init__(self, tmp: Path, topology: Topology) -> None:
        self.tmp = tmp
        self.topology = topology
        self.out = tmp / "rendered"

    def client(self, host: str) -> dict:
        return json.loads((self.out / host / "client.json5").read_text().split("\n", 1)[1])

    def settings(self, host: str) -> SessionSettings:
        """The host's rendered config, failing within 10 s instead of retrying forever."""
        return SessionSettings(mode="client", config_file=self.out / host / "client.json5",
                               site=SITE, overrides=("connect/timeout_ms:10000",
                                                     "connect/exit_on_failure:true"))


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """Certificates, passwords and configs through the CLI, then the router as a process."""
    tmp = tmp_path_factory.mktemp("secure-site")
    topology = topology_for(tmp, free_port())
    topo_file = tmp / "site.yaml"
    topo_file.write_bytes(msgspec.yaml.encode(topology))
    runner = CliRunner()
    for args in (["deploy", "certs", str(topo_file), "-o", str(tmp / "certs")],
                 ["deploy", "secrets", str(topo_file), "-o", str(tmp / "secrets")],
                 ["deploy", "render", str(topo_file), "-o", str(tmp / "rendered"),
                  "--secrets", str(tmp / "secrets")]):
        result = runner.invoke(cli, args, catch_exceptions=False)
        assert result.exit_code == 0, result.output
    s = Site(tmp, topology)
    router_spec = topology.hosts["hub"].services[0]
    argv = service_argv(topology, "hub", router_spec, s.out / "hub" / "router.json5")
    router = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)
    try:
        line = router.stderr.readline()
        assert "running" in line, line + router.stderr.read()
        yield s
    finally:
        router.send_signal(signal.SIGINT)
        _, err = router.communicate(timeout=20)
    assert router.returncode == 0, err


def test_certs_and_secrets_files(site):
    certs, secrets = site.tmp / "certs", site.tmp / "secrets"
    assert sorted(p.name for p in certs.iterdir()) == [
        "ca.key", "ca.pem", "hub.key", "hub.pem", "robot.key", "robot.pem",
        "sensors.key", "sensors.pem"]
    for private in ("ca.key", "hub.key", "robot.key"):
        assert (certs / private).stat().st_mode & 0o777 == 0o600
    cert = x509.load_pem_x509_certificate((certs / "hub.pem").read_bytes())
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert sorted(map(str, san.get_values_for_type(x509.IPAddress))) == ["127.0.0.1"]
    assert sorted(san.get_values_for_type(x509.DNSName)) == ["hub", "localhost"]
    users = (secrets / "users.txt").read_text().splitlines()
    assert [u.split(":")[0] for u in users] == ["hub", "robot", "sensors"]
    assert all((secrets / f).stat().st_mode & 0o777 == 0o600 for f in os.listdir(secrets))
    passwords = security.read_secrets(site.topology, secrets)
    assert users == [f"{h}:{passwords[h]}" for h in sorted(passwords)]
    assert len(set(passwords.values())) == 3 and all(len(p) >= 32 for p in passwords.values())
    assert (site.out / "robot" / "client.json5").stat().st_mode & 0o777 == 0o600


def test_existing_material_is_kept_unless_forced(site, tmp_path):
    runner = CliRunner()
    topo_file = site.tmp / "site.yaml"
    before = {p.name: p.read_bytes() for p in (site.tmp / "certs").iterdir()}
    result = runner.invoke(cli, ["deploy", "certs", str(topo_file), "-o",
                                 str(site.tmp / "certs")], catch_exceptions=False)
    assert result.exit_code == 0 and "no files written" in result.output
    assert before == {p.name: p.read_bytes() for p in (site.tmp / "certs").iterdir()}
    # a new host gets a certificate from the existing CA, the others are untouched
    copy = tmp_path / "certs"
    copy.mkdir()
    for name, data in before.items():
        (copy / name).write_bytes(data)
    (copy / "robot.pem").unlink()
    assert security.write_certs(site.topology, copy) == [copy / "robot.pem", copy / "robot.key"]
    assert (copy / "hub.pem").read_bytes() == before["hub.pem"]
    ca = x509.load_pem_x509_certificate(before["ca.pem"])
    robot = x509.load_pem_x509_certificate((copy / "robot.pem").read_bytes())
    robot.verify_directly_issued_by(ca)
    assert len(security.write_certs(site.topology, copy, force=True)) == 8


def test_render_needs_the_secrets_when_auth_is_on(site, tmp_path):
    result = CliRunner().invoke(cli, ["deploy", "render", str(site.tmp / "site.yaml"), "-o",
                                      str(tmp_path)])
    assert result.exit_code != 0
    assert isinstance(result.exception, ConfigError) and "--secrets" in str(result.exception)
    with pytest.raises(ConfigError, match="no password for host 'robot'"):
        render.client_config(site.topology, "robot", {"hub": "x"})


def test_authorised_clients_exchange_samples_and_see_each_other(site):
    with open_session(site.settings("hub")) as hub, \
            open_session(site.settings("sensors")) as sensors, \
            open_session(site.settings("robot")) as robot:
        at_hub, at_robot = [], []
        subscribe_samples(hub, f"netrobot/{SITE}/**", lambda k, s: at_hub.append(k))
        subscribe_samples(robot, keys.kind_expr("perception", "track", site=SITE),
                          lambda k, s: at_robot.append(k))
        detections = SamplePublisher(sensors, keys.key("perception", "detections", "kinect-1",
                                                       site=SITE),
                                     "netrobot.PersonDetections", source="detect-1")
        track = SamplePublisher(hub, keys.key("perception", "track", 1, site=SITE),
                                "netrobot.PersonTrack", source="tracker")
        state = SamplePublisher(robot, keys.key("robot", "state", "robot-1", site=SITE),
                                "netrobot.RobotState", source="robot-1")

        def delivered() -> bool:
            detections.put(msgspec.structs.replace(EXAMPLES["netrobot.PersonDetections"],
                                                   sensor_id="kinect-1"))
            track.put(EXAMPLES["netrobot.PersonTrack"])
            state.put(EXAMPLES["netrobot.RobotState"])
            return (bool(at_robot) and f"netrobot/{SITE}/robot/state/robot-1" in at_hub
                    and f"netrobot/{SITE}/perception/detections/kinect-1" in at_hub)

        wait_until(delivered, timeout=10, what="allowed samples through the secure router")
        # a restricted host's service, as 'netrobot up' names it, is seen as netrobot
        # status sees it (liveliness and health), and it sees the others' tokens
        health = []
        subscribe_samples(hub, keys.kind_expr("system", "health", site=SITE),
                          lambda k, s: health.append(s.instance))
        hub_token = hub.liveliness().declare_token(
            keys.liveliness_key("recorder", "hub.recorder", site=SITE))
        alive = f"netrobot/{SITE}/system/alive/"
        with RobotService(robot, site=SITE, instance="robot.robot", health_period_s=0.2):
            wait_until(lambda: alive + "robot/robot.robot" in live_services(hub, SITE),
                       timeout=10, what="robot's token at the hub")
            wait_until(lambda: "robot.robot" in health, timeout=10, what="robot's health")
            wait_until(lambda: alive + "recorder/hub.recorder" in live_services(robot, SITE),
                       timeout=10, what="hub's token at the robot")
        hub_token.undeclare()


class RobotService(Service):
    name = "robot"  # what the robot command runs (its liveliness key's service chunk)


def test_a_host_cannot_pass_for_another_hosts_service(site, observer):
    """The robot host, with valid credentials, declares the hub recorder's liveliness token
    (as 'netrobot up' names it, and as 'central') and publishes its health: the router
    refuses all of it, and netrobot status lists no such recorder. Its own service's token
    and health go through."""
    root = f"netrobot/{SITE}/system"
    robot = site.client("robot")
    spoofed = probe_unauthorised(robot, observer, [f"{root}/health/hub.recorder"], site=SITE,
                                 timeout_s=2.0, liveliness=[f"{root}/alive/recorder/hub.recorder",
                                                            f"{root}/alive/recorder/central"])
    assert spoofed.connected and spoofed.routed and spoofed.sent == 7
    assert spoofed.accepted == 0
    own = probe_unauthorised(robot, observer, [f"{root}/health/robot.robot"], site=SITE,
                             liveliness=[f"{root}/alive/robot/robot.robot"])
    assert own.accepted == own.sent == 6
    # and what netrobot status shows while the robot tries
    with open_session(site.settings("robot")) as session:
        token = session.liveliness().declare_token(f"{root}/alive/recorder/central")
        fake = SamplePublisher(session, f"{root}/health/central", "netrobot.ServiceHealth",
                               source="central")
        fake.put(msgspec.structs.replace(EXAMPLES["netrobot.ServiceHealth"],
                                         instance="central", service="recorder"))
        result = CliRunner().invoke(cli, ["status", "--json", "--wait", "1.0", "--site", SITE,
                                          "--mode", "client", "-c",
                                          str(site.out / "hub" / "client.json5")])
        token.undeclare()
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)["services"]
    assert not any(r["instance"] == "central" for r in rows), rows


def test_a_host_may_put_only_on_its_own_services_keys(site, observer):
    """The sensors host runs kinect-1 and its detector: it may publish that sensor's depth
    and detections, not the tracker's tracks (the hub runs it) nor another sensor's
    detections; the robot only its own state."""
    sensors, robot = site.client("sensors"), site.client("robot")
    root = f"netrobot/{SITE}"
    for client, keys_ in ((sensors, [f"{root}/perception/track/9",
                                     f"{root}/perception/detections/kinect-2",
                                     f"{root}/perception/depth/kinect-2",
                                     f"{root}/robot/state/robot-1"]),
                          (robot, [f"{root}/perception/detections/kinect-1",
                                   f"{root}/robot/state/robot-2"])):
        refused = probe_unauthorised(client, observer, keys_, site=SITE)
        assert refused.routed and refused.sent == 5 * len(keys_) and refused.accepted == 0
    allowed = probe_unauthorised(sensors, observer, [f"{root}/perception/detections/kinect-1",
                                                     f"{root}/perception/depth/kinect-1"],
                                 site=SITE)
    assert allowed.accepted == allowed.sent == 10


@pytest.fixture
def observer(site):
    with open_session(site.settings("hub")) as session:
        yield session


FORBIDDEN = f"netrobot/{SITE}/perception/track/9"


def test_acl_drops_the_robots_put_on_perception_but_not_its_own_state(site, observer):
    robot = site.client("robot")
    denied = probe_unauthorised(robot, observer, [FORBIDDEN], site=SITE)
    assert denied.connected and denied.routed and denied.sent == 5
    assert denied.accepted == 0
    allowed = probe_unauthorised(robot, observer, [f"netrobot/{SITE}/robot/state/robot-1"],
                                 site=SITE)
    assert allowed.connected and allowed.accepted == allowed.sent == 5
    # the tracker's host may publish tracks
    hub = probe_unauthorised(site.client("hub"), observer, [FORBIDDEN], site=SITE)
    assert hub.accepted == 5


def test_acl_refuses_a_subscription_beyond_the_allowed_keys(site):
    with open_session(site.settings("hub")) as hub, \
            open_session(site.settings("robot")) as robot:
        everything, allowed = [], []
        robot.declare_subscriber(f"netrobot/{SITE}/**", lambda s: everything.append(s))
        robot.declare_subscriber(f"netrobot/{SITE}/behaviour/action/robot-1",
                                 lambda s: allowed.append(s))

        def arrived() -> bool:
            hub.put(f"netrobot/{SITE}/learning/model/m", b"secret")
            hub.put(f"netrobot/{SITE}/behaviour/action/robot-1", b"go")
            return bool(allowed)

        wait_until(arrived, timeout=10, what="the robot's allowed subscription")
        # the allowed sample reached the superset subscriber only through the session's
        # own dispatch; the refused subscription brought nothing else
        assert {str(s.key_expr) for s in everything} == {
            f"netrobot/{SITE}/behaviour/action/robot-1"}


def test_wrong_password_or_user_cannot_connect(site, observer):
    robot = site.client("robot")
    for bad in (tamper(robot, password="not-the-password"),
                tamper(robot, user="intruder"),
                tamper(robot, password=site.client("sensors")["transport"]["auth"]["usrpwd"]
                       ["password"])):
        result = probe_unauthorised(bad, observer, [FORBIDDEN], site=SITE,
                                    connect_timeout_ms=1000)
        assert not result.connected and result.accepted == 0, result


def test_without_tls_or_with_another_cas_certificate_cannot_connect(site, observer, tmp_path):
    other = Topology(site="other", router="hub",
                     hosts={"robot": site.topology.hosts["robot"],
                            "hub": site.topology.hosts["hub"]})
    security.write_certs(other, tmp_path)
    robot = site.client("robot")
    attempts = {
        "plain tcp": tamper(robot, plain_tcp=True),
        "no client certificate": tamper(robot, no_client_cert=True),
        "client certificate of another CA": tamper(robot, cert=str(tmp_path / "robot.pem"),
                                                   key=str(tmp_path / "robot.key")),
        "trusting another CA": tamper(robot, ca=str(tmp_path / "ca.pem")),
    }
    for what, config in attempts.items():
        result = probe_unauthorised(config, observer, [FORBIDDEN], site=SITE,
                                    connect_timeout_ms=1000)
        assert not result.connected and result.accepted == 0, what


def test_a_password_counts_only_with_its_hosts_certificate(site, observer):
    """The robot's certificate with the hub's (unrestricted) password matches no ACL
    subject: default deny, nothing at all gets through."""
    certs = site.tmp / "certs"
    hub_password = site.client("hub")["transport"]["auth"]["usrpwd"]["password"]
    mixed = tamper(site.client("robot"), user="hub", password=hub_password)
    assert mixed["transport"]["link"]["tls"]["connect_certificate"] == str(certs / "robot.pem")
    result = probe_unauthorised(mixed, observer, [FORBIDDEN], site=SITE, timeout_s=1.0)
    assert result.connected and not result.routed and result.accepted == 0

