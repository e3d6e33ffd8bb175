"""The learned shopkeeper on a real bus: segments, formations, clusters, behaviour, hot swap.

Models are trained on simulated recordings of other seeds than the one replayed (a robot is
trained on yesterday's shop and acts in today's), with the stop locations fitted on the
training recording, as ``netrobot train`` does.
"""

import concurrent.futures
import math
import threading
import time

import msgspec
import pytest
from helpers import wait_until

from netrobot import codec, keys
from netrobot.bus.pubsub import SamplePublisher, subscribe_samples
from netrobot.clock import ServiceClock
from netrobot.learning.episodes import read_episode, rows_from_episode
from netrobot.learning.model import ShopkeeperModel
from netrobot.learning.online import destination
from netrobot.learning.segmentation import detect_events
from netrobot.learning.services import (
    BehaviourService,
    FormationService,
    SegmentationService,
    UtteranceClusterService,
    model_version_of,
)
from netrobot.messages import (
    AsrUtterance,
    CustomerAction,
    ModelAnnouncement,
    PersonTrack,
    RobotAction,
    ServiceHealth,
    UtteranceClusterAssignment,
)
from netrobot.recording.player import Player, PlayOptions
from netrobot.recording.reader import read_messages
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.scenario import load_scenario

SHOP = load_scenario("camera-shop")
SITE = SHOP.site.name  # replayed keys keep the recording's site
PRODUCTS = SHOP.site.product_positions()
T0 = 1_800_000_000 * 10**9
REPLAY_RATE = 25.0


