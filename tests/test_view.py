"""netrobot view: samples -> Foxglove messages, and a real bridge served over WebSocket."""

from __future__ import annotations

import asyncio
import json
import re
import struct
import time

import aiohttp
import msgspec
import numpy as np
import pytest
from click.testing import CliRunner
from helpers import wait_until

from netrobot import codec, keys
from netrobot.bus.pubsub import SamplePublisher
from netrobot.errors import ConfigError
from netrobot.learning.stops import StopLocations
from netrobot.messages import (
    AsrUtterance,
    DepthFrame,
    FormationState,
    Location,
    PersonTrack,
    RobotAction,
    RobotState,
)
from netrobot.shop.site import load_site
from netrobot.view import bridge as view_bridge
from netrobot.view import scene

SHOP = load_site("camera-shop")
SITE = SHOP.name
T0 = 1_800_000_000 * 10**9


def _track(track_id=7, role="customer", state="confirmed", **kw) -> PersonTrack:
    fields = dict(stamp_ns=T0, frame_id="world", source="tracker", seq=0, track_id=track_id,
                  x=1.5, y=2.0, vx=0.0, vy=0.0, speed=0.0, motion_angle_rad=0.0, height_m=1.72,
                  state=state, role=role)
    fields.update(kw)
    return PersonTrack(**fields)


def _utterance(text="how much is this camera") -> AsrUtterance:
    return AsrUtterance(stamp_ns=T0, frame_id="world", source="asr", seq=0, utterance_id="u1",
                        device_id="phone-1", speaker_role="customer", tap_start_ns=T0 - 10**9,
                        tap_end_ns=T0, text=text, confidence=0.8, language="en", track_id=7)


def _ids(message) -> list[str]:
    """Entity ids of a scene update (foxglove messages expose no getters, only a repr)."""
    return re.findall(r'\bid: "([^"]*)"', repr(message))


def _rgba(rgba) -> str:
    r, g, b, a = rgba
    return f"Color {{ r: {r}, g: {g}, b: {b}, a: {a} }}"


# -- conversions -----------------------------------------------------------------------------
def test_a_track_is_a_role_coloured_person_with_its_id_as_text():
    update = scene.person_update(_track(role="shopkeeper"), stamp_ns=T0 + 5)
    text = repr(update)
    assert _ids(update) == ["person/7"]
    assert _rgba(scene.ROLE_COLORS["shopkeeper"]) in text
    assert 'text: "7 shopkeeper"' in text
    assert "CylinderPrimitive" in text and "SpherePrimitive" in text
    assert f"sec: {T0 // 10**9}, nsec: 5" in text  # drawn at the stamp asked for
    customer = repr(scene.person_update(_track(role="customer")))
    assert _rgba(scene.ROLE_COLORS["customer"]) in customer


def test_a_robot_track_names_its_agent_and_a_lost_track_is_deleted():
    robot = scene.person_update(_track(track_id=3, role="robot", agent_id="r1"),
                                stop_location="sony")
    assert 'text: "3 robot r1 @ sony"' in repr(robot)
    lost = scene.person_update(_track(state="lost"))
    assert "SceneEntityDeletion" in repr(lost) and 'id: "person/7"' in repr(lost)
    assert "entities=[]" in repr(lost)


def test_facing_draws_an_arrow_and_tentative_tracks_are_faint():
    assert "ArrowPrimitive" in repr(scene.person_update(_track(facing_angle_rad=1.0)))
    assert "arrows: []" in repr(scene.person_update(_track()))
    assert "a: 0.35" in repr(scene.person_update(_track(state="tentative")))


def test_robot_state_is_a_robot_entity_with_what_it_does():
    state = RobotState(stamp_ns=T0, frame_id="world", source="robot", seq=0, robot_id="r1",
                       x=2.0, y=1.0, theta_rad=np.pi / 2, speaking=True, moving=True,
                       speech_text="Hello!")
    update = scene.robot_update(state)
    assert _ids(update) == ["robot/r1"]
    assert 'text: "r1 · moving · says: Hello!"' in repr(update)
    q = scene.yaw_quaternion(np.pi / 2)
    assert "z=0.7071" in repr(q) and "w=0.7071" in repr(q)


