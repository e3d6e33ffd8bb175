"""The real phone page in headless Chromium against a real PhoneIngestService on real Zenoh.

page (src/netrobot/phones/web) -> WebSocket -> PhoneIngestService -> bus -> listener and a
Recorder writing MCAP. Headless Chromium has no working speech recogniser, so the page runs
its text-box path (``?speech=off``, or a SpeechRecognition that fails); the recogniser's own
path is driven by a scripted stand-in for the browser's SpeechRecognition.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from helpers import wait_until
from samples import EXAMPLES

from netrobot import codec, keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.messages import AsrUtterance
from netrobot.phones.config import PhoneIngestConfig
from netrobot.phones.service import PhoneIngestService
from netrobot.recording.reader import read_messages
from netrobot.recording.recorder import Recorder, RecorderConfig

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.is_file():
    pytest.skip(f"no Chromium at {CHROMIUM}", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed",
                               exc_type=ImportError)
expect = sync_api.expect

SITE = "test"
CODE = "c0de-for-tests"
ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
UI_TIMEOUT_MS = 15_000


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        try:
            b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        except sync_api.Error as exc:
            pytest.skip(f"Chromium does not start here: {exc}")
        yield b
        b.close()


@pytest.fixture
def context(browser):
    ctx = browser.new_context()
    ctx.set_default_timeout(UI_TIMEOUT_MS)
    yield ctx
    ctx.close()


@dataclass
class Shop:
    """The phone service, a listener on the bus and a recorder, on two peers."""

    service_peer: object
    recorder: Recorder
    heard: list[AsrUtterance] = field(default_factory=list)
    svc: PhoneIngestService | None = None

    def start_service(self, port: int = 0) -> PhoneIngestService:
        config = PhoneIngestConfig(host="127.0.0.1", port=port, enrol_code=CODE)
        self.svc = PhoneIngestService(self.service_peer, config, site=SITE)
        self.svc.start()
        return self.svc

    def texts(self) -> Counter[str]:
        return Counter(u.text for u in list(self.heard))

    def page_url(self, **extra: str) -> str:
        query = "&".join(f"{k}={v}" for k, v in {"code": CODE, **extra}.items())
        return f"{self.svc.url}/?{query}"


@pytest.fixture
def shop(zenoh_peers, tmp_path):
    service_peer, observer = zenoh_peers(2, site=SITE)
    recorder = Recorder(
        observer,
        RecorderConfig(output=tmp_path / "phones.mcap", key_exprs=(keys.site_root(SITE),)),
        site=SITE,
    )
    with contextlib.ExitStack() as stack:
        recorder.start()
        stack.callback(recorder.stop)
        s = Shop(service_peer, recorder)
        subscribe_samples(observer, keys.kind_expr("speech", "utterance", site=SITE),
                          lambda key, u: None if key.endswith("/probe") else s.heard.append(u))
        # One probe sample from the service's peer proves both subscriptions reached it
        # (declared in this order on one session): the first utterance reaches both.
        probe_seen = []
        subscribe_samples(observer, keys.key("speech", "utterance", "probe", site=SITE),
                          lambda key, u: probe_seen.append(u))
        probe = SamplePublisher(service_peer, keys.key("speech", "utterance", "probe", site=SITE),
                                AsrUtterance.schema_name, source="probe")
        assert probe.wait_for_subscribers()
        wait_until(lambda: (probe.put(EXAMPLES["netrobot.AsrUtterance"]), probe_seen)[1],
                   what="the bus from the service's peer")
        probe.undeclare()
        s.start_service()
        stack.callback(lambda: s.svc.stop())
        yield s


def recorded_utterances(recorder: Recorder) -> list[AsrUtterance]:
    out = []
    for msg in read_messages(recorder.writer.paths):
        if "/speech/utterance/" in msg.topic and not msg.topic.endswith("/probe"):
            out.append(codec.decode(msg.wire(), key=msg.topic))
    return out


# -- the page, as a person uses it ----------------------------------------------------------
def open_phone(context, shop: Shop, **query: str):
    page = context.new_page()
    page.goto(shop.page_url(**query))
    return page


def register(page, device_id: str, role: str = "customer", name: str = "Ann") -> None:
    page.fill("#device-id", device_id)
    page.select_option("#role", role)
    page.fill("#display-name", name)
    page.click("#register")
    expect(page.locator("#status")).to_have_text("online")
    assert page.evaluate("JSON.parse(localStorage.getItem('netrobot.device')).token")


def say(page, text: str, *, check: bool = True) -> None:
    """Tap, type what was said, tap again."""
    page.click("#talk")
    if check:
        expect(page.locator("#talk")).to_have_attribute("data-state", "recording")
    page.fill("#text", text)
    page.click("#talk")
    if check:
        expect(page.locator("#talk")).to_have_attribute("data-state", "idle")


def log_states(page) -> list[tuple[str, str, str]]:
    """(id, state, text) of every #log item, oldest first."""
    return page.eval_on_selector_all(
        "#log li", "els => els.map(e => [e.dataset.id, e.dataset.state, "
        "e.querySelector('.said').textContent]).reverse()")


