"""What a phone sends, checked and turned into bus samples (pure, no I/O).

Everything here raises :class:`RejectError` with one of the reasons of docs/phones.md and a
message a person can act on; nothing else escapes, whatever the bytes were.
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING, Any

import msgspec

from netrobot.messages import LABEL_PATTERN, LANGUAGE_PATTERN, AsrUtterance
from netrobot.phones.clock import tap_refusal
from netrobot.phones.rejection import RejectError

if TYPE_CHECKING:
    from netrobot.phones.registry import Device

MAX_TEXT_CHARS = 2000
MAX_ALTERNATIVES = 10
MAX_ID_CHARS = 128
MAX_NAME_CHARS = 64
MAX_PHONE_MS = 1e14
"""Phone times are ms since the Unix epoch; anything past the year 5000 is not a clock."""

_ID = re.compile(r"[\x21-\x7e]{1,128}")
_LANGUAGE = re.compile(LANGUAGE_PATTERN)
_LABEL = re.compile(LABEL_PATTERN)


_decoder = msgspec.json.Decoder()


def decode_json(data: bytes | str, max_bytes: int) -> dict[str, Any]:
    """One JSON object of at most ``max_bytes`` bytes (the size is checked first)."""
    size = len(data.encode("utf-8", "surrogatepass")) if isinstance(data, str) else len(data)
    if size > max_bytes:
        raise RejectError("too_large", f"message of {size} bytes; at most {max_bytes}")
    try:
        obj = _decoder.decode(data)
    except msgspec.ValidationError as exc:  # numbers out of range (1e400)
        raise RejectError("malformed", f"not usable JSON: {exc}") from None
    except (msgspec.DecodeError, RecursionError, UnicodeError) as exc:
        raise RejectError("malformed", f"not JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise RejectError("malformed", f"expected a JSON object, got {type(obj).__name__}")
    return obj


def readable_id(obj: object) -> str | None:
    """The message's ``id`` when it is a plausible one, for error replies."""
    value = obj.get("id") if isinstance(obj, dict) else None
    return value if isinstance(value, str) and _ID.fullmatch(value) else None


class UtteranceIn(msgspec.Struct, kw_only=True):
    """An utterance as a phone sends it (unknown fields are ignored)."""

    id: str
    tap_start_ms: float
    tap_end_ms: float
    text: str
    confidence: float
    alternatives: list[str] = []
    language: str = "en-US"
    type: str | None = None
    device_id: str | None = None


class RegistrationIn(msgspec.Struct, kw_only=True):
    device_id: str
    role: str
    code: str | None = None
    display_name: str | None = None
    spot: tuple[float, float] | None = None


class AssignIn(msgspec.Struct, kw_only=True):
    device_id: str
    track_id: int | None


class PongIn(msgspec.Struct, kw_only=True):
    type: str
    id: int
    t0: float
    t1: float
    t2: float


def _convert(obj: dict[str, Any], kind: type[Any], what: str) -> Any:
    try:
        return msgspec.convert(obj, kind)
    except msgspec.ValidationError as exc:
        raise RejectError("malformed", f"bad {what}: {exc}", id=readable_id(obj)) from None


def _finite(value: float, name: str, id: str | None) -> float:
    if not math.isfinite(value):
        raise RejectError("malformed", f"{name} must be a finite number", id=id)
    return value


