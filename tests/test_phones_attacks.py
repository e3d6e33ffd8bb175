"""The phone service under attack by phones that are enrolled (they have the code and a
token), and by clients that do not speak HTTP: a lying clock puts no absurd time on the bus,
held connections lock no one out, and bad requests are one log line each, not tracebacks."""

from __future__ import annotations

import asyncio
import logging
import resource
import socket
import time
import uuid
from types import SimpleNamespace

import aiohttp
import pytest
from helpers import wait_until
from test_phones_server import CODE, SITE, health, register, reply, run

from netrobot import keys
from netrobot.bus.pubsub import subscribe_samples
from netrobot.phones.clock import MAX_OFFSET_MS
from netrobot.phones.config import PhoneIngestConfig
from netrobot.phones.server import CLOSE_REPLACED
from netrobot.phones.service import PhoneIngestService

ATTACKERS = 500
pytestmark = pytest.mark.timeout(180)


@pytest.fixture
def shop(zenoh_peers):
    """A service whose registrations are not rate limited per address: the attackers here
    all come from 127.0.0.1, as a crowd of enrolled phones would come from many."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    wanted = 4 * ATTACKERS + 512  # both ends of every socket live in this process
    if soft != resource.RLIM_INFINITY and soft < wanted:
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(wanted, hard), hard))
    service_peer, listener = zenoh_peers(2, site=SITE)
    utterances = []
    subscribe_samples(listener, keys.kind_expr("speech", "utterance", site=SITE),
                      lambda _k, s: utterances.append(s))
    config = PhoneIngestConfig(host="127.0.0.1", port=0, enrol_code=CODE,
                               register_rate_per_s=10_000, register_burst=10_000)
    with PhoneIngestService(service_peer, config, site=SITE) as service:
        yield SimpleNamespace(service=service, url=service.url, utterances=utterances)


def now_ms() -> float:
    return time.time_ns() / 1e6


def utterance(text: str, clock_ms: float) -> dict:
    return {"type": "utterance", "id": str(uuid.uuid4()), "tap_start_ms": clock_ms - 2000,
            "tap_end_ms": clock_ms - 500, "text": text, "confidence": 0.9,
            "alternatives": [], "language": "en-US"}


async def lying_phone(http, url: str, name: str, *, pong_lie_ms: float, tap_lie_ms: float,
                      n: int = 3) -> list[dict]:
    """A registered phone whose pongs are ``pong_lie_ms`` off the truth and whose tap times
    are ``tap_lie_ms`` off; the server's answers to its ``n`` utterances."""
    token = await register(http, url, name)
    answers = []
    async with http.ws_connect(f"{url}/api/ws?token={token}") as ws:
        for i in range(n):
            ping = await ws.receive_json()
            while ping["type"] != "ping":
                ping = await ws.receive_json()
            t1 = now_ms() + pong_lie_ms
            await ws.send_json({"type": "pong", "id": ping["id"], "t0": ping["t0"], "t1": t1,
                                "t2": t1 + 1})
            await ws.send_json(utterance(f"{name} says {i}", now_ms() + tap_lie_ms))
            answers.append(await reply(ws, answer_pings=False))
    return answers


def test_a_lying_clock_exchange_gets_no_absurd_stamp_onto_the_bus(shop):
    lie = 1e17  # ms: the year 3 million, what an attacker's phone claimed

    async def scenario():
        async with aiohttp.ClientSession() as http:
            behind = await lying_phone(http, shop.url, "behind", pong_lie_ms=-lie, tap_lie_ms=0)
            ahead = await lying_phone(http, shop.url, "ahead", pong_lie_ms=lie, tap_lie_ms=0)
            # a clock 95 years fast in pongs and taps alike: consistent, and still not real
            fast = await lying_phone(http, shop.url, "fast", pong_lie_ms=3e12, tap_lie_ms=3e12)
            # within a minute of the truth: believed, and corrected for
            skewed = await lying_phone(http, shop.url, "skewed", pong_lie_ms=20_000,
                                       tap_lie_ms=20_000)
            return behind, ahead, fast, skewed, await health(http, shop.url)

    started_ns = time.time_ns()
    behind, ahead, fast, skewed, counts = run(scenario())
    assert [a["type"] for a in behind + ahead + skewed] == ["ack"] * 9
    assert [(a["type"], a["reason"]) for a in fast] == [("error", "implausible_time")] * 3
    c = counts["counters"]
    assert c["pongs_implausible"] == 9 and c["rejected.implausible_time"] == 3
    wait_until(lambda: len(shop.utterances) == 9, what="the nine believable utterances")
    time.sleep(0.3)
    assert len(shop.utterances) == 9  # nothing of "fast"
    for u in shop.utterances:  # every stamp on the bus is near when it was said
        for stamp in (u.stamp_ns, u.tap_start_ns, u.tap_end_ns):
            assert abs(stamp - started_ns) < 60e9, (u.device_id, stamp)
    skewed_on_bus = [u for u in shop.utterances if u.device_id == "skewed"]
    assert all(abs(u.tap_end_ns - (u.received_ns - 500e6)) < 100e6 for u in skewed_on_bus)
    devices = {d["device_id"]: d for d in counts["devices"]}
    assert devices["behind"]["offset_ms"] is None and devices["fast"]["offset_ms"] is None
    assert abs(devices["skewed"]["offset_ms"] - 20_000) < MAX_OFFSET_MS / 100