def stored_queue(page) -> list[dict]:
    return page.evaluate("""() => {
        const d = JSON.parse(localStorage.getItem('netrobot.device'));
        return JSON.parse(localStorage.getItem('netrobot.queue.' + d.device_id) || '[]');
    }""")


# -- tests ------------------------------------------------------------------------------------
def test_a_typed_utterance_is_on_the_bus_and_in_the_recording(context, shop):
    page = open_phone(context, shop, speech="off")
    expect(page.locator("#talk")).to_be_disabled()
    assert page.input_value("#device-id").startswith("phone-")  # a random default id
    register(page, "phone-t1", name="Ann")
    expect(page.locator("#speech-note")).to_contain_text("off")

    before_ms = time.time() * 1000
    say(page, "do you have a cheaper one")
    expect(page.locator("#log li")).to_have_count(1)
    expect(page.locator("#log li")).to_have_attribute("data-state", "acked")
    expect(page.locator("#queued")).to_have_text("0")
    [(uid, _, text)] = log_states(page)
    assert text == "do you have a cheaper one"

    wait_until(lambda: shop.texts()["do you have a cheaper one"] == 1, what="utterance on bus")
    [u] = shop.heard
    assert (u.utterance_id, u.device_id, u.speaker_role) == (uid, "phone-t1", "customer")
    assert (u.confidence, u.alternatives, u.language) == (1.0, [], "en-US")
    assert u.tap_start_ns <= u.tap_end_ns <= u.received_ns
    # server clock: the page's tap times, corrected by the ping/pong offset (same machine)
    assert abs(u.tap_start_ns / 1e6 - before_ms) < 5000
    assert stored_queue(page) == []

    shop.recorder.stop()
    assert [(r.utterance_id, r.text) for r in recorded_utterances(shop.recorder)] == [
        (uid, "do you have a cheaper one")]


def test_utterances_said_offline_are_queued_and_arrive_once_after_reconnecting(context, shop):
    page = open_phone(context, shop, speech="off")
    register(page, "phone-t2")
    say(page, "before the network went")
    expect(page.locator("#log li")).to_have_attribute("data-state", "acked")

    # The phone loses its network. Chromium's offline emulation does not close an open
    # WebSocket (frames just stop); the page notices (the browser's offline event, or no
    # ping for 7 s) and must queue from then on. New connections fail while offline.
    context.set_offline(True)
    expect(page.locator("#status")).not_to_have_text("online")
    offline = ["one said offline", "two said offline", "three said offline"]
    for text in offline:
        say(page, text)
    expect(page.locator("#queued")).to_have_text("3")
    assert [t for _, s, t in log_states(page) if s == "queued"] == offline
    assert [q["text"] for q in stored_queue(page)] == offline
    time.sleep(0.5)
    assert not any(shop.texts()[t] for t in offline), "nothing leaks out while offline"

    context.set_offline(False)
    expect(page.locator("#status")).to_have_text("online")
    expect(page.locator("#queued")).to_have_text("0")
    expect(page.locator("#log li[data-state=acked]")).to_have_count(4)
    wait_until(lambda: all(shop.texts()[t] for t in offline), what="queued utterances on bus")
    time.sleep(1.0)  # anything sent twice would show up by now
    assert shop.texts() == Counter(["before the network went", *offline])
    assert [u.text for u in shop.heard] == ["before the network went", *offline], "in order"
    assert stored_queue(page) == []


