"""A small error hierarchy whose messages say what was wrong and how to fix it."""

from __future__ import annotations


class NetrobotError(Exception):
    """Base class of every error netrobot raises on purpose."""


class ConfigError(NetrobotError):
    """A configuration file or command-line value is invalid; raised before any session opens."""


class KeyExprError(NetrobotError):
    """A key expression does not follow the netrobot key scheme."""


class SampleError(NetrobotError):
    """A sample could not be decoded or does not match its schema.

    ``reason`` is a short machine-readable category used as a health counter name
    (``bad_json``, ``schema``, ``oversized``, ``unknown_schema``, ``bad_encoding``, ``non_finite``;
    ``wrong_schema``: another schema than the key's kind carries, ``bad_key``: a malformed
    ``netrobot/`` key, ``depth_size``: pixels that are not ``width * height * 2`` bytes,
    ``clock``: a stamp the receiving service's clock does not believe).
    """

    def __init__(self, reason: str, message: str, *, key: str | None = None) -> None:
        self.reason = reason
        self.key = key
        where = f" on {key!r}" if key else ""
        super().__init__(f"{reason}{where}: {message}")


class PathError(NetrobotError):
    """A file or directory a command was given cannot be used (see :mod:`netrobot.files`)."""


class RecordingError(NetrobotError):
    """An MCAP recording cannot be read, written or recovered."""


class SimulationError(NetrobotError):
    """A simulation stopped making progress (a script waits for something that never happens)."""
