"""``netrobot deploy render`` of the shipped deploy/shop.yaml: the file tree, the systemd
units, Zenoh configs that Zenoh accepts, and service command lines the real CLI accepts."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import msgspec
import pytest
import zenoh
from click.testing import CliRunner

from netrobot.cli import cli
from netrobot.deploy import render, systemd
from netrobot.deploy.topology import Topology, check, load_topology
from netrobot.errors import ConfigError

SHOP = Path(__file__).resolve().parents[1] / "deploy" / "shop.yaml"
SECRETS = {"compute": "pw-compute", "sensors-1": "pw-sensors", "robot": "pw-robot"}


@pytest.fixture(scope="module")
def shop() -> Topology:
    return load_topology(SHOP)


@pytest.fixture(scope="module")
def files(shop) -> dict[str, str]:
    return render.render(shop, SECRETS)


def unit_value(text: str, key: str) -> list[str]:
    return [line.split("=", 1)[1] for line in text.splitlines() if line.startswith(key + "=")]


def exec_start(text: str) -> list[str]:
    (line,) = unit_value(text, "ExecStart")
    return [a.replace("%%", "%").replace("$$", "$") for a in shlex.split(line)]


def test_the_file_tree(shop, files):
    expected = set()
    for host, spec in shop.hosts.items():
        expected.add(f"{host}/client.json5")
        expected |= {f"{host}/systemd/netrobot-{s.name}.service" for s in spec.services}
        expected.add(f"{host}/systemd/netrobot.target")
        if any(s.command == "router" for s in spec.services):  # the site's or an edge router
            expected.add(f"{host}/router.json5")
    assert set(files) == expected
    assert list(files) == sorted(files)
    assert render.render(shop, SECRETS) == files  # deterministic


def test_units_run_the_service_commands_with_backoff(shop, files):
    for host, spec in shop.hosts.items():
        for service in spec.services:
            text = files[f"{host}/systemd/netrobot-{service.name}.service"]
            argv = exec_start(text)
            config = "router.json5" if service.command == "router" else "client.json5"
            mode = "router" if service.command == "router" else "client"
            # every service runs as <host>.<name>: the ACL ties its token and health to it
            named = ([] if service.command == "router"
                     else ["--instance", f"{host}.{service.name}"])
            assert argv == ["/usr/bin/env", "netrobot", service.command,
                            "--config", f"/etc/netrobot/{host}/{config}", "--mode", mode,
                            "--site", "camera-shop", *named, *service.args]
            assert unit_value(text, "Restart") == ["always"]
            assert unit_value(text, "RestartSec") == ["1s"]
            assert unit_value(text, "RestartSteps") == ["5"]
            assert unit_value(text, "RestartMaxDelaySec") == ["30s"]
            assert unit_value(text, "StartLimitIntervalSec") == ["300"]
            assert unit_value(text, "StartLimitBurst") == ["30"]
            assert unit_value(text, "User") == [spec.user]
            assert unit_value(text, "WorkingDirectory") == [spec.workdir]
            assert unit_value(text, "PartOf") == ["netrobot.target"]
            assert unit_value(text, "WantedBy") == ["netrobot.target"]
            after = ["network-online.target"]
            has_router = any(s.command == "router" for s in spec.services)
            if has_router and service.command != "router":  # the host's router first
                after.append("netrobot-router.service")
            assert unit_value(text, "After") == [" ".join(after)]
            assert unit_value(text, "Wants") == [" ".join(after)]
        target = files[f"{host}/systemd/netrobot.target"]
        wants = unit_value(target, "Wants")[0].split()
        assert wants == ["network-online.target",
                         *sorted(f"netrobot-{s.name}.service" for s in spec.services)]
        assert unit_value(target, "WantedBy") == ["multi-user.target"]


def test_every_service_command_line_is_accepted_by_the_cli(shop, files, tmp_path,
                                                           monkeypatch):
    """What the units run parses with the real commands' options, in the unit's working
    directory (the model directories exist there)."""
    (tmp_path / "models" / "current").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    for host, spec in shop.hosts.items():
        for service in spec.services:
            argv = exec_start(files[f"{host}/systemd/netrobot-{service.name}.service"])
            name, args = argv[2], argv[3:]
            assert name in cli.commands, f"{host}/{service.name}: no command {name!r}"
            command = cli.commands[name]
            with command.make_context(name, list(args)) as ctx:
                assert ctx.params["site"] == "camera-shop"
                assert ctx.params["config_file"] == Path(f"/etc/netrobot/{host}") / (
                    "router.json5" if name == "router" else "client.json5")


def test_zenoh_accepts_the_configs(shop, files):
    for path, text in files.items():
        if path.endswith(".json5"):
            conf = zenoh.Config.from_json5(text)
            assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


def _json(files, path):
    return json.loads(files[path].split("\n", 1)[1])


def test_client_configs_reach_the_router_with_tls_and_their_password(files):
    """The compute host's services reach the site router on loopback; the other hosts'
    through their edge router, which links to the site with the host's credentials."""
    compute = _json(files, "compute/client.json5")
    assert compute["connect"]["endpoints"] == ["tls/127.0.0.1:7447"]
    for host in ("sensors-1", "robot"):
        local = _json(files, f"{host}/client.json5")
        assert local["mode"] == "client"
        # the host's password for its own router; no TLS: the link never leaves the host
        assert local["transport"] == {"auth": {"usrpwd": {"user": host,
                                                          "password": SECRETS[host]}}}
        assert local["connect"]["endpoints"] == ["tcp/127.0.0.1:7447"]
        edge = _json(files, f"{host}/router.json5")
        assert edge["mode"] == "router"
        assert edge["listen"]["endpoints"] == ["tcp/127.0.0.1:7447"]
        assert edge["connect"]["endpoints"] == ["tls/10.0.0.1:7447"]
        assert edge["transport"]["link"]["protocols"] == ["tls", "tcp"]
        assert edge["transport"]["auth"]["usrpwd"]["dictionary_file"] == (
            f"/etc/netrobot/secrets/{host}.users")
    for host, conf in (("compute", compute), ("sensors-1", _json(files, "sensors-1/router.json5")),
                       ("robot", _json(files, "robot/router.json5"))):
        usrpwd = {k: v for k, v in conf["transport"]["auth"]["usrpwd"].items()
                  if k != "dictionary_file"}
        assert usrpwd == {"user": host, "password": SECRETS[host]}
        assert conf["transport"]["link"]["tls"] == {
            "root_ca_certificate": "/etc/netrobot/certs/ca.pem",
            "connect_certificate": f"/etc/netrobot/certs/{host}.pem",
            "connect_private_key": f"/etc/netrobot/certs/{host}.key",
            "enable_mtls": True, "verify_name_on_connect": True}


