"""The bus as a Foxglove data source: a service that logs a site's samples into channels of a
foxglove-sdk WebSocket server.

Topics (all in frame ``world``):

* ``/netrobot/scene/static``: the site's room, furniture, places and sensors and a model's
  learned stop locations (re-sent whenever a client subscribes, and every few seconds);
* ``/netrobot/scene/people``: person tracks, coloured by role, with id, robot agent and the
  stop location of their current stop; ``/netrobot/scene/truth``: simulator ground truth;
* ``/netrobot/scene/robot``: robot states; ``/netrobot/scene/formations``: formations;
* ``/netrobot/depth/<sensor>``: depth frames as ``mono16`` images (at most ``depth_hz`` per
  sensor, and only while someone watches);
* ``/netrobot/log/utterances`` and ``/netrobot/log/robot_actions``: logs.

The bridge does not care whether a sample comes from live services or ``netrobot play``.
Zenoh callbacks convert and log at once; the channels are thread-safe. Bad samples are
counted (``invalid.<reason>``) by :func:`~netrobot.bus.pubsub.subscribe_samples`.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import foxglove
import numpy as np
import zenoh
from foxglove.channels import LogChannel, RawImageChannel, SceneUpdateChannel

from netrobot import keys
from netrobot.bus.pubsub import subscribe_samples
from netrobot.messages import (
    AsrUtterance,
    DepthFrame,
    FormationState,
    MotionSegment,
    PersonTrack,
    RobotAction,
    RobotState,
)
from netrobot.service import Service
from netrobot.shop.site import Site
from netrobot.view import scene

log = logging.getLogger(__name__)

STATIC_TOPIC = "/netrobot/scene/static"
PEOPLE_TOPIC = "/netrobot/scene/people"
TRUTH_TOPIC = "/netrobot/scene/truth"
ROBOT_TOPIC = "/netrobot/scene/robot"
FORMATIONS_TOPIC = "/netrobot/scene/formations"
UTTERANCES_TOPIC = "/netrobot/log/utterances"
ACTIONS_TOPIC = "/netrobot/log/robot_actions"
DEPTH_TOPIC_PREFIX = "/netrobot/depth/"

SCENE_TOPICS = (STATIC_TOPIC, PEOPLE_TOPIC, TRUTH_TOPIC, ROBOT_TOPIC, FORMATIONS_TOPIC)
LOG_TOPICS = (UTTERANCES_TOPIC, ACTIONS_TOPIC)


class _Listener:
    """foxglove ServerListener: re-sends the static scene to a client that subscribes to it."""

    def __init__(self, bridge: FoxgloveBridge) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._bridge.counters.incr("client_subscriptions")
        if channel.topic == STATIC_TOPIC:
            self._bridge.publish_static()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        pass


class FoxgloveBridge(Service):
    """Serves a site's people, robot, formations, depth, utterances and actions to Foxglove.

    ``port=0`` picks a free port (read :attr:`port` after :meth:`start`). Given the site
    itself (``site=`` a :class:`~netrobot.shop.site.Site`), it draws the shop; ``stops``
    (``{role: [(name, x, y)]}``, see :func:`netrobot.view.scene.load_stop_locations`) draws
    learned stop locations.
    """

    name = "view"

    def __init__(
        self,
        session: zenoh.Session,
        *,
        site: str | Site = keys.DEFAULT_SITE,
        host: str = "127.0.0.1",
        port: int = 8765,
        stops: scene.StopLocationsByRole | None = None,
        depth_hz: float = 5.0,
        static_period_s: float = 5.0,
        server_name: str = "netrobot",
        instance: str | None = None,
        health_period_s: float = 1.0,
    ) -> None:
        super().__init__(session, site=site, instance=instance, health_period_s=health_period_s)
        self.host = host
        self.requested_port = port
        self.stops = stops
        self.depth_period_ns = int(1e9 / depth_hz) if depth_hz > 0 else 0
        self.static_period_s = static_period_s
        self.server_name = server_name
        self._lock = threading.Lock()
        self._positions: dict[int, tuple[float, float]] = {}
        self._stop_at: dict[int, str] = {}
        self._depth_channels: dict[str, RawImageChannel] = {}
        self._depth_last_ns: dict[str, int] = {}
        self._subscribers: list[zenoh.Subscriber] = []
        self._server: Any = None
        self._context: foxglove.Context | None = None
        self._channels: dict[str, Any] = {}
        self._static_thread: threading.Thread | None = None

    # -- life cycle ------------------------------------------------------------------------
    def setup(self) -> None:
        self._context = foxglove.Context()
        for topic in SCENE_TOPICS:
            self._channels[topic] = SceneUpdateChannel(topic, context=self._context)
        for topic in LOG_TOPICS:
            self._channels[topic] = LogChannel(topic, context=self._context)
        self._server = foxglove.start_server(
            name=self.server_name, host=self.host, port=self.requested_port,
            context=self._context, server_listener=_Listener(self))
        self.publish_static()
        handlers: list[tuple[str, str, Callable[[str, Any], None]]] = [
            ("perception", "track", self._on_track),
            ("truth", "track", self._on_truth_track),
            ("robot", "state", self._on_robot_state),
            ("behaviour", "formation", self._on_formation),
            ("behaviour", "segment", self._on_segment),
            ("speech", "utterance", self._on_utterance),
            ("behaviour", "action", self._on_action),
            ("perception", "depth", self._on_depth),
        ]
        for domain, kind, handler in handlers:
            self._subscribers.append(subscribe_samples(
                self.session, keys.kind_expr(domain, kind, site=self.site), handler,
                counters=self.counters))
        self._static_thread = threading.Thread(target=self._static_loop,
                                               name=f"{self.instance}-static", daemon=True)
        self._static_thread.start()
        log.info("%s serving Foxglove on ws://%s:%d", self.instance, self.host, self.port)

    def teardown(self) -> None:
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        if self._static_thread is not None:
            self._static_thread.join(timeout=5)
        if self._server is not None:
            self._server.stop()
        for channel in [*self._channels.values(), *self._depth_channels.values()]:
            channel.close()

    def status(self) -> tuple[str, str]:
        if self._server is None:
            return "error", "no Foxglove server"
        return "ok", f"Foxglove on ws://{self.host}:{self.port}"

    @property
    def port(self) -> int:
        """The port the WebSocket server listens on (the free one chosen for ``port=0``)."""
        if self._server is None:
            raise RuntimeError("the bridge is not started")
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def app_url(self) -> str | None:
        """A Foxglove web-app link that opens this server as its data source."""
        return None if self._server is None else self._server.app_url()

    @property
    def topics(self) -> list[str]:
        with self._lock:
            return [*self._channels, *(c.topic() for c in self._depth_channels.values())]

    # -- the static scene ------------------------------------------------------------------
    def publish_static(self) -> None:
        if self.site_description is None and not self.stops:
            return
        now = time.time_ns()
        self._channels[STATIC_TOPIC].log(scene.static_scene(self.site_description, self.stops, now),
                                         log_time=now)
        self.counters.incr("static_scenes")

    def _static_loop(self) -> None:
        while not self._stop.wait(self.static_period_s):
            self.publish_static()

    # -- handlers (Zenoh threads) ------------------------------------------------------------
    def _log_scene(self, topic: str, update: Any, now: int) -> None:
        self._channels[topic].log(update, log_time=now)

    def _track(self, track: PersonTrack, topic: str, prefix: str) -> None:
        now = time.time_ns()
        with self._lock:
            if prefix == "person":
                if track.state == "lost":
                    self._positions.pop(track.track_id, None)
                    self._stop_at.pop(track.track_id, None)
                else:
                    self._positions[track.track_id] = (track.x, track.y)
            stop_location = self._stop_at.get(track.track_id) if prefix == "person" else None
        self._log_scene(topic, scene.person_update(track, stamp_ns=now, prefix=prefix,
                                                   stop_location=stop_location), now)

    def _on_track(self, key: str, track: PersonTrack) -> None:
        self._track(track, PEOPLE_TOPIC, "person")
        self.counters.incr("tracks")

    def _on_truth_track(self, key: str, track: PersonTrack) -> None:
        self._track(track, TRUTH_TOPIC, "truth")
        self.counters.incr("truth_tracks")

    def _on_robot_state(self, key: str, state: RobotState) -> None:
        now = time.time_ns()
        self._log_scene(ROBOT_TOPIC, scene.robot_update(state, stamp_ns=now), now)
        self.counters.incr("robot_states")

    def _on_formation(self, key: str, formation: FormationState) -> None:
        now = time.time_ns()
        with self._lock:
            positions = dict(self._positions)
        self._log_scene(FORMATIONS_TOPIC,
                        scene.formation_update(formation, positions, stamp_ns=now), now)
        self.counters.incr("formations")

    def _on_segment(self, key: str, segment: MotionSegment) -> None:
        with self._lock:
            if segment.motion == "stopped" and segment.event != "end" and segment.stop_location:
                self._stop_at[segment.track_id] = segment.stop_location
            else:
                self._stop_at.pop(segment.track_id, None)
        self.counters.incr("segments")

    def _on_utterance(self, key: str, utterance: AsrUtterance) -> None:
        now = time.time_ns()
        self._channels[UTTERANCES_TOPIC].log(scene.utterance_log(utterance, stamp_ns=now),
                                             log_time=now)
        self.counters.incr("utterances")

    def _on_action(self, key: str, action: RobotAction) -> None:
        now = time.time_ns()
        self._channels[ACTIONS_TOPIC].log(scene.action_log(action, stamp_ns=now), log_time=now)
        self.counters.incr("robot_actions")

    def _depth_channel(self, sensor_id: str) -> RawImageChannel:
        with self._lock:
            channel = self._depth_channels.get(sensor_id)
            if channel is None:
                channel = RawImageChannel(DEPTH_TOPIC_PREFIX + sensor_id, context=self._context)
                self._depth_channels[sensor_id] = channel
            return channel

    def _on_depth(self, key: str, frame: tuple[DepthFrame, np.ndarray]) -> None:
        header, pixels = frame
        sensor_id = keys.parse(key).entity
        channel = self._depth_channel(sensor_id)  # advertised from the first frame on
        now = time.time_ns()
        with self._lock:
            due = now - self._depth_last_ns.get(sensor_id, 0) >= self.depth_period_ns
            if due and channel.has_sinks():
                self._depth_last_ns[sensor_id] = now
            else:
                due = False
        if not due:
            self.counters.incr("depth_skipped")
            return
        channel.log(scene.depth_image(header, pixels, stamp_ns=now), log_time=now)
        self.counters.incr("depth_frames")
