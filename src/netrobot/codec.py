"""Encode samples to bytes on the bus and decode them back, validating at the boundary.

Structured samples travel as JSON with the Zenoh encoding ``application/json;<schema>``.
Depth frames travel as raw little-endian 16-bit pixels (``application/octet-stream;
netrobot.DepthFrame``) with their JSON header in the Zenoh attachment, so no per-pixel Python
work happens on either side.
"""

from __future__ import annotations

import functools
import math
import operator
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgspec
import msgspec.inspect as mi
import numpy as np

from netrobot import keys
from netrobot.errors import KeyExprError, SampleError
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


# -- character sets ------------------------------------------------------------------------
# msgspec would check a ``pattern`` with one regular-expression call per field and sample,
# which costs more than decoding the rest of it; the types state their patterns for the JSON
# Schema only (``extra_json_schema``), and these checks, compiled once per type, match each
# string once: values seen to pass (ids repeat on every sample) are remembered.
Check = Callable[[Any, str], None]
_MAX_REMEMBERED = 1 << 16


class _CharsError(ValueError):
    """A string outside its character set (a ``schema`` error to the caller)."""


class _Pattern:
    __slots__ = ("passed", "pattern", "search")

    def __init__(self, pattern: str) -> None:
        self.pattern = pattern
        self.search = re.compile(pattern).search
        self.passed: set[str] = set()

    def check(self, value: str, path: str) -> None:
        if value in self.passed:
            return
        if self.search(value) is None:
            raise _CharsError(f"Expected `str` matching regex {self.pattern!r} - at `{path}`")
        if len(self.passed) >= _MAX_REMEMBERED:
            self.passed.clear()
        self.passed.add(value)


def _pattern_of(info: mi.Type) -> _Pattern | None:
    if isinstance(info, mi.Metadata):
        pattern = (info.extra_json_schema or {}).get("pattern")
        return _Pattern(pattern) if pattern else None
    return None


def _optional(info: mi.Type) -> mi.Type:
    """``T | None`` -> ``T`` (None passes every check)."""
    if isinstance(info, mi.UnionType):
        inner = [t for t in info.types if not isinstance(t, mi.NoneType)]
        if len(inner) == 1:
            return inner[0]
    return info


def _compile(info: mi.Type) -> Check | None:
    """The check of every pattern inside a value of this type, or None if there is none."""
    info = _optional(info)
    pattern = _pattern_of(info)
    if pattern is not None:
        return lambda value, path: None if value is None else pattern.check(value, path)
    if isinstance(info, mi.ListType):
        item = _compile(info.item_type)
        if item is None:
            return None

        def check_list(value: Any, path: str) -> None:
            for i, v in enumerate(value):
                item(v, f"{path}[{i}]")

        return check_list
    if isinstance(info, mi.DictType):
        key, val = _pattern_of(info.key_type), _compile(info.value_type)
        if key is None and val is None:
            return None

        def check_dict(value: Any, path: str) -> None:
            for k, v in value.items():
                if key is not None:
                    key.check(k, f"{path}.key")
                if val is not None:
                    val(v, f"{path}[{k!r}]")

        return check_dict
    if isinstance(info, mi.StructType):
        strings, nested = [], []  # the common case first: a field that is an id
        for f in info.fields:
            field_pattern = _pattern_of(_optional(f.type))
            if field_pattern is not None:
                strings.append((f.name, field_pattern))
            elif (check := _compile(f.type)) is not None:
                nested.append((f.name, check))
        if not strings and not nested:
            return None
        names = [name for name, _ in strings]
        get = operator.attrgetter(*names) if len(names) > 1 else (
            lambda v, name=names[0] if names else "": (getattr(v, name),))
        seen: set[tuple[Any, ...]] = set()  # whole tuples of ids that passed

        def check_struct(value: Any, path: str) -> None:
            if strings:
                ids = get(value)
                if ids not in seen:
                    for v, name, pat in zip(ids, names, (p for _, p in strings), strict=True):
                        if v is not None and v not in pat.passed:
                            pat.check(v, f"{path}.{name}")
                    if len(seen) >= _MAX_REMEMBERED:
                        seen.clear()
                    seen.add(ids)
            for name, check in nested:
                v = getattr(value, name)
                if v is not None:
                    check(v, f"{path}.{name}")

        return check_struct
    return None


