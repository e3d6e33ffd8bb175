"""pytest fixtures for end-to-end tests with real in-process Zenoh peers.

Registered as a pytest plugin (entry point ``netrobot``), so any project that installs
netrobot gets ``zenoh_peers``: ``a, b = zenoh_peers(2)`` gives two connected peer sessions
on free loopback ports, no multicast, closed after the test.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import pytest
import zenoh

from netrobot.bus.local import local_peers


@pytest.fixture
def zenoh_peers() -> Iterator[Callable[..., list[zenoh.Session]]]:
    with contextlib.ExitStack() as stack:

        def make(n: int = 2, *, site: str = "test") -> list[zenoh.Session]:
            return stack.enter_context(local_peers(n, site=site))

        yield make
