"""A topology's per-host Zenoh configurations (and, in ``netrobot deploy render``, its
systemd units): pure functions from a :class:`Topology` to dicts and text.

Each host gets ``client.json5`` (what its services open: Zenoh client mode, connected to the
site's router; loopback on the router host) and the router host also ``router.json5``
(router mode, listening on ``port``). Multicast scouting is off everywhere: a shop's
endpoints are explicit. Clients keep retrying the router (``connect/exit_on_failure``
false, retry period capped at 1 s), so services may start before it and reconnect within
about a second after it restarts.
"""

from __future__ import annotations

from typing import Any

from netrobot.deploy.topology import Topology

RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}


def client_config(topology: Topology, host: str) -> dict[str, Any]:
    """The Zenoh config of ``host``'s services (client mode, connected to the router)."""
    topology.host(host)
    return {
        "mode": "client",
        "connect": {"endpoints": [topology.router_endpoint(from_host=host)],
                    "timeout_ms": -1, "exit_on_failure": False, "retry": dict(RETRY)},
        "scouting": {"multicast": {"enabled": False}},
    }


def router_config(topology: Topology) -> dict[str, Any]:
    """The Zenoh config of the site's router (listens on every interface at ``port``)."""
    proto = "tls" if topology.security.tls else "tcp"
    return {
        "mode": "router",
        "listen": {"endpoints": [f"{proto}/0.0.0.0:{topology.router_host.port}"]},
        "scouting": {"multicast": {"enabled": False}},
    }
