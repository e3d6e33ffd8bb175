"""ROS 2's own Zenoh wire format, as ``rmw_zenoh`` defines it (ros2/rmw_zenoh ``docs/design.md``).

Pure functions, no session: key expressions, liveliness tokens, the attachment and the type
names and hashes, so that a ROS 2 robot running ``rmw_zenoh`` and netrobot meet on one bus
with no bridge between them.

* **data**: ``<domain_id>/<topic>/<type>/<type_hash>``, the topic's fully qualified name
  without its leading slash, the type as DDS names it (``geometry_msgs::msg::dds_::PoseStamped_``)
  and its RIHS01 hash; the payload is the message in CDR (little-endian, with its 4-byte
  encapsulation header);
* **attachment** of every put: sequence number (int64 LE), source timestamp (int64 LE, ns
  since the Unix epoch), the gid's length (one byte, 16) and the 16-byte publisher gid;
* **graph**: liveliness tokens ``@ros2_lv/<domain>/<zid>/<node_id>/<entity_id>/<kind>/
  <enclave>/<namespace>/<node>[/<topic>/<type>/<hash>/<qos>]``, names mangled (``/`` to
  ``%``), kinds ``NN`` (node), ``MP`` (publisher), ``MS`` (subscription).

Messages are (de)serialised by ``rosbags`` from its ROS 2 Jazzy type store (the distribution
Nav2 ships on; these types are the same from Humble on), and type hashes are computed as
``rosidl`` does (REP-2016: ``RIHS01_`` and the SHA-256 of the type description); the tests
check them against hashes ROS 2 itself publishes.
"""

from __future__ import annotations

import functools
import hashlib
import re
import struct
from dataclasses import dataclass
from typing import Any

from netrobot.errors import ConfigError, SampleError

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
GID_SIZE = 16
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
NO_TYPE_HASH = "TypeHashNotSupported"
"""What Humble's ``rmw_zenoh`` writes in place of the hash."""
DEFAULT_QOS = "::,10:,:,:,,"
"""Reliable, volatile, keep last 10: the compact QoS of ``rmw_zenoh``'s liveliness tokens
(empty fields are the defaults; the depth is written, as for ``ros2 topic pub``)."""

_ATTACHMENT = struct.Struct("<qqB16s")
_DATA_KEY = re.compile(r"^(\d+)/(.+)/([A-Za-z0-9_]+)::msg::dds_::([A-Za-z0-9_]+)_/([^/]+)$")
_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


@functools.cache
def typestore() -> Any:
    """The ROS 2 type store every conversion uses (rosbags' Jazzy definitions; built on
    first use, half a second, so that a recorder of no ROS 2 topic never pays for it)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def dds_type_name(msgtype: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs::msg::dds_::PoseStamped_``."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


@functools.cache
def type_hash(msgtype: str) -> str:
    """The type's RIHS01 hash, as ``rosidl`` computes it."""
    return str(typestore().hash_rihs01(msgtype))


@functools.cache
def message_definition(msgtype: str) -> bytes:
    """The ``ros2msg`` schema text of a type (its definition and every type it uses), as
    MCAP's ROS 2 profile stores it."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return str(text).encode()


def known_type(msgtype: str) -> bool:
    return msgtype in typestore().fielddefs


def check_topic(topic: str, what: str = "topic") -> str:
    """A fully qualified name (``/goal_pose``, ``/robot1/odom``); ConfigError if not."""
    if not _NAME.match(topic):
        raise ConfigError(f"ROS 2 {what} {topic!r} is not a fully qualified name like "
                          f"/goal_pose")
    return topic


def data_key(domain_id: int, topic: str, msgtype: str) -> str:
    """The Zenoh key of a topic's samples."""
    name = check_topic(topic).strip("/")
    return f"{domain_id}/{name}/{dds_type_name(msgtype)}/{type_hash(msgtype)}"


