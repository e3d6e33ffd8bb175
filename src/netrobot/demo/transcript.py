"""Customer actions and robot actions on the bus, paired into scenes (the paper's Table I)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from netrobot import keys
from netrobot.bus.pubsub import subscribe_samples
from netrobot.messages import CustomerAction, RobotAction


@dataclass
class Scene:
    """One row of the paper's Table I: a customer action and the robot's reply."""

    t_s: float
    customer_speech: str | None
    customer_motion: str | None
    robot_speech: str | None = None
    robot_motion: str | None = None
    formation: str | None = None
    action_id: str = ""


@dataclass
class Transcript:
    """Customer actions and robot actions on the bus, paired into scenes."""

    scenes: list[Scene] = field(default_factory=list)
    on_scene: Callable[[Scene], None] | None = None
    _by_action: dict[str, Scene] = field(default_factory=dict)
    _early: dict[str, RobotAction] = field(default_factory=dict)
    _t0: int | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _subs: list[zenoh.Subscriber] = field(default_factory=list)

    def attach(self, session: zenoh.Session, site: str) -> Transcript:
        self._subs = [
            subscribe_samples(session, keys.kind_expr("behaviour", "customer_action", site=site),
                              self._on_customer),
            subscribe_samples(session, keys.kind_expr("behaviour", "action", site=site),
                              self._on_robot),
        ]
        return self

    def detach(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._subs = []

    def _t(self, stamp_ns: int) -> float:
        if self._t0 is None:
            self._t0 = stamp_ns
        return (stamp_ns - self._t0) / 1e9

    def _on_customer(self, key: str, action: object) -> None:
        if not isinstance(action, CustomerAction):
            return
        motion = None
        if action.trigger == "motion_start":
            motion = f"walks from {_place(action.location)}"
        elif action.trigger == "yield":
            motion = f"stands at {_place(action.location)} in silence"
        elif action.gesture is not None:
            motion = {"nod": "nods", "shake": "shakes their head"}.get(action.gesture,
                                                                       action.gesture)
        with self._lock:
            scene = Scene(self._t(action.stamp_ns), action.speech_text, motion,
                          action_id=action.action_id)
            self._by_action[action.action_id] = scene
            pending = self._early.pop(action.action_id, None)
        if pending is not None:
            self._fill(scene, pending)
        else:
            with self._lock:
                self.scenes.append(scene)

    def _on_robot(self, key: str, action: object) -> None:
        if not isinstance(action, RobotAction):
            return
        with self._lock:
            scene = self._by_action.get(action.in_reply_to or "")
            if scene is None:  # the reply overtook its customer action
                self._early[action.in_reply_to or ""] = action
                return
        self._fill(scene, action)

    def _fill(self, scene: Scene, action: RobotAction) -> None:
        scene.robot_speech = action.speech_text
        target = action.target_location.name if action.target_location else None
        scene.formation = action.target_formation
        scene.robot_motion = (f"{action.target_formation} at {target}" if target
                              else action.target_formation)
        with self._lock:
            if scene not in self.scenes:
                self.scenes.append(scene)
        if self.on_scene is not None:
            self.on_scene(scene)


def _place(location: object) -> str:
    name = getattr(location, "name", None)
    return name if name and name != "NONE" else "somewhere"
