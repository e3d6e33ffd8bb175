"""How one bus sample maps to one MCAP message (and back), shared by writer, reader and player.

Valid structured samples are stored verbatim as ``json`` messages under their bundled JSON
Schema; depth frames as ROS 2 ``sensor_msgs/msg/Image`` CDR (Foxglove shows them), with the
netrobot header fields kept in MCAP fields and channel metadata; a ROS 2 robot's messages
on the same bus (``rmw_zenoh`` keys, see :mod:`netrobot.ros2.wire`) verbatim as ``cdr``
under their ``ros2msg`` definition, the attachment's timestamp and sequence number in the
MCAP fields and its gid in the channel's metadata; anything that does not decode is stored
raw on a channel marked ``netrobot.invalid`` so nothing is lost.
"""

from __future__ import annotations

import functools
import struct
from dataclasses import dataclass
from typing import NamedTuple

import msgspec

from netrobot import codec, keys, schemas
from netrobot.errors import SampleError
from netrobot.messages import SAMPLE_TYPES, DepthFrame, Stamp
from netrobot.recording import cdr
from netrobot.ros2 import wire as ros2

META_ENCODING = "zenoh_encoding"
META_INVALID = "netrobot.invalid"
META_SOURCE = "netrobot.source"
META_FRAMING = "netrobot.framing"
ATTACHMENT_PREFIXED = "u32le-attachment-prefixed"
META_ROS2_GID = "ros2.gid"
META_ROS2_TYPE_HASH = "ros2.type_hash"


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """Everything needed to register one MCAP channel (and its schema)."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    metadata: tuple[tuple[str, str], ...]
    invalid: str | None = None
    """Why samples on this channel did not decode (None for valid channels)."""

    @property
    def ident(self) -> tuple[str, str, tuple[tuple[str, str], ...]]:
        return self.topic, self.message_encoding, self.metadata


class _Header(msgspec.Struct):
    """Only the header fields: what an unvalidated recording still needs from a sample (the
    stamp bounded all the same, so that every recorded time fits the file's fields)."""

    stamp_ns: Stamp
    seq: int


_header_decoder = msgspec.json.Decoder(_Header)
_MAX_ROUTES = 65536


class _Route(NamedTuple):
    encoding: str
    channel: ChannelSpec
    schema_name: str


_json_routes: dict[str, _Route] = {}
"""key -> route of the JSON samples on it that decoded once: skips re-parsing the encoding
string and key for every sample."""


class Entry(NamedTuple):
    """One message ready for an MCAP writer (a named tuple: one is built per sample)."""

    channel: ChannelSpec
    publish_ns: int
    sequence: int
    data: bytes


_new_tuple = tuple.__new__  # the hot path builds Entry without its Python-level __new__


@functools.lru_cache(maxsize=65536)
def _json_channel(topic: str, schema_name: str, encoding: str) -> ChannelSpec:
    return ChannelSpec(
        topic,
        "json",
        schema_name,
        "jsonschema",
        schemas.schema_bytes(schema_name),
        ((META_ENCODING, encoding),),
    )


@functools.lru_cache(maxsize=4096)
def _depth_channel(topic: str, source: str, encoding: str) -> ChannelSpec:
    return ChannelSpec(
        topic,
        cdr.MESSAGE_ENCODING,
        cdr.SCHEMA_NAME,
        cdr.SCHEMA_ENCODING,
        cdr.SCHEMA_TEXT,
        ((META_ENCODING, encoding), (META_SOURCE, source)),
    )


def invalid_entry(
    key: str, payload: bytes, encoding: str, attachment: bytes | None, receive_ns: int, reason: str
) -> Entry:
    """A sample that failed to decode, kept byte for byte (attachment prefixed when present)."""
    meta = [(META_ENCODING, encoding), (META_INVALID, reason)]
    data = payload
    if attachment is not None:
        meta.append((META_FRAMING, ATTACHMENT_PREFIXED))
        data = struct.pack("<I", len(attachment)) + attachment + payload
    mime, _ = codec.split_encoding(encoding)
    channel = ChannelSpec(
        key, mime or "application/octet-stream", "", "", b"", tuple(meta), invalid=reason
    )
    return Entry(channel, receive_ns, 0, data)


def to_entry(
    key: str,
    payload: bytes,
    encoding: str,
    attachment: bytes | None,
    receive_ns: int,
    *,
    validate: bool = True,
) -> Entry:
    """Map one received sample to the MCAP message that records it; never raises."""
    route = _json_routes.get(key)
    if route is not None and route.encoding == encoding:
        # the hot path: a JSON key already seen with this encoding
        try:
            if validate:
                sample = codec.decode_json(payload, route.schema_name, key=key)
            else:
                sample = _header_decoder.decode(payload)
        except (SampleError, msgspec.DecodeError) as exc:
            reason = exc.reason if isinstance(exc, SampleError) else "schema"
            return invalid_entry(key, payload, encoding, attachment, receive_ns, reason)
        return _new_tuple(Entry, (route.channel, sample.stamp_ns, sample.seq & 0xFFFFFFFF, payload))
    if key[:1].isdigit():
        parsed = ros2.parse_data_key(key)
        if parsed is not None:
            return _ros2_entry(parsed, key, payload, encoding, attachment, receive_ns, validate)
    mime, schema_name = codec.split_encoding(encoding)
    if schema_name is None:
        schema_name = keys.schema_for_key(key)
    try:
        if schema_name not in SAMPLE_TYPES:
            raise SampleError(
                "unknown_schema", f"encoding {encoding!r} names no known schema", key=key
            )
        codec.check_key(key, schema_name, mime)
        if schema_name == codec.DEPTH_SCHEMA:
            return _depth_entry(key, payload, encoding, attachment)
        if validate:
            sample = codec.decode_json(payload, schema_name, key=key)
            stamp_ns, seq = sample.stamp_ns, sample.seq
        else:
            header = _header_decoder.decode(payload)
            stamp_ns, seq = header.stamp_ns, header.seq
        channel = _json_channel(key, schema_name, encoding)
        if len(_json_routes) < _MAX_ROUTES or key in _json_routes:
            _json_routes[key] = _Route(encoding, channel, schema_name)
        return Entry(channel, stamp_ns, seq & 0xFFFFFFFF, payload)
    except (SampleError, msgspec.DecodeError) as exc:
        reason = exc.reason if isinstance(exc, SampleError) else "schema"
        return invalid_entry(key, payload, encoding, attachment, receive_ns, reason)


@functools.lru_cache(maxsize=4096)
def _ros2_channel(key: str, msgtype: str, type_hash: str, encoding: str, gid: str) -> ChannelSpec:
    return ChannelSpec(
        key,
        ros2.MESSAGE_ENCODING,
        msgtype,
        ros2.SCHEMA_ENCODING,
        ros2.message_definition(msgtype),
        ((META_ENCODING, encoding), (META_ROS2_GID, gid), (META_ROS2_TYPE_HASH, type_hash),
         (META_SOURCE, gid)),  # the publisher, whose sequence numbers `info` checks
    )


def _ros2_entry(parsed: ros2.DataKey, key: str, payload: bytes, encoding: str,
                attachment: bytes | None, receive_ns: int, validate: bool) -> Entry:
    """A ROS 2 message: kept as its CDR bytes under its type's definition, when the type is
    one this netrobot knows with the hash on the key (another hash is another definition)."""
    try:
        if not ros2.known_type(parsed.msgtype):
            raise SampleError("unknown_ros2_type", f"no definition of {parsed.msgtype}", key=key)
        if parsed.type_hash not in (ros2.type_hash(parsed.msgtype), ros2.NO_TYPE_HASH):
            raise SampleError("ros2_type_hash", f"{parsed.msgtype} with hash "
                              f"{parsed.type_hash}, not {ros2.type_hash(parsed.msgtype)}", key=key)
        att = ros2.decode_attachment(attachment)
        if validate:
            ros2.deserialize(payload, parsed.msgtype)
    except SampleError as exc:
        return invalid_entry(key, payload, encoding, attachment, receive_ns, exc.reason)
    channel = _ros2_channel(key, parsed.msgtype, parsed.type_hash, encoding, att.gid.hex())
    return Entry(channel, att.source_timestamp_ns, att.sequence_number & 0xFFFFFFFF, payload)


def _depth_entry(key: str, payload: bytes, encoding: str, attachment: bytes | None) -> Entry:
    header, _ = codec.decode_depth(codec.Wire(payload, encoding, attachment), key=key)
    image = cdr.Image(
        header.stamp_ns,
        header.frame_id,
        header.height,
        header.width,
        header.encoding,
        header.width * 2,
        payload,
    )
    return Entry(
        _depth_channel(key, header.source, encoding),
        header.stamp_ns,
        header.seq & 0xFFFFFFFF,
        cdr.encode_image(image),
    )


def is_verbatim(metadata: dict[str, str], message_encoding: str) -> bool:
    """Whether a channel's messages are the bus payloads byte for byte, with no attachment
    (valid JSON samples, raw invalid ones): then :func:`to_wire` only attaches the encoding."""
    if metadata.get(META_FRAMING) == ATTACHMENT_PREFIXED:
        return False
    return message_encoding != cdr.MESSAGE_ENCODING or META_INVALID in metadata


def wire_encoding(metadata: dict[str, str]) -> str:
    """The Zenoh encoding a channel's samples had on the bus."""
    return metadata.get(META_ENCODING, "application/octet-stream")


def to_wire(
    metadata: dict[str, str], message_encoding: str, publish_ns: int, sequence: int, data: bytes
) -> codec.Wire:
    """Invert :func:`to_entry`: the bytes, encoding and attachment to publish on replay."""
    encoding = wire_encoding(metadata)
    if is_verbatim(metadata, message_encoding):
        return codec.Wire(bytes(data), encoding, None)
    if metadata.get(META_FRAMING) == ATTACHMENT_PREFIXED:
        (n,) = struct.unpack_from("<I", data)
        return codec.Wire(bytes(data[4 + n :]), encoding, bytes(data[4 : 4 + n]))
    if META_ROS2_GID in metadata:  # a ROS 2 message: the attachment from the MCAP fields
        gid = bytes.fromhex(metadata[META_ROS2_GID])
        return codec.Wire(bytes(data), encoding,
                          ros2.Attachment(sequence, publish_ns, gid).encode())
    image = cdr.decode_image(data)  # a depth frame stored as sensor_msgs/Image
    header = DepthFrame(
        stamp_ns=image.stamp_ns,
        frame_id=image.frame_id,
        source=metadata.get(META_SOURCE, ""),
        seq=sequence,
        width=image.width,
        height=image.height,
    )
    return codec.Wire(bytes(image.data), encoding, msgspec.json.encode(header))