def test_a_long_queue_survives_closing_the_page_and_is_resent_within_the_rate_limit(
        context, shop):
    page = open_phone(context, shop, speech="off")
    register(page, "phone-t3")
    context.set_offline(True)
    expect(page.locator("#status")).not_to_have_text("online")
    said = [f"utterance number {i}" for i in range(45)]  # over the server's burst (2 x 20)
    for text in said:
        say(page, text, check=False)
    expect(page.locator("#queued")).to_have_text(str(len(said)))
    page.close()  # the battery dies; the queue is in localStorage

    context.set_offline(False)
    page = context.new_page()
    page.goto(shop.svc.url + "/?speech=off")  # no code needed: the token is stored
    expect(page.locator("#status")).to_have_text("online")
    expect(page.locator("#log li[data-state=acked]")).to_have_count(len(said))
    expect(page.locator("#queued")).to_have_text("0")
    wait_until(lambda: sum(shop.texts().values()) == len(said), what="every utterance")
    time.sleep(0.5)
    assert [u.text for u in shop.heard] == said, "each once, in order"
    assert shop.svc.counters["rejected.rate_limited"] == 0, "the page paces its resend"


def test_a_lost_ack_on_a_dead_link_is_resent_and_acked_as_duplicate(context, shop):
    """The link dies just after the server published an utterance: its ack never arrives
    and the socket does not know it is dead. The page's ping watchdog drops it, resends the
    utterance on a new connection, and the server answers duplicate: on the bus once."""
    page = context.new_page()
    state = {"connections": 0, "kill_after_next_ack": False}

    def route(ws):
        state["connections"] += 1
        dead = {"yes": False}
        server = ws.connect_to_server()

        def from_page(message):
            if not dead["yes"]:
                server.send(message)

        def from_server(message):
            if dead["yes"]:
                return
            if state["kill_after_next_ack"] and json.loads(message).get("type") == "ack":
                state["kill_after_next_ack"] = False
                dead["yes"] = True  # this ack and everything after it is lost, both ways
                return
            ws.send(message)

        ws.on_message(from_page)
        server.on_message(from_server)

    page.route_web_socket("**/api/ws*", route)
    page.goto(shop.page_url(speech="off"))
    register(page, "phone-t4")
    assert state["connections"] == 1
    state["kill_after_next_ack"] = True
    say(page, "is this one waterproof")
    wait_until(lambda: shop.texts()["is this one waterproof"] == 1, what="published")
    expect(page.locator("#queued")).to_have_text("1")  # no ack: still queued
    # no ping for 7 s -> the page drops the socket, reconnects, resends the queue
    expect(page.locator("#log li")).to_have_attribute("data-state", "acked", timeout=20_000)
    assert state["connections"] == 2
    expect(page.locator("#log li .state")).to_contain_text("already received")
    expect(page.locator("#queued")).to_have_text("0")
    time.sleep(0.5)
    assert shop.texts() == Counter(["is this one waterproof"])
    assert shop.svc.counters["duplicates"] == 1


def test_a_restarted_server_makes_the_phone_register_again_and_nothing_is_lost(context, shop):
    page = open_phone(context, shop, speech="off")
    register(page, "phone-t5")
    port = shop.svc.port
    shop.svc.stop()  # the service goes down and comes back without its registry
    expect(page.locator("#status")).not_to_have_text("online")
    say(page, "said while the server was down")
    expect(page.locator("#queued")).to_have_text("1")
    shop.start_service(port=port)

    # the old token is unknown to the new server: the page says so and asks to register
    expect(page.locator("#error")).to_contain_text("register again", timeout=20_000)
    expect(page.locator("#register-panel")).to_have_attribute("open", "")
    expect(page.locator("#talk")).to_be_disabled()
    expect(page.locator("#queued")).to_have_text("1")
    assert page.input_value("#device-id") == "phone-t5"
    page.click("#register")
    expect(page.locator("#status")).to_have_text("online")
    expect(page.locator("#log li")).to_have_attribute("data-state", "acked")
    wait_until(lambda: shop.texts()["said while the server was down"] == 1, what="resent")
    time.sleep(0.5)
    assert shop.texts() == Counter(["said while the server was down"])


