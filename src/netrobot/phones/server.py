"""The phones' HTTP/WebSocket server (docs/phones.md), as an aiohttp application.

:func:`make_app` builds the application around a :class:`Backend` (what publishes on the
bus and keeps speaker associations: :class:`netrobot.phones.service.PhoneIngestService` in
production, a fake in a unit test). Every handler runs on one event loop; every rejection is
answered with its reason and counted as ``rejected.<reason>``, accepted utterances as
``accepted``, resent ones as ``duplicates``; an unexpected failure is answered 500 and counted
as ``errors``, and the server goes on.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import logging
import math
import sys
import time
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import msgspec
from aiohttp import WSCloseCode, WSMsgType, web
from aiohttp.http_exceptions import HttpProcessingError

from netrobot.bus.pubsub import Counters
from netrobot.errors import SampleError
from netrobot.messages import AsrUtterance
from netrobot.phones.clock import WINDOW as CLOCK_WINDOW
from netrobot.phones.clock import ClockOffsetEstimator, refusal
from netrobot.phones.config import PhoneIngestConfig
from netrobot.phones.ingest import (
    decode_json,
    parse_assign,
    parse_pong,
    parse_registration,
    parse_utterance,
    readable_id,
)
from netrobot.phones.registry import Device, DeviceRegistry, TokenBucket
from netrobot.phones.rejection import RejectError

log = logging.getLogger(__name__)

WEB_DIR = Path(__file__).parent / "web"
WAV_TYPES = frozenset({"audio/wav", "audio/x-wav", "audio/wave", "audio/vnd.wave"})
CLOSE_UNAUTHORISED = 4401
CLOSE_FORBIDDEN = 4403
CLOSE_REPLACED = 4409
"""A newer connection of the same device took this one's place."""
CLOSE_FLOOD = 4429
HOLD_FOR_CLOCK_S = 1.5
"""A new phone's first utterances wait this long at most for its first pong (clock offset)."""
BODY_TIMEOUT_S = 30.0
MAX_ADDRESSES = 4096
MAX_QUEUED_AUDIO = 4

PLACEHOLDER = """<!doctype html><html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>netrobot</title>
</head><body><h1>netrobot phones</h1><p>The phone page is not installed on this server
(src/netrobot/phones/web/index.html is missing). The API is up: see docs/phones.md.</p>
</body></html>"""

INTERNAL = "the server failed on this message (it is logged): send it again later"

SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",  # the page URL carries the enrolment code
    "X-Frame-Options": "DENY",
    "Cache-Control": "no-store",
}


class Backend(Protocol):
    """What the server needs from the rest of the system."""

    def device_registered(self, device: Device) -> None:
        """A device registered (or re-registered): feed its role and spot to the associator."""

    def publish_utterance(self, utterance: AsrUtterance) -> AsrUtterance:
        """Set the utterance's track, publish it, return what was published."""
        ...

    def assign(self, device_id: str, track_id: int | None) -> None:
        """An operator pins (track id) or unpins (None) a device's speaker."""


@dataclass(eq=False)
class _Socket:
    """One open WebSocket of one device."""

    ws: web.WebSocketResponse
    device: Device
    opened: float = field(default_factory=time.monotonic)
    clock: ClockOffsetEstimator = field(default_factory=ClockOffsetEstimator)
    pings: OrderedDict[int, float] = field(default_factory=OrderedDict)
    next_ping: int = 0
    held: list[tuple[dict[str, Any], int]] = field(default_factory=list)
    floods: int = 0
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    release: asyncio.Task[None] | None = None

    @property
    def offset_ms(self) -> float | None:
        own = self.clock.offset_ms
        return own if own is not None else self.device.offset_ms

    @property
    def holding(self) -> bool:
        """Whether utterances wait for a first clock offset (none known for the device)."""
        return (self.offset_ms is None and time.monotonic() - self.opened < HOLD_FOR_CLOCK_S)


def _server_ms(now_ns: int) -> float:
    return round(now_ns / 1e6, 3)


def _encode(obj: dict[str, Any]) -> str:
    return msgspec.json.encode(obj).decode()