def test_static_scene_draws_furniture_places_sensors_and_stop_locations():
    stops = {"customer": [("sony", 1.2, 3.2)], "shopkeeper": [("service_counter", 5.2, 1.6)]}
    update = scene.static_scene(SHOP, stops, T0)
    ids = _ids(update)
    for box in SHOP.obstacles:
        assert f"furniture/{box.name}" in ids
    assert "room/floor" in ids
    assert {f"place/{p}" for p in SHOP.places} <= set(ids)
    assert {f"sensor/{s.id}" for s in SHOP.sensors} <= set(ids)
    assert {"stop/customer/0", "stop/shopkeeper/0"} <= set(ids)
    assert 'text: "sony (customer)"' in repr(update)
    counter = SHOP.room.counter
    assert (f"size: Some(Vector3 {{ x: {counter.width}, y: {counter.depth}, "
            f"z: {counter.height} }})") in repr(update)
    assert _ids(scene.static_scene(None, None, T0)) == []


def test_stop_locations_load_from_a_model_config(tmp_path):
    stops = StopLocations(scene_objects := {"sony": (1.2, 3.2), "canon": (4.7, 3.1)},
                          n_clusters=2).fit({"customer": [[1.2, 3.2], [1.25, 3.1],
                                                          [4.7, 3.1], [4.6, 3.15]]})
    assert scene_objects
    (tmp_path / "config.json").write_text(json.dumps({"model": {}, "stops": stops.to_config()}))
    loaded = scene.load_stop_locations(tmp_path)
    assert sorted(name for name, _, _ in loaded["customer"]) == ["canon", "sony"]
    (tmp_path / "config.json").write_text(json.dumps({"stops": None}))
    assert scene.load_stop_locations(tmp_path) == {}
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(ConfigError):
        scene.load_stop_locations(tmp_path)
    with pytest.raises(ConfigError, match="not a netrobot model"):
        scene.load_stop_locations(tmp_path / "missing")


def test_formation_is_a_line_between_participants_with_its_kind():
    formation = FormationState(stamp_ns=T0, frame_id="world", source="f", seq=0,
                               formation_id="shop", kind="present_object", participants=[7, 3],
                               since_ns=T0, target=Location(name="sony", x=1.2, y=3.2))
    update = scene.formation_update(formation, {7: (1.0, 2.0), 3: (2.0, 2.0)})
    text = repr(update)
    assert _ids(update) == ["formation/shop"]
    assert 'text: "present object → sony"' in text
    assert "Point3 { x: 1.0, y: 2.0, z: 1.0 }, Point3 { x: 2.0, y: 2.0, z: 1.0 }" in text
    assert "Point3 { x: 1.5, y: 2.0, z: 1.0 }" in text  # centre to target
    # participants not seen yet: only the target and the text
    alone = repr(scene.formation_update(formation, {}))
    assert "LinePrimitive" not in alone and "SpherePrimitive" in alone
    ended = scene.formation_update(msgspec.structs.replace(formation, kind="none"), {})
    assert "SceneEntityDeletion" in repr(ended)


def test_depth_frame_is_a_mono16_image_of_its_pixels():
    header = DepthFrame(stamp_ns=T0, frame_id="kinect-1", source="kinect-1", seq=0,
                        width=4, height=3)
    pixels = np.arange(12, dtype=np.uint16).reshape(3, 4) * 1000
    image = scene.depth_image(header, pixels)
    assert 'encoding="mono16"' in repr(image) and "step=8" in repr(image)
    assert pixels.astype("<u2").tobytes() in image.encode()
    with pytest.raises(ValueError):
        scene.depth_image(header, pixels[:2])


