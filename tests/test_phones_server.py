"""The phone ingestion service on a real bus, with a real server and aiohttp as the phone.

Each test runs the service in-process on a free loopback port and talks to it the way the
phone page does (register, WebSocket with ping/pong, utterances, resends after reconnects),
then checks what arrived on the bus and what ``/api/health`` counted.
"""

import asyncio
import io
import os
import signal
import ssl
import subprocess
import sys
import time
import uuid
import wave
from pathlib import Path
from types import SimpleNamespace

import aiohttp
import numpy as np
import pytest
from helpers import wait_until

from netrobot import keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.clock import ServiceClock
from netrobot.errors import ConfigError
from netrobot.messages import MAX_STAMP_NS, MIN_STAMP_NS, PersonTrack
from netrobot.phones.config import PhoneIngestConfig
from netrobot.phones.service import PhoneIngestService

SITE = "test"
CODE = "open-sesame"
ADMIN = "let-me-assign"
SKEW_MS = 5000.0
"""The test phone's clock runs this far ahead of the server's."""
ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def shop(zenoh_peers):
    service_peer, listener = zenoh_peers(2, site=SITE)
    utterances, associations = [], []
    subscribe_samples(listener, keys.kind_expr("speech", "utterance", site=SITE),
                      lambda _k, s: utterances.append(s))
    subscribe_samples(listener, keys.kind_expr("speech", "association", site=SITE),
                      lambda _k, s: associations.append(s))
    config = PhoneIngestConfig(host="127.0.0.1", port=0, enrol_code=CODE, admin_token=ADMIN)
    with PhoneIngestService(service_peer, config, site=SITE) as service:
        assert service.port and service.url == f"http://127.0.0.1:{service.port}"
        yield SimpleNamespace(service=service, url=service.url, listener=listener,
                              utterances=utterances, associations=associations)


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 45))


def server_ms() -> float:
    return time.time_ns() / 1e6


def phone_ms() -> float:
    return server_ms() + SKEW_MS


def utterance(text="do you have a cheaper one", *, uid=None, start_ago_ms=2000.0,
              end_ago_ms=500.0, **extra):
    now = phone_ms()
    obj = {"type": "utterance", "id": uid or str(uuid.uuid4()), "tap_start_ms": now - start_ago_ms,
           "tap_end_ms": now - end_ago_ms, "text": text, "confidence": 0.82,
           "alternatives": ["do you have a cheap one"], "language": "en-US"}
    obj.update(extra)
    return obj


async def register(http, url, device_id, role="customer", **extra):
    body = {"device_id": device_id, "role": role, "display_name": device_id, "code": CODE,
            **extra}
    async with http.post(f"{url}/api/register", json=body) as r:
        data = await r.json()
        assert r.status == 200, data
        assert data["device_id"] == device_id and data["limits"]["max_message_bytes"] == 16384
        return data["token"]


async def reply(ws, *, answer_pings=True):
    """The next message that is not a ping; pings are answered with the skewed clock."""
    while True:
        msg = await ws.receive()
        if msg.type != aiohttp.WSMsgType.TEXT:
            return msg
        data = msg.json()
        if data["type"] != "ping":
            return data
        if answer_pings:
            t1 = phone_ms()
            await ws.send_json({"type": "pong", "id": data["id"], "t0": data["t0"], "t1": t1,
                                "t2": phone_ms()})


async def health(http, url):
    async with http.get(f"{url}/api/health") as r:
        assert r.status == 200
        return await r.json()


def bearer(token):
    return {"Authorization": f"Bearer {token}"}


def close_to_server_time(bus_ns: int, expected_server_ms: float, tolerance_ms: float = 40.0):
    return abs(bus_ns / 1e6 - expected_server_ms) < tolerance_ms


# -- the WebSocket ----------------------------------------------------------------------

