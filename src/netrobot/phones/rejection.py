"""Why the phone server refuses a message: one error type with the reasons of docs/phones.md,
shared by the message parsers and the device registry."""

from __future__ import annotations

from typing import Any

from netrobot.errors import NetrobotError

HTTP_STATUS: dict[str, int] = {
    "malformed": 400,
    "unauthorised": 401,
    "forbidden": 403,
    "too_large": 413,
    "unsupported": 415,
    "implausible_time": 422,
    "rate_limited": 429,
}
"""Rejection reason -> HTTP status (docs/phones.md, "Errors")."""


class RejectError(NetrobotError):
    """A message the server refuses: ``reason`` (a key of :data:`HTTP_STATUS`) and why.

    ``id`` is the utterance id the rejection answers, when the message had a readable one.
    """

    def __init__(self, reason: str, message: str, *, id: str | None = None) -> None:
        if reason not in HTTP_STATUS:
            raise ValueError(f"unknown rejection reason {reason!r}")
        self.reason = reason
        self.message = message
        self.id = id
        super().__init__(f"{reason}: {message}")

    @property
    def status(self) -> int:
        return HTTP_STATUS[self.reason]

    def reply(self) -> dict[str, Any]:
        """The error object sent back to the phone."""
        return {"type": "error", "id": self.id, "reason": self.reason, "message": self.message}
