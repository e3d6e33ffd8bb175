"""Versioned model directories that load without executing code.

A model is a directory ``models/NAME/`` holding ``manifest.json`` (name, version, created,
inputs with their SHA-256, parameters, metrics), ``config.json`` (every fitted part's
JSON-able configuration) and ``arrays.npz`` (its numeric arrays, read with
``allow_pickle=False``). Nothing is pickled: a model from a stranger is data, not code.
Saving writes a sibling temporary directory and renames it into place, so a crash never
leaves half a model where a service would load it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from netrobot import __version__
from netrobot.errors import NetrobotError, PathError
from netrobot.files import os_reason, output_dir

FORMAT = "netrobot-model/1"


class ModelError(NetrobotError):
    """A model directory that is missing, incomplete or of another format."""


@dataclass
class StoredModel:
    """What a model directory holds, in memory."""

    manifest: dict[str, Any]
    config: dict[str, Any]
    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def version(self) -> str:
        return str(self.manifest.get("version", ""))


def file_digest(path: str | Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_model_output(directory: str | Path) -> Path:
    """Check that a model can be saved at ``directory``: :func:`save_model` replaces what is
    there, so that must be nothing, an empty directory or a model. Raises :class:`PathError`."""
    directory = output_dir(directory)
    if directory.is_dir() and any(directory.iterdir()) and not (
            directory / "manifest.json").is_file():
        raise PathError(f"{directory}: exists and is not a netrobot model (no manifest.json); "
                        "refusing to replace it")
    return directory


def save_model(
    directory: str | Path,
    *,
    name: str,
    config: dict[str, Any],
    arrays: dict[str, np.ndarray],
    inputs: list[str | Path] = (),  # type: ignore[assignment]
    parameters: dict[str, Any] | None = None,
    metrics: dict[str, Any] | None = None,
) -> StoredModel:
    """Write a model directory atomically; its version is a digest of config and arrays."""
    directory = Path(directory)
    digest = hashlib.sha256(json.dumps(config, sort_keys=True).encode())
    for key in sorted(arrays):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(arrays[key]).tobytes())
    manifest = {
        "format": FORMAT,
        "name": name,
        "version": digest.hexdigest()[:12],
        "created_ns": time.time_ns(),
        "netrobot": __version__,
        "inputs": [{"path": str(p), "sha256": file_digest(p)} for p in inputs],
        "parameters": parameters or {},
        "metrics": metrics or {},
    }
    tmp = directory.with_name(f".{directory.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    (tmp / "config.json").write_text(json.dumps(config) + "\n")
    np.savez_compressed(tmp / "arrays.npz", **arrays)
    if directory.exists():
        old = directory.with_name(f".{directory.name}.old-{os.getpid()}")
        directory.rename(old)
        tmp.rename(directory)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(directory)
    return StoredModel(manifest, config, dict(arrays))


def load_model(directory: str | Path) -> StoredModel:
    """Read a model directory; raises :class:`ModelError` with what is wrong."""
    directory = Path(directory)
    manifest = _read_json(directory / "manifest.json")
    if manifest.get("format") != FORMAT:
        raise ModelError(f"{directory / 'manifest.json'}: format {manifest.get('format')!r}, "
                         f"expected {FORMAT!r}")
    config = _read_json(directory / "config.json")
    path = directory / "arrays.npz"
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise ModelError(f"{directory}: not a netrobot model ({path.name} missing)") from None
    except OSError as exc:
        raise ModelError(f"{path}: {os_reason(exc)}") from None
    except (ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ModelError(f"{path}: not a readable array file ({exc})") from None
    return StoredModel(manifest, config, arrays)


def _read_json(path: Path) -> dict[str, Any]:
    """One of a model's JSON files; :class:`ModelError` naming the file and what is wrong."""
    try:
        value = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise ModelError(f"{path.parent}: not a netrobot model ({path.name} missing)") from None
    except OSError as exc:
        raise ModelError(f"{path}: {os_reason(exc)}") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise ModelError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(value, dict):
        raise ModelError(f"{path}: expected a JSON object, got {type(value).__name__}")
    return value


def check_kind(config: Mapping[str, Any], kind: str) -> None:
    """Refuse a saved part's config that is not of ``kind`` (its ``"kind"`` entry)."""
    if config.get("kind") != kind:
        raise ValueError(f"not a {kind} config: kind={config.get('kind')!r}")


def prefixed(prefix: str, arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A part's arrays under ``prefix`` (``"encoder."``), as its owner saves them."""
    return {prefix + k: v for k, v in arrays.items()}


def unprefixed(prefix: str, arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays saved under ``prefix``, without it: what the part itself loads."""
    return {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