def test_ws_utterance_reaches_the_bus_on_the_server_clock_once(shop):
    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, shop.url, "phone-3")
            async with http.ws_connect(f"{shop.url}/api/ws?token={token}") as ws:
                ping = await ws.receive_json()  # at connect
                assert ping["type"] == "ping" and isinstance(ping["id"], int)
                assert abs(ping["t0"] - server_ms()) < 1000
                t1 = phone_ms()
                await ws.send_json({"type": "pong", "id": ping["id"], "t0": ping["t0"],
                                    "t1": t1, "t2": phone_ms()})
                sent_at = server_ms()
                u = utterance()
                await ws.send_json(u)
                assert await reply(ws) == {"type": "ack", "id": u["id"], "duplicate": False}
                await ws.send_json(u)  # resent: the ack was lost, say
                assert await reply(ws) == {"type": "ack", "id": u["id"], "duplicate": True}
            # the phone reconnects and resends its queue
            async with http.ws_connect(f"{shop.url}/api/ws?token={token}") as ws:
                await ws.send_json(u)
                assert (await reply(ws))["duplicate"] is True
            return u, sent_at, await health(http, shop.url)

    u, sent_at, counts = run(scenario())
    wait_until(lambda: shop.utterances, what="the utterance on the bus")
    time.sleep(0.3)
    assert len(shop.utterances) == 1, shop.utterances
    bus = shop.utterances[0]
    assert bus.utterance_id == u["id"] and bus.device_id == "phone-3"
    assert bus.speaker_role == "customer" and bus.text == "do you have a cheaper one"
    assert bus.confidence == 0.82 and bus.alternatives == ["do you have a cheap one"]
    assert close_to_server_time(bus.tap_start_ns, sent_at - 2000)
    assert close_to_server_time(bus.tap_end_ns, sent_at - 500)
    assert close_to_server_time(bus.received_ns, sent_at)
    assert bus.track_id is None  # no tracks on the bus
    assert counts["counters"]["accepted"] == 1 and counts["counters"]["duplicates"] == 2
    device = next(d for d in counts["devices"] if d["device_id"] == "phone-3")
    assert abs(device["offset_ms"] - SKEW_MS) < 25
    # the device was announced (no track yet)
    wait_until(lambda: any(a.device_id == "phone-3" for a in shop.associations),
               what="the association of phone-3")


YEAR_MS = 365.25 * 86_400_000


@pytest.mark.parametrize("lie", [
    lambda now: now - 40 * YEAR_MS,  # "my clock is 40 years slow": 2066 stamps
    lambda now: 0.0,                 # "it is 1970 here": stamps twice the epoch
    lambda now: now + 30 * YEAR_MS,  # "30 years fast": stamps from 1996
    lambda now: 9.9e13,              # "the year 5100": stamps before the epoch
], ids=["40-years-slow", "epoch", "30-years-fast", "year-5100"])
def test_a_phone_lying_in_the_clock_exchange_cannot_stamp_outside_the_window(shop, lie):
    """Whatever offset a phone's pongs claim, the lie is not believed, and what reaches the
    bus is stamped no later than its receipt (this phone's clock runs 5 s fast: its tap is
    moved back to end on receipt), inside the schemas' window, believed by a live service's
    clock."""
    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, shop.url, "liar")
            async with http.ws_connect(f"{shop.url}/api/ws?token={token}") as ws:
                ping = await ws.receive_json()
                t = lie(phone_ms())
                await ws.send_json({"type": "pong", "id": ping["id"], "t0": ping["t0"],
                                    "t1": t, "t2": t})
                await ws.send_json(utterance("how much is this"))
                answer = await reply(ws, answer_pings=False)
            return answer, await health(http, shop.url)

    answer, counts = run(scenario())
    assert answer["type"] == "ack"
    wait_until(lambda: shop.utterances, what="the utterance on the bus")
    bus = shop.utterances[0]
    assert bus.tap_end_ns == bus.received_ns and bus.stamp_ns == bus.tap_end_ns
    assert MIN_STAMP_NS <= bus.tap_start_ns <= bus.tap_end_ns <= MAX_STAMP_NS
    assert ServiceClock().admits(bus.stamp_ns)
    assert counts["counters"]["pongs_implausible"] == 1
    assert counts["counters"]["clock_corrected"] == 1


