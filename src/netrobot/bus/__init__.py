"""Thin Zenoh wiring: session factory, typed publishers/subscribers, liveliness."""

from netrobot.bus.pubsub import (
    Counters,
    RawSample,
    SamplePublisher,
    subscribe_raw,
    subscribe_samples,
)
from netrobot.bus.session import DEFAULT_ROUTER_ENDPOINT, SessionSettings, open_session

__all__ = [
    "DEFAULT_ROUTER_ENDPOINT",
    "Counters",
    "RawSample",
    "SamplePublisher",
    "SessionSettings",
    "open_session",
    "subscribe_raw",
    "subscribe_samples",
]
