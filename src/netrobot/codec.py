"""Encode samples to bytes on the bus and decode them back, validating at the boundary.

Structured samples travel as JSON with the Zenoh encoding ``application/json;<schema>``.
Depth frames travel as raw little-endian 16-bit pixels (``application/octet-stream;
netrobot.DepthFrame``) with their JSON header in the Zenoh attachment, so no per-pixel Python
work happens on either side.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np

from netrobot.errors import SampleError
from netrobot.messages import SAMPLE_TYPES, DepthFrame, Sample

JSON_ENCODING = "application/json"
RAW_ENCODING = "application/octet-stream"
DEPTH_SCHEMA = DepthFrame.schema_name
MAX_JSON_BYTES = 1 << 20
"""Largest structured sample accepted (1 MiB); larger ones are rejected as ``oversized``."""


@dataclass(frozen=True, slots=True)
class Wire:
    """One sample as it crosses the bus: payload, encoding string and optional attachment."""

    payload: bytes
    encoding: str
    attachment: bytes | None = None


def encoding_for(schema_name: str) -> str:
    """Zenoh encoding string of a schema: ``<mime>;<schema name>``."""
    mime = RAW_ENCODING if schema_name == DEPTH_SCHEMA else JSON_ENCODING
    return f"{mime};{schema_name}"


def split_encoding(encoding: str) -> tuple[str, str | None]:
    """Split ``'application/json;netrobot.PersonTrack'`` into mime type and schema name."""
    mime, _, schema = str(encoding).partition(";")
    return mime, (schema or None)


_encoder = msgspec.json.Encoder()


@functools.cache
def _decoder(schema_name: str) -> msgspec.json.Decoder:
    # msgspec checks types, required and unknown fields, enums and the numeric and length
    # bounds declared in netrobot.messages; tests/test_schemas.py proves these are exactly
    # the constraints of the JSON Schema files, and that both accept and reject alike.
    try:
        return msgspec.json.Decoder(SAMPLE_TYPES[schema_name])
    except KeyError:
        raise SampleError("unknown_schema", f"no schema named {schema_name!r}") from None


def encode(sample: Sample) -> Wire:
    """Serialise and validate a structured sample; NaN or infinity is refused, not nulled."""
    if isinstance(sample, DepthFrame):
        raise SampleError("bad_encoding", "depth frames carry pixels: use encode_depth()")
    payload = _encoder.encode(sample)
    _check_finite(sample, type(sample).__name__)
    decode_json(payload, sample.schema_name)
    return Wire(payload, encoding_for(sample.schema_name))


def _check_finite(value: Any, path: str) -> None:
    # msgspec writes NaN as null, which an optional field would silently accept.
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SampleError("non_finite", f"{path} is {value}")
    elif isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            _check_finite(getattr(value, name), f"{path}.{name}")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check_finite(item, f"{path}[{i}]")
    elif isinstance(value, dict):
        for name, item in value.items():
            _check_finite(item, f"{path}[{name!r}]")


def encode_depth(header: DepthFrame, pixels: np.ndarray) -> Wire:
    """Depth frame as raw uint16 bytes plus its JSON header as the attachment."""
    if pixels.dtype != np.uint16 or pixels.shape != (header.height, header.width):
        raise SampleError(
            "schema",
            f"depth pixels must be uint16 of shape ({header.height}, {header.width}), "
            f"got {pixels.dtype} {pixels.shape}",
        )
    attachment = _encoder.encode(header)
    _check_finite(header, "DepthFrame")
    decode_json(attachment, DEPTH_SCHEMA)
    data = pixels.astype("<u2", copy=False)
    return Wire(np.ascontiguousarray(data).tobytes(), encoding_for(DEPTH_SCHEMA), attachment)


def decode_json(payload: bytes, schema_name: str, *, key: str | None = None) -> Sample:
    """Parse and validate a structured payload into its typed struct (the recorder's path)."""
    if len(payload) > MAX_JSON_BYTES:
        raise SampleError(
            "oversized", f"{len(payload)} bytes exceeds the {MAX_JSON_BYTES}-byte limit", key=key
        )
    try:
        return _decoder(schema_name).decode(payload)
    except msgspec.ValidationError as exc:
        raise SampleError("schema", f"{schema_name}: {exc}", key=key) from None
    except msgspec.DecodeError as exc:
        raise SampleError("bad_json", str(exc), key=key) from None


def decode(wire: Wire, *, key: str | None = None) -> Sample | tuple[DepthFrame, np.ndarray]:
    """Decode a sample from the bus into its typed struct (or depth header + pixel view)."""
    mime, schema_name = split_encoding(wire.encoding)
    if schema_name not in SAMPLE_TYPES:
        raise SampleError(
            "unknown_schema", f"encoding {wire.encoding!r} names no known schema", key=key
        )
    if schema_name == DEPTH_SCHEMA:
        return decode_depth(wire, key=key)
    if mime != JSON_ENCODING:
        raise SampleError(
            "bad_encoding", f"{schema_name} must be {JSON_ENCODING}, got {mime}", key=key
        )
    return decode_json(wire.payload, schema_name, key=key)


def decode_depth(wire: Wire, *, key: str | None = None) -> tuple[DepthFrame, np.ndarray]:
    """Depth header from the attachment and a zero-copy (height, width) uint16 pixel view."""
    if wire.attachment is None:
        raise SampleError("schema", "depth frame without its header attachment", key=key)
    header = decode_json(wire.attachment, DEPTH_SCHEMA, key=key)
    assert isinstance(header, DepthFrame)
    expected = header.width * header.height * 2
    if len(wire.payload) != expected:
        raise SampleError(
            "schema",
            f"depth payload is {len(wire.payload)} bytes, header says {header.width}x"
            f"{header.height}x2 = {expected}",
            key=key,
        )
    pixels = np.frombuffer(wire.payload, dtype="<u2").reshape(header.height, header.width)
    return header, pixels