def test_a_queue_resent_before_the_first_pong_still_gets_server_times(shop):
    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, shop.url, "phone-queue")
            async with http.ws_connect(f"{shop.url}/api/ws?token={token}") as ws:
                sent_at = server_ms()
                queued = [utterance(f"number {i}") for i in range(3)]
                for u in queued:  # at open, before reading the ping
                    await ws.send_json(u)
                acks = [await reply(ws) for _ in queued]
            return queued, acks, sent_at

    queued, acks, sent_at = run(scenario())
    assert [a["id"] for a in acks] == [u["id"] for u in queued]
    wait_until(lambda: len(shop.utterances) == 3, what="three utterances")
    assert [u.text for u in shop.utterances] == ["number 0", "number 1", "number 2"]
    for u in shop.utterances:
        assert close_to_server_time(u.tap_start_ns, sent_at - 2000, 50)


# -- HTTP -------------------------------------------------------------------------------

def test_http_post_uses_the_last_websocket_offset(shop):
    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, shop.url, "phone-http")
            u = utterance("is this on sale")
            u.pop("type")
            async with http.post(f"{shop.url}/api/utterances", json=u,
                                 headers=bearer(token)) as r:
                assert r.status == 200
                assert await r.json() == {"type": "ack", "id": u["id"], "duplicate": False}
            async with http.ws_connect(f"{shop.url}/api/ws?token={token}") as ws:
                await ws.send_json({"type": "nothing"})  # answers the ping on the way
                assert (await reply(ws))["reason"] == "malformed"
            sent_at = server_ms()
            u2 = utterance("and this one")
            async with http.post(f"{shop.url}/api/utterances", json=u2,
                                 headers=bearer(token)) as r:
                assert (await r.json())["duplicate"] is False
            async with http.post(f"{shop.url}/api/utterances", json=u2,
                                 headers=bearer(token)) as r:
                assert r.status == 200 and (await r.json())["duplicate"] is True
            return u, sent_at

    u, sent_at = run(scenario())
    wait_until(lambda: len(shop.utterances) == 2, what="two utterances")
    time.sleep(0.2)
    first, second = shop.utterances
    assert len(shop.utterances) == 2
    # no offset known yet: the phone's times as they are, but a phone 5 s fast would have
    # ended its tap after the server got it, so both move back to end on receipt; then the
    # WebSocket's offset
    assert first.tap_end_ns == first.received_ns
    assert abs((first.tap_end_ns - first.tap_start_ns) / 1e6
               - (u["tap_end_ms"] - u["tap_start_ms"])) < 1e-3
    assert close_to_server_time(second.tap_start_ns, sent_at - 2000)
    assert second.seq == first.seq + 1


# -- rejections ----------------------------------------------------------------------------

