"""Several "hosts" on one Linux machine: network namespaces on a bridge, as a shop's PCs on
its Ethernet switch. For the multi-host test and ``bench/faults.py``; needs root and
``ip`` (iproute2).

Each host is a namespace with one veth whose other end is on a bridge in the calling
namespace, which also gets an address on the subnet (the observer: a test or benchmark
process that reaches every host). Cutting a host's link sets its bridge-side end down: the
host keeps running, as with a pulled cable.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, field

from netrobot.errors import NetrobotError


class NamespaceError(NetrobotError):
    """Network namespaces cannot be made here (not root, no iproute2, no permission)."""


def _ip(*args: str, netns: str | None = None) -> None:
    cmd = ["ip", *(["-n", netns] if netns else []), *args]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise NamespaceError(f"{' '.join(cmd)}: {done.stderr.strip() or done.returncode}")


@dataclass
class NetnsLab:
    """Hosts ``names`` at ``<prefix>.1``, ``.2``, ... on a /24; the observer at ``.254``."""

    names: Sequence[str]
    prefix: str = "10.213.7"
    tag: str = field(default_factory=lambda: f"nr{os.getpid() % 100000}")

    def __post_init__(self) -> None:
        self.addresses = {n: f"{self.prefix}.{k + 1}" for k, n in enumerate(self.names)}
        self.observer = f"{self.prefix}.254"
        self.bridge = f"{self.tag}br"
        self._made: list[str] = []

    def netns(self, host: str) -> str:
        return f"{self.tag}-{host}"

    def _veth(self, host: str) -> str:
        return f"{self.tag}v{self.names.index(host)}"

    def up(self) -> NetnsLab:
        """Create the bridge, the namespaces and their links (undone by :meth:`down`)."""
        if os.geteuid() != 0 or shutil.which("ip") is None:
            raise NamespaceError("network namespaces need root and iproute2's ip")
        try:
            _ip("link", "add", self.bridge, "type", "bridge")
            self._made.append("bridge")
            _ip("addr", "add", f"{self.observer}/24", "dev", self.bridge)
            _ip("link", "set", self.bridge, "up")
            for host in self.names:
                ns, veth = self.netns(host), self._veth(host)
                _ip("netns", "add", ns)
                self._made.append(ns)
                _ip("link", "add", veth, "type", "veth", "peer", "name", "eth0", "netns", ns)
                _ip("link", "set", veth, "master", self.bridge)
                _ip("link", "set", veth, "up")
                _ip("addr", "add", f"{self.addresses[host]}/24", "dev", "eth0", netns=ns)
                _ip("link", "set", "eth0", "up", netns=ns)
                _ip("link", "set", "lo", "up", netns=ns)
        except NamespaceError:
            self.down()
            raise
        return self

    def down(self) -> None:
        """Remove what :meth:`up` made (namespaces take their veth ends with them)."""
        for made in reversed(self._made):
            if made == "bridge":
                subprocess.run(["ip", "link", "del", self.bridge], capture_output=True,
                               check=False)
            else:
                subprocess.run(["ip", "netns", "del", made], capture_output=True, check=False)
        self._made.clear()

    def cut(self, host: str) -> None:
        """Pull ``host``'s cable: its link to the switch goes down."""
        _ip("link", "set", self._veth(host), "down")

    def restore(self, host: str) -> None:
        _ip("link", "set", self._veth(host), "up")

    def command(self, host: str, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside ``host``'s namespace."""
        return ["ip", "netns", "exec", self.netns(host), *argv]

    def __enter__(self) -> NetnsLab:
        return self.up()

    def __exit__(self, *exc: object) -> None:
        self.down()
