"""The shop's machines described once: hosts, their Zenoh endpoints and roles, and which
services run where with which arguments.

A topology is YAML (``deploy/shop.yaml`` is the shipped example)::

    site: camera-shop               # a shipped site's name, or a site file
    router: compute                 # the host that runs the site's Zenoh router
    security: {tls: true, auth: true}
    hosts:
      compute:
        address: 10.0.0.1           # how the other hosts reach it
        port: 7447                  # the router's port (router host only)
        services:
          - {name: router, command: router}
          - {name: recorder, command: record, args: ["-o", "/var/lib/netrobot/recordings"]}
      sensors-1:
        address: 10.0.0.2
        services:
          - {name: tracker, command: track}
    acl:                            # what each host's user may subscribe to (and put on)
      sensors-1: {subscribe: ["perception/**"]}

Every service runs ``netrobot <command> <args>`` with the host's rendered Zenoh config
(``--config``), the site (``--site``) and its instance name ``<host>.<name>``; a host's
services connect to the router as Zenoh clients, the router host's as well (through
loopback). Keys in ``acl`` are relative to ``netrobot/<site>/``; a listed host puts on its
own services' keys (:mod:`netrobot.deploy.manifest`) and any extra ``put`` keys, and reads
``system/**`` (liveliness, health), so ``netrobot status`` sees every service. Pure data and
validation: no I/O beyond reading the file.
"""

from __future__ import annotations

import re
from pathlib import Path

import msgspec

from netrobot.errors import ConfigError, KeyExprError
from netrobot.shop.site import is_site_file, site_name
from netrobot.yamlfile import read_yaml

NAME = re.compile(r"^[a-z0-9][a-z0-9-]{0,62}$")
"""Host and service names: they become systemd unit names, Zenoh users and file names."""


class ServiceSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One service on one host: ``netrobot <command> <args>``."""

    name: str
    command: str
    args: list[str] = []
    env: dict[str, str] = {}
    restart: bool = True
    """Restart when it exits (with backoff); False for one-shot jobs."""


class HostSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    address: str
    """IP or DNS name the other hosts connect to."""
    port: int = 7447
    """The router's listening port (used on the router host)."""
    user: str = "netrobot"
    """The Unix user the rendered systemd units run as."""
    workdir: str = "/var/lib/netrobot"
    services: list[ServiceSpec] = []


class SecuritySpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    tls: bool = False
    """TLS on every link, certificates from ``netrobot deploy certs``."""
    auth: bool = False
    """User/password authentication: one Zenoh user per host (its name)."""
    certs_dir: str = "/etc/netrobot/certs"
    """Where each host finds ``ca.pem``, ``<host>.pem`` and ``<host>.key``."""
    secrets_dir: str = "/etc/netrobot/secrets"
    """Where each host finds its password (and the router the users file)."""


class AclSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    put: list[str] = []
    subscribe: list[str] = []


class Topology(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    site: str
    """The site: a shipped site's name or a site file (relative to the topology file); every
    service gets it as ``--site``."""
    router: str
    hosts: dict[str, HostSpec]
    security: SecuritySpec = SecuritySpec()
    acl: dict[str, AclSpec] = {}
    """Per host user; a host not listed may put and subscribe anything (no ACL for it). A
    listed host's ``put`` adds to its services' own keys (never another host's)."""

    @property
    def site_name(self) -> str:
        """The site's name on the bus (read from the site file when one is given)."""
        return site_name(self.site)

    @property
    def router_host(self) -> HostSpec:
        return self.hosts[self.router]

    def host(self, name: str) -> HostSpec:
        try:
            return self.hosts[name]
        except KeyError:
            raise ConfigError(f"no host {name!r} in the topology; hosts: "
                              f"{sorted(self.hosts)}") from None

    def router_endpoint(self, *, from_host: str | None = None) -> str:
        """The router's endpoint as ``from_host`` reaches it (loopback on the router host)."""
        proto = "tls" if self.security.tls else "tcp"
        r = self.router_host
        address = "127.0.0.1" if from_host == self.router else r.address
        return f"{proto}/{address}:{r.port}"


def check(topology: Topology, origin: str = "topology") -> Topology:
    """Cross-field rules msgspec cannot express; raises :class:`ConfigError` naming them."""
    try:
        name = topology.site_name
    except (ConfigError, KeyExprError) as exc:
        raise ConfigError(f"{origin}: site: {exc}") from None
    if not NAME.match(name):
        raise ConfigError(f"{origin}: site name {name!r} must match {NAME.pattern}")
    if topology.router not in topology.hosts:
        raise ConfigError(f"{origin}: router host {topology.router!r} is not among the hosts "
                          f"{sorted(topology.hosts)}")
    for host, spec in topology.hosts.items():
        if not NAME.match(host):
            raise ConfigError(f"{origin}: host name {host!r} must match {NAME.pattern}")
        names = [s.name for s in spec.services]
        for name in names:
            if not NAME.match(name):
                raise ConfigError(f"{origin}: service {host}/{name} must match {NAME.pattern}")
        duplicates = {n for n in names if names.count(n) > 1}
        if duplicates:
            raise ConfigError(f"{origin}: host {host} has services {sorted(duplicates)} twice")
        if not 0 < spec.port < 65536:
            raise ConfigError(f"{origin}: host {host} port {spec.port} is out of range")
    for user in topology.acl:
        if user not in topology.hosts:
            raise ConfigError(f"{origin}: acl names {user!r}, which is not a host")
    if topology.acl and not topology.security.auth:
        raise ConfigError(f"{origin}: acl needs security.auth (users identify the hosts)")
    return topology


def load_topology(path: str | Path) -> Topology:
    """Read and validate a topology YAML file; a site file it names relative to itself is
    made absolute (the services run elsewhere)."""
    topology = read_yaml(path, Topology, "topology")
    if is_site_file(topology.site) and not Path(topology.site).is_absolute():
        resolved = (Path(path).parent / topology.site).resolve()
        topology = msgspec.structs.replace(topology, site=str(resolved))
    return check(topology, str(path))