def test_every_rejection_is_answered_counted_and_survived(shop):
    async def post(http, path, *, status, reason, token=None, **kwargs):
        headers = kwargs.pop("headers", {})
        if token is not None:
            headers.update(bearer(token))
        async with http.post(f"{shop.url}{path}", headers=headers, **kwargs) as r:
            body = await r.json()
            assert (r.status, body["reason"]) == (status, reason), body
            assert body["type"] == "error" and body["message"]
            if status == 401:
                assert r.headers["WWW-Authenticate"] == "Bearer"
            return body

    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, shop.url, "phone-a")
            other = await register(http, shop.url, "phone-b")
            reg = {"device_id": "phone-c", "role": "customer"}
            await post(http, "/api/register", json={**reg, "code": "guess"},
                       status=401, reason="unauthorised")
            await post(http, "/api/register", json=reg, status=401, reason="unauthorised")
            await post(http, "/api/register", json={**reg, "role": "robot", "code": CODE},
                       status=400, reason="malformed")
            await post(http, "/api/register", json={**reg, "device_id": "a/b", "code": CODE},
                       status=400, reason="malformed")
            u = utterance()
            await post(http, "/api/utterances", json=u, status=401, reason="unauthorised")
            await post(http, "/api/utterances", json=u, token="not-a-token",
                       status=401, reason="unauthorised")
            await post(http, "/api/utterances", json=u, headers={"Authorization": token},
                       status=401, reason="unauthorised")  # no "Bearer"
            await post(http, "/api/utterances?device_id=phone-b", json=u, token=token,
                       status=403, reason="forbidden")
            body = await post(http, "/api/utterances", json={**u, "device_id": "phone-b"},
                              token=token, status=403, reason="forbidden")
            assert body["id"] == u["id"]
            for data in (b"{oops", b"[1, 2]", b'"text"', b"", b"\xff\xfe\x00",
                         b'{"id": "x", "tap_start_ms": NaN, "tap_end_ms": 1, "text": "",'
                         b' "confidence": 0}'):
                await post(http, "/api/utterances", data=data, token=token, status=400,
                           reason="malformed")
            for bad in ({"tap_start_ms": 1e400}, {"tap_end_ms": u["tap_start_ms"] - 1},
                        {"confidence": "high"}, {"text": None}, {"alternatives": ["a"] * 11},
                        {"text": "x" * 2001}):
                body = await post(http, "/api/utterances", data=_json({**u, **bad}),
                                  token=token, status=400, reason="malformed")
            assert body["id"] == u["id"]
            await post(http, "/api/utterances", data=b"{" + b" " * 20000 + b"}", token=token,
                       status=413, reason="too_large")
            taps = f"tap_start_ms={u['tap_start_ms']}&tap_end_ms={u['tap_end_ms']}"
            await post(http, f"/api/audio?id=a&{taps}",
                       data=b"\0" * (2 * 1024 * 1024 + 1), token=token,
                       headers={"Content-Type": "audio/wav"}, status=413, reason="too_large")
            await post(http, "/api/audio?id=a&tap_start_ms=1&tap_end_ms=2",
                       data=b"\0" * 100, token=token, headers={"Content-Type": "audio/wav"},
                       status=422, reason="implausible_time")  # 1970: refused before the work
            for bad in ({"tap_start_ms": u["tap_end_ms"] - 10 * 60_000},  # a 10 min tap
                        {"tap_start_ms": u["tap_start_ms"] + 3600_000,  # an hour ahead
                         "tap_end_ms": u["tap_end_ms"] + 3600_000},
                        {"tap_start_ms": u["tap_start_ms"] - 3 * 86400_000,  # 3 days old
                         "tap_end_ms": u["tap_end_ms"] - 3 * 86400_000}):
                await post(http, "/api/utterances", data=_json({**u, **bad}), token=token,
                           status=422, reason="implausible_time")
            await post(http, f"/api/audio?id=a&{taps}", data=b"RIFF",
                       token=token, headers={"Content-Type": "audio/ogg"}, status=415,
                       reason="unsupported")
            await post(http, "/api/assign", json={"device_id": "phone-a", "track_id": 3},
                       token="wrong", status=401, reason="unauthorised")
            await post(http, "/api/assign", json={"device_id": "nobody", "track_id": 3},
                       token=ADMIN, status=400, reason="malformed")

            # WebSocket: a bad token closes the socket (4401), other errors do not
            async with http.ws_connect(f"{shop.url}/api/ws?token=nope") as ws:
                assert (await ws.receive_json())["reason"] == "unauthorised"
                assert (await ws.receive()).type == aiohttp.WSMsgType.CLOSE
                assert ws.close_code == 4401
            async with http.ws_connect(f"{shop.url}/api/ws") as ws:
                assert (await ws.receive_json())["reason"] == "unauthorised"
            async with http.ws_connect(f"{shop.url}/api/ws?token={other}&device_id=phone-a"
                                       ) as ws:
                assert (await ws.receive_json())["reason"] == "forbidden"
            async with http.ws_connect(f"{shop.url}/api/ws?token={token}") as ws:
                for frame, reason in [("{oops", "malformed"), ("[]", "malformed"),
                                      ('{"type": "dance"}', "malformed"),
                                      ('{"type": "pong", "id": "x"}', "malformed"),
                                      (_json(u).decode().replace(
                                          '"confidence": 0.82', '"confidence": 1e999'),
                                       "malformed"),
                                      ("x" * 20000, "too_large")]:
                    await ws.send_str(frame)
                    got = await reply(ws)
                    assert got["type"] == "error" and got["reason"] == reason, (frame, got)
                await ws.send_bytes(b"\x00\x01")
                assert (await reply(ws))["reason"] == "malformed"
                await ws.send_json({**u, "tap_end_ms": u["tap_start_ms"] - 1})
                assert (await reply(ws))["reason"] == "malformed"
                # and after all that, a good utterance on the same socket
                await ws.send_json(u)
                assert await reply(ws) == {"type": "ack", "id": u["id"], "duplicate": False}
            good = utterance("still listening")
            async with http.post(f"{shop.url}/api/utterances", json=good,
                                 headers=bearer(other)) as r:
                assert r.status == 200 and (await r.json())["duplicate"] is False
            return u, good, await health(http, shop.url)

    u, good, counts = run(scenario())
    c = counts["counters"]
    assert c["rejected.unauthorised"] == 2 + 3 + 1 + 2  # register, http, assign, ws
    assert c["rejected.forbidden"] == 3
    assert c["rejected.malformed"] == 2 + 6 + 6 + 1 + 7
    assert c["rejected.too_large"] == 3
    assert c["rejected.unsupported"] == 1
    assert c["rejected.implausible_time"] == 4
    assert c["accepted"] == 2 and c.get("errors", 0) == 0
    wait_until(lambda: len(shop.utterances) == 2, what="the two good utterances")
    assert {x.utterance_id for x in shop.utterances} == {u["id"], good["id"]}


