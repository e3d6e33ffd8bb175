"""Typed YAML files (sites, scenarios, topologies): one way to find and read them, one kind
of error."""

from __future__ import annotations

import importlib.resources
from pathlib import Path
from typing import TypeVar

import msgspec
import msgspec.yaml

from netrobot.errors import ConfigError

T = TypeVar("T")


def shipped_dir(folder: str) -> Path:
    """Where the shipped YAML files of ``folder`` (``sites``, ``scenarios``) are: the copy
    packaged in a wheel (``netrobot/_<folder>``), else the checkout's top-level folder."""
    packaged = importlib.resources.files("netrobot") / f"_{folder}"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / folder


def shipped_names(folder: str) -> list[str]:
    """The names of the shipped YAML files of ``folder``."""
    return sorted(p.stem for p in shipped_dir(folder).glob("*.yaml"))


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