def _bearer(request: web.Request) -> str | None:
    header = request.headers.get("Authorization", "")
    scheme, _, token = header.partition(" ")
    return token.strip() if scheme.lower() == "bearer" and token.strip() else None


class HttpErrorLog(logging.LoggerAdapter):
    """aiohttp's server log: a request that is not valid HTTP (a bad request line, header or
    chunk; a client gone mid-request) is one line (a warning at most) and counted as
    ``rejected.bad_http``, not a traceback; any other failure keeps its traceback."""

    def __init__(self, logger: logging.Logger, counters: Counters) -> None:
        super().__init__(logger, {})
        self.counters = counters

    def log(self, level: int, msg: object, *args: object, exc_info: Any = None,
            **kwargs: Any) -> None:
        exc = exc_info if isinstance(exc_info, BaseException) else (
            sys.exc_info()[1] if exc_info is True else None)
        if isinstance(exc, HttpProcessingError | ConnectionError):
            self.counters.incr("rejected.bad_http")
            detail = " ".join(str(getattr(exc, "message", "") or exc).split())[:200]
            super().log(min(level, logging.WARNING), "%s: %s", str(msg) % args,
                        detail or type(exc).__name__)
            return
        super().log(level, msg, *args, exc_info=exc_info, **kwargs)


