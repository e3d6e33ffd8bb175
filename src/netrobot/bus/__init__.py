"""Thin Zenoh wiring: session factory, typed publishers/subscribers, liveliness."""

from netrobot.bus.pubsub import (
    Counters,
    RawSample,
    SamplePublisher,
    subscribe_raw,
    subscribe_samples,
)
from netrobot.bus.session import LOCAL_BUS, SessionSettings, open_session

__all__ = [
    "LOCAL_BUS",
    "Counters",
    "RawSample",
    "SamplePublisher",
    "SessionSettings",
    "open_session",
    "subscribe_raw",
    "subscribe_samples",
]
