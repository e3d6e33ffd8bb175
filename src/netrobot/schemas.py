"""Load the JSON Schemas in ``schemas/`` and validate samples against them.

The files are draft 2020-12 and share ``header.schema.json`` through ``allOf``. For MCAP
schema records (which must be self-contained) each schema is *bundled*: header properties
merged in, so one document describes one sample. Validation itself runs on the mirrored
types (:mod:`netrobot.codec`), which tests prove equivalent to these files.
"""

from __future__ import annotations

import copy
import functools
import importlib.resources
from pathlib import Path
from typing import Any

import orjson

from netrobot.errors import SampleError

HEADER_FILE = "header.schema.json"


def schema_dir() -> Path:
    """Directory holding the schema files: packaged copy in a wheel, ``schemas/`` in a checkout."""
    packaged = importlib.resources.files("netrobot") / "_schemas"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "schemas"


@functools.cache
def _documents() -> dict[str, dict[str, Any]]:
    """Schema name (the ``title``) -> raw document, for every file in :func:`schema_dir`."""
    docs: dict[str, dict[str, Any]] = {}
    for path in sorted(schema_dir().glob("*.schema.json")):
        doc = orjson.loads(path.read_bytes())
        docs[doc["title"]] = doc
    return docs


def schema_names() -> list[str]:
    """Names of every sample schema (the header excluded)."""
    return [name for name, doc in _documents().items() if not _is_header(doc)]


def _is_header(doc: dict[str, Any]) -> bool:
    return doc["$id"].endswith("/" + HEADER_FILE)


def raw_schema(name: str) -> dict[str, Any]:
    """The schema document exactly as stored in ``schemas/``."""
    try:
        return _documents()[name]
    except KeyError:
        raise SampleError("unknown_schema", f"no schema named {name!r} in {schema_dir()}") from None


@functools.cache
def bundled_schema(name: str) -> dict[str, Any]:
    """A self-contained copy of one schema: the shared header merged into its properties."""
    doc = copy.deepcopy(raw_schema(name))
    header = next(d for d in _documents().values() if _is_header(d))
    doc.pop("allOf", None)
    doc["properties"] = {**header["properties"], **doc["properties"]}
    doc["required"] = [*header["required"], *doc.get("required", [])]
    doc["additionalProperties"] = doc.pop("unevaluatedProperties", False)
    return doc


@functools.cache
def schema_bytes(name: str) -> bytes:
    """Bundled schema as JSON bytes, as stored in MCAP schema records."""
    return orjson.dumps(bundled_schema(name), option=orjson.OPT_SORT_KEYS)