def data_key_any_hash(domain_id: int, topic: str, msgtype: str) -> str:
    """A subscription's key expression: the topic and type, any hash (Humble's ``rmw_zenoh``
    writes ``TypeHashNotSupported`` there)."""
    return f"{domain_id}/{check_topic(topic).strip('/')}/{dds_type_name(msgtype)}/*"


@dataclass(frozen=True, slots=True)
class DataKey:
    """A ROS 2 data key, parsed."""

    domain_id: int
    topic: str
    msgtype: str
    type_hash: str


def parse_data_key(key: str) -> DataKey | None:
    """The parts of a ``rmw_zenoh`` message key, or None for any other key."""
    m = _DATA_KEY.match(key)
    if m is None:
        return None
    domain, name, package, typ, hash_ = m.groups()
    return DataKey(int(domain), "/" + name, f"{package}/msg/{typ}", hash_)


def mangle(name: str) -> str:
    """A name inside one key chunk: ``/`` to ``%`` (``%`` alone for an empty namespace)."""
    return name.replace("/", "%") or "%"


def node_token(domain_id: int, zid: str, node_id: int, name: str, namespace: str = "") -> str:
    """The liveliness key announcing a node."""
    return (f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{node_id}/{NODE}/%/"
            f"{mangle(namespace)}/{name}")


def entity_token(domain_id: int, zid: str, node_id: int, entity_id: int, kind: str,
                 node: str, topic: str, msgtype: str, *, namespace: str = "",
                 qos: str = DEFAULT_QOS) -> str:
    """The liveliness key announcing a node's publisher (``MP``) or subscription (``MS``)."""
    return (f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{entity_id}/{kind}/%/"
            f"{mangle(namespace)}/{node}/{mangle(check_topic(topic))}/"
            f"{dds_type_name(msgtype)}/{type_hash(msgtype)}/{qos}")


def gid_of(token: str) -> bytes:
    """A publisher's 16-byte gid, derived from its liveliness key as ``rmw_zenoh`` does (it
    uses XXH3-128 of the key; any stable 16 bytes unique to the entity serve, here BLAKE2b)."""
    return hashlib.blake2b(token.encode(), digest_size=GID_SIZE).digest()


@dataclass(frozen=True, slots=True)
class Attachment:
    """What ``rmw_zenoh`` attaches to every message."""

    sequence_number: int
    source_timestamp_ns: int
    gid: bytes

    def encode(self) -> bytes:
        return _ATTACHMENT.pack(self.sequence_number, self.source_timestamp_ns, GID_SIZE,
                                self.gid)


def decode_attachment(raw: bytes | None) -> Attachment:
    """The attachment of a received message; SampleError ``bad_attachment`` if it is not one."""
    if raw is None or len(raw) != _ATTACHMENT.size:
        raise SampleError("bad_attachment", f"a ROS 2 attachment is {_ATTACHMENT.size} bytes, "
                          f"not {None if raw is None else len(raw)}")
    seq, stamp, n, gid = _ATTACHMENT.unpack(raw)
    if n != GID_SIZE:
        raise SampleError("bad_attachment", f"ROS 2 attachment gid of {n} bytes, not 16")
    return Attachment(seq, stamp, gid)


def serialize(message: Any, msgtype: str) -> bytes:
    """A message object (from :func:`typestore` ``.types``) in CDR."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def deserialize(payload: bytes | memoryview, msgtype: str) -> Any:
    """A CDR payload as a message object; SampleError ``bad_cdr`` if it does not decode."""
    try:
        return typestore().deserialize_cdr(payload, msgtype)
    except Exception as exc:  # rosbags raises assorted errors on short or wrong bytes
        raise SampleError("bad_cdr", f"{msgtype} does not decode: {exc}") from exc


def as_builtins(message: Any) -> Any:
    """A message object as plain dicts, lists and numbers (for JSON lines)."""
    if hasattr(message, "__dataclass_fields__"):
        return {name: as_builtins(getattr(message, name))
                for name in message.__dataclass_fields__ if name != "__msgtype__"}
    if hasattr(message, "tolist"):
        return message.tolist()
    if isinstance(message, list | tuple):
        return [as_builtins(m) for m in message]
    return message