def test_500_enrolled_attackers_holding_connections_do_not_lock_a_phone_out(shop):
    async def scenario():
        gate = asyncio.Semaphore(50)
        async with aiohttp.ClientSession(
                connector=aiohttp.TCPConnector(limit=0)) as http:
            legit = await register(http, shop.url, "legit")

            async def enrol(i):
                async with gate:
                    return await register(http, shop.url, f"attacker-{i}")

            tokens = await asyncio.gather(*(enrol(i) for i in range(ATTACKERS)))
            held: list[aiohttp.ClientWebSocketResponse] = []

            async def hold(token):
                async with gate:
                    held.append(await http.ws_connect(f"{shop.url}/api/ws?token={token}",
                                                      autoping=True))

            # every attacker connects twice: the second connection replaces the first
            await asyncio.gather(*(hold(t) for t in tokens))
            await asyncio.gather(*(hold(t) for t in tokens))
            # one attacker opens a hundred more of its own
            await asyncio.gather(*(hold(tokens[0]) for _ in range(100)))
            during = await health(http, shop.url)
            async with http.ws_connect(f"{shop.url}/api/ws?token={legit}") as ws:
                said = utterance("do you have this in blue", now_ms())
                await ws.send_json(said)
                ack = await reply(ws)
            for ws in held:
                await ws.close()
            # the page in a second tab: the first one is told why it lost its link
            async with http.ws_connect(f"{shop.url}/api/ws?token={legit}") as first:
                await first.receive_json()  # its ping: it is connected
                async with http.ws_connect(f"{shop.url}/api/ws?token={legit}"):
                    while (await first.receive()).type != aiohttp.WSMsgType.CLOSE:
                        pass
            return said, ack, during, first.close_code

    said, ack, during, first_code = run(scenario())
    assert ack == {"type": "ack", "id": said["id"], "duplicate": False}
    assert during["connected"] == ATTACKERS  # one slot per device, however many it opens
    assert during["counters"]["replaced"] == ATTACKERS + 100
    assert first_code == CLOSE_REPLACED
    wait_until(lambda: any(u.device_id == "legit" for u in shop.utterances),
               what="the legitimate utterance on the bus")


HOSTILE = [
    b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03hello\r\n\r\n",  # TLS to a plain port
    b"GET / HTTP/1.1\r\nHost x\r\n\r\n",  # a header without a colon
    b"GET / HTTP/1.1\r\nX: " + b"a" * 20000 + b"\r\n\r\n",  # a header too long
    b"POST /api/register HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n",
    b"GET / HTTP/9.9\r\n\r\n",
    b"POST /api/register HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n"
    b"Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n",
]


def _send_raw(port: int, data: bytes, *, close_early: bool = False) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(data)
        if close_early:
            return b""
        try:
            return s.recv(64)
        except TimeoutError:
            return b""


def test_bad_requests_are_one_log_line_each_not_tracebacks(shop, caplog):
    caplog.set_level(logging.DEBUG, logger="aiohttp")
    caplog.set_level(logging.INFO, logger="netrobot.phones")
    port = shop.service.port
    answers = [_send_raw(port, data) for data in HOSTILE]
    # a body shorter than its Content-Length, then the client goes away
    _send_raw(port, b"POST /api/register HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n{}",
              close_early=True)

    async def counts():
        async with aiohttp.ClientSession() as http:
            return await health(http, shop.url)

    wait_until(lambda: run(counts())["counters"].get("disconnected", 0) == 1, timeout=20,
               what="the early close counted")
    assert all(a.startswith(b"HTTP/1.") and b" 400 " in a for a in answers), answers
    c = run(counts())["counters"]
    assert c["rejected.bad_http"] == len(HOSTILE)
    assert c.get("errors", 0) == 0
    assert all(r.exc_info is None and "\n" not in r.getMessage() for r in caplog.records)
    loud = [r for r in caplog.records if r.levelno >= logging.WARNING]
    # all but the TLS handshake, which aiohttp itself logs at debug level (it is common)
    assert len(loud) == len(HOSTILE) - 1, [r.getMessage() for r in loud]
    for record in loud:
        assert record.getMessage().startswith("Error handling request from 127.0.0.1: ")
