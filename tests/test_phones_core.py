"""Pure cores of the phone service: clock offset, registry and rate limits, utterance checks."""

import math

import pytest

from netrobot.phones.clock import (
    IMPLAUSIBLE,
    INCONSISTENT,
    MAX_OFFSET_MS,
    ClockOffsetEstimator,
    refusal,
    tap_refusal,
)
from netrobot.phones.ingest import (
    decode_json,
    parse_assign,
    parse_pong,
    parse_registration,
    parse_utterance,
)
from netrobot.phones.registry import DeviceRegistry, IdMemory, TokenBucket
from netrobot.phones.rejection import HTTP_STATUS, RejectError

pytestmark = pytest.mark.timeout(30)


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


# -- clock -------------------------------------------------------------------------------

def test_one_exchange_gives_the_ntp_offset_and_delay():
    est = ClockOffsetEstimator()
    assert est.offset_ms is None and est.to_server_ms(1234.0) == 1234.0
    # Phone 5000 ms ahead; 10 ms out, 30 ms back, phone holds the ping 2 ms.
    ex = est.add(t0=1000, t1=6010, t2=6012, t3=1042)
    assert ex is not None
    assert ex.offset_ms == pytest.approx(((6010 - 1000) + (6012 - 1042)) / 2)  # 4990
    assert ex.delay_ms == pytest.approx((1042 - 1000) - (6012 - 6010))  # 40
    assert est.to_server_ms(16000) == pytest.approx(16000 - 4990)


def test_the_least_delay_exchange_of_the_last_16_wins():
    est = ClockOffsetEstimator()
    true_offset = 5000.0

    def exchange(t0, out_ms, back_ms):
        t1 = t0 + out_ms + true_offset
        t2 = t1 + 1
        return est.add(t0, t1, t2, t2 - true_offset + back_ms)

    exchange(0, 50, 10)  # delay 60, offset +20
    exchange(2000, 2, 2)  # delay 4, offset exact
    exchange(4000, 5, 95)  # delay 100, offset -45
    assert est.offset_ms == pytest.approx(true_offset)
    assert est.delay_ms == pytest.approx(4)
    for i in range(14):
        exchange(6000 + 2000 * i, 10, 30)
    assert len(est) == 16  # the first one left the window; the good one is the oldest
    assert est.offset_ms == pytest.approx(true_offset)
    exchange(40000, 10, 30)
    assert len(est) == 16
    assert est.delay_ms == pytest.approx(40)
    assert est.offset_ms == pytest.approx(true_offset - 10)


def test_inconsistent_exchanges_are_ignored():
    est = ClockOffsetEstimator()
    assert est.add(0, 10, 5, 20) is None  # answered before it received
    assert est.add(10, 0, 1, 5) is None  # came back before it left
    assert est.add(0, math.nan, 1, 5) is None
    assert est.add(0, 0, 1000, 5) is None  # a delay far below zero
    assert est.offset_ms is None and len(est) == 0
    assert est.add(0, 0, 6, 5) is not None  # -1 ms: clock granularity, kept as 0
    assert est.delay_ms == 0


def test_an_offset_of_more_than_a_minute_is_refused():
    est = ClockOffsetEstimator()
    now = 1.7e12
    assert est.add(now, now + 30_000, now + 30_001, now + 4) is not None  # 30 s: plausible
    lie = 1e17  # "the year 3 million"
    assert refusal(now, now - lie, now - lie + 1, now + 4) == IMPLAUSIBLE
    assert est.add(now, now - lie, now - lie + 1, now + 4) is None
    assert est.add(now, now + MAX_OFFSET_MS + 10, now + MAX_OFFSET_MS + 11, now + 4) is None
    assert est.offset_ms == pytest.approx(30_000 - 1.5)  # the lies changed nothing
    assert refusal(0, 10, 5, 20) == INCONSISTENT and refusal(0, 0, 6, 5) is None


def test_taps_that_cannot_be_real_are_refused():
    received = 1_700_000_000_000_000_000
    second = 10**9
    assert tap_refusal(received - 3 * second, received - second, received) is None
    assert "longer than the longest utterance" in tap_refusal(
        received - 600 * second, received, received)
    assert "after it arrived" in tap_refusal(received + 100 * second, received + 101 * second,
                                             received)
    assert tap_refusal(received + 30 * second, received + 31 * second, received) is None
    assert "before it arrived" in tap_refusal(received - 2 * 86400 * second,
                                              received - 2 * 86400 * second + second, received)
    assert tap_refusal(received - 3600 * second, received - 3590 * second, received) is None


# -- registry ----------------------------------------------------------------------------

def test_token_bucket_bursts_then_refills_at_its_rate():
    clock = FakeClock()
    bucket = TokenBucket(20, 40, clock=clock)
    assert sum(bucket.allow() for _ in range(100)) == 40
    clock.t += 0.5
    assert sum(bucket.allow() for _ in range(100)) == 10
    clock.t += 100
    assert bucket.tokens == 40


