"""netrobot samples as Foxglove messages: a 3D scene, depth images and logs (pure).

Everything is drawn in one frame, ``world`` (the shop's floor frame: metres, z up), so the
3D panel needs no transforms. Entity ids are stable per thing (``person/7``, ``robot/r1``,
``formation/shop``), so each update replaces the previous drawing of that thing; a lost
track or a formation of kind ``none`` becomes a deletion. Every function takes the stamp
to draw at (``stamp_ns``; the sample's own stamp when omitted): the bridge passes the time
it received the sample, which keeps entity lifetimes right when a replay carries old stamps.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Duration,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point3,
    Pose,
    Quaternion,
    RawImage,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from netrobot import geometry
from netrobot.errors import ConfigError
from netrobot.messages import (
    AsrUtterance,
    DepthFrame,
    FormationState,
    Location,
    PersonTrack,
    RobotAction,
    RobotState,
)
from netrobot.shop.site import Box, Site

FRAME = "world"
RGBA = tuple[float, float, float, float]

ROLE_COLORS: dict[str, RGBA] = {
    "customer": (0.22, 0.56, 0.96, 0.9),
    "shopkeeper": (0.96, 0.56, 0.16, 0.9),
    "robot": (0.20, 0.80, 0.36, 0.95),
    "unknown": (0.62, 0.62, 0.62, 0.8),
}
FORMATION_COLORS: dict[str, RGBA] = {
    "present_object": (0.90, 0.25, 0.85, 0.9),
    "face_to_face": (0.95, 0.80, 0.10, 0.9),
    "waiting": (0.30, 0.85, 0.85, 0.9),
    "none": (0.6, 0.6, 0.6, 0.5),
}
FURNITURE_COLOR: RGBA = (0.55, 0.42, 0.30, 1.0)
FLOOR_COLOR: RGBA = (0.85, 0.85, 0.82, 1.0)
PLACE_COLOR: RGBA = (0.35, 0.35, 0.35, 0.6)
SENSOR_COLOR: RGBA = (0.15, 0.15, 0.15, 0.9)
TEXT_COLOR: RGBA = (1.0, 1.0, 1.0, 1.0)

PERSON_DIAMETER_M = 0.45
DEFAULT_HEIGHT_M = 1.7
TRACK_LIFETIME_S = 1.5
"""A track not updated for this long disappears (tracks come at sensor rate)."""
ROBOT_LIFETIME_S = 3.0


# -- small builders --------------------------------------------------------------------------
def timestamp(stamp_ns: int) -> Timestamp:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return Timestamp(sec=sec, nsec=nsec)


def duration(seconds: float) -> Duration:
    sec, nsec = divmod(round(seconds * 1e9), 1_000_000_000)
    return Duration(sec=sec, nsec=nsec)


def color(rgba: RGBA, alpha: float | None = None) -> Color:
    r, g, b, a = rgba
    return Color(r=r, g=g, b=b, a=a if alpha is None else alpha)


def yaw_quaternion(theta_rad: float) -> Quaternion:
    """Rotation by ``theta_rad`` about +z (counter-clockwise from +x seen from above)."""
    x, y, z, w = geometry.yaw_quaternion(theta_rad)
    return Quaternion(x=x, y=y, z=z, w=w)


def pose(x: float, y: float, z: float = 0.0, yaw_rad: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=yaw_quaternion(yaw_rad))


def label(text: str, x: float, y: float, z: float, *, size: float = 14.0) -> TextPrimitive:
    return TextPrimitive(pose=pose(x, y, z), billboard=True, font_size=size,
                         scale_invariant=True, color=color(TEXT_COLOR), text=text)


def role_color(role: str) -> RGBA:
    return ROLE_COLORS.get(role, ROLE_COLORS["unknown"])


def _metadata(**items: object) -> list[KeyValuePair]:
    return [KeyValuePair(key=k, value=str(v)) for k, v in items.items() if v is not None]


def _arrow(x: float, y: float, z: float, yaw: float, rgba: RGBA) -> ArrowPrimitive:
    return ArrowPrimitive(pose=pose(x, y, z, yaw), shaft_length=0.35, shaft_diameter=0.04,
                          head_length=0.12, head_diameter=0.1, color=color(rgba))


def delete(entity_id: str, stamp_ns: int) -> SceneUpdate:
    return SceneUpdate(deletions=[SceneEntityDeletion(
        timestamp=timestamp(stamp_ns), type=SceneEntityDeletionType.MatchingId, id=entity_id)])


def delete_all(stamp_ns: int) -> SceneUpdate:
    return SceneUpdate(deletions=[SceneEntityDeletion(
        timestamp=timestamp(stamp_ns), type=SceneEntityDeletionType.All)])


# -- people and robot -----------------------------------------------------------------------
def person_id(track_id: int, prefix: str = "person") -> str:
    return f"{prefix}/{track_id}"


def person_label(track: PersonTrack, stop_location: str | None = None) -> str:
    """``7 customer``; with the robot agent (``7 robot r1``) and where it stopped."""
    text = f"{track.track_id} {track.role}"
    if track.agent_id:
        text += f" {track.agent_id}"
    if stop_location:
        text += f" @ {stop_location}"
    return text


def person_entity(track: PersonTrack, *, stamp_ns: int | None = None, prefix: str = "person",
                  stop_location: str | None = None) -> SceneEntity:
    """A person as a role-coloured body cylinder and head sphere with its id as text.

    Tentative tracks are drawn faint; the facing (or, when walking, motion) direction is an
    arrow at chest height.
    """
    stamp = track.stamp_ns if stamp_ns is None else stamp_ns
    height = track.height_m if track.height_m > 0.3 else DEFAULT_HEIGHT_M
    rgba = role_color(track.role)
    alpha = 0.35 if track.state == "tentative" else rgba[3]
    head_d = 0.24
    body_h = max(height - head_d, 0.1)
    arrows = []
    heading = track.facing_angle_rad
    if heading is None and track.speed > 0.1:
        heading = track.motion_angle_rad
    if heading is not None:
        arrows.append(_arrow(track.x, track.y, body_h * 0.75, heading, rgba))
    return SceneEntity(
        timestamp=timestamp(stamp),
        frame_id=FRAME,
        id=person_id(track.track_id, prefix),
        lifetime=duration(TRACK_LIFETIME_S),
        metadata=_metadata(role=track.role, state=track.state, source=track.source,
                           stamp_ns=track.stamp_ns, speed=round(track.speed, 3),
                           agent_id=track.agent_id, stop_location=stop_location),
        cylinders=[CylinderPrimitive(
            pose=pose(track.x, track.y, body_h / 2),
            size=Vector3(x=PERSON_DIAMETER_M, y=PERSON_DIAMETER_M, z=body_h),
            bottom_scale=1.0, top_scale=1.0, color=color(rgba, alpha))],
        spheres=[SpherePrimitive(
            pose=pose(track.x, track.y, body_h + head_d / 2),
            size=Vector3(x=head_d, y=head_d, z=head_d), color=color(rgba, alpha))],
        arrows=arrows,
        texts=[label(person_label(track, stop_location), track.x, track.y, height + 0.25)],
    )


def person_update(track: PersonTrack, *, stamp_ns: int | None = None, prefix: str = "person",
                  stop_location: str | None = None) -> SceneUpdate:
    """The scene change one track sample makes: redraw it, or delete it once lost."""
    stamp = track.stamp_ns if stamp_ns is None else stamp_ns
    if track.state == "lost":
        return delete(person_id(track.track_id, prefix), stamp)
    return SceneUpdate(entities=[person_entity(track, stamp_ns=stamp, prefix=prefix,
                                               stop_location=stop_location)])


def robot_label(state: RobotState) -> str:
    parts = [state.robot_id]
    if state.moving:
        parts.append("moving")
    if state.speaking:
        parts.append(f"says: {state.speech_text}" if state.speech_text else "speaking")
    return " · ".join(parts)


def robot_entity(state: RobotState, *, stamp_ns: int | None = None) -> SceneEntity:
    """The robot: a green base cylinder, a body cube, a heading arrow and what it is doing."""
    stamp = state.stamp_ns if stamp_ns is None else stamp_ns
    rgba = ROLE_COLORS["robot"]
    return SceneEntity(
        timestamp=timestamp(stamp),
        frame_id=FRAME,
        id=f"robot/{state.robot_id}",
        lifetime=duration(ROBOT_LIFETIME_S),
        metadata=_metadata(robot_id=state.robot_id, action=state.current_action_id,
                           speaking=state.speaking, moving=state.moving,
                           stamp_ns=state.stamp_ns),
        cylinders=[CylinderPrimitive(pose=pose(state.x, state.y, 0.15, state.theta_rad),
                                     size=Vector3(x=0.5, y=0.5, z=0.3), bottom_scale=1.0,
                                     top_scale=1.0, color=color(rgba))],
        cubes=[CubePrimitive(pose=pose(state.x, state.y, 0.75, state.theta_rad),
                             size=Vector3(x=0.3, y=0.35, z=0.9), color=color(rgba))],
        arrows=[_arrow(state.x, state.y, 1.0, state.theta_rad, rgba)],
        texts=[label(robot_label(state), state.x, state.y, 1.5)],
    )


def robot_update(state: RobotState, *, stamp_ns: int | None = None) -> SceneUpdate:
    return SceneUpdate(entities=[robot_entity(state, stamp_ns=stamp_ns)])


# -- formations -----------------------------------------------------------------------------
def formation_label(formation: FormationState) -> str:
    text = formation.kind.replace("_", " ")
    if formation.target is not None:
        text += f" → {formation.target.name}"
    return text


def formation_update(formation: FormationState, positions: Mapping[int, tuple[float, float]],
                     *, stamp_ns: int | None = None) -> SceneUpdate:
    """A formation as a line through its participants' last positions, its kind as text at
    their centre and a marker at the target; kind ``none`` deletes the drawing.

    ``positions`` maps track ids to their last (x, y); participants without one are skipped.
    """
    stamp = formation.stamp_ns if stamp_ns is None else stamp_ns
    entity_id = f"formation/{formation.formation_id}"
    if formation.kind == "none":
        return delete(entity_id, stamp)
    rgba = FORMATION_COLORS.get(formation.kind, FORMATION_COLORS["none"])
    points = [positions[p] for p in formation.participants if p in positions]
    z = 1.0
    lines, spheres, texts = [], [], []
    if len(points) >= 2:
        lines.append(LinePrimitive(
            type=LinePrimitiveLineType.LineLoop if len(points) > 2
            else LinePrimitiveLineType.LineStrip,
            pose=pose(0.0, 0.0, 0.0), thickness=4.0, scale_invariant=True,
            points=[Point3(x=x, y=y, z=z) for x, y in points], color=color(rgba)))
    target: Location | None = formation.target
    if points:
        cx = sum(p[0] for p in points) / len(points)
        cy = sum(p[1] for p in points) / len(points)
    elif target is not None:
        cx, cy = target.x, target.y
    else:
        cx = cy = None
    if target is not None:
        spheres.append(SpherePrimitive(pose=pose(target.x, target.y, 0.05),
                                       size=Vector3(x=0.3, y=0.3, z=0.1), color=color(rgba)))
        if cx is not None and points:
            lines.append(LinePrimitive(
                type=LinePrimitiveLineType.LineStrip, pose=pose(0.0, 0.0, 0.0), thickness=2.0,
                scale_invariant=True, color=color(rgba, 0.5),
                points=[Point3(x=cx, y=cy, z=z), Point3(x=target.x, y=target.y, z=0.05)]))
    if cx is not None:
        texts.append(label(formation_label(formation), cx, cy, z + 0.2, size=12.0))
    return SceneUpdate(entities=[SceneEntity(
        timestamp=timestamp(stamp), frame_id=FRAME, id=entity_id,
        metadata=_metadata(kind=formation.kind,
                           participants=",".join(str(p) for p in formation.participants),
                           target=target.name if target else None, since_ns=formation.since_ns),
        lines=lines, spheres=spheres, texts=texts)])


# -- the static shop --------------------------------------------------------------------------
def box_entity(box: Box, stamp_ns: int, *, prefix: str = "furniture") -> SceneEntity:
    return SceneEntity(
        timestamp=timestamp(stamp_ns), frame_id=FRAME, id=f"{prefix}/{box.name}",
        frame_locked=True,
        cubes=[CubePrimitive(pose=pose(box.x, box.y, box.height / 2),
                             size=Vector3(x=box.width, y=box.depth, z=box.height),
                             color=color(FURNITURE_COLOR))],
        texts=[label(box.name, box.x, box.y, box.height + 0.1, size=11.0)],
    )


def site_entities(site: Site, stamp_ns: int) -> list[SceneEntity]:
    """The room's floor, its furniture (counter, obstacles, display tables) as cubes, its named
    places as labelled discs and its ceiling sensors as small cubes."""
    room = site.room
    entities = [SceneEntity(
        timestamp=timestamp(stamp_ns), frame_id=FRAME, id="room/floor", frame_locked=True,
        metadata=_metadata(site=site.name),
        cubes=[CubePrimitive(pose=pose(room.width / 2, room.depth / 2, -0.01),
                             size=Vector3(x=room.width, y=room.depth, z=0.02),
                             color=color(FLOOR_COLOR))],
        lines=[LinePrimitive(
            type=LinePrimitiveLineType.LineLoop, pose=pose(0.0, 0.0, 0.0), thickness=3.0,
            scale_invariant=True, color=color((0.2, 0.2, 0.2, 1.0)),
            points=[Point3(x=x, y=y, z=0.0)
                    for x, y in ((0, 0), (room.width, 0), (room.width, room.depth),
                                 (0, room.depth))])],
    )]
    entities += [box_entity(box, stamp_ns) for box in site.obstacles]
    for name, place in site.places.items():
        entities.append(SceneEntity(
            timestamp=timestamp(stamp_ns), frame_id=FRAME, id=f"place/{name}", frame_locked=True,
            cylinders=[CylinderPrimitive(pose=pose(place.x, place.y, 0.005),
                                         size=Vector3(x=0.35, y=0.35, z=0.01), bottom_scale=1.0,
                                         top_scale=1.0, color=color(PLACE_COLOR))],
            arrows=[ArrowPrimitive(
                pose=pose(place.x, place.y, 0.02, math.radians(place.facing_deg)),
                shaft_length=0.2, shaft_diameter=0.02, head_length=0.08, head_diameter=0.06,
                color=color(PLACE_COLOR))],
            texts=[label(name, place.x, place.y, 0.1, size=10.0)],
        ))
    for sensor in site.sensors:
        entities.append(SceneEntity(
            timestamp=timestamp(stamp_ns), frame_id=FRAME, id=f"sensor/{sensor.id}",
            frame_locked=True,
            cubes=[CubePrimitive(pose=pose(sensor.x, sensor.y, sensor.height_m,
                                           math.radians(sensor.yaw_deg)),
                                 size=Vector3(x=0.25, y=0.07, z=0.06),
                                 color=color(SENSOR_COLOR))],
            texts=[label(sensor.id, sensor.x, sensor.y, sensor.height_m + 0.1, size=9.0)],
        ))
    return entities


StopLocationsByRole = Mapping[str, Sequence[tuple[str, float, float]]]


def load_stop_locations(model_dir: str | Path) -> dict[str, list[tuple[str, float, float]]]:
    """Learned stop locations ``{role: [(name, x, y), ...]}`` of a trained model directory
    (its ``config.json``'s ``stops``; empty when the model has none). Reads JSON only."""
    path = Path(model_dir) / "config.json"
    try:
        config = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{model_dir}: not a netrobot model (no config.json)") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: unreadable: {exc}") from None
    stops = config.get("stops") or {}
    out: dict[str, list[tuple[str, float, float]]] = {}
    try:
        for role, entry in (stops.get("roles") or {}).items():
            names = [str(n) for n in entry["names"]]
            centres = [(float(c[0]), float(c[1])) for c in entry["centres"]]
            if len(names) != len(centres):
                raise ValueError(f"{len(names)} names for {len(centres)} centres")
            out[str(role)] = [(n, x, y) for n, (x, y) in zip(names, centres, strict=True)]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ConfigError(f"{path}: bad stop locations: {exc}") from None
    return out


