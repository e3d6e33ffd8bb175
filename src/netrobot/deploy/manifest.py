"""What each ``netrobot`` command publishes, so a topology says who may put on which key.

A host on a secured site gets put rights only on the keys of the services it runs: the
tracker's host on ``perception/track/*``, a detector's host on the detections of its own
sensor, and every service's host on that service's liveliness token and health keys alone.
Those keys follow from the topology: a service ``<name>`` on host ``<host>`` runs as
instance ``<host>.<name>`` (:func:`instance_of`; ``netrobot up`` and the rendered units pass
``--instance``), its token is ``system/alive/<service>/<host>.<name>`` and its health
``system/health/<host>.<name>``. Pure data; keys are relative to ``netrobot/<site>/``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from netrobot.deploy.topology import ServiceSpec, Topology
from netrobot.errors import ConfigError


@dataclass(frozen=True)
class CommandManifest:
    """One command: the service it runs and the keys it publishes.

    ``publishes`` may name a command-line option, ``{--sensor}``, replaced by its value in
    the service's ``args`` (or by ``defaults[option]``; with neither the topology is wrong).
    """

    service: str | None
    """The service's name in its liveliness key (``Service.name``); None: not a service."""
    publishes: tuple[str, ...] = ()
    defaults: dict[str, str] = field(default_factory=dict)


MANIFESTS: dict[str, CommandManifest] = {
    "router": CommandManifest(None),
    "record": CommandManifest("recorder"),
    "kinect": CommandManifest("depth-camera", ("perception/depth/{--sensor}",)),
    "detect": CommandManifest("detector", ("perception/detections/{--sensor}",)),
    "track": CommandManifest("tracker", ("perception/track/*",)),
    "phones": CommandManifest("phones", ("speech/utterance/*", "speech/association/*")),
    "segments": CommandManifest("segmentation", ("behaviour/segment/*",)),
    "formations": CommandManifest("formation", ("behaviour/formation/*",)),
    "clusters": CommandManifest("clusters", ("speech/cluster/*",)),
    "behave": CommandManifest(
        "behaviour", ("behaviour/customer_action/*", "behaviour/action/{--robot-id}"),
        {"--robot-id": "robot-1"}),
    "robot": CommandManifest("robot", ("robot/state/{--id}",), {"--id": "robot-1"}),
    # and, outside the site's keys, ROS 2's own (<domain>/<topic>/..., @ros2_lv/<domain>/...):
    # a host running it is left out of the acl, whose keys are the site's
    "ros2": CommandManifest("ros2-robot", ("robot/state/{--robot-id}",),
                            {"--robot-id": "robot-1"}),
    "announce": CommandManifest(None, ("learning/model/*",)),
    "view": CommandManifest("view"),
    "simulate": CommandManifest(
        "simulator", ("truth/**", "perception/depth/*", "speech/utterance/*")),
}
_OPTION = re.compile(r"\{(--[a-z-]+)\}")


def manifest_of(command: str, where: str) -> CommandManifest:
    try:
        return MANIFESTS[command]
    except KeyError:
        raise ConfigError(f"{where}: command {command!r} has no manifest, so its put rights "
                          f"are unknown; known: {', '.join(sorted(MANIFESTS))}") from None


def option_value(args: list[str], option: str) -> str | None:
    """The value of ``--option VALUE`` or ``--option=VALUE`` in ``args`` (the last one)."""
    value = None
    for i, arg in enumerate(args):
        if arg == option and i + 1 < len(args):
            value = args[i + 1]
        elif arg.startswith(option + "="):
            value = arg.split("=", 1)[1]
    return value


def instance_of(host: str, service: ServiceSpec) -> str | None:
    """The instance name a service runs as: its own ``--instance``, else ``<host>.<name>``;
    None for a command that runs no service (no liveliness, no health)."""
    manifest = MANIFESTS.get(service.command)
    if manifest is None or manifest.service is None:
        return None
    return option_value(service.args, "--instance") or f"{host}.{service.name}"


def service_keys(topology: Topology, host: str, service: ServiceSpec) -> list[str]:
    """Every key ``service`` on ``host`` puts on (liveliness tokens included)."""
    where = f"service {host}/{service.name}"
    manifest = manifest_of(service.command, where)
    out = []
    for pattern in manifest.publishes:
        def value(match: re.Match[str]) -> str:
            option = match.group(1)
            found = option_value(service.args, option) or manifest.defaults.get(option)
            if found is None:
                raise ConfigError(f"{where}: {service.command} needs {option} (it names the "
                                  f"keys the service publishes)")
            return found

        out.append(_OPTION.sub(value, pattern))
    instance = instance_of(host, service)
    if instance is not None:
        out += [f"system/alive/{manifest.service}/{instance}", f"system/health/{instance}"]
    return out


def host_keys(topology: Topology, host: str) -> list[str]:
    """Every key the services of ``host`` put on, sorted."""
    return sorted({k for s in topology.host(host).services
                   for k in service_keys(topology, host, s)})