def test_utterances_and_robot_actions_are_logs():
    log = scene.utterance_log(_utterance())
    assert 'message="customer #7: how much is this camera  (0.80, phone-1)"' in repr(log)
    assert 'name="speech/phone-1"' in repr(log) and "level=2" in repr(log)  # Info
    action = RobotAction(stamp_ns=T0, frame_id="world", source="b", seq=0, action_id="a1",
                         robot_id="r1", target_formation="present_object",
                         target_location=Location(name="sony", x=1.2, y=3.2), model_version="v",
                         speech_text="It costs 650 dollars.", confidence=0.9)
    assert scene.action_text(action) == (
        "r1 says 'It costs 650 dollars.', present object at sony  (0.90)")
    assert 'name="robot/r1"' in repr(scene.action_log(action))
    idle = msgspec.structs.replace(action, speech_text=None, target_location=None,
                                   target_formation="none", confidence=None)
    assert scene.action_text(idle) == "r1 does nothing"


# -- a real bridge on the bus, watched over WebSocket ------------------------------------------
# foxglove-sdk 0.30 accepts only "foxglove.sdk.v1" (the successor of "foxglove.websocket.v1",
# with the same serverInfo / advertise / subscribe / message-data messages); offer both, as
# the Foxglove app does.
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


class FoxgloveClient:
    """Just enough of the Foxglove WebSocket protocol: advertise, subscribe, message data."""

    def __init__(self, ws: aiohttp.ClientWebSocketResponse) -> None:
        self.ws = ws
        self.info: dict | None = None
        self.channels: dict[str, dict] = {}
        self.messages: list[tuple[int, int, bytes]] = []
        self._next_sub = 1
        self.subscriptions: dict[int, str] = {}

    async def pump(self, until, timeout: float = 10.0, must: bool = True) -> None:
        """Handle server messages until ``until()``; fail after ``timeout`` when ``must``."""
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                if must:
                    raise AssertionError("timed out waiting on the Foxglove server")
                return
            try:
                msg = await self.ws.receive(timeout=min(left, 0.2))
            except TimeoutError:
                continue
            if msg.type == aiohttp.WSMsgType.TEXT:
                data = json.loads(msg.data)
                if data["op"] == "serverInfo":
                    self.info = data
                elif data["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in data["channels"]})
            elif msg.type == aiohttp.WSMsgType.BINARY:
                assert msg.data[0] == 0x01, "only message data is expected"
                sub_id, log_time = struct.unpack_from("<IQ", msg.data, 1)
                self.messages.append((sub_id, log_time, msg.data[13:]))
            else:
                raise AssertionError(f"unexpected WebSocket message {msg.type}")

    async def subscribe(self, topic: str) -> int:
        sub_id, self._next_sub = self._next_sub, self._next_sub + 1
        self.subscriptions[sub_id] = topic
        await self.ws.send_str(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sub_id, "channelId": self.channels[topic]["id"]}]}))
        return sub_id

    def received(self, topic: str) -> list[bytes]:
        return [p for s, _, p in self.messages if self.subscriptions.get(s) == topic]


def _publisher(session, domain, kind, entity, schema):
    pub = SamplePublisher(session, keys.key(domain, kind, entity, site=SITE), schema,
                          source="test")
    assert pub.wait_for_subscribers()
    return pub