def stop_location_entities(stops: StopLocationsByRole, stamp_ns: int) -> list[SceneEntity]:
    """Each learned stop location as a role-coloured sphere on the floor with its name."""
    entities = []
    for role, locations in stops.items():
        rgba = role_color(role)
        for i, (name, x, y) in enumerate(locations):
            entities.append(SceneEntity(
                timestamp=timestamp(stamp_ns), frame_id=FRAME, id=f"stop/{role}/{i}",
                frame_locked=True, metadata=_metadata(role=role, name=name),
                spheres=[SpherePrimitive(pose=pose(x, y, 0.1), size=Vector3(x=0.2, y=0.2, z=0.2),
                                         color=color(rgba, 0.6))],
                texts=[label(f"{name} ({role})", x, y, 0.35, size=10.0)],
            ))
    return entities


def static_scene(site: Site | None, stops: StopLocationsByRole | None,
                 stamp_ns: int) -> SceneUpdate:
    """Everything that does not move: the site's shop and learned stop locations."""
    entities: list[SceneEntity] = []
    if site is not None:
        entities += site_entities(site, stamp_ns)
    if stops:
        entities += stop_location_entities(stops, stamp_ns)
    return SceneUpdate(entities=entities)


# -- images and logs --------------------------------------------------------------------------
def depth_image(header: DepthFrame, pixels: np.ndarray, *, stamp_ns: int | None = None
                ) -> RawImage:
    """A depth frame as a ``mono16`` image (little-endian uint16, one row = width * 2 bytes)."""
    if pixels.shape != (header.height, header.width):
        raise ValueError(f"pixels {pixels.shape} do not match header "
                         f"{header.height}x{header.width}")
    data = np.ascontiguousarray(pixels, dtype="<u2").tobytes()
    return RawImage(timestamp=timestamp(header.stamp_ns if stamp_ns is None else stamp_ns),
                    frame_id=header.frame_id, width=header.width, height=header.height,
                    encoding="mono16", step=header.width * 2, data=data)