def _train(path, kind):
    rows, stops = rows_from_episode(read_episode([path], tracks="truth"), SHOP.site)
    return ShopkeeperModel(kind=kind, site=SHOP.site.name, stops=stops).fit(rows)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Model a: the improved predictor, in memory (as a service given a model object);
    model b: another recording, saved and loaded from its directory (what an announcement
    points at). The majority predictor for b keeps this test independent of which
    predictors can be saved; a version differs whatever the predictor."""
    tmp = tmp_path_factory.mktemp("learning-services")
    replay = simulate_to_mcap(SHOP, tmp / "replay.mcap", interactions=2, seed=1,
                              progress=False).paths
    train_a = simulate_to_mcap(SHOP, tmp / "a.mcap", interactions=10, seed=11,
                               progress=False).paths[0]
    train_b = simulate_to_mcap(SHOP, tmp / "b.mcap", interactions=3, seed=12,
                               progress=False).paths[0]
    model_a = _train(train_a, "improved")
    _train(train_b, "majority").save(tmp / "models" / "b")
    model_b = ShopkeeperModel.load(tmp / "models" / "b")
    assert model_version_of(model_a) != model_version_of(model_b)
    return {"replay": replay, "a": model_a, "b": model_b, "dir_b": tmp / "models" / "b"}


def _collect(session, site, kind_pairs):
    out = {pair: [] for pair in kind_pairs}
    for domain, kind in kind_pairs:
        subscribe_samples(session, keys.kind_expr(domain, kind, site=site),
                          lambda key, s, pair=(domain, kind): out[pair].append(s))
    return out


def _await_subscribers(session, site, *pairs):
    for domain, kind in pairs:
        pub = SamplePublisher(session, keys.key(domain, kind, "probe", site=site),
                              keys.KINDS[(domain, kind)], source="test")
        assert pub.wait_for_subscribers(), f"nobody subscribes {domain}/{kind}"
        pub.undeclare()


def _expected_customer_actions(paths):
    """Offline count with the same cores: customer utterances + customer motion starts."""
    tracks: dict[int, list[tuple[float, float, float]]] = {}
    speech = 0
    for msg in read_messages(paths, topics=[f"{keys.ROOT}/*/truth/track/*",
                                            f"{keys.ROOT}/*/speech/utterance/*"]):
        sample = codec.decode_json(msg.data, msg.schema_name)
        if isinstance(sample, PersonTrack) and sample.role == "customer":
            tracks.setdefault(sample.track_id, []).append(
                (sample.stamp_ns / 1e9, sample.x, sample.y))
        elif isinstance(sample, AsrUtterance) and sample.speaker_role == "customer":
            speech += 1
    starts = sum(
        sum(e.kind == "motion_start" for e in detect_events([r[0] for r in rows],
                                                            [r[1:] for r in rows]))
        for rows in tracks.values())
    return speech, starts


def _all_services(session, model, site, **kwargs):
    kwargs.setdefault("clock", ServiceClock(speed=0))  # synthetic stamps, unpaced
    return [
        SegmentationService(session, model, track_kind="truth", site=site, **kwargs),
        FormationService(session, model, track_kind="truth", site=site,
                         products=PRODUCTS, **kwargs),
        UtteranceClusterService(session, model, site=site, **kwargs),
        BehaviourService(session, model, track_kind="truth", site=site, products=PRODUCTS,
                         **kwargs),
    ]


YEAR_2065_NS = 3_000_000_000 * 10**9


def _poison(session, site, paths, segmentation, stop):
    """Once the services follow the replay, samples stamped where no clock is on real
    track and utterance keys: 2^64 - 1 and 2^63 - 1 (outside the schemas' window) and 2065
    (inside it, far from the services' clock). Returns how many of each it sent."""
    first = next(m for m in read_messages(paths, topics=[f"{keys.ROOT}/*/truth/track/*"]))
    track = codec.decode_json(first.data, first.schema_name)
    utt = next(m for m in read_messages(paths, topics=[f"{keys.ROOT}/*/speech/utterance/*"]))
    utterance = codec.decode_json(utt.data, utt.schema_name)
    sent = {"schema": 0, "clock": 0}
    wait_until(lambda: segmentation.counters["received"] > 20 or stop.is_set(),
               what="the replay under way")
    for stamp, reason in ((2**64 - 1, "schema"), (2**63 - 1, "schema"), (YEAR_2065_NS, "clock")):
        for sample, key in ((track, first.topic), (utterance, utt.topic)):
            raw = msgspec.to_builtins(msgspec.structs.replace(sample, stamp_ns=0))
            session.put(key, msgspec.json.encode({**raw, "stamp_ns": stamp}),
                        encoding=f"application/json;{sample.schema_name}")
            sent[reason] += 1
    return sent


@pytest.mark.parametrize("poisoned", [False, True], ids=["clean", "future-stamped-samples"])
def test_a_replayed_shop_gets_one_robot_action_per_customer_action(world, zenoh_peers,
                                                                   poisoned):
    """With ``poisoned``, a track and an utterance stamped 2^64 - 1, 2^63 - 1 and in 2065
    arrive mid-replay: each is refused by name and nothing else changes (before, one track
    stamped 2^63 - 1 took segmentation and formation to no output at all)."""
    player_peer, service_peer, viewer = zenoh_peers(3, site=SITE)
    model = world["a"]
    seen = _collect(viewer, SITE, [("behaviour", "action"), ("behaviour", "customer_action"),
                                   ("behaviour", "segment"), ("behaviour", "formation"),
                                   ("speech", "cluster")])
    services = _all_services(service_peer, model, SITE, clock=ServiceClock(speed=REPLAY_RATE))
    stop = threading.Event()
    poisoner = concurrent.futures.ThreadPoolExecutor(1)
    for s in services:
        s.start()
    try:
        _await_subscribers(player_peer, SITE, ("truth", "track"), ("speech", "utterance"))
        _await_subscribers(service_peer, SITE, ("behaviour", "action"),
                           ("behaviour", "segment"), ("behaviour", "formation"))
        sent = (poisoner.submit(_poison, viewer, SITE, world["replay"], services[0], stop)
                if poisoned else None)
        started = time.monotonic()
        stats = Player(player_peer, world["replay"], PlayOptions(rate=REPLAY_RATE)).run()
        assert stats.published > 1000 and time.monotonic() - started < 20
        wait_until(lambda: all(s.idle for s in services), what="services done")
        time.sleep(0.3)
        wait_until(lambda: all(s.idle for s in services), what="services done")
    finally:
        stop.set()
        poisoner.shutdown()
        for s in services:
            s.stop()
    _, _, clusters, behaviour = services
    speech, starts = _expected_customer_actions(world["replay"])
    customer_actions = seen[("behaviour", "customer_action")]
    actions = seen[("behaviour", "action")]
    triggers = [c.trigger for c in customer_actions]
    assert triggers.count("speech") == speech > 0
    assert triggers.count("motion_start") == starts > 0
    # exactly one robot action per customer action, each replying to its own
    assert len(actions) == len(customer_actions)
    assert sorted(a.in_reply_to for a in actions) == sorted(c.action_id for c in customer_actions)
    assert {a.model_version for a in actions} == {model_version_of(model)}
    typical = {t for t in [*model.labeler_.utterances_.values(),
                           *model.labeler_.placed_.values()] if t != "NONE"}
    # the robot says what a shopkeeper said: a training utterance the improved model's
    # chooser kept (or, for other predictors, a class's typical one)
    chooser = getattr(model.predictor_, "chooser_", None)
    sayable = typical | set(chooser.texts_ if chooser is not None else ())
    spoken = [a.speech_text for a in actions if a.speech_text is not None]
    assert spoken and set(spoken) <= sayable
    assert all(a.target_formation in ("waiting", "face_to_face", "present_object")
               for a in actions)
    locations = [a.target_location for a in actions if a.target_location is not None]
    assert locations and {loc.name for loc in locations} <= set(model.stops.names_["shopkeeper"])
    # two interactions, each with its own id, customers at named places
    assert len({c.interaction_id for c in customer_actions}) == 2
    assert behaviour.counters["interactions"] == 2
    assert {c.location.name for c in customer_actions if c.location} - {"NONE"}
    # the other services did their part
    segments = seen[("behaviour", "segment")]
    assert {s.event for s in segments} == {"start", "end"}
    assert any(s.stop_location for s in segments if s.motion == "stopped")
    kinds = {f.kind for f in seen[("behaviour", "formation")]}
    assert "waiting" in kinds and kinds & {"present_object", "face_to_face"}
    assigned = seen[("speech", "cluster")]
    assert len(assigned) == clusters.counters["assignments"] > 0
    assert all(a.typical_utterance in typical or a.typical_utterance == "" for a in assigned)
    refused = {"schema": 4, "clock": 2} if poisoned else {}  # 2 keys x 3 stamps
    assert sent is None or sent.result() == refused
    for s in services:
        counts = s.counters.snapshot()
        assert not any(k in ("errors", "dropped", "handler_errors") for k in counts), counts
        invalid = {k.removeprefix("invalid."): v for k, v in counts.items()
                   if k.startswith("invalid.")}
        # segmentation and formation follow tracks, clusters utterances, behaviour both
        expected = {k: v // 2 for k, v in refused.items()} if s is not behaviour else refused
        assert invalid == expected, (s.name, counts)


# -- synthetic input for the bus-level tests -------------------------------------------------
class Shop:
    """A customer and a shopkeeper standing near each other, published sample by sample."""

    def __init__(self, session, site):
        self.session, self.site, self.t = session, site, 0
        self.tracks = {tid: SamplePublisher(session, keys.key("truth", "track", tid, site=site),
                                            PersonTrack.schema_name, source="test")
                       for tid in (1, 2)}
        self.speech = SamplePublisher(session, keys.key("speech", "utterance", "phone-2",
                                                        site=site),
                                      AsrUtterance.schema_name, source="test")
        self.n = 0

    def wait(self):
        for pub in (*self.tracks.values(), self.speech):
            assert pub.wait_for_subscribers()

    def step(self, frames=5):
        for _ in range(frames):
            self.t += 100_000_000
            for tid, role, x in ((1, "shopkeeper", 5.0), (2, "customer", 4.0)):
                self.tracks[tid].put(PersonTrack(
                    stamp_ns=T0 + self.t, frame_id="world", source="test", seq=0,
                    track_id=tid, x=x, y=3.0, vx=0.0, vy=0.0, speed=0.0,
                    motion_angle_rad=0.0, height_m=1.7, state="confirmed",
                    facing_angle_rad=math.pi if tid == 1 else 0.0, role=role))

    def say(self, text, role="customer"):
        self.n += 1
        self.speech.put(AsrUtterance(
            stamp_ns=T0 + self.t, frame_id="world", source="test", seq=0,
            utterance_id=f"u{self.n}", device_id="phone-2", speaker_role=role,
            tap_start_ns=T0 + self.t - 10**9, tap_end_ns=T0 + self.t, text=text,
            confidence=0.9, language="en-US"))


def test_an_announced_model_is_swapped_in_without_a_restart(world, zenoh_peers, tmp_path):
    site = "test"
    test_peer, service_peer, viewer = zenoh_peers(3, site=site)
    seen = _collect(viewer, site, [("behaviour", "action"), ("behaviour", "customer_action"),
                                   ("speech", "cluster"), ("system", "health")])
    behaviour = BehaviourService(service_peer, world["a"], track_kind="truth", site=site,
                                 products=PRODUCTS,
                                 health_period_s=0.1, clock=ServiceClock(speed=0))
    clusters = UtteranceClusterService(service_peer, world["a"], site=site,
                                       health_period_s=0.1, clock=ServiceClock(speed=0))
    version_a, version_b = model_version_of(world["a"]), model_version_of(world["b"])
    announce = SamplePublisher(test_peer, keys.key("learning", "model", "shop", site=site),
                               ModelAnnouncement.schema_name, source="test")

    def announcement(uri, version):
        return ModelAnnouncement(stamp_ns=0, frame_id="world", source="test", seq=0,
                                 model_name="shop", version=version, created_ns=T0, uri=uri)

    with behaviour, clusters:
        shop = Shop(test_peer, site)
        shop.wait()
        assert announce.wait_for_subscribers()
        _await_subscribers(service_peer, site, ("behaviour", "action"), ("speech", "cluster"))
        shop.step()
        # samples of different keys may be delivered on different threads: let the
        # customer's track be seen before they speak, as it is in a shop
        wait_until(lambda: behaviour.counters["interactions"] == 1, what="customer seen")
        shop.say("hello can you show me a camera")
        shop.say("may I help you", role="shopkeeper")
        wait_until(lambda: len(seen[("behaviour", "action")]) == 1
                   and len(seen[("speech", "cluster")]) == 1, what="first answers")
        assert seen[("behaviour", "action")][0].model_version == version_a
        assert seen[("speech", "cluster")][0].model_version == version_a

        announce.put(announcement(str(world["dir_b"]), version_b))
        wait_until(lambda: behaviour.counters["model_swaps"] == 1
                   and clusters.counters["model_swaps"] == 1, what="swap to model b")
        assert behaviour.model_version == clusters.model_version == version_b
        wait_until(lambda: any(h.source == behaviour.instance and h.model_version == version_b
                               for h in seen[("system", "health")]), what="health shows b")
        shop.step()
        shop.say("how much is this one")
        shop.say("may I help you", role="shopkeeper")
        wait_until(lambda: len(seen[("behaviour", "action")]) == 2
                   and len(seen[("speech", "cluster")]) == 2, what="answers after the swap")
        assert seen[("behaviour", "action")][1].model_version == version_b
        assert seen[("speech", "cluster")][1].model_version == version_b
        # the same interaction went on: the swap kept the service's state
        customer_actions = seen[("behaviour", "customer_action")]
        assert len({c.interaction_id for c in customer_actions}) == 1

        # a bad model is counted and the good one kept
        (tmp_path / "broken").mkdir()
        (tmp_path / "broken" / "manifest.json").write_text("{not json")
        for uri in (str(tmp_path / "missing"), str(tmp_path / "broken"), "http://x/model"):
            announce.put(announcement(uri, "v-bad"))
        wait_until(lambda: behaviour.counters["model_load_failed"] == 3
                   and clusters.counters["model_load_failed"] == 3, what="bad models counted")
        shop.step()
        shop.say("thank you")
        wait_until(lambda: len(seen[("behaviour", "action")]) == 3, what="answer after bad")
        assert seen[("behaviour", "action")][2].model_version == version_b
        assert behaviour.model_version == version_b and behaviour.counters["model_swaps"] == 1
        # announcing the version in use again changes nothing
        announce.put(announcement(str(world["dir_b"]), version_b))
        wait_until(lambda: behaviour.counters["model_unchanged"] == 1, what="unchanged")
    assert behaviour.counters["errors"] == 0 and clusters.counters["errors"] == 0


def test_malformed_samples_are_counted_and_the_services_go_on(world, zenoh_peers):
    site = "test"
    test_peer, service_peer, viewer = zenoh_peers(3, site=site)
    seen = _collect(viewer, site, [("behaviour", "action")])
    services = _all_services(service_peer, world["a"], site)
    segmentation, formation, clusters, behaviour = services
    for s in services:
        s.start()
    try:
        shop = Shop(test_peer, site)
        shop.wait()
        _await_subscribers(service_peer, site, ("behaviour", "action"))
        # every key the bad samples go to must be routed to the services first
        _await_subscribers(test_peer, site, ("learning", "model"))
        track_key = keys.key("truth", "track", 2, site=site)
        utt_key = keys.key("speech", "utterance", "phone-2", site=site)
        json_track = f"application/json;{PersonTrack.schema_name}"
        good = msgspec.json.decode(codec.encode(PersonTrack(
            stamp_ns=T0, frame_id="world", source="test", seq=0, track_id=2, x=1.0, y=1.0,
            vx=0.0, vy=0.0, speed=0.0, motion_angle_rad=0.0, height_m=1.7,
            state="confirmed")).payload)
        huge = msgspec.json.encode(good).replace(b'"x":1.0', b'"x":1e999')
        nan = msgspec.json.encode(good).replace(b'"x":1.0', b'"x":NaN')
        missing = msgspec.json.encode({k: v for k, v in good.items() if k != "x"})
        utterance = codec.encode(AsrUtterance(
            stamp_ns=T0, frame_id="world", source="test", seq=0, utterance_id="x",
            device_id="phone-2", speaker_role="customer", tap_start_ns=T0, tap_end_ns=T0,
            text="hello", confidence=0.5, language="en"))
        bad = [
            (track_key, b"{garbage", json_track),  # not JSON
            (track_key, nan, json_track),  # NaN is not JSON either
            (track_key, huge, json_track),  # infinity
            (track_key, missing, json_track),  # a required field missing
            (track_key, utterance.payload, utterance.encoding),  # another type on a track key
            (track_key, b"{}", "application/json;netrobot.Nothing"),  # unknown schema
            (utt_key, b"[1, 2]", f"application/json;{AsrUtterance.schema_name}"),
            (keys.key("learning", "model", "x", site=site), b"{}",
             f"application/json;{ModelAnnouncement.schema_name}"),
        ]
        for key, payload, encoding in bad:
            test_peer.put(key, payload, encoding=encoding)

        def invalid(service):
            return sum(v for k, v in service.counters.snapshot().items()
                       if k.startswith("invalid."))

        # segmentation and formation see the 6 bad tracks; behaviour those and the bad
        # utterance; clusters the utterance; all the bad announcement
        wait_until(lambda: invalid(segmentation) == 7 and invalid(formation) == 7
                   and invalid(behaviour) == 8 and invalid(clusters) == 2,
                   what="bad samples counted")
        assert behaviour.counters["invalid.wrong_schema"] == 1
        shop.step(15)
        wait_until(lambda: behaviour.counters["interactions"] == 1, what="customer seen")
        shop.say("can you show me a camera")
        wait_until(lambda: len(seen[("behaviour", "action")]) == 1, what="still answering")
    finally:
        for s in services:
            s.stop()
    for s in services:
        assert s.counters["errors"] == 0 and s.counters["handler_errors"] == 0, s.name


def test_destination_is_the_stop_ahead(world):
    stops = world["a"].stops
    names = stops.names_["customer"]
    centres = stops.centres_["customer"]
    i, j = 0, 1
    (x0, y0), (x1, y1) = centres[i], centres[j]
    vx, vy = x1 - x0, y1 - y0
    to = destination(stops, "customer", x0, y0, vx, vy, leaving=names[i])
    assert to != names[i] and to != "NONE"
    assert destination(stops, "customer", x0, y0, 0.0, 0.0) == "NONE"
    assert destination(None, "customer", x0, y0, vx, vy) == "NONE"


def test_the_cli_announces_a_model(world, zenoh_peers):
    from netrobot.cli.behaviour import announcement_of

    sample = announcement_of(world["dir_b"])
    assert sample.version == model_version_of(world["b"])
    assert sample.uri == str(world["dir_b"].resolve())
    _ = (CustomerAction, RobotAction, ServiceHealth, UtteranceClusterAssignment)


def test_the_rows_served_online_are_the_rows_trained_on_offline(world, zenoh_peers):
    """Replayed through the behaviour service on the bus, every customer action gets exactly
    the input row that training makes of the same recording (one builder for both)."""
    from netrobot.learning.episodes import rows_from_recording
    from netrobot.learning.model import inputs_only

    model = world["a"]
    offline = [inputs_only(r) for r in rows_from_recording(world["replay"], SHOP.site,
                                                            stops=model.stops, tracks="truth")]
    player_peer, service_peer = zenoh_peers(2, site=SITE)
    served: list = []
    behaviour = BehaviourService(service_peer, model, track_kind="truth", site=SITE,
                                 products=PRODUCTS, on_turn=lambda row, _: served.append(row),
                                 clock=ServiceClock(speed=REPLAY_RATE))
    with behaviour:
        _await_subscribers(player_peer, SITE, ("truth", "track"), ("speech", "utterance"))
        Player(player_peer, world["replay"], PlayOptions(rate=REPLAY_RATE)).run()
        wait_until(lambda: behaviour.idle, what="the service done")
    assert behaviour.counters["dropped"] == 0
    assert len(offline) > 10 and len(served) == len(offline)
    key = lambda r: (r.trial, r.index)  # noqa: E731
    for online_row, offline_row in zip(sorted(served, key=key), sorted(offline, key=key),
                                       strict=True):
        assert online_row == offline_row