def test_id_memory_forgets_the_least_recently_used():
    memory = IdMemory(3)
    for i in "abc":
        memory.remember(i, i.upper())
    assert memory.get("a") == "A"  # a is now the most recent
    memory.remember("d")
    assert "b" not in memory and {"a", "c", "d"} == {i for i in "abcd" if i in memory}
    assert len(memory) == 3


def test_registration_tokens_and_rotation():
    registry = DeviceRegistry("s3cret", rate_per_s=5)
    with pytest.raises(RejectError) as err:
        registry.register("phone-1", "customer", code="wrong")
    assert err.value.reason == "unauthorised"
    with pytest.raises(RejectError) as err:
        registry.register("phone-1", "customer", code=None)
    assert err.value.reason == "unauthorised"
    for bad_id in ("", "a/b", "x" * 65, "ph one", "émile"):
        with pytest.raises(RejectError) as err:
            registry.register(bad_id, "customer", code="s3cret")
        assert err.value.reason == "malformed"
    with pytest.raises(RejectError):
        registry.register("phone-1", "robot", code="s3cret")

    device, token = registry.register("phone-1", "customer", code="s3cret", display_name="Ann")
    assert len(token) >= 40 and registry.authenticate(token) is device
    assert device.bucket.burst == 10  # burst is twice the rate
    assert registry.authenticate(token, "phone-1") is device
    with pytest.raises(RejectError) as err:
        registry.authenticate(token, "phone-2")
    assert err.value.reason == "forbidden"
    for bad in (None, "", "nope", 42, "x" * 1000):
        with pytest.raises(RejectError) as err:
            registry.authenticate(bad)
        assert err.value.reason == "unauthorised"

    device.accepted.remember("u-1")
    again, new_token = registry.register("phone-1", "shopkeeper", code="s3cret",
                                         spot=(1.0, 2.0))
    assert again is device and new_token != token
    assert device.role == "shopkeeper" and device.spot == (1.0, 2.0)
    assert "u-1" in device.accepted  # resends after re-registering are still duplicates
    with pytest.raises(RejectError) as err:
        registry.authenticate(token)
    assert err.value.reason == "unauthorised"
    assert registry.authenticate(new_token) is device

    other, other_token = registry.register("phone-2", "customer", code="s3cret")
    assert registry.authenticate(other_token) is other and len(registry) == 2


def test_registry_is_bounded():
    registry = DeviceRegistry("c", max_devices=2)
    registry.register("a", "customer", code="c")
    registry.register("b", "customer", code="c")
    registry.register("a", "customer", code="c")  # re-registering needs no room
    with pytest.raises(RejectError) as err:
        registry.register("c", "customer", code="c")
    assert err.value.reason == "rate_limited"


# -- ingest ------------------------------------------------------------------------------

@pytest.fixture
def device():
    registry = DeviceRegistry("c")
    return registry.register("phone-3", "customer", code="c")[0]


RECEIVED_NS = 1_700_000_008_000_000_000
"""When the server received ``good()`` (just after its tap ended, on the phone's clock)."""


def good(**changes):
    obj = {"type": "utterance", "id": "2b1c1d0e-5a4f-4c1b-9d55-0a7f3b3f6a11",
           "tap_start_ms": 1_700_000_005_000.0, "tap_end_ms": 1_700_000_007_500,
           "text": " do you have a cheaper one ", "confidence": 0.82,
           "alternatives": ["do you have a cheap one"], "language": "en-US"}
    obj.update(changes)
    return {k: v for k, v in obj.items() if v is not ...}


def test_an_utterance_becomes_a_sample_on_the_server_clock(device):
    u = parse_utterance(good(), device, offset_ms=5000.0, received_ns=1_700_000_003_000_000_000)
    assert u.utterance_id == "2b1c1d0e-5a4f-4c1b-9d55-0a7f3b3f6a11"
    assert u.device_id == "phone-3" and u.speaker_role == "customer"
    assert u.tap_start_ns == 1_700_000_000_000 * 10**6
    assert u.tap_end_ns == 1_700_000_002_500 * 10**6 == u.stamp_ns
    assert u.received_ns == 1_700_000_003_000_000_000
    assert u.text == "do you have a cheaper one" and u.confidence == 0.82
    assert u.alternatives == ["do you have a cheap one"] and u.track_id is None
    # no offset known: phone times as they are; type and language may be left out
    u = parse_utterance(good(type=..., language=...), device, None, RECEIVED_NS)
    assert u.tap_start_ns == 1_700_000_005_000 * 10**6 and u.language == "en-US"


