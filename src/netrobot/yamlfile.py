"""Typed YAML files (scenarios, topologies): one way to read them, one kind of error."""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

import msgspec
import msgspec.yaml

from netrobot.errors import ConfigError

T = TypeVar("T")


def read_yaml(path: str | Path, type_: type[T], what: str) -> T:
    """``path`` decoded as ``type_``; a :class:`ConfigError` naming the file and the field
    when it is missing, not YAML, or does not fit (``what``: "scenario", "topology")."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} file {path} does not exist")
    try:
        return msgspec.yaml.decode(path.read_bytes(), type=type_)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except msgspec.DecodeError as exc:  # the YAML parser's message spans lines
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None