def test_router_config_listens_with_tls_users_and_acl(files):
    conf = json.loads(files["compute/router.json5"].split("\n", 1)[1])
    assert conf["mode"] == "router"
    assert conf["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
    assert conf["transport"]["auth"] == {
        "usrpwd": {"dictionary_file": "/etc/netrobot/secrets/users.txt"}}
    tls = conf["transport"]["link"]["tls"]
    assert tls["listen_certificate"] == "/etc/netrobot/certs/compute.pem"
    assert tls["listen_private_key"] == "/etc/netrobot/certs/compute.key"
    assert tls["enable_mtls"] is True
    acl = conf["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    # each restricted host puts only on its own services' keys, tokens and health
    assert rules["robot-put"]["key_exprs"] == [f"netrobot/camera-shop/{k}" for k in (
        "robot/state/robot-1", "system/alive/recorder/robot.buffer",
        "system/alive/robot/robot.robot", "system/health/robot.buffer",
        "system/health/robot.robot")]
    assert rules["robot-put"]["flows"] == ["ingress"]
    assert {"put", "liveliness_token"} <= set(rules["robot-put"]["messages"])
    assert rules["sensors-1-put"]["key_exprs"] == [f"netrobot/camera-shop/{k}" for k in (
        "perception/depth/kinect-1", "perception/detections/kinect-1",
        "system/alive/depth-camera/sensors-1.kinect-1", "system/alive/detector/sensors-1.detect-1",
        "system/alive/recorder/sensors-1.buffer", "system/health/sensors-1.buffer",
        "system/health/sensors-1.detect-1", "system/health/sensors-1.kinect-1")]
    assert rules["robot-subscribe"]["key_exprs"] == [
        "netrobot/camera-shop/behaviour/action/robot-1",
        "netrobot/camera-shop/behaviour/customer_action/**",
        "netrobot/camera-shop/perception/**", "netrobot/camera-shop/robot/**"]
    # everyone reads system/** (netrobot status), nobody writes it there
    assert rules["system-read"]["key_exprs"] == ["netrobot/camera-shop/system/**"]
    assert rules["system-read"]["flows"] == ["ingress"]
    assert {"liveliness_query", "declare_liveliness_subscriber", "declare_subscriber"} <= set(
        rules["system-read"]["messages"]) and "put" not in rules["system-read"]["messages"]
    assert rules["system-delivered"]["flows"] == ["egress"]
    assert {"liveliness_token", "put"} <= set(rules["system-delivered"]["messages"])
    policies = {p["id"]: p for p in acl["policies"]}
    assert policies["unrestricted"]["subjects"] == ["compute"]
    for host in ("robot", "sensors-1"):
        assert {"system-read", "system-delivered", f"{host}-put"} <= set(
            policies[host]["rules"])
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["robot"] == {"id": "robot", "usernames": ["robot"],
                                 "cert_common_names": ["robot"]}


def test_cli_render_writes_the_same_tree(tmp_path):
    secrets = tmp_path / "secrets"
    secrets.mkdir()
    for host, password in SECRETS.items():
        (secrets / f"{host}.password").write_text(password + "\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["deploy", "render", str(SHOP), "-o", str(out),
                                      "--secrets", str(secrets)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    written = {str(p.relative_to(out)): p.read_text() for p in out.rglob("*") if p.is_file()}
    assert written == render.render(load_topology(SHOP), SECRETS)
    assert (out / "robot" / "client.json5").stat().st_mode & 0o777 == 0o600
    assert (out / "robot" / "systemd" / "netrobot.target").stat().st_mode & 0o777 == 0o644


def small(**changes) -> Topology:
    doc = {"site": "s", "router": "a",
           "hosts": {"a": {"address": "192.168.1.5", "port": 7500, "user": "shop",
                           "workdir": "/srv/shop",
                           "services": [{"name": "router", "command": "router"},
                                        {"name": "once", "command": "record", "restart": False,
                                         "args": ["-o", "my recs/100%", "$HOME"],
                                         "env": {"B": "two words", "A": "1"}}]}}}
    doc.update(changes)
    return check(msgspec.convert(doc, Topology))


def test_without_security_plain_tcp_and_no_secrets_needed():
    topo = small()
    client = render.client_config(topo, "a")
    assert client["connect"]["endpoints"] == ["tcp/127.0.0.1:7500"]
    assert "transport" not in client
    router = render.router_config(topo)
    assert router["listen"]["endpoints"] == ["tcp/0.0.0.0:7500"]
    assert "transport" not in router and "access_control" not in router
    loopback = small(hosts={"a": {"address": "127.0.0.1"}})
    assert render.router_config(loopback)["listen"]["endpoints"] == ["tcp/127.0.0.1:7447"]


def test_acl_put_keys_may_not_take_another_hosts_service_or_system_keys():
    services = [{"name": "router", "command": "router"},
                {"name": "tracker", "command": "track"}]
    hosts = {"a": {"address": "10.0.0.1", "services": services},
             "b": {"address": "10.0.0.2",
                   "services": [{"name": "d", "command": "detect", "args": ["--sensor", "k1"]}]}}
    for put, clash in ((["perception/**"], "perception/track/\\*.*compute|a/tracker"),
                       (["perception/track/9"], "a/tracker"),
                       (["system/alive/recorder/central"], "liveliness and health")):
        topo = small(hosts=hosts, security={"auth": True}, acl={"b": {"put": put}})
        with pytest.raises(ConfigError, match=clash):
            render.router_config(topo)
    ok = small(hosts=hosts, security={"auth": True}, acl={"b": {"put": ["speech/utterance/x"]}})
    rules = {r["id"]: r for r in render.router_config(ok)["access_control"]["rules"]}
    assert rules["b-put"]["key_exprs"] == [f"netrobot/s/{k}" for k in (
        "perception/detections/k1", "speech/utterance/x", "system/alive/detector/b.d",
        "system/health/b.d")]


def test_a_service_without_the_option_naming_its_keys_is_a_config_error():
    hosts = {"a": {"address": "10.0.0.1", "services": [{"name": "router", "command": "router"}]},
             "b": {"address": "10.0.0.2", "services": [{"name": "d", "command": "detect"}]}}
    with pytest.raises(ConfigError, match="b/d: detect needs --sensor"):
        render.router_config(small(hosts=hosts, security={"auth": True}, acl={"b": {}}))
    hosts["b"]["services"] = [{"name": "x", "command": "mystery"}]
    with pytest.raises(ConfigError, match="'mystery' has no manifest"):
        render.router_config(small(hosts=hosts, security={"auth": True}, acl={"b": {}}))


def test_acl_keys_must_be_key_expressions():
    topo = small(security={"auth": True}, acl={"a": {"put": ["perception/a**"]}})
    with pytest.raises(ConfigError, match="'perception/a\\*\\*' is not a valid key"):
        render.router_config(topo)


def test_unit_quoting_env_restart_and_layout_options():
    topo = small()
    once = topo.hosts["a"].services[1]
    text = systemd.service_unit(topo, "a", once, config_root="/opt/cfg",
                                executable="/opt/netrobot/bin/python -m netrobot")
    assert exec_start(text) == ["/opt/netrobot/bin/python", "-m", "netrobot", "record",
                                "--config", "/opt/cfg/a/client.json5", "--mode", "client",
                                "--site", "s", "--instance", "a.once", "-o", "my recs/100%",
                                "$HOME"]
    assert '"-o"' not in text and '"my recs/100%%"' in text and "$$HOME" in text
    assert unit_value(text, "Environment") == ['A=1', '"B=two words"', "PYTHONUNBUFFERED=1"]
    assert unit_value(text, "Restart") == ["on-failure"]
    assert unit_value(text, "User") == ["shop"]
    assert unit_value(text, "WorkingDirectory") == ["/srv/shop"]
    assert unit_value(text, "StateDirectory") == []  # only for /var/lib/... workdirs
    files = render.render(topo, config_root="/opt/cfg")
    assert sorted(files) == ["a/client.json5", "a/router.json5",
                             "a/systemd/netrobot-once.service",
                             "a/systemd/netrobot-router.service", "a/systemd/netrobot.target"]


def test_secrets_give_each_edge_router_a_dictionary_of_its_own_host(shop, tmp_path):
    from netrobot.deploy import security

    security.write_secrets(shop, tmp_path)
    passwords = security.read_secrets(shop, tmp_path)
    site_users = (tmp_path / "users.txt").read_text().splitlines()
    assert sorted(u.split(":")[0] for u in site_users) == sorted(shop.hosts)
    for host in ("sensors-1", "robot"):  # the hosts with an edge router in shop.yaml
        assert (tmp_path / f"{host}.users").read_text() == f"{host}:{passwords[host]}\n"
        assert (tmp_path / f"{host}.users").stat().st_mode & 0o777 == 0o600
    assert not (tmp_path / "compute.users").exists()  # the site router reads users.txt


@pytest.mark.parametrize(("service", "message"), [
    ("{name: tracker, command: trakc}",
     "service box/tracker: 'trakc' is not a netrobot command; did you mean 'track'?"),
    ("{name: rec, command: record, args: [--flush-every, '1']}",
     "service box/rec: 'netrobot record --flush-every 1': No such option '--flush-every'"),
    ("{name: rec, command: record, args: [-o]}",
     "service box/rec: 'netrobot record -o': Option '-o' requires an argument"),
])
def test_render_refuses_a_service_the_cli_does_not_have(tmp_path, service, message):
    topo = tmp_path / "site.yaml"
    topo.write_text("site: s\nrouter: box\nhosts:\n  box:\n    address: 127.0.0.1\n"
                    f"    services:\n      - {service}\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["deploy", "render", str(topo), "-o", str(out)])
    assert result.exit_code != 0
    assert message in str(result.exception), result.exception
    assert not out.exists()  # nothing written for a topology that cannot run


def test_a_realsense_sensor_pc_renders():
    root = Path(__file__).resolve().parents[1]
    topo = load_topology(root / "deploy" / "realsense-shop.yaml")
    conf = render.router_config(topo)
    rules = {r["id"]: r for r in conf["access_control"]["rules"]}
    assert "netrobot/camera-shop/perception/depth/kinect-2" in rules["sensors-rs-put"]["key_exprs"]
    assert ("netrobot/camera-shop/system/health/sensors-rs.camera-2"
            in rules["sensors-rs-put"]["key_exprs"])