def test_bridge_serves_tracks_utterances_depth_and_the_shop_to_a_websocket_client(zenoh_peers):
    sensor_peer, view_peer = zenoh_peers(2, site=SITE)
    stops = {"customer": [("sony", 1.2, 3.2)]}
    bridge = view_bridge.FoxgloveBridge(view_peer, site=SHOP, port=0, stops=stops,
                                        depth_hz=0, health_period_s=0.2)

    async def watch() -> FoxgloveClient:
        async with aiohttp.ClientSession() as http, http.ws_connect(
                bridge.url, protocols=SUBPROTOCOLS) as ws:
            assert ws.protocol in SUBPROTOCOLS
            client = FoxgloveClient(ws)
            expected = {*view_bridge.SCENE_TOPICS, *view_bridge.LOG_TOPICS, depth_topic}
            await client.pump(lambda: client.info is not None
                              and expected <= set(client.channels))
            assert client.info["name"] == "netrobot"
            assert client.channels[view_bridge.PEOPLE_TOPIC]["schemaName"] == \
                "foxglove.SceneUpdate"
            assert client.channels[view_bridge.UTTERANCES_TOPIC]["schemaName"] == "foxglove.Log"

            # the static shop comes as soon as one subscribes to it
            await client.subscribe(view_bridge.STATIC_TOPIC)
            await client.pump(lambda: client.received(view_bridge.STATIC_TOPIC))
            assert b"service_counter" in client.received(view_bridge.STATIC_TOPIC)[0]

            await client.subscribe(view_bridge.PEOPLE_TOPIC)
            await client.subscribe(view_bridge.UTTERANCES_TOPIC)
            deadline = time.monotonic() + 10
            while bridge.counters["client_subscriptions"] < 3:  # the server took them
                assert time.monotonic() < deadline, "subscriptions not taken"
                await asyncio.sleep(0.01)
            track_pub = _publisher(sensor_peer, "perception", "track", 7,
                                   PersonTrack.schema_name)
            speech_pub = _publisher(sensor_peer, "speech", "utterance", "phone-1",
                                    AsrUtterance.schema_name)
            track_pub.put(_track())
            speech_pub.put(_utterance())
            await client.pump(lambda: client.received(view_bridge.PEOPLE_TOPIC)
                              and client.received(view_bridge.UTTERANCES_TOPIC))
            person = client.received(view_bridge.PEOPLE_TOPIC)[0]
            assert b"person/7" in person and b"7 customer" in person
            assert b"how much is this camera" in client.received(view_bridge.UTTERANCES_TOPIC)[0]

            # depth: the sensor's channel was advertised with its first frame (unwatched, so
            # skipped); now that the client watches, frames come as images
            assert client.channels[depth_topic]["schemaName"] == "foxglove.RawImage"
            deadline = time.monotonic() + 10
            while not client.received(depth_topic):
                assert time.monotonic() < deadline, "no depth image"
                # (re)subscribe: the SDK may not know a channel it just advertised yet
                await client.subscribe(depth_topic)
                for _ in range(5):
                    depth_pub.put_depth(header, pixels)
                    await client.pump(lambda: bool(client.received(depth_topic)), timeout=0.2,
                                      must=False)
            image = client.received(depth_topic)[0]
            assert pixels.tobytes() in image and b"mono16" in image
            return client

    depth_topic = view_bridge.DEPTH_TOPIC_PREFIX + "kinect-1"
    header = DepthFrame(stamp_ns=0, frame_id="kinect-1", source="kinect-1", seq=0,
                        width=8, height=8)
    pixels = np.full((8, 8), 1234, np.uint16)
    with bridge:
        assert bridge.port > 0
        depth_pub = _publisher(sensor_peer, "perception", "depth", "kinect-1",
                               DepthFrame.schema_name)
        depth_pub.put_depth(header, pixels)
        wait_until(lambda: bridge.counters["depth_skipped"] == 1, what="unwatched depth skipped")
        assert depth_topic in bridge.topics and bridge.counters["depth_frames"] == 0
        asyncio.run(watch())
        # a bad sample on a watched key is counted, and the bridge goes on
        sensor_peer.put(keys.key("perception", "track", 9, site=SITE), b"{not json",
                        encoding=codec.encoding_for(PersonTrack.schema_name))
        wait_until(lambda: bridge.counters["invalid.bad_json"] == 1, what="bad sample counted")
        counts = bridge.counters.snapshot()
    assert counts["tracks"] == 1 and counts["utterances"] == 1
    assert counts["static_scenes"] >= 2  # at start and for the subscribing client
    assert counts["depth_frames"] >= 1
    assert counts.get("handler_errors", 0) == 0


def test_view_command_help_mentions_replay():
    from netrobot.cli import cli

    result = CliRunner().invoke(cli, ["view", "--help"])
    assert result.exit_code == 0, result.output
    assert "netrobot play" in result.output and "--port" in result.output
    assert "--model" in result.output and "--site" in result.output
