"""Detection messages in, the track samples to publish out: the tracker's whole job as one
pure core, fed by the live tracker service from the bus and by batch perception
(:mod:`netrobot.perception.batch`) from a recording, so both publish the same tracks.

The robot's own published pose (``robot/state``) labels its track (``role="robot"``,
``agent_id``). Every sensor's message updates every track, but consumers need one sample per
track per sensor period, not one per sensor: a track is published at most every
:data:`PUBLISH_PERIOD_NS`, and at once when its state changes.
"""

from __future__ import annotations

import numpy as np

from netrobot.messages import PersonDetection, PersonDetections, PersonTrack, RobotState
from netrobot.perception.tracker import Tracker
from netrobot.perception.types import Detection, TrackEstimate
from netrobot.shop.site import Site

PUBLISH_PERIOD_NS = 30_000_000
"""Tracks are published at most once per 30 ms each (sensor rate), state changes at once."""
POSE_STALE_NS = 1_000_000_000


def detection_message(sensor_id: str, stamp_ns: int, detections: list[Detection]
                      ) -> PersonDetections:
    return PersonDetections(
        stamp_ns=stamp_ns, frame_id="world", source=sensor_id, seq=0, sensor_id=sensor_id,
        detections=[PersonDetection(x=d.x, y=d.y, head_height_m=d.head_height_m,
                                    covariance=list(d.covariance), score=d.score,
                                    orientation_rad=d.orientation_rad) for d in detections])


def detections_of(message: PersonDetections) -> list[Detection]:
    return [Detection(message.sensor_id, message.stamp_ns, d.x, d.y, d.head_height_m,
                      tuple(d.covariance), d.score, d.orientation_rad)  # type: ignore[arg-type]
            for d in message.detections]


def track_message(track: TrackEstimate, source: str) -> PersonTrack:
    # The tracker holds the motion angle while a person stands; recomputing it from a
    # near-zero velocity would make it jump.
    speed = getattr(track, "speed_mps", float(np.hypot(track.vx, track.vy)))
    angle = getattr(track, "motion_angle_rad", float(np.arctan2(track.vy, track.vx)))
    return PersonTrack(
        stamp_ns=track.stamp_ns, frame_id="world", source=source, seq=0,
        track_id=track.track_id, x=track.x, y=track.y, vx=track.vx, vy=track.vy, speed=speed,
        motion_angle_rad=angle, height_m=track.height_m,
        state=track.state, facing_angle_rad=track.facing_rad,
        role="robot" if track.label else "unknown", agent_id=track.label)


def tracker_for(site: Site, rate_hz: float = Tracker.TUNED_HZ) -> Tracker:
    """The site's tracker: its door is where people leave; time-outs for ``rate_hz``."""
    door = site.room.door
    return Tracker.for_frame_rate(rate_hz, exits=[(door.x, door.y)])


class TrackStream:
    """A tracker and what publishing its tracks needs (module docstring). Not thread-safe."""

    def __init__(self, tracker, *, source: str = "tracker",
                 period_ns: int = PUBLISH_PERIOD_NS) -> None:
        self.tracker = tracker
        self.source = source
        self.period_ns = period_ns
        self.poses_: dict[str, tuple[float, float, int]] = {}
        """robot id -> (x, y, the detections' stamp when it arrived)."""
        self.now_ns_ = 0
        self.last_sent_: dict[int, tuple[int, str]] = {}  # id -> (stamp_ns, state) last sent

    def see_robot(self, state: RobotState) -> None:
        """A robot's own pose: the track nearest it carries its id (and follows the pose)."""
        self.poses_[state.robot_id] = (state.x, state.y, self.now_ns_)

    def see(self, message: PersonDetections) -> list[PersonTrack]:
        """One sensor's detections; the track samples due now. A robot pose not renewed for
        :data:`POSE_STALE_NS` of the detections' time is no longer believed."""
        self.now_ns_ = max(self.now_ns_, message.stamp_ns)
        poses = {name: (x, y) for name, (x, y, since) in self.poses_.items()
                 if self.now_ns_ - since <= POSE_STALE_NS}
        tracks = self.tracker.update(detections_of(message), message.stamp_ns,
                                     known_poses=poses)
        out = []
        for track in tracks:
            last_stamp, last_state = self.last_sent_.get(track.track_id, (None, None))
            if (last_state == track.state and last_stamp is not None
                    and track.stamp_ns - last_stamp < self.period_ns):
                continue
            self.last_sent_[track.track_id] = (track.stamp_ns, track.state)
            out.append(track_message(track, self.source))
        alive = {t.track_id for t in tracks}
        for gone in self.last_sent_.keys() - alive:
            del self.last_sent_[gone]
        return out


__all__ = ["PUBLISH_PERIOD_NS", "TrackStream", "detection_message", "detections_of",
           "track_message", "tracker_for"]