@functools.cache
def _decoder(schema_name: str) -> tuple[msgspec.json.Decoder, Check | None]:
    # msgspec checks types, required and unknown fields, enums and the numeric and length
    # bounds declared in netrobot.messages, the second item the character sets;
    # tests/test_schemas.py proves these are exactly the constraints of the JSON Schema
    # files, and that both accept and reject alike.
    try:
        sample_type = SAMPLE_TYPES[schema_name]
    except KeyError:
        raise SampleError("unknown_schema", f"no schema named {schema_name!r}") from None
    return msgspec.json.Decoder(sample_type), _compile(mi.type_info(sample_type))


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
        decoder, check = _decoder(schema_name)
        sample = decoder.decode(payload)
        if check is not None:
            check(sample, "$")
        return sample
    except (msgspec.ValidationError, _CharsError) as exc:
        raise SampleError("schema", f"{schema_name}: {exc}", key=key) from None
    except msgspec.DecodeError as exc:
        raise SampleError("bad_json", str(exc), key=key) from None


def check_key(key: str | None, schema_name: str, mime: str) -> None:
    """Whether a sample of ``schema_name`` sent as ``mime`` may travel on ``key``.

    Each ``<domain>/<kind>`` carries one schema (:data:`netrobot.keys.KINDS`): a sample of
    another schema there is ``wrong_schema``, a malformed ``netrobot/`` key ``bad_key``, a
    mime type other than the schema's ``bad_encoding``. ``key=None`` checks the mime only.
    """
    expected_mime = RAW_ENCODING if schema_name == DEPTH_SCHEMA else JSON_ENCODING
    if mime != expected_mime:
        raise SampleError(
            "bad_encoding", f"{schema_name} must be {expected_mime}, got {mime!r}", key=key
        )
    if key is None:
        return
    try:
        expected = keys.sample_schema(key)
    except KeyExprError as exc:
        raise SampleError("bad_key", str(exc), key=key) from None
    if expected is not None and expected != schema_name:
        raise SampleError("wrong_schema", f"the key carries {expected}, not {schema_name}", key=key)


def decode(wire: Wire, *, key: str | None = None) -> Sample | tuple[DepthFrame, np.ndarray]:
    """Decode a sample from the bus into its typed struct (or depth header + pixel view),
    checking it against its key (:func:`check_key`) when ``key`` is given."""
    mime, schema_name = split_encoding(wire.encoding)
    if schema_name not in SAMPLE_TYPES:
        raise SampleError(
            "unknown_schema", f"encoding {wire.encoding!r} names no known schema", key=key
        )
    if schema_name == DEPTH_SCHEMA:
        return decode_depth(wire, key=key)
    check_key(key, schema_name, mime)
    return decode_json(wire.payload, schema_name, key=key)


def decode_depth(wire: Wire, *, key: str | None = None) -> tuple[DepthFrame, np.ndarray]:
    """Depth header from the attachment and a zero-copy (height, width) uint16 pixel view;
    a payload of another size than ``width * height * 2`` is ``depth_size``."""
    check_key(key, DEPTH_SCHEMA, split_encoding(wire.encoding)[0])
    if wire.attachment is None:
        raise SampleError("schema", "depth frame without its header attachment", key=key)
    header = decode_json(wire.attachment, DEPTH_SCHEMA, key=key)
    assert isinstance(header, DepthFrame)
    expected = header.width * header.height * 2
    if len(wire.payload) != expected:
        raise SampleError(
            "depth_size",
            f"depth payload is {len(wire.payload)} bytes, header says {header.width}x"
            f"{header.height}x2 = {expected}",
            key=key,
        )
    pixels = np.frombuffer(wire.payload, dtype="<u2").reshape(header.height, header.width)
    return header, pixels
