"""A ROS 2 node on a Zenoh session, as ``rmw_zenoh`` makes one: tokens, puts, subscriptions.

The node announces itself and each of its publishers and subscriptions with liveliness tokens
(so ``ros2 node list`` and ``ros2 topic info`` on the robot list them), puts CDR payloads with
``rmw_zenoh``'s attachment, and hands each received message to a callback decoded; a message
that does not decode is counted (``invalid.bad_cdr``, ``invalid.bad_attachment``) and dropped,
never raised into Zenoh's thread.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from netrobot.bus.pubsub import Counters
from netrobot.errors import SampleError
from netrobot.ros2 import wire

log = logging.getLogger(__name__)
_node_ids = itertools.count()
"""Node ids are unique per session, as in one ROS 2 context; one counter per process is that."""

MessageHandler = Callable[[Any, wire.Attachment | None], None]
"""Called with each decoded message and its attachment (None when it had none we read)."""


class Ros2Publisher:
    """One topic's publisher: serialises, numbers and attaches each message."""

    def __init__(self, session: zenoh.Session, token: str, key: str, msgtype: str) -> None:
        self.key = key
        self.msgtype = msgtype
        self.gid = wire.gid_of(token)
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self._pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        self._token = session.liveliness().declare_token(token)

    def put(self, message: Any) -> bytes:
        """Publish a message object; returns its CDR bytes."""
        payload = wire.serialize(message, self.msgtype)
        self.put_cdr(payload)
        return payload

    def put_cdr(self, payload: bytes) -> None:
        """Publish an already serialised message."""
        with self._lock:
            seq = next(self._seq)
        attachment = wire.Attachment(seq, time.time_ns(), self.gid).encode()
        self._pub.put(payload, attachment=attachment)

    def has_subscribers(self) -> bool:
        return bool(self._pub.matching_status.matching)

    def undeclare(self) -> None:
        self._token.undeclare()
        self._pub.undeclare()


class Ros2Subscription:
    """One topic's subscription: every message decoded to ``handler(message, attachment)``;
    one whose attachment is missing or not rmw_zenoh's (an older release wrote another
    layout) is delivered all the same, counted ``invalid.bad_attachment``."""

    def __init__(self, session: zenoh.Session, token: str, key_expr: str, msgtype: str,
                 handler: MessageHandler, counters: Counters) -> None:
        self.msgtype = msgtype
        self._handler = handler
        self._counters = counters
        self._sub = session.declare_subscriber(key_expr, self._on_sample)
        self._token = session.liveliness().declare_token(token)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            message = wire.deserialize(sample.payload.to_bytes(), self.msgtype)
        except SampleError as exc:
            self._counters.incr(f"invalid.{exc.reason}")
            log.warning("%s: %s", sample.key_expr, exc)
            return
        attachment = None
        try:
            raw = sample.attachment.to_bytes() if sample.attachment is not None else None
            attachment = wire.decode_attachment(raw)
        except SampleError as exc:  # counted; the message itself is good (an older rmw_zenoh)
            self._counters.incr(f"invalid.{exc.reason}")
            log.debug("%s: %s", sample.key_expr, exc)
        try:
            self._handler(message, attachment)
        except Exception:
            self._counters.incr("errors")
            log.exception("handling %s failed", sample.key_expr)

    def undeclare(self) -> None:
        self._token.undeclare()
        self._sub.undeclare()


class Ros2Node:
    """A node named ``name`` in ``namespace`` of ROS domain ``domain_id`` on ``session``."""

    def __init__(self, session: zenoh.Session, name: str, *, domain_id: int = 0,
                 namespace: str = "", counters: Counters | None = None) -> None:
        self.session = session
        self.name = name
        self.domain_id = domain_id
        self.namespace = namespace
        self.counters = counters or Counters()
        self.zid = str(session.info.zid())
        self.node_id = next(_node_ids)
        self._entity_ids = itertools.count(self.node_id * 1000 + 1)
        self._token = session.liveliness().declare_token(
            wire.node_token(domain_id, self.zid, self.node_id, name, namespace))
        self._entities: list[Ros2Publisher | Ros2Subscription] = []

    def _token_for(self, kind: str, topic: str, msgtype: str) -> str:
        return wire.entity_token(self.domain_id, self.zid, self.node_id, next(self._entity_ids),
                                 kind, self.name, topic, msgtype, namespace=self.namespace)

    def publisher(self, topic: str, msgtype: str) -> Ros2Publisher:
        pub = Ros2Publisher(self.session, self._token_for(wire.PUBLISHER, topic, msgtype),
                            wire.data_key(self.domain_id, topic, msgtype), msgtype)
        self._entities.append(pub)
        return pub

    def subscribe(self, topic: str, msgtype: str, handler: MessageHandler) -> Ros2Subscription:
        sub = Ros2Subscription(self.session, self._token_for(wire.SUBSCRIPTION, topic, msgtype),
                               wire.data_key_any_hash(self.domain_id, topic, msgtype), msgtype,
                               handler, self.counters)
        self._entities.append(sub)
        return sub

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
        self._entities.clear()
        self._token.undeclare()
