"""systemd units for one host of a topology: one ``netrobot-<service>.service`` per service
and ``netrobot.target`` that starts them all (``systemctl enable --now netrobot.target``).

Each unit runs :func:`netrobot.deploy.commands.service_argv` (the supervisor's argv too)
with the host's rendered config at ``<config_root>/<host>/{client,router}.json5``, as
``User=`` the host's user in its ``workdir``. Restarts back off: ``RestartSec=`` 1 s, grown
over ``RestartSteps=`` to ``RestartMaxDelaySec=`` 30 s (systemd >= 254; older ones ignore
the two keys with a warning and restart every second), and the start limit (30 starts in
5 minutes) stops a crash loop there. ``restart: true`` services restart whenever they
exit, ``restart: false`` ones only when they fail. Every service wants the network and,
on a host with a router (the site's, or its own edge router), the router unit: ``Wants=``
not ``Requires=``, since clients reconnect by themselves and a router restart should not
restart everything.

Pure: text out, deterministic (sorted), so a test can compare it.
"""

from __future__ import annotations

import re
import shlex
from pathlib import PurePosixPath

from netrobot.deploy.commands import ROUTER_COMMAND, config_name, service_argv
from netrobot.deploy.topology import ServiceSpec, Topology

TARGET = "netrobot.target"
DEFAULT_CONFIG_ROOT = "/etc/netrobot"
DEFAULT_EXECUTABLE = "/usr/bin/env netrobot"
RESTART_SEC = 1
RESTART_STEPS = 5
RESTART_MAX_DELAY_SEC = 30
START_LIMIT_INTERVAL_SEC = 300
START_LIMIT_BURST = 30
STOP_TIMEOUT_SEC = 20

_PLAIN = re.compile(r"^[A-Za-z0-9_@%+=:,./*\-]+$")


def unit_name(service: ServiceSpec) -> str:
    return f"netrobot-{service.name}.service"


def config_path(topology: Topology, host: str, service: ServiceSpec,
                config_root: str = DEFAULT_CONFIG_ROOT) -> str:
    """Where the unit's Zenoh config lives on the host: ``<root>/<host>/<name>.json5``."""
    topology.host(host)
    return str(PurePosixPath(config_root) / host / config_name(service))


def quote(arg: str, *, expand_dollar: bool = True) -> str:
    """One argument as systemd reads it back: ``%`` (specifiers) and, in ``ExecStart=``,
    ``$`` (variables) doubled; quoted when it has spaces, quotes or backslashes."""
    arg = arg.replace("%", "%%")
    if expand_dollar:
        arg = arg.replace("$", "$$")
    if arg and _PLAIN.match(arg) and arg != ";":
        return arg
    return '"' + arg.replace("\\", "\\\\").replace('"', '\\"') + '"'


def exec_argv(topology: Topology, host: str, service: ServiceSpec, *,
              config_root: str = DEFAULT_CONFIG_ROOT,
              executable: str = DEFAULT_EXECUTABLE) -> list[str]:
    """The unit's command line; ``executable`` may be several words (``/usr/bin/env netrobot``,
    or a virtualenv's ``/opt/netrobot/bin/netrobot``)."""
    words = shlex.split(executable)
    if not words:
        raise ValueError("executable must not be empty")
    argv = service_argv(topology, host, service, config_path(topology, host, service,
                                                             config_root),
                        executable=words[-1])
    return [*words[:-1], *argv]


def _header(topology: Topology, host: str) -> str:
    return (f"# Rendered by 'netrobot deploy render' for host {host} of site {topology.site}: "
            f"edit the topology, not this file.\n")


def service_unit(topology: Topology, host: str, service: ServiceSpec, *,
                 config_root: str = DEFAULT_CONFIG_ROOT,
                 executable: str = DEFAULT_EXECUTABLE) -> str:
    """The ``netrobot-<service>.service`` text."""
    spec = topology.host(host)
    after = ["network-online.target"]
    if service.command != ROUTER_COMMAND:  # the site's or the host's own router
        after += [unit_name(s) for s in spec.services if s.command == ROUTER_COMMAND]
    env = {"PYTHONUNBUFFERED": "1", **service.env}
    argv = exec_argv(topology, host, service, config_root=config_root, executable=executable)
    lines = [
        _header(topology, host).rstrip("\n"),
        "[Unit]",
        f"Description=netrobot {service.name} (netrobot {service.command}) on {host}",
        f"PartOf={TARGET}",
        f"Wants={' '.join(after)}",
        f"After={' '.join(after)}",
        f"StartLimitIntervalSec={START_LIMIT_INTERVAL_SEC}",
        f"StartLimitBurst={START_LIMIT_BURST}",
        "",
        "[Service]",
        "Type=exec",
        f"User={spec.user}",
        f"WorkingDirectory={spec.workdir.replace('%', '%%')}",
    ]
    workdir = PurePosixPath(spec.workdir)
    if workdir.is_relative_to("/var/lib") and workdir != PurePosixPath("/var/lib"):
        lines.append(f"StateDirectory={workdir.relative_to('/var/lib')}")  # created, owned
    lines += [f"Environment={quote(f'{k}={env[k]}', expand_dollar=False)}" for k in sorted(env)]
    lines += [
        f"ExecStart={' '.join(quote(a) for a in argv)}",
        f"Restart={'always' if service.restart else 'on-failure'}",
        f"RestartSec={RESTART_SEC}s",
        f"RestartSteps={RESTART_STEPS}",
        f"RestartMaxDelaySec={RESTART_MAX_DELAY_SEC}s",
        f"TimeoutStopSec={STOP_TIMEOUT_SEC}s",
        f"SyslogIdentifier=netrobot-{service.name}",
        "",
        "[Install]",
        f"WantedBy={TARGET}",
    ]
    return "\n".join(lines) + "\n"


def target_unit(topology: Topology, host: str) -> str:
    """``netrobot.target``: wants every service of the host."""
    spec = topology.host(host)
    wants = " ".join(unit_name(s) for s in sorted(spec.services, key=lambda s: s.name))
    lines = [
        _header(topology, host).rstrip("\n"),
        "[Unit]",
        f"Description=netrobot services of site {topology.site} on {host}",
        "Wants=network-online.target" + (f" {wants}" if wants else ""),
        "After=network-online.target",
        "",
        "[Install]",
        "WantedBy=multi-user.target",
    ]
    return "\n".join(lines) + "\n"


def host_units(topology: Topology, host: str, *, config_root: str = DEFAULT_CONFIG_ROOT,
               executable: str = DEFAULT_EXECUTABLE) -> dict[str, str]:
    """Unit file name -> text for every unit of ``host``, sorted by name."""
    spec = topology.host(host)
    units = {unit_name(s): service_unit(topology, host, s, config_root=config_root,
                                        executable=executable) for s in spec.services}
    units[TARGET] = target_unit(topology, host)
    return dict(sorted(units.items()))
