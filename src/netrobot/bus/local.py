"""In-process Zenoh peers on loopback: for tests, the demo and benchmarks.

No multicast: the first peer listens on a free loopback port, the others connect to it.
"""

from __future__ import annotations

import contextlib
import socket
import time
from collections.abc import Iterator

import zenoh

from netrobot.bus.session import SessionSettings, open_session
from netrobot.errors import ConfigError


def free_port() -> int:
    """A TCP port on 127.0.0.1 free at the time of the call."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def loopback_endpoint(port: int | None = None) -> str:
    return f"tcp/127.0.0.1:{port or free_port()}"


def wait_connected(session: zenoh.Session, peers: int, timeout: float = 5.0) -> None:
    """Block until ``session`` sees ``peers`` other sessions (peers or routers)."""
    deadline = time.monotonic() + timeout
    while True:
        seen = len(list(session.info.peers_zid())) + len(list(session.info.routers_zid()))
        if seen >= peers:
            return
        if time.monotonic() > deadline:
            raise ConfigError(f"only {seen} of {peers} Zenoh peers connected after {timeout} s")
        time.sleep(0.01)


@contextlib.contextmanager
def local_peers(n: int, *, site: str = "test") -> Iterator[list[zenoh.Session]]:
    """``n`` connected peer sessions in this process; closed on exit."""
    endpoint = loopback_endpoint()
    hub = SessionSettings(listen=(endpoint,), site=site)
    others = SessionSettings(connect=(endpoint,), listen=("tcp/127.0.0.1:0",), site=site)
    with contextlib.ExitStack() as stack:
        sessions = [stack.enter_context(open_session(hub))]
        for _ in range(n - 1):
            sessions.append(stack.enter_context(open_session(others)))
        for session in sessions:  # gossip meshes the peers; wait for every link
            wait_connected(session, n - 1)
        yield sessions
