"""Python types of every sample on the bus, one per schema in ``schemas/``.

The JSON Schemas in ``schemas/`` are the contract; these structs mirror them for typed
encode/decode, and ``tests/test_schemas.py`` fails when the two drift apart. Units are SI
(metres, radians, m/s); every ``*_ns`` is nanoseconds since the Unix epoch (UTC).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import msgspec

# Constraints shared with the JSON Schemas (msgspec enforces them when decoding). Every
# number and string on the bus is bounded: a value outside these is nonsense, not data.
MIN_STAMP_NS = 946_684_800 * 10**9
"""2000-01-01T00:00:00Z: the earliest time any sample may describe."""
MAX_STAMP_NS = 4_102_444_800 * 10**9
"""2100-01-01T00:00:00Z: the latest; fits every MCAP and CDR time field (unsigned 32-bit s)."""
MAX_INT = 2**53 - 1
"""Largest id or count: an integer every JSON reader (JavaScript's included) reads exactly."""
MAX_METRES = 10_000.0
"""No shop is 10 km wide: the bound of every position, world frame."""
MAX_SPEED = 100.0
"""m/s: far above any person or robot, far below nonsense."""
MAX_RADIANS = 100.0
"""Angles are meaningful modulo 2*pi; beyond 16 turns a value is not an angle."""
MAX_TEXT = 2000
"""Characters of recognised or spoken text (the phones' limit)."""

_END = r"$(?!\n)"
# Python's (and msgspec's) '$' also matches before a final newline; '(?!\n)' makes it
# "end of string" in Python and ECMA-262 (JSON Schema validators) alike.
KEY_PART_PATTERN = r"^[A-Za-z0-9_.\-]{1,128}" + _END
"""An id that is also a key chunk (a device, robot, sensor, service instance)."""
IDENT_PATTERN = r"^[\x21-\x7e]{0,128}" + _END
"""Any other id: printable ASCII, no space, no control character (empty: none)."""
LABEL_PATTERN = r"^[^\x00-\x1f\x7f]{0,128}" + _END
"""A name people read (a place, product, intent): any text without control characters."""
LANGUAGE_PATTERN = r"^[A-Za-z]{2,8}(-[A-Za-z0-9]{1,8}){0,4}" + _END
"""A BCP 47 language tag such as en-US."""

Stamp = Annotated[int, msgspec.Meta(ge=MIN_STAMP_NS, le=MAX_STAMP_NS)]
Count = Annotated[int, msgspec.Meta(ge=0, le=MAX_INT)]
TrackId = Annotated[int, msgspec.Meta(ge=0, le=MAX_INT)]
ClusterId = Annotated[int, msgspec.Meta(ge=-1, le=MAX_INT)]
Metres = Annotated[float, msgspec.Meta(ge=-MAX_METRES, le=MAX_METRES)]
Distance = Annotated[float, msgspec.Meta(ge=0, le=MAX_METRES)]
Velocity = Annotated[float, msgspec.Meta(ge=-MAX_SPEED, le=MAX_SPEED)]
Speed = Annotated[float, msgspec.Meta(ge=0, le=MAX_SPEED)]
Radians = Annotated[float, msgspec.Meta(ge=-MAX_RADIANS, le=MAX_RADIANS)]
HeightM = Annotated[float, msgspec.Meta(ge=0, le=10)]
Seconds = Annotated[float, msgspec.Meta(ge=0, le=1e10)]
Figure = Annotated[float, msgspec.Meta(ge=-1e12, le=1e12)]
Unit = Annotated[float, msgspec.Meta(ge=0, le=1)]
Pixels = Annotated[int, msgspec.Meta(ge=8, le=4096)]
Focal = Annotated[float, msgspec.Meta(gt=0, le=100_000)]
PrincipalPoint = Annotated[float, msgspec.Meta(ge=-4096, le=8192)]
Covariance = Annotated[
    list[Annotated[float, msgspec.Meta(ge=-1e6, le=1e6)]], msgspec.Meta(min_length=4, max_length=4)
]


def _chars(pattern: str) -> msgspec.Meta:
    """A string of a character set: in the JSON Schema as ``pattern``, and checked by
    :mod:`netrobot.codec` after msgspec decodes (which remembers the ids it has seen pass:
    most repeat on every sample, and a regular expression per field and sample costs more
    than the rest of the decoding)."""
    return msgspec.Meta(extra_json_schema={"pattern": pattern})


KeyPart = Annotated[str, _chars(KEY_PART_PATTERN)]
Ident = Annotated[str, _chars(IDENT_PATTERN)]
Label = Annotated[str, _chars(LABEL_PATTERN)]
Language = Annotated[str, _chars(LANGUAGE_PATTERN)]
Text = Annotated[str, msgspec.Meta(max_length=MAX_TEXT)]
LongText = Annotated[str, msgspec.Meta(max_length=4096)]

Role = Literal["customer", "shopkeeper", "robot", "unknown"]
FormationKind = Literal["none", "present_object", "face_to_face", "waiting"]


class Sample(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Header shared by every sample: when, in which frame, from whom, in which order."""

    schema_name: ClassVar[str] = ""
    stamp_ns: Stamp
    frame_id: KeyPart
    source: KeyPart
    seq: Count


class Location(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """A named place in the shop's world frame (a stop location, product, counter)."""

    name: Label
    x: Metres
    y: Metres


class DepthFrame(Sample, frozen=True):
    """Metadata of one depth image; the pixels travel beside it as raw bytes."""

    schema_name: ClassVar[str] = "netrobot.DepthFrame"
    width: Pixels
    height: Pixels
    encoding: Literal["16UC1"] = "16UC1"
    depth_unit_m: Annotated[float, msgspec.Meta(gt=0, le=1)] = 0.001
    fx: Focal | None = None
    """The device's intrinsics in pixels (None: not reported; the site's sensor model holds)."""
    fy: Focal | None = None
    cx: PrincipalPoint | None = None
    cy: PrincipalPoint | None = None


class PersonDetection(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """One person seen by one sensor, in the world frame."""

    x: Metres
    y: Metres
    head_height_m: HeightM
    covariance: Covariance
    score: Unit
    orientation_rad: Radians | None = None


class PersonDetections(Sample, frozen=True):
    """Every person one ceiling sensor saw in one frame, already in the world frame."""

    schema_name: ClassVar[str] = "netrobot.PersonDetections"
    sensor_id: KeyPart
    detections: Annotated[list[PersonDetection], msgspec.Meta(max_length=512)]


class PersonTrack(Sample, frozen=True):
    """One fused person track at sensor rate: position, velocity, heading and track state."""

    schema_name: ClassVar[str] = "netrobot.PersonTrack"
    track_id: TrackId
    x: Metres
    y: Metres
    vx: Velocity
    vy: Velocity
    speed: Speed
    motion_angle_rad: Radians
    height_m: HeightM
    state: Literal["tentative", "confirmed", "lost"]
    facing_angle_rad: Radians | None = None
    role: Role = "unknown"
    agent_id: KeyPart | None = None
    """The robot (an agent publishing its own pose) this track is associated with."""


class AsrUtterance(Sample, frozen=True):
    """One phone utterance: tap times, recognised text and its speaker."""

    schema_name: ClassVar[str] = "netrobot.AsrUtterance"
    utterance_id: Ident
    device_id: KeyPart
    speaker_role: Role
    tap_start_ns: Stamp
    tap_end_ns: Stamp
    text: Text
    confidence: Unit
    language: Language
    alternatives: Annotated[list[Text], msgspec.Meta(max_length=32)] = []
    received_ns: Stamp | None = None
    track_id: TrackId | None = None


AssociationMethod = Literal["operator", "spot", "nearest_shopkeeper", "kept", "none"]


class SpeakerAssociation(Sample, frozen=True):
    """Which tracked person a phone's speaker is, and by which rule that was decided."""

    schema_name: ClassVar[str] = "netrobot.SpeakerAssociation"
    device_id: KeyPart
    speaker_role: Role
    track_id: TrackId | None
    method: AssociationMethod
    distance_m: Distance | None = None
    """The distance the choice was made on (to the spot, shopkeeper or last position)."""
    display_name: Label | None = None


class MotionSegment(Sample, frozen=True):
    """A walking or stopped segment of one track; 'start'/'end' events mark motion changes."""

    schema_name: ClassVar[str] = "netrobot.MotionSegment"
    segment_id: Ident
    track_id: TrackId
    role: Role
    motion: Literal["stopped", "walking"]
    event: Literal["start", "update", "end"]
    start_ns: Stamp
    x: Metres
    y: Metres
    end_ns: Stamp | None = None
    stop_location: Label | None = None


class FormationState(Sample, frozen=True):
    """The spatial formation currently held by a group of tracks, with its target."""

    schema_name: ClassVar[str] = "netrobot.FormationState"
    formation_id: KeyPart
    kind: FormationKind
    participants: Annotated[list[TrackId], msgspec.Meta(max_length=64)]
    since_ns: Stamp
    target: Location | None = None


class UtteranceClusterAssignment(Sample, frozen=True):
    """Which learned shopkeeper-speech cluster an utterance belongs to."""

    schema_name: ClassVar[str] = "netrobot.UtteranceClusterAssignment"
    utterance_id: Ident
    cluster_id: ClusterId
    typical_utterance: Text
    is_junk: bool
    model_version: Ident


class CustomerAction(Sample, frozen=True):
    """One discretised customer action: the input of the behaviour predictor."""

    schema_name: ClassVar[str] = "netrobot.CustomerAction"
    action_id: Ident
    interaction_id: Ident
    customer_track_id: TrackId
    trigger: Literal["speech", "motion_start", "stop", "yield", "gesture"]
    """``yield``: the customer stood still in silence long enough to be answered."""
    formation: FormationKind
    speech_text: Text | None = None
    location: Location | None = None
    shopkeeper_location: Location | None = None
    gesture: Literal["nod", "shake", "point"] | None = None
    """A head nod or shake that was the action (or came with its speech)."""


class RobotAction(Sample, frozen=True):
    """What the robot should do next: speech + target formation + target location."""

    schema_name: ClassVar[str] = "netrobot.RobotAction"
    action_id: Ident
    robot_id: KeyPart
    target_formation: FormationKind
    target_location: Location | None
    model_version: Ident
    speech_text: Text | None = None
    speech_cluster_id: ClusterId | None = None
    in_reply_to: Ident | None = None
    confidence: Unit | None = None


class RobotState(Sample, frozen=True):
    """The robot's own pose and what it is doing."""

    schema_name: ClassVar[str] = "netrobot.RobotState"
    robot_id: KeyPart
    x: Metres
    y: Metres
    theta_rad: Radians
    speaking: bool
    moving: bool
    current_action_id: Ident | None = None
    speech_text: Text | None = None


class ServiceHealth(Sample, frozen=True):
    """Periodic health of one service instance: counters, rates, status."""

    schema_name: ClassVar[str] = "netrobot.ServiceHealth"
    service: KeyPart
    instance: KeyPart
    host: Ident
    pid: Annotated[int, msgspec.Meta(ge=0, le=2**32 - 1)]
    uptime_s: Seconds
    status: Literal["ok", "degraded", "error"]
    counters: Annotated[dict[Ident, Count], msgspec.Meta(max_length=1024)]
    rates: Annotated[dict[Ident, Figure], msgspec.Meta(max_length=1024)] = {}
    model_version: Ident | None = None
    message: Text = ""


class ModelAnnouncement(Sample, frozen=True):
    """A trained model became available; services reload when the version changes."""

    schema_name: ClassVar[str] = "netrobot.ModelAnnouncement"
    model_name: KeyPart
    version: Ident
    created_ns: Stamp
    uri: LongText
    trained_on: Annotated[list[LongText], msgspec.Meta(max_length=10_000)] = []
    metrics: Annotated[dict[Ident, Figure], msgspec.Meta(max_length=1024)] = {}


JointName = Literal[
    "head", "nose", "neck", "chest", "pelvis",
    "shoulder_left", "elbow_left", "hand_left", "shoulder_right", "elbow_right", "hand_right",
    "hip_left", "knee_left", "foot_left", "hip_right", "knee_right", "foot_right",
]
"""The body joints of a :class:`Skeleton`: the common part of the Azure Kinect / Orbbec
body-tracking joint set (32 joints) and OpenNI's 15 (see ``docs/skeletons.md``)."""


class Joint(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """One tracked body joint in the shop frame (metres, z up from the floor)."""

    name: JointName
    x: Metres
    y: Metres
    z: Metres
    confidence: Unit
    """0: not seen (predicted), 1: seen clearly (Azure Kinect NONE/LOW/MEDIUM/HIGH map to
    0, 0.33, 0.67, 1; OpenNI's confidence is already 0-1)."""


class Skeleton(Sample, frozen=True):
    """One body seen by a body-tracking sensor, its joints in the shop frame."""

    schema_name: ClassVar[str] = "netrobot.Skeleton"
    sensor_id: KeyPart
    body_id: Count
    """The sensor SDK's own body id (stable while the SDK keeps the body)."""
    joints: Annotated[list[Joint], msgspec.Meta(max_length=64)]
    track_id: TrackId | None = None
    """The fused person track this body belongs to, when known."""


GestureKind = Literal["nod", "shake", "point", "none"]


class Gesture(Sample, frozen=True):
    """A recognised body gesture of one person (``none``: the last gesture is over)."""

    schema_name: ClassVar[str] = "netrobot.Gesture"
    track_id: TrackId
    gesture: GestureKind
    confidence: Unit
    start_ns: Stamp
    end_ns: Stamp
    target: Location | None = None
    """What a pointing gesture points at (a product display), when it meets one."""
    log_likelihood: Figure | None = None
    """Per frame, of the winning model (the rejection thresholds' scale)."""


AttentionKind = Literal["robot", "shopkeeper", "product", "none"]


class Attention(Sample, frozen=True):
    """What one person's head faces: the robot, the shopkeeper, a product, or nothing."""

    schema_name: ClassVar[str] = "netrobot.Attention"
    track_id: TrackId
    attending: AttentionKind
    since_ns: Stamp
    target: Location | None = None
    target_track_id: TrackId | None = None
    angle_rad: Radians | None = None
    """Between the head's direction and the target's."""


class TrueUtterance(Sample, frozen=True):
    """Simulator ground truth of one utterance: what was said, and what the phone heard."""

    schema_name: ClassVar[str] = "netrobot.TrueUtterance"
    utterance_id: Ident
    interaction_id: Ident
    speaker_track_id: TrackId
    role: Role
    true_text: Text
    recognised_text: Text
    outcome: Literal["correct", "minor", "nonsense"]
    intent: Label
    start_ns: Stamp
    end_ns: Stamp
    product: Label | None = None


class InteractionEvent(Sample, frozen=True):
    """Simulator ground truth: someone entered, left, started walking, stopped or spoke."""

    schema_name: ClassVar[str] = "netrobot.InteractionEvent"
    interaction_id: Ident
    track_id: TrackId
    role: Role
    event: Literal["enter", "leave", "motion_start", "stop", "speech"]
    place_from: Label | None = None
    place_to: Label | None = None
    utterance_id: Ident | None = None
    shopkeeper_style: Literal["proactive", "passive"] | None = None


SAMPLE_TYPES: dict[str, type[Sample]] = {
    t.schema_name: t
    for t in (
        DepthFrame,
        PersonDetections,
        PersonTrack,
        AsrUtterance,
        SpeakerAssociation,
        MotionSegment,
        FormationState,
        UtteranceClusterAssignment,
        CustomerAction,
        RobotAction,
        RobotState,
        ServiceHealth,
        ModelAnnouncement,
        TrueUtterance,
        InteractionEvent,
        Skeleton,
        Gesture,
        Attention,
    )
}