# A stand-in for the browser's recogniser: what it "hears" is set by the test.
FAKE_SPEECH = """
(() => {
  class FakeRecognition {
    constructor() { this.lang = ""; this.maxAlternatives = 1; window.__recognition = this; }
    start() {
      window.__startedWith = {lang: this.lang, max: this.maxAlternatives,
                              continuous: this.continuous};
      const fail = window.__speechFails;
      if (fail) setTimeout(() => { this.onerror && this.onerror({error: fail});
                                   this.onend && this.onend(); }, 10);
    }
    stop() {
      setTimeout(() => {
        const heard = window.__heard || [];
        const result = heard.map(([t, c]) => ({transcript: t, confidence: c}));
        result.isFinal = true;
        if (heard.length) this.onresult && this.onresult({resultIndex: 0, results: [result]});
        this.onend && this.onend();
      }, 50);
    }
    abort() {}
  }
  window.SpeechRecognition = window.webkitSpeechRecognition = FakeRecognition;
})();
"""


def test_recognised_speech_is_sent_with_its_confidence_and_alternatives(context, shop):
    context.add_init_script(FAKE_SPEECH)
    page = open_phone(context, shop)
    page.select_option("#language", "en-GB")
    register(page, "phone-t6", role="shopkeeper", name="Bob")
    page.evaluate("window.__heard = [['we have a cheaper one', 0.82], "
                  "['we have a cheap one', 0.4], ['we have a cheaper son', 0.1]]")
    page.click("#talk")
    assert page.evaluate("window.__startedWith") == {"lang": "en-GB", "max": 3,
                                                     "continuous": True}
    page.click("#talk")
    expect(page.locator("#log li")).to_have_attribute("data-state", "acked")
    wait_until(lambda: shop.heard, what="utterance")
    [u] = shop.heard
    assert (u.text, u.confidence, u.language, u.speaker_role) == (
        "we have a cheaper one", 0.82, "en-GB", "shopkeeper")
    assert u.alternatives == ["we have a cheap one", "we have a cheaper son"]


def test_a_failing_recogniser_falls_back_to_the_text_box(context, shop):
    context.add_init_script(FAKE_SPEECH + "window.__speechFails = 'not-allowed';")
    page = open_phone(context, shop)
    register(page, "phone-t7")
    page.click("#talk")
    expect(page.locator("#error")).to_contain_text("not-allowed")
    expect(page.locator("#speech-note")).to_contain_text("type what you say")
    page.fill("#text", "where are the tripods")
    page.click("#talk")
    expect(page.locator("#log li")).to_have_attribute("data-state", "acked")
    # and from now on the page does not try the recogniser again
    page.evaluate("window.__startedWith = null")
    say(page, "thanks")
    assert page.evaluate("window.__startedWith") is None
    wait_until(lambda: len(shop.heard) == 2, what="both utterances")
    assert [(u.text, u.confidence) for u in shop.heard] == [
        ("where are the tripods", 1.0), ("thanks", 1.0)]


def test_headless_chromiums_own_recogniser_fails_and_the_page_uses_the_text_box(context, shop):
    page = open_phone(context, shop)  # no ?speech=off: whatever this browser has
    has_api = page.evaluate("!!(window.SpeechRecognition || window.webkitSpeechRecognition)")
    register(page, "phone-t8")
    page.click("#talk")
    page.fill("#text", "hello there")
    page.click("#talk")
    expect(page.locator("#log li")).to_have_attribute("data-state", "acked")
    wait_until(lambda: shop.texts()["hello there"] == 1, what="utterance")
    # No API at all, or one without a microphone or service: typed text is what is sent.
    # When (and how fast) a headless recogniser gives up differs between Chromium builds
    # and machine load, so its note is checked only once it has reported.
    note = page.locator("#speech-note").inner_text()
    if not has_api:
        assert "no speech recognition" in note
    elif "unavailable" in note:
        assert "type what you say" in note


def test_an_empty_utterance_is_not_sent_and_a_bad_code_is_shown(context, shop):
    page = context.new_page()
    page.goto(shop.svc.url + "/?code=wrong&speech=off")
    page.fill("#device-id", "phone-t9")
    page.click("#register")
    expect(page.locator("#error")).to_contain_text("unauthorised")
    expect(page.locator("#talk")).to_be_disabled()
    page.fill("#code", CODE)
    register(page, "phone-t9")
    page.click("#talk")
    page.click("#talk")
    expect(page.locator("#error")).to_contain_text("Nothing to send")
    expect(page.locator("#log li")).to_have_count(0)
    assert shop.svc.counters["rejected.unauthorised"] == 1