def parse_utterance(
    obj: dict[str, Any], device: Device, offset_ms: float | None, received_ns: int
) -> AsrUtterance:
    """Check an utterance object and make the bus sample, times on the server clock.

    ``offset_ms`` is phone minus server (None: no estimate, times are taken as they are);
    a tap that cannot be real next to ``received_ns`` (server ns) is ``implausible_time``
    (:func:`netrobot.phones.clock.tap_refusal`). ``track_id`` is left None: the association
    is the caller's. A tap cannot have ended after it arrived: when its times on the server
    clock say so (an offset error), both move back so that it ends on receipt, and no
    service refuses it as stamped ahead of its clock.
    """
    if not isinstance(obj, dict):
        raise RejectError("malformed", "an utterance is a JSON object")
    u: UtteranceIn = _convert(obj, UtteranceIn, "utterance")
    if not _ID.fullmatch(u.id):
        raise RejectError("malformed", f"id must be 1-{MAX_ID_CHARS} printable ASCII characters "
                          "(a uuid)")
    uid = u.id
    if u.type is not None and u.type != "utterance":
        raise RejectError("malformed", f"type {u.type!r} is not an utterance", id=uid)
    if u.device_id is not None and u.device_id != device.device_id:
        raise RejectError("forbidden", f"this token belongs to {device.device_id!r}, "
                          f"not {u.device_id!r}", id=uid)
    start = _finite(u.tap_start_ms, "tap_start_ms", uid)
    end = _finite(u.tap_end_ms, "tap_end_ms", uid)
    if not (0 <= start <= MAX_PHONE_MS and 0 <= end <= MAX_PHONE_MS):
        raise RejectError("malformed", "tap times are ms since the Unix epoch", id=uid)
    if end < start:
        raise RejectError("malformed", "tap_end_ms is before tap_start_ms", id=uid)
    confidence = _finite(u.confidence, "confidence", uid)
    if not 0 <= confidence <= 1:
        raise RejectError("malformed", "confidence must be in [0, 1]", id=uid)
    if len(u.text) > MAX_TEXT_CHARS:
        raise RejectError("malformed", f"text longer than {MAX_TEXT_CHARS} characters", id=uid)
    if len(u.alternatives) > MAX_ALTERNATIVES:
        raise RejectError("malformed", f"more than {MAX_ALTERNATIVES} alternatives", id=uid)
    if any(len(a) > MAX_TEXT_CHARS for a in u.alternatives):
        raise RejectError("malformed", f"an alternative longer than {MAX_TEXT_CHARS} "
                          "characters", id=uid)
    if not _LANGUAGE.search(u.language):
        raise RejectError("malformed", "language must be a BCP 47 tag such as en-US", id=uid)
    offset = 0.0 if offset_ms is None else _finite(offset_ms, "offset", uid)
    start_ns = round((start - offset) * 1e6)
    end_ns = round((end - offset) * 1e6)
    if start_ns < 0:
        raise RejectError("malformed", "tap time before 1970 on the server clock", id=uid)
    why = tap_refusal(start_ns, end_ns, received_ns)
    if why is not None:
        raise RejectError("implausible_time", why, id=uid)
    if end_ns > received_ns:  # after its own arrival: an offset error, never on the bus
        start_ns, end_ns = start_ns - (end_ns - received_ns), received_ns
    return AsrUtterance(
        stamp_ns=end_ns,
        frame_id="world",
        source=device.device_id,
        seq=0,
        utterance_id=uid,
        device_id=device.device_id,
        speaker_role=device.role,  # type: ignore[arg-type]
        tap_start_ns=start_ns,
        tap_end_ns=end_ns,
        text=u.text.strip(),
        confidence=confidence,
        language=u.language,
        alternatives=[a.strip() for a in u.alternatives],
        received_ns=received_ns,
        track_id=None,
    )


def parse_registration(obj: dict[str, Any]) -> RegistrationIn:
    """A registration request; the code itself is checked by the registry."""
    r: RegistrationIn = _convert(obj, RegistrationIn, "registration")
    if r.display_name is not None and len(r.display_name) > MAX_NAME_CHARS:
        raise RejectError("malformed", f"display_name longer than {MAX_NAME_CHARS} characters")
    if r.display_name is not None and not _LABEL.search(r.display_name):
        raise RejectError("malformed", "display_name must be text without control characters")
    if r.spot is not None and not all(math.isfinite(v) for v in r.spot):
        raise RejectError("malformed", "spot must be [x, y] in metres, finite")
    return r


def parse_assign(obj: dict[str, Any]) -> AssignIn:
    a: AssignIn = _convert(obj, AssignIn, "assignment")
    if a.track_id is not None and not 0 <= a.track_id < 2**63:
        raise RejectError("malformed", "track_id must be a non-negative 64-bit integer")
    return a


def parse_pong(obj: dict[str, Any]) -> PongIn:
    p: PongIn = _convert(obj, PongIn, "pong")
    for name in ("t0", "t1", "t2"):
        _finite(getattr(p, name), name, None)
    return p
