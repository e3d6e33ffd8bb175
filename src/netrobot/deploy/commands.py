"""How a topology's service becomes a command line: the same argv for the supervisor
(``netrobot up``) and the rendered systemd units, so the two never drift apart."""

from __future__ import annotations

import sys
from pathlib import Path

from netrobot.deploy.manifest import instance_of, option_value
from netrobot.deploy.topology import ServiceSpec, Topology

ROUTER_COMMAND = "router"


def service_argv(topology: Topology, host: str, service: ServiceSpec, config: str | Path, *,
                 executable: str | None = None) -> list[str]:
    """``netrobot <command> --config <host config> --site <site> [--instance <host>.<name>]
    <args>``.

    ``executable``: the program that runs ``netrobot`` (default: this interpreter with
    ``-m netrobot``; the rendered units use the installed ``netrobot`` script). The router
    gets the router-mode config, every other service the host's client config. A service
    runs as instance ``<host>.<name>`` (unless its args name one): the access control lets
    only that host put that instance's liveliness token and health.
    """
    program = [executable] if executable else [sys.executable, "-m", "netrobot"]
    mode = "router" if service.command == ROUTER_COMMAND else "client"
    instance = instance_of(host, service)
    named = ([] if instance is None or option_value(service.args, "--instance")
             else ["--instance", instance])
    return [*program, service.command, "--config", str(config), "--mode", mode,
            "--site", topology.site, *named, *service.args]


def config_name(service: ServiceSpec) -> str:
    """Which rendered Zenoh config a service uses: ``router.json5`` or ``client.json5``."""
    return "router.json5" if service.command == ROUTER_COMMAND else "client.json5"
