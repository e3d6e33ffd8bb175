"""Small helpers for tests: waiting on a real bus (no fixed sleeps where a condition exists),
and where the real data lives."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path


def wait_until(
    condition: Callable[[], bool], timeout: float = 10.0, what: str = "condition"
) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.01)


REAL_DATA = Path(os.environ.get(
    "NETROBOT_REAL_DATA",
    Path(__file__).resolve().parents[2] / "shared/data/camera-shop-hh/interactions.csv"))
"""The real camera-shop interactions (``../shared`` beside the repository, or
``$NETROBOT_REAL_DATA``); the tests that use it skip when it is absent."""


class PrivateNetwork:
    """A network namespace with only its own loopback, for tests of the embedded default.

    With no session flags every netrobot command joins the machine-wide local bus on
    ``tcp/127.0.0.1:7447``; this machine is shared with other engineers' test suites, so a
    test that starts such commands runs them in here (``ip netns exec``) and meets no one
    else's processes. Needs root and iproute2 (as the deploy tests' namespaces do).
    """

    _made = 0

    def __init__(self) -> None:
        PrivateNetwork._made += 1
        self.name = f"nrt{os.getpid()}x{PrivateNetwork._made}"

    def __enter__(self) -> PrivateNetwork:
        import pytest

        if os.geteuid() != 0 or shutil.which("ip") is None:
            pytest.skip("a private network namespace needs root and iproute2's ip")
        for argv in (["ip", "netns", "add", self.name],
                     ["ip", "-n", self.name, "link", "set", "lo", "up"]):
            done = subprocess.run(argv, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                self.__exit__()
                raise RuntimeError(f"{' '.join(argv)}: {done.stderr.strip()}")
        return self

    def __exit__(self, *exc: object) -> None:
        subprocess.run(["ip", "netns", "del", self.name], capture_output=True, check=False)

    def argv(self, argv: list[str]) -> list[str]:
        """``argv`` run inside the namespace."""
        return ["ip", "netns", "exec", self.name, *argv]

    def listening(self) -> list[str]:
        """Local addresses of every listening TCP and UDP socket in the namespace."""
        done = subprocess.run(self.argv(["ss", "-ltunH"]), capture_output=True, text=True,
                              check=True)
        return [line.split()[4] for line in done.stdout.splitlines() if line.strip()]