def _json(obj) -> bytes:
    import json

    return json.dumps(obj).encode()


def test_floods_are_limited_counted_and_closed(shop):
    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, shop.url, "phone-flood")

            async def one(i):
                u = utterance(f"spam {i}")
                async with http.post(f"{shop.url}/api/utterances", json=u,
                                     headers=bearer(token)) as r:
                    return r.status

            started = time.monotonic()
            statuses = await asyncio.gather(*(one(i) for i in range(100)))
            took = time.monotonic() - started
            async with http.ws_connect(f"{shop.url}/api/ws?token={token}") as ws:
                for _ in range(300):
                    if ws.closed:
                        break
                    try:
                        await ws.send_str('{"type": "noise"}')
                    except ConnectionError:
                        break
                reasons = []
                while True:
                    msg = await reply(ws)
                    if not isinstance(msg, dict):
                        break
                    reasons.append(msg["reason"])
                close_code = ws.close_code
            await asyncio.sleep(0.3)  # the bucket refills at 20/s
            async with http.post(f"{shop.url}/api/utterances", json=utterance("calm again"),
                                 headers=bearer(token)) as r:
                after = r.status
            return statuses, took, reasons, close_code, after, await health(http, shop.url)

    statuses, took, reasons, close_code, after, counts = run(scenario())
    assert set(statuses) == {200, 429}
    # the burst (2 x 20/s), plus what refilled meanwhile
    assert 40 <= statuses.count(200) <= 40 + 20 * took + 1
    assert close_code == 4429
    assert reasons.count("rate_limited") == 80  # closed after 2 x burst floods in a row
    assert after == 200
    c = counts["counters"]
    assert c["rejected.rate_limited"] == statuses.count(429) + 80
    assert c["accepted"] == statuses.count(200) + 1


# -- speaker association --------------------------------------------------------------------

def _track(track_id, x, y, stamp_ns=None, **extra):
    return PersonTrack(stamp_ns=stamp_ns or time.time_ns(), frame_id="world", source="tracker",
                       seq=0, track_id=track_id, x=x, y=y, vx=0.0, vy=0.0, speed=0.0,
                       motion_angle_rad=0.0, height_m=1.7, state="confirmed", **extra)


