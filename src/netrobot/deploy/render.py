"""A topology's per-host Zenoh configurations and systemd units: pure functions from a
:class:`Topology` (and, with ``security.auth``, the hosts' passwords) to dicts and text.

Each host gets ``client.json5`` (what its services open: Zenoh client mode, connected to the
site's router; loopback on the router host) and the router host also ``router.json5``
(router mode, listening on ``port`` on every interface, or on loopback only when the
router's address is a loopback one: a one-machine site). Multicast scouting is off
everywhere: a shop's endpoints are explicit. Clients keep retrying the router
(``connect/exit_on_failure`` false, retry period capped at 1 s), so services may start
before it and reconnect within about a second after it restarts. TLS, passwords and access
control come from :mod:`netrobot.deploy.security`.

``netrobot deploy render TOPOLOGY -o DIR`` writes :func:`render` as this tree::

    DIR/<host>/client.json5                      -> /etc/netrobot/<host>/client.json5
    DIR/<host>/router.json5   (router host)      -> /etc/netrobot/<host>/router.json5
    DIR/<host>/systemd/netrobot-<service>.service, netrobot.target  -> /etc/systemd/system/

The units name the configs at ``<config_root>/<host>/`` (default ``/etc/netrobot``), so a
host's directory is copied as it is; with auth ``client.json5`` holds the host's password
(Zenoh reads it only from the config) and is written 0600.
"""

from __future__ import annotations

import ipaddress
import json
from collections.abc import Mapping
from typing import Any

from netrobot.deploy import security, systemd
from netrobot.deploy.commands import ROUTER_COMMAND
from netrobot.deploy.topology import Topology

RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
CLIENT = "client.json5"
ROUTER = "router.json5"


def has_edge_router(topology: Topology, host: str) -> bool:
    """Whether ``host`` (not the site router's) runs its own router: an edge router."""
    return host != topology.router and any(
        s.command == ROUTER_COMMAND for s in topology.host(host).services)


def _retrying(endpoint: str) -> dict[str, Any]:
    return {"endpoints": [endpoint], "timeout_ms": -1, "exit_on_failure": False,
            "retry": dict(RETRY)}


def client_config(topology: Topology, host: str,
                  secrets: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The Zenoh config of ``host``'s services (client mode, connected to the router).

    On a host with an edge router they connect to it on loopback (plain TCP, the host's
    user and password: the link never leaves the host), so they keep talking to each
    other, and its buffer recorder keeps recording, while the host is cut off from the
    site. ``secrets``: host -> password, needed when ``security.auth`` is on (a clear
    :class:`ConfigError` otherwise, rather than a session that never authenticates).
    """
    scouting = {"multicast": {"enabled": False}}
    if has_edge_router(topology, host):
        local = f"tcp/127.0.0.1:{topology.host(host).port}"
        config = {"mode": "client", "connect": _retrying(local), "scouting": scouting}
        auth = security.client_security(topology, host, secrets).get("auth")
        if auth:  # a router with a password accepts only clients that have one
            config["transport"] = {"auth": auth}
        return config
    config: dict[str, Any] = {
        "mode": "client",
        "connect": _retrying(topology.router_endpoint(from_host=host)),
        "scouting": scouting,
    }
    transport = security.client_security(topology, host, secrets)
    if transport:
        config["transport"] = transport
    return config


def edge_router_config(topology: Topology, host: str,
                       secrets: Mapping[str, str] | None = None) -> dict[str, Any]:
    """A host's own router: listens on loopback for the host's services and links to the
    site router as the host (its TLS certificate, user and password; the site's ACL for
    the host applies to what crosses that link)."""
    config: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": [f"tcp/127.0.0.1:{topology.host(host).port}"]},
        "connect": _retrying(topology.router_endpoint(from_host=host)),
        "scouting": {"multicast": {"enabled": False}},
    }
    transport = security.client_security(topology, host, secrets)
    if "link" in transport:  # TLS to the site, plain TCP on loopback
        transport["link"]["protocols"] = ["tls", "tcp"]
    if "auth" in transport:  # its own host's services, on loopback
        transport["auth"]["usrpwd"]["dictionary_file"] = security.host_users_file_path(
            topology, host)
    if transport:
        config["transport"] = transport
    return config


def listen_address(topology: Topology) -> str:
    """Every interface, unless the router's address is loopback (then only loopback)."""
    try:
        loopback = ipaddress.ip_address(topology.router_host.address).is_loopback
    except ValueError:
        loopback = topology.router_host.address == "localhost"
    return "127.0.0.1" if loopback else "0.0.0.0"


def router_config(topology: Topology) -> dict[str, Any]:
    """The Zenoh config of the site's router, with its TLS, user dictionary and ACL."""
    proto = "tls" if topology.security.tls else "tcp"
    config: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": [
            f"{proto}/{listen_address(topology)}:{topology.router_host.port}"]},
        "scouting": {"multicast": {"enabled": False}},
    }
    transport = security.router_security(topology)
    if transport:
        config["transport"] = transport
    acl = security.access_control(topology)
    if acl is not None:
        config["access_control"] = acl
    return config


def to_json5(config: Mapping[str, Any], comment: str = "") -> str:
    """Stable text of a config (sorted keys; JSON is JSON5), with an optional comment."""
    head = "".join(f"// {line}\n" for line in comment.splitlines())
    return head + json.dumps(config, indent=2, sort_keys=True) + "\n"


def render_host(topology: Topology, host: str, secrets: Mapping[str, str] | None = None, *,
                config_root: str = systemd.DEFAULT_CONFIG_ROOT,
                executable: str = systemd.DEFAULT_EXECUTABLE) -> dict[str, str]:
    """Relative path -> text of everything one host needs, sorted by path."""
    comment = (f"Rendered by 'netrobot deploy render' for host {host} of site "
               f"{topology.site_name}: edit the topology, not this file.")
    files = {CLIENT: to_json5(client_config(topology, host, secrets), comment)}
    if host == topology.router:
        files[ROUTER] = to_json5(router_config(topology), comment)
    elif has_edge_router(topology, host):
        files[ROUTER] = to_json5(edge_router_config(topology, host, secrets), comment)
    for name, text in systemd.host_units(topology, host, config_root=config_root,
                                         executable=executable).items():
        files[f"systemd/{name}"] = text
    return dict(sorted(files.items()))


def render(topology: Topology, secrets: Mapping[str, str] | None = None, *,
           config_root: str = systemd.DEFAULT_CONFIG_ROOT,
           executable: str = systemd.DEFAULT_EXECUTABLE) -> dict[str, str]:
    """``<host>/<path>`` -> text for every host of the topology, sorted."""
    files = {}
    for host in sorted(topology.hosts):
        for path, text in render_host(topology, host, secrets, config_root=config_root,
                                      executable=executable).items():
            files[f"{host}/{path}"] = text
    return files


def is_secret(path: str, topology: Topology) -> bool:
    """Whether a rendered file holds a password (written 0600)."""
    return topology.security.auth and path.rsplit("/", 1)[-1] in (CLIENT, ROUTER)
