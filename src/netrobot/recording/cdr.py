"""ROS 2 ``sensor_msgs/msg/Image`` in CDR, so Foxglove shows recorded depth frames as images.

Written by hand because generic CDR serialisers walk ``uint8[]`` element by element; here the
pixels are one slice, so encoding and decoding a 512x424 frame is a single memory copy.

ROS 2 declares ``builtin_interfaces/Time.sec`` as ``int32``, which ends in January 2038.
Stamps are written as the seconds' unsigned 32-bit value instead: the same bytes as ROS 2
until 2038, and right to 2106 for any reader that takes them as unsigned (this one does), so
every stamp the schemas allow (up to 2100) is written; the MCAP ``publish_time`` beside it
carries the full stamp in any case.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

SCHEMA_NAME = "sensor_msgs/msg/Image"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
SCHEMA_TEXT = b"""std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
_ENCAPSULATION_LE = b"\x00\x01\x00\x00"


@dataclass(frozen=True, slots=True)
class Image:
    stamp_ns: int
    frame_id: str
    height: int
    width: int
    encoding: str
    step: int
    data: bytes | memoryview


def _pad(n: int, align: int) -> int:
    return (-n) % align


def _cdr_string(value: str, offset: int) -> tuple[bytes, int]:
    raw = value.encode() + b"\x00"
    out = b"\x00" * _pad(offset, 4) + struct.pack("<I", len(raw)) + raw
    return out, offset + len(out)


def encode_image(image: Image) -> bytes:
    """CDR bytes (little-endian, with encapsulation header) of one image."""
    sec, nanosec = divmod(image.stamp_ns, 1_000_000_000)
    parts = [struct.pack("<II", sec, nanosec)]
    offset = 8
    frame, offset = _cdr_string(image.frame_id, offset)
    parts.append(frame)
    parts.append(b"\x00" * _pad(offset, 4) + struct.pack("<II", image.height, image.width))
    offset += _pad(offset, 4) + 8
    enc, offset = _cdr_string(image.encoding, offset)
    parts.append(enc)
    parts.append(b"\x00")  # is_bigendian
    offset += 1
    parts.append(b"\x00" * _pad(offset, 4) + struct.pack("<II", image.step, len(image.data)))
    return _ENCAPSULATION_LE + b"".join(parts) + bytes(image.data)


def _read_string(buf: memoryview, offset: int) -> tuple[str, int]:
    offset += _pad(offset, 4)
    (length,) = struct.unpack_from("<I", buf, offset + 4)
    start = offset + 8
    return bytes(buf[start : start + length - 1]).decode(), offset + 4 + length


def decode_image(data: bytes) -> Image:
    """Parse :func:`encode_image` output; ``data`` of the result is a zero-copy view."""
    if data[:4] != _ENCAPSULATION_LE:
        raise ValueError("not little-endian CDR: bad encapsulation header")
    buf = memoryview(data)
    sec, nanosec = struct.unpack_from("<II", buf, 4)
    frame_id, offset = _read_string(buf, 8)  # offsets below are relative to byte 4
    offset += _pad(offset, 4)
    height, width = struct.unpack_from("<II", buf, 4 + offset)
    encoding, offset = _read_string(buf, offset + 8)
    offset += 1 + _pad(offset + 1, 4)
    step, length = struct.unpack_from("<II", buf, 4 + offset)
    start = 4 + offset + 8
    return Image(
        sec * 1_000_000_000 + nanosec,
        frame_id,
        height,
        width,
        encoding,
        step,
        buf[start : start + length],
    )