def test_utterances_carry_the_speakers_track(shop):
    tracker = SamplePublisher(shop.listener, keys.key("perception", "track", "all", site=SITE),
                              PersonTrack.schema_name, source="tracker")
    assert tracker.wait_for_subscribers()

    def publish_tracks():
        for t in (_track(1, 0.0, 0.0), _track(2, 1.0, 0.5), _track(3, 5.0, 5.0),
                  _track(9, 0.5, 0.0, agent_id="robot-1")):
            tracker.put(t)

    publish_tracks()
    wait_until(lambda: len(shop.service.associator.tracks) == 4, what="tracks")

    async def scenario():
        async with aiohttp.ClientSession() as http:
            publish_tracks()
            keeper = await register(http, shop.url, "keeper", role="shopkeeper", spot=[0.2, 0.1])
            customer = await register(http, shop.url, "cust")
            results = {}
            for name, token in (("keeper", keeper), ("cust", customer)):
                publish_tracks()  # the associator forgets tracks silent for 1 s
                async with http.post(f"{shop.url}/api/utterances", json=utterance(name),
                                     headers=bearer(token)) as r:
                    assert r.status == 200
            headers = bearer(ADMIN)
            async with http.post(f"{shop.url}/api/assign", headers=headers,
                                 json={"device_id": "cust", "track_id": 3}) as r:
                assert r.status == 200, await r.text()
                results["assign"] = await r.json()
            publish_tracks()
            async with http.post(f"{shop.url}/api/utterances", json=utterance("pinned"),
                                 headers=bearer(customer)) as r:
                assert r.status == 200
            return results

    results = run(scenario())
    assert results["assign"] == {"type": "ack", "device_id": "cust", "track_id": 3}
    wait_until(lambda: len(shop.utterances) == 3, what="three utterances")
    by_text = {u.text: u for u in shop.utterances}
    assert by_text["keeper"].track_id == 1  # at the counter spot
    assert by_text["keeper"].speaker_role == "shopkeeper"
    assert by_text["cust"].track_id == 2  # nearest free track to the shopkeeper, not the robot
    assert by_text["pinned"].track_id == 3  # the operator's pin wins
    wait_until(lambda: any(a.device_id == "cust" and a.method == "operator" and a.track_id == 3
                           for a in shop.associations), what="the operator's association")
    wait_until(lambda: any(a.device_id == "keeper" and a.method == "spot"
                           for a in shop.associations), what="the shopkeeper's association")
    keeper_assoc = [a for a in shop.associations if a.device_id == "keeper"]
    assert keeper_assoc[-1].method == "spot" and keeper_assoc[-1].track_id == 1


# -- server-side recognition -------------------------------------------------------------------

def _wav(samples: np.ndarray, rate=16000, channels=1) -> bytes:
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(samples.astype("<i2").tobytes())
    return buf.getvalue()


def test_audio_is_recognised_on_the_server_and_published(shop):
    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, shop.url, "phone-mic")
            now = phone_ms()
            query = f"tap_start_ms={now - 1500}&tap_end_ms={now}&language=en-US"
            headers = {**bearer(token), "Content-Type": "audio/wav"}
            rng = np.random.default_rng(1)
            quiet = _wav(rng.normal(0, 30, 16000))
            async with http.post(f"{shop.url}/api/audio?id=mic-1&{query}", data=quiet,
                                 headers=headers) as r:
                first = (r.status, await r.json())
            async with http.post(f"{shop.url}/api/audio?id=mic-1&{query}", data=quiet,
                                 headers=headers) as r:
                again = (r.status, await r.json())
            async with http.post(f"{shop.url}/api/audio?id=mic-2&{query}",
                                 data=_wav(rng.normal(0, 30, 8000), rate=8000),
                                 headers=headers) as r:
                eight_khz = (r.status, await r.json())
            async with http.post(f"{shop.url}/api/audio?id=mic-3&tap_start_ms=x&tap_end_ms=1",
                                 data=quiet, headers=headers) as r:
                bad_query = (r.status, await r.json())
            return first, again, eight_khz, bad_query

    first, again, eight_khz, bad_query = run(scenario())
    assert first[0] == 200, first
    assert first[1]["type"] == "ack" and first[1]["duplicate"] is False
    assert isinstance(first[1]["text"], str)
    assert again[0] == 200 and again[1]["duplicate"] is True
    assert again[1]["text"] == first[1]["text"]
    assert eight_khz[0] == 415 and eight_khz[1]["reason"] == "unsupported"
    assert bad_query[0] == 400 and bad_query[1]["reason"] == "malformed"
    wait_until(lambda: shop.utterances, what="the recognised utterance")
    time.sleep(0.2)
    assert len(shop.utterances) == 1 and shop.utterances[0].utterance_id == "mic-1"
    assert shop.utterances[0].text == first[1]["text"]


# -- pages, TLS, life cycle --------------------------------------------------------------------