class PhoneServer:
    """The server's state: registry, open sockets, per-address limits; :meth:`app` builds
    the aiohttp application."""

    def __init__(
        self,
        config: PhoneIngestConfig,
        backend: Backend,
        counters: Counters,
        *,
        registry: DeviceRegistry | None = None,
        wall_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.config = config
        self.backend = backend
        self.counters = counters
        self.registry = registry or DeviceRegistry(
            config.enrol_code, rate_per_s=config.rate_per_s, max_devices=config.max_devices)
        self.wall_ns = wall_ns
        self.web_dir = Path(config.web_dir) if config.web_dir else WEB_DIR
        self.sockets: set[_Socket] = set()
        self._closing: set[asyncio.Task[Any]] = set()
        self.http_log = HttpErrorLog(log, counters)
        """aiohttp's server log for this app (:class:`HttpErrorLog`)."""
        self._by_device: dict[str, _Socket] = {}
        """One socket per device: a device's slot is its own, so no device or group of
        enrolled devices can take the others' (at most one socket per registered device)."""
        self._addresses: OrderedDict[str, TokenBucket] = OrderedDict()
        self._asr_pool: ThreadPoolExecutor | None = None
        self._asr_queued = 0
        counters.track("connected", lambda: len(self.sockets))

    # -- application -----------------------------------------------------------------------
    def app(self) -> web.Application:
        limit = max(self.config.max_message_bytes, self.config.max_audio_bytes) + 65536
        app = web.Application(client_max_size=limit, middlewares=[self._middleware])
        app.router.add_get("/", self.index)
        app.router.add_get("/static/{path:.+}", self.static)
        app.router.add_get("/favicon.ico", self.favicon)
        app.router.add_post("/api/register", self.register)
        app.router.add_get("/api/ws", self.websocket)
        app.router.add_post("/api/utterances", self.utterances)
        app.router.add_post("/api/audio", self.audio)
        app.router.add_post("/api/assign", self.assign)
        app.router.add_get("/api/health", self.health)
        app.on_shutdown.append(self._on_shutdown)
        app.on_cleanup.append(self._on_cleanup)
        app[APP_KEY] = self
        return app

    async def _on_shutdown(self, _app: web.Application) -> None:
        await asyncio.gather(
            *(sock.ws.close(code=WSCloseCode.GOING_AWAY, message=b"server shutting down")
              for sock in list(self.sockets)), return_exceptions=True)

    async def _on_cleanup(self, _app: web.Application) -> None:
        if self._asr_pool is not None:
            self._asr_pool.shutdown(wait=False, cancel_futures=True)

    @web.middleware
    async def _middleware(self, request: web.Request, handler: Any) -> web.StreamResponse:
        try:
            response = await handler(request)
        except RejectError as exc:
            response = self._reject_http(exc)
        except web.HTTPRequestEntityTooLarge as exc:
            response = self._reject_http(RejectError("too_large", exc.text or "body too large"))
        except web.HTTPException:
            raise
        except asyncio.CancelledError:
            raise
        except ConnectionResetError:  # the client left mid-request: nobody to answer
            self.counters.incr("disconnected")
            log.info("phone client left during %s %s", request.method, request.path)
            return web.Response(status=499)
        except Exception:
            self.counters.incr("errors")
            log.exception("phone server failed on %s %s", request.method, request.path)
            response = web.json_response(
                {"type": "error", "id": None, "reason": "internal", "message": INTERNAL},
                status=500)
        if not response.prepared:
            for name, value in SECURITY_HEADERS.items():
                response.headers.setdefault(name, value)
        return response

    # -- helpers ---------------------------------------------------------------------------
    def _count(self, exc: RejectError) -> None:
        self.counters.incr(f"rejected.{exc.reason}")

    def _reject_http(self, exc: RejectError) -> web.Response:
        self._count(exc)
        response = web.json_response(exc.reply(), status=exc.status, dumps=_encode)
        if exc.reason == "unauthorised":
            response.headers["WWW-Authenticate"] = "Bearer"
        return response

    def _address_allows(self, request: web.Request) -> bool:
        address = request.remote or "?"
        bucket = self._addresses.get(address)
        if bucket is None:
            bucket = TokenBucket(self.config.register_rate_per_s, self.config.register_burst)
            self._addresses[address] = bucket
            while len(self._addresses) > MAX_ADDRESSES:
                self._addresses.popitem(last=False)
        self._addresses.move_to_end(address)
        return bucket.allow()

    async def _read_body(self, request: web.Request, limit: int) -> bytes:
        if request.content_length is not None and request.content_length > limit:
            raise RejectError("too_large", f"body of {request.content_length} bytes; at most "
                              f"{limit}")
        chunks, size = [], 0
        try:
            async with asyncio.timeout(BODY_TIMEOUT_S):
                while chunk := await request.content.read(65536):
                    size += len(chunk)
                    if size > limit:
                        raise RejectError("too_large", f"body over {limit} bytes")
                    chunks.append(chunk)
        except TimeoutError:
            raise RejectError("malformed", f"the body did not arrive within {BODY_TIMEOUT_S:g} "
                              "s") from None
        return b"".join(chunks)

    def _authenticate(self, request: web.Request) -> Device:
        device = self.registry.authenticate(_bearer(request), request.query.get("device_id"))
        if not device.bucket.allow():
            raise RejectError("rate_limited", f"over {self.config.rate_per_s:g} messages per "
                              "second: slow down")
        device.last_seen_ns = self.wall_ns()
        return device

    def _accept(self, device: Device, obj: dict[str, Any], offset_ms: float | None,
                received_ns: int, *, text: str | None = None) -> dict[str, Any]:
        """Publish one utterance (or recognise a resend) and make its ack."""
        uid = readable_id(obj)
        if uid is not None and uid in device.accepted:
            self.counters.incr("duplicates")
            ack: dict[str, Any] = {"type": "ack", "id": uid, "duplicate": True}
            if text is not None:
                ack["text"] = device.accepted.get(uid) or ""
            return ack
        utterance = parse_utterance(obj, device, offset_ms, received_ns)
        if utterance.tap_end_ns == received_ns:  # moved back: the phone's clock is off
            self.counters.incr("clock_corrected")
        sent = self.backend.publish_utterance(utterance)
        device.accepted.remember(utterance.utterance_id, sent.text)
        self.counters.incr("accepted")
        ack = {"type": "ack", "id": utterance.utterance_id, "duplicate": False}
        if text is not None:
            ack["text"] = sent.text
        return ack

    # -- pages -----------------------------------------------------------------------------
    async def index(self, request: web.Request) -> web.StreamResponse:
        page = self.web_dir / "index.html"
        if page.is_file():
            return web.FileResponse(page, headers={"Content-Type": "text/html; charset=utf-8"})
        return web.Response(text=PLACEHOLDER, content_type="text/html")

    async def favicon(self, request: web.Request) -> web.StreamResponse:
        icon = self.web_dir / "favicon.ico"
        return web.FileResponse(icon) if icon.is_file() else web.Response(status=204)

    async def static(self, request: web.Request) -> web.StreamResponse:
        root = self.web_dir.resolve()
        try:
            path = (root / request.match_info["path"]).resolve()
        except (OSError, ValueError):
            raise web.HTTPNotFound() from None
        if not path.is_relative_to(root) or not path.is_file():
            raise web.HTTPNotFound()
        return web.FileResponse(path)

    # -- API -------------------------------------------------------------------------------
    async def register(self, request: web.Request) -> web.Response:
        if not self._address_allows(request):
            raise RejectError("rate_limited", "too many registrations from this address: wait "
                              "a minute")
        body = await self._read_body(request, self.config.max_message_bytes)
        r = parse_registration(decode_json(body, self.config.max_message_bytes))
        device, token = self.registry.register(
            r.device_id, r.role, code=r.code, display_name=r.display_name, spot=r.spot)
        self.backend.device_registered(device)
        self.counters.incr("registered")
        log.info("phone %s registered as %s", device.device_id, device.role)
        return web.json_response({
            "device_id": device.device_id, "token": token,
            "limits": {"max_message_bytes": self.config.max_message_bytes,
                       "rate_per_s": self.config.rate_per_s,
                       "max_audio_bytes": self.config.max_audio_bytes}})

    async def utterances(self, request: web.Request) -> web.Response:
        received_ns = self.wall_ns()
        device = self._authenticate(request)
        body = await self._read_body(request, self.config.max_message_bytes)
        obj = decode_json(body, self.config.max_message_bytes)
        try:
            return web.json_response(self._accept(device, obj, device.offset_ms, received_ns))
        except RejectError as exc:
            exc.id = exc.id or readable_id(obj)
            raise

    async def audio(self, request: web.Request) -> web.Response:
        received_ns = self.wall_ns()
        device = self._authenticate(request)
        q = request.query
        uid = q.get("id")
        if request.content_type not in WAV_TYPES:
            raise RejectError("unsupported", "send Content-Type: audio/wav (16 kHz mono 16-bit "
                              "PCM)", id=uid)
        obj: dict[str, Any] = {"id": uid, "language": q.get("language", "en-US"), "text": "",
                               "confidence": 0.0, "alternatives": []}
        for name in ("tap_start_ms", "tap_end_ms"):
            try:
                obj[name] = float(q[name])
            except (KeyError, ValueError):
                raise RejectError("malformed", f"query parameter {name} must be a number "
                                  "(phone ms)", id=uid) from None
        if uid is not None and uid in device.accepted:
            return web.json_response(self._accept(device, obj, device.offset_ms, received_ns,
                                                  text=""))
        parse_utterance(obj, device, device.offset_ms, received_ns)  # reject before the work
        body = await self._read_body(request, self.config.max_audio_bytes)
        if self._asr_queued >= MAX_QUEUED_AUDIO:
            raise RejectError("rate_limited", "the recogniser is busy: try again", id=uid)
        from netrobot.phones.recognizer import RecognizerUnavailable, recognise_wav

        if self._asr_pool is None:
            self._asr_pool = ThreadPoolExecutor(1, thread_name_prefix="phones-asr")
        self._asr_queued += 1
        try:
            loop = asyncio.get_running_loop()
            recognition = await loop.run_in_executor(
                self._asr_pool, recognise_wav, body, obj["language"])
        except SampleError as exc:
            reason = exc.reason if exc.reason in ("unsupported", "too_large") else "unsupported"
            raise RejectError(reason, str(exc), id=uid) from None
        except RecognizerUnavailable as exc:
            raise RejectError("unsupported", f"this server cannot recognise audio ({exc}): "
                              "send text", id=uid) from None
        finally:
            self._asr_queued -= 1
        confidence = float(recognition.confidence)
        obj["text"] = str(recognition.text)
        obj["confidence"] = min(max(confidence, 0.0), 1.0) if math.isfinite(confidence) else 0.0
        obj["alternatives"] = [str(a) for a in list(recognition.alternatives)[:10]]
        return web.json_response(self._accept(device, obj, device.offset_ms, received_ns,
                                              text=obj["text"]))

    async def assign(self, request: web.Request) -> web.Response:
        if not self._address_allows(request):
            raise RejectError("rate_limited", "too many requests from this address")
        admin = self.config.admin_token
        token = _bearer(request)
        if not admin:
            raise RejectError("unauthorised", "no admin token configured: start the service "
                              "with --admin-token")
        if token is None or not hmac.compare_digest(token.encode(), admin.encode()):
            raise RejectError("unauthorised", "wrong or missing admin token")
        body = await self._read_body(request, self.config.max_message_bytes)
        a = parse_assign(decode_json(body, self.config.max_message_bytes))
        if a.device_id not in self.registry:
            raise RejectError("malformed", f"no registered device {a.device_id!r}")
        self.backend.assign(a.device_id, a.track_id)
        self.counters.incr("assigned")
        return web.json_response({"type": "ack", "device_id": a.device_id,
                                  "track_id": a.track_id})

    async def health(self, request: web.Request) -> web.Response:
        devices = [
            {"device_id": d.device_id, "role": d.role, "connections": d.connections,
             "offset_ms": d.offset_ms, "delay_ms": d.delay_ms}
            for d in self.registry.devices()]
        return web.json_response({
            "counters": self.counters.snapshot(), "connected": len(self.sockets),
            "devices": devices}, dumps=_encode)

    # -- WebSocket -------------------------------------------------------------------------
    async def websocket(self, request: web.Request) -> web.StreamResponse:
        ws = web.WebSocketResponse(
            max_msg_size=4 * self.config.max_message_bytes, heartbeat=20.0, compress=False,
            timeout=2.0)
        if not ws.can_prepare(request).ok:
            raise RejectError("malformed", "this URL takes a WebSocket upgrade")
        await ws.prepare(request)
        try:
            device = self.registry.authenticate(request.query.get("token"),
                                                request.query.get("device_id"))
        except RejectError as exc:
            self._count(exc)
            await self._send(ws, exc.reply())
            code = CLOSE_UNAUTHORISED if exc.reason == "unauthorised" else CLOSE_FORBIDDEN
            await ws.close(code=code, message=exc.reason.encode())
            return ws
        sock = _Socket(ws, device)
        old = self._by_device.get(device.device_id)
        self._by_device[device.device_id] = sock
        self.sockets.add(sock)
        device.connections += 1
        if old is not None:  # the phone reconnected, or opened the page again elsewhere
            self.counters.incr("replaced")
            closing = asyncio.create_task(old.ws.close(code=CLOSE_REPLACED, message=b"replaced"))
            self._closing.add(closing)  # not awaited: a peer that never answers cannot stall
            closing.add_done_callback(self._closing.discard)
        pinger = asyncio.create_task(self._ping_loop(sock))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await self._on_text(sock, msg.data)
                elif msg.type == WSMsgType.BINARY:
                    await self._reply_error(sock, RejectError(
                        "malformed", "send JSON text frames, not binary"))
                elif msg.type == WSMsgType.ERROR:
                    exc = ws.exception()
                    reason = "too_large" if "size" in str(exc).lower() else "malformed"
                    self._count(RejectError(reason, str(exc)))
                    break
                if ws.closed:
                    break
        except Exception:  # the socket went away in the middle of something
            self.counters.incr("errors")
            log.exception("phone socket of %s failed", device.device_id)
        finally:
            pinger.cancel()
            if sock.release is not None:
                sock.release.cancel()
            self.sockets.discard(sock)
            if self._by_device.get(device.device_id) is sock:
                del self._by_device[device.device_id]
            device.connections -= 1
            if not ws.closed:
                await ws.close()
        return ws

    async def _send(self, ws: web.WebSocketResponse, obj: dict[str, Any]) -> None:
        if ws.closed:
            return
        # The phone may have gone away: it resends after reconnecting.
        with contextlib.suppress(ConnectionError, RuntimeError):
            await ws.send_str(_encode(obj))

    async def _reply_error(self, sock: _Socket, exc: RejectError) -> None:
        self._count(exc)
        await self._send(sock.ws, exc.reply())
        if exc.reason == "rate_limited":
            sock.floods += 1
            if sock.floods >= 2 * self.registry.burst:
                await sock.ws.close(code=CLOSE_FLOOD, message=b"rate_limited")

    async def _ping_loop(self, sock: _Socket) -> None:
        try:
            while not sock.ws.closed:
                t0 = _server_ms(self.wall_ns())
                sock.next_ping += 1
                sock.pings[sock.next_ping] = t0
                while len(sock.pings) > CLOCK_WINDOW:
                    sock.pings.popitem(last=False)
                await self._send(sock.ws, {"type": "ping", "id": sock.next_ping, "t0": t0})
                await asyncio.sleep(self.config.ping_period_s)
        except asyncio.CancelledError:
            pass
        except Exception:
            self.counters.incr("errors")
            log.exception("pinging %s failed", sock.device.device_id)

    async def _release_later(self, sock: _Socket) -> None:
        await asyncio.sleep(max(HOLD_FOR_CLOCK_S - (time.monotonic() - sock.opened), 0.0))
        await self._release_held(sock)

    async def _release_held(self, sock: _Socket) -> None:
        async with sock.lock:
            held, sock.held = sock.held, []
            for obj, received_ns in held:
                await self._utterance(sock, obj, received_ns)

    async def _utterance(self, sock: _Socket, obj: dict[str, Any], received_ns: int) -> None:
        try:
            reply = self._accept(sock.device, obj, sock.offset_ms, received_ns)
        except RejectError as exc:
            exc.id = exc.id or readable_id(obj)
            await self._reply_error(sock, exc)
            return
        except Exception:  # publishing failed: the phone keeps it queued and resends
            self.counters.incr("errors")
            log.exception("utterance of %s not published", sock.device.device_id)
            await self._send(sock.ws, {"type": "error", "id": readable_id(obj),
                                       "reason": "internal", "message": INTERNAL})
            return
        sock.floods = 0
        await self._send(sock.ws, reply)

    async def _on_text(self, sock: _Socket, data: str) -> None:
        received_ns = self.wall_ns()
        device = sock.device
        device.last_seen_ns = received_ns
        obj: dict[str, Any] | None = None
        try:
            if not device.bucket.allow():
                raise RejectError("rate_limited", f"over {self.config.rate_per_s:g} messages "
                                  "per second: slow down")
            obj = decode_json(data, self.config.max_message_bytes)
            kind = obj.get("type")
            if kind == "pong":
                self._pong(sock, obj, received_ns)
                if sock.held:
                    await self._release_held(sock)
                return
            if kind != "utterance":
                raise RejectError("malformed", f"unknown message type {kind!r}: expected "
                                  "'utterance' or 'pong'", id=readable_id(obj))
        except RejectError as exc:
            exc.id = exc.id or readable_id(obj)
            await self._reply_error(sock, exc)
            return
        if sock.holding and len(sock.held) < 4 * self.registry.burst:
            sock.held.append((obj, received_ns))
            if sock.release is None:
                sock.release = asyncio.create_task(self._release_later(sock))
            return
        await self._release_held(sock)  # in order: what waited goes first
        async with sock.lock:
            await self._utterance(sock, obj, received_ns)

    def _pong(self, sock: _Socket, obj: dict[str, Any], received_ns: int) -> None:
        pong = parse_pong(obj)
        t0 = sock.pings.pop(pong.id, None)
        if t0 is None:
            self.counters.incr("pongs_unmatched")
            return
        t3 = _server_ms(received_ns)
        if sock.clock.add(t0, pong.t1, pong.t2, t3) is None:
            self.counters.incr(f"pongs_{refusal(t0, pong.t1, pong.t2, t3)}")
            return
        sock.device.offset_ms = sock.clock.offset_ms
        sock.device.delay_ms = sock.clock.delay_ms


APP_KEY: web.AppKey[PhoneServer] = web.AppKey("phone_server", PhoneServer)


def make_app(
    config: PhoneIngestConfig,
    backend: Backend,
    counters: Counters,
    *,
    registry: DeviceRegistry | None = None,
) -> web.Application:
    """The aiohttp application of docs/phones.md; ``app[APP_KEY]`` is its :class:`PhoneServer`."""
    return PhoneServer(config, backend, counters, registry=registry).app()