def test_an_utterance_never_ends_after_its_receipt(device):
    """An offset error puts a tap's end after its arrival (within the minute
    ``tap_refusal`` allows): both tap times move back so that it ends on receipt, and no
    service's clock takes it for a sample from the future."""
    received = 1_700_000_003_000_000_000
    ahead = parse_utterance(good(), device, offset_ms=-30_000.0, received_ns=received)
    assert ahead.tap_end_ns == ahead.stamp_ns == received
    assert ahead.tap_end_ns - ahead.tap_start_ns == 2_500 * 10**6


@pytest.mark.parametrize("changes, reason", [
    ({"tap_start_ms": math.nan}, "malformed"),
    ({"tap_end_ms": math.inf}, "malformed"),
    ({"confidence": math.nan}, "malformed"),
    ({"confidence": 1.5}, "malformed"),
    ({"confidence": True}, "malformed"),
    ({"tap_start_ms": "1700000005000"}, "malformed"),
    ({"tap_end_ms": 1_700_000_004_999}, "malformed"),  # end before start
    ({"tap_start_ms": -5.0}, "malformed"),
    ({"text": 5}, "malformed"),
    ({"text": "x" * 2001}, "malformed"),
    ({"text": ...}, "malformed"),
    ({"id": ...}, "malformed"),
    ({"id": ""}, "malformed"),
    ({"id": "with space"}, "malformed"),
    ({"id": "ends-in-a-newline\n"}, "malformed"),
    ({"language": "en-US\n"}, "malformed"),
    ({"alternatives": ["a"] * 11}, "malformed"),
    ({"alternatives": "a"}, "malformed"),
    ({"alternatives": [1]}, "malformed"),
    ({"language": "english please"}, "malformed"),
    ({"type": "pong"}, "malformed"),
    ({"device_id": "phone-4"}, "forbidden"),
    ({"tap_start_ms": 1_699_999_000_000}, "implausible_time"),  # a 17 minute tap
    ({"tap_start_ms": 1e13, "tap_end_ms": 1e13}, "implausible_time"),  # the year 2286
])
def test_bad_utterances_are_rejected_with_their_reason(device, changes, reason):
    with pytest.raises(RejectError) as err:
        parse_utterance(good(**changes), device, 0.0, RECEIVED_NS)
    assert err.value.reason == reason
    assert err.value.status == HTTP_STATUS[reason]
    assert err.value.reply()["type"] == "error" and err.value.message


def test_the_limits_are_inclusive(device):
    u = parse_utterance(good(text="x" * 2000, alternatives=["a"] * 10,
                             tap_end_ms=1_700_000_005_000.0), device, 0.0, RECEIVED_NS)
    assert len(u.text) == 2000 and u.tap_end_ns == u.tap_start_ns


def test_decode_json_checks_size_first_then_syntax():
    assert decode_json(b'{"a": 1}', 16) == {"a": 1}
    assert decode_json('{"a": "é"}', 16) == {"a": "é"}
    cases = [(b'{"a": "' + b"x" * 20 + b'"}', "too_large"), (b"{oops", "malformed"),
             (b'{"a": NaN}', "malformed"), (b'{"a": Infinity}', "malformed"),
             (b'{"a": 1e400}', "malformed"), (b"[1, 2]", "malformed"), (b'"x"', "malformed"),
             (b"\xff\xfe", "malformed"), (b"[" * 4000, "malformed"), (b"", "malformed")]
    for data, reason in cases:
        with pytest.raises(RejectError) as err:
            decode_json(data, 16 if reason == "too_large" else 100_000)
        assert err.value.reason == reason, data[:20]


def test_registration_assignment_and_pong_messages():
    r = parse_registration({"device_id": "p", "role": "shopkeeper", "code": "c",
                            "display_name": "Bo", "spot": [1, 2.5]})
    assert r.spot == (1.0, 2.5) and r.display_name == "Bo"
    assert parse_registration({"device_id": "p", "role": "customer"}).code is None
    for bad in ({"device_id": 3, "role": "customer"}, {"role": "customer"},
                {"device_id": "p", "role": "customer", "spot": [1]},
                {"device_id": "p", "role": "customer", "spot": [1, math.inf]},
                {"device_id": "p", "role": "customer", "display_name": "x" * 65}):
        with pytest.raises(RejectError) as err:
            parse_registration(bad)
        assert err.value.reason == "malformed"
    assert parse_assign({"device_id": "p", "track_id": 17}).track_id == 17
    assert parse_assign({"device_id": "p", "track_id": None}).track_id is None
    for bad in ({"device_id": "p"}, {"device_id": "p", "track_id": -1},
                {"device_id": "p", "track_id": 1.5}, {"device_id": "p", "track_id": "17"}):
        with pytest.raises(RejectError):
            parse_assign(bad)
    assert parse_pong({"type": "pong", "id": 7, "t0": 1, "t1": 2, "t2": 3}).t2 == 3
    with pytest.raises(RejectError):
        parse_pong({"type": "pong", "id": 7, "t0": 1, "t1": math.nan, "t2": 3})