def test_the_phone_page_and_nothing_else_is_served(shop):
    async def scenario():
        async with aiohttp.ClientSession() as http:
            out = {}
            for path in ("/", "/?code=abc", "/static/app.js", "/static/nope.js",
                         "/static/%2e%2e/server.py", "/static/..%2fservice.py", "/api/ws",
                         "/api/nothing"):
                async with http.get(f"{shop.url}{path}") as r:
                    out[path] = (r.status, r.headers.get("Content-Type", ""),
                                 r.headers.get("X-Content-Type-Options"), await r.read())
            return out

    out = run(scenario())
    status, ctype, nosniff, body = out["/"]
    assert status == 200 and ctype.startswith("text/html") and nosniff == "nosniff"
    assert b"netrobot" in body and out["/?code=abc"][0] == 200
    if (ROOT / "src/netrobot/phones/web/app.js").is_file():
        assert out["/static/app.js"][0] == 200
        assert "javascript" in out["/static/app.js"][1]
    for path in ("/static/nope.js", "/static/%2e%2e/server.py", "/static/..%2fservice.py",
                 "/api/nothing"):
        assert out[path][0] == 404, path
    assert out["/api/ws"][0] == 400  # not a WebSocket upgrade


def test_tls(zenoh_peers, tmp_path):
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    try:
        subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
                        "-subj", "/CN=localhost", "-addext", "subjectAltName=IP:127.0.0.1",
                        "-keyout", str(key), "-out", str(cert)], check=True,
                       capture_output=True, timeout=30)
    except (OSError, subprocess.CalledProcessError) as exc:
        pytest.skip(f"no openssl to make a certificate: {exc}")
    (peer,) = zenoh_peers(1, site=SITE)
    config = PhoneIngestConfig(host="127.0.0.1", port=0, enrol_code=CODE, tls_cert=cert,
                               tls_key=key)
    with PhoneIngestService(peer, config, site=SITE) as service:
        assert service.url.startswith("https://127.0.0.1:")
        context = ssl.create_default_context(cafile=str(cert))

        async def scenario():
            connector = aiohttp.TCPConnector(ssl=context)
            async with aiohttp.ClientSession(connector=connector) as http:
                token = await register(http, service.url, "phone-tls")
                wss = service.url.replace("https://", "wss://")
                async with http.ws_connect(f"{wss}/api/ws?token={token}") as ws:
                    assert (await ws.receive_json())["type"] == "ping"
            async with aiohttp.ClientSession() as plain:
                with pytest.raises(aiohttp.ClientError):
                    await plain.get(f"http://127.0.0.1:{service.port}/api/health")

        run(scenario())
    with pytest.raises(ConfigError):
        PhoneIngestConfig(tls_cert=cert)


def test_a_taken_port_is_a_clear_error(zenoh_peers):
    (peer,) = zenoh_peers(1, site=SITE)
    first = PhoneIngestService(peer, PhoneIngestConfig(host="127.0.0.1", port=0), site=SITE)
    with first:
        taken = PhoneIngestConfig(host="127.0.0.1", port=first.port)
        with pytest.raises(ConfigError, match="cannot listen"):
            PhoneIngestService(peer, taken, site=SITE).start()


def test_services_phones_runs_until_interrupted():
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "services/phones.py"), "--host", "127.0.0.1", "--port", "0",
         "--enrol-code", "xyz", "-l", "tcp/127.0.0.1:0", "--site", SITE],
        stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stderr.readline()
        assert line.startswith("phones: open http://127.0.0.1:") and line.rstrip().endswith(
            "/?code=xyz"), line
        url = line.split("open ", 1)[1].split("/?", 1)[0]

        async def check():
            async with aiohttp.ClientSession() as http:
                return await health(http, url)

        assert run(check())["connected"] == 0
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_stopping_closes_open_sockets_promptly(zenoh_peers):
    (peer,) = zenoh_peers(1, site=SITE)
    service = PhoneIngestService(peer, PhoneIngestConfig(host="127.0.0.1", port=0,
                                                         enrol_code=CODE), site=SITE).start()

    async def scenario():
        async with aiohttp.ClientSession() as http:
            token = await register(http, service.url, "phone-late")
            async with http.ws_connect(f"{service.url}/api/ws?token={token}") as ws:
                assert (await ws.receive_json())["type"] == "ping"
                started = time.monotonic()
                stopping = asyncio.create_task(asyncio.to_thread(service.stop))
                msg = await reply(ws)
                await stopping
                return msg, ws.close_code, time.monotonic() - started

    msg, code, took = run(scenario())
    assert msg.type == aiohttp.WSMsgType.CLOSE and code == 1001  # going away: reconnect later
    assert took < 5