def utterance_text(u: AsrUtterance) -> str:
    who = u.speaker_role if u.track_id is None else f"{u.speaker_role} #{u.track_id}"
    return f"{who}: {u.text}  ({u.confidence:.2f}, {u.device_id})"


def utterance_log(u: AsrUtterance, *, stamp_ns: int | None = None) -> Log:
    return Log(timestamp=timestamp(u.stamp_ns if stamp_ns is None else stamp_ns),
               level=LogLevel.Info, message=utterance_text(u), name=f"speech/{u.device_id}")


def action_text(a: RobotAction) -> str:
    parts = []
    if a.speech_text:
        parts.append(f"says {a.speech_text!r}")
    formation = a.target_formation.replace("_", " ")
    if a.target_location is not None:
        parts.append(f"{formation} at {a.target_location.name}")
    elif a.target_formation != "none":
        parts.append(formation)
    if not parts:
        parts.append("does nothing")
    text = f"{a.robot_id} " + ", ".join(parts)
    if a.confidence is not None:
        text += f"  ({a.confidence:.2f})"
    return text


def action_log(a: RobotAction, *, stamp_ns: int | None = None) -> Log:
    return Log(timestamp=timestamp(a.stamp_ns if stamp_ns is None else stamp_ns),
               level=LogLevel.Info, message=action_text(a), name=f"robot/{a.robot_id}")

