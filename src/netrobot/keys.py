"""The one module that builds and parses netrobot key expressions.

Scheme: ``netrobot/<site>/<domain>/<kind>/<entity-id>``, for example
``netrobot/camera-shop/perception/track/17`` or
``netrobot/camera-shop/speech/utterance/phone-3``.
Each (domain, kind) pair carries exactly one sample type, listed in :data:`KINDS`, so a
key alone tells a subscriber which schema to expect. Liveliness tokens of running services
live under ``netrobot/<site>/system/alive/<service>/<instance>``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from netrobot.errors import KeyExprError

ROOT = "netrobot"
DEFAULT_SITE = "camera-shop"

# (domain, kind) -> schema name of the samples published there.
KINDS: dict[tuple[str, str], str] = {
    ("perception", "depth"): "netrobot.DepthFrame",
    ("perception", "detections"): "netrobot.PersonDetections",
    ("perception", "track"): "netrobot.PersonTrack",
    ("perception", "skeleton"): "netrobot.Skeleton",
    ("speech", "utterance"): "netrobot.AsrUtterance",
    ("speech", "association"): "netrobot.SpeakerAssociation",
    ("speech", "cluster"): "netrobot.UtteranceClusterAssignment",
    ("behaviour", "segment"): "netrobot.MotionSegment",
    ("behaviour", "formation"): "netrobot.FormationState",
    ("behaviour", "gesture"): "netrobot.Gesture",
    ("behaviour", "attention"): "netrobot.Attention",
    ("behaviour", "customer_action"): "netrobot.CustomerAction",
    ("behaviour", "action"): "netrobot.RobotAction",
    ("robot", "state"): "netrobot.RobotState",
    ("system", "health"): "netrobot.ServiceHealth",
    ("learning", "model"): "netrobot.ModelAnnouncement",
    # Ground truth, published only by the simulator, beside what its sensors publish.
    ("truth", "track"): "netrobot.PersonTrack",
    ("truth", "formation"): "netrobot.FormationState",
    ("truth", "utterance"): "netrobot.TrueUtterance",
    ("truth", "event"): "netrobot.InteractionEvent",
}

TRACK_SOURCES = ("perception", "truth")
"""The domains person tracks come from: the tracker (``perception/track``) or, in a
simulation, the ground truth (``truth/track``, for ablations and scoring only)."""

_CHUNK = re.compile(r"[A-Za-z0-9_.\-]{1,128}")
"""Site, entity and service chunks (the sample types' ``KeyPart`` ids are the same set)."""


def check_chunk(value: str, what: str) -> str:
    if not _CHUNK.fullmatch(value):
        raise KeyExprError(
            f"{what} {value!r} must be 1-128 letters, digits, '_', '-' or '.'"
        )
    return value


@dataclass(frozen=True, slots=True)
class Key:
    """A parsed netrobot key: ``netrobot/<site>/<domain>/<kind>/<entity>``."""

    site: str
    domain: str
    kind: str
    entity: str

    def __str__(self) -> str:
        return f"{ROOT}/{self.site}/{self.domain}/{self.kind}/{self.entity}"

    @property
    def schema_name(self) -> str | None:
        """The schema carried on this key, or None for a key outside :data:`KINDS`."""
        return KINDS.get((self.domain, self.kind))


def key(domain: str, kind: str, entity: str | int, *, site: str = DEFAULT_SITE) -> str:
    """Build a concrete key; ``(domain, kind)`` must be one of :data:`KINDS`."""
    if (domain, kind) not in KINDS:
        known = ", ".join(f"{d}/{k}" for d, k in KINDS)
        raise KeyExprError(f"unknown key kind {domain}/{kind}; known kinds: {known}")
    return str(
        Key(check_chunk(site, "site"), domain, kind, check_chunk(str(entity), "entity id"))
    )


def parse(key_expr: str) -> Key:
    """Split a concrete key into its parts; raise :class:`KeyExprError` when it is not one."""
    parts = str(key_expr).split("/")
    if len(parts) != 5 or parts[0] != ROOT:
        raise KeyExprError(
            f"{key_expr!r} is not a netrobot key: expected {ROOT}/<site>/<domain>/<kind>/<entity>"
        )
    return Key(*parts[1:])


def schema_for_key(key_expr: str) -> str | None:
    """The schema name a key carries, or None when the key is not a known netrobot key."""
    try:
        return parse(key_expr).schema_name
    except KeyExprError:
        return None


def sample_schema(key_expr: str) -> str | None:
    """The one schema a sample on this key must have, or None for a key outside ``netrobot/``.

    A ``netrobot/`` key must be a well-formed key of a known kind: anything else (a chunk
    with a control character, an unknown kind, too few or too many chunks) raises
    :class:`KeyExprError`, so that no subscriber or recorder takes it for a sample key.
    """
    if not str(key_expr).startswith(ROOT + "/"):
        return None
    parsed = parse(key_expr)
    check_chunk(parsed.site, "site")
    check_chunk(parsed.entity, "entity id")
    schema = parsed.schema_name
    if schema is None:
        raise KeyExprError(f"{key_expr!r} has no known kind {parsed.domain}/{parsed.kind}")
    return schema


def site_root(site: str = DEFAULT_SITE) -> str:
    """Key expression matching everything published on one site."""
    return f"{ROOT}/{check_chunk(site, 'site')}/**"


def kind_expr(domain: str, kind: str, *, site: str = DEFAULT_SITE) -> str:
    """Key expression matching every entity of one kind, e.g. all tracks."""
    return f"{ROOT}/{check_chunk(site, 'site')}/{domain}/{kind}/*"


def liveliness_key(service: str, instance: str, *, site: str = DEFAULT_SITE) -> str:
    """Liveliness token key of one running service instance."""
    return (
        f"{ROOT}/{check_chunk(site, 'site')}/system/alive/"
        f"{check_chunk(service, 'service')}/{check_chunk(instance, 'instance')}"
    )


def liveliness_expr(site: str = "*") -> str:
    """Key expression matching the liveliness tokens of every service on a site."""
    return f"{ROOT}/{site}/system/alive/**"
