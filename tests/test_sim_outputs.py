"""The simulator's outputs: an MCAP recording (batch) and the live bus, as real sensors publish."""

import subprocess
import sys
from collections import Counter

from helpers import wait_until
from mcap_core import check_with_mcap_core

from netrobot import keys
from netrobot.bus.pubsub import Counters, subscribe_samples
from netrobot.messages import AsrUtterance, PersonTrack, TrueUtterance
from netrobot.recording.reader import read_messages
from netrobot.sim.batch import simulate_to_mcap
from netrobot.sim.live import LiveSimulator
from netrobot.sim.scenario import load_scenario

SCENARIO = load_scenario("camera-shop")


def test_batch_recording_holds_sensors_phones_and_truth(tmp_path):
    result = simulate_to_mcap(SCENARIO, tmp_path / "sim.mcap", interactions=3, seed=4,
                              progress=False)
    messages = list(read_messages(result.paths))
    kinds = Counter("/".join(m.topic.split("/")[2:4]) for m in messages)
    assert kinds["truth/track"] > 0 and kinds["truth/formation"] > 0
    assert kinds["speech/utterance"] == kinds["truth/utterance"] > 5
    assert kinds["truth/event"] > 0
    assert not [m for m in messages if m.invalid_reason]
    phone = [m for m in messages if "/speech/utterance/" in m.topic]
    seqs: dict[str, list[int]] = {}
    for m in phone:
        seqs.setdefault(m.topic, []).append(m.sequence)
    assert all(s == list(range(len(s))) for s in seqs.values())
    times = [m.log_ns for m in messages]
    assert times == sorted(times)
    [js] = check_with_mcap_core(*result.paths)
    assert js["ok"] and js["messageCount"] == len(messages)


def test_phone_sends_after_the_tap_and_truth_keeps_both_texts(tmp_path):
    result = simulate_to_mcap(SCENARIO, tmp_path / "sim.mcap", interactions=4, seed=9,
                              progress=False)
    import msgspec

    phone, truth = {}, {}
    for m in read_messages(result.paths, topics=["**/speech/utterance/*", "**/truth/utterance/*"]):
        if "/truth/" in m.topic:
            t = msgspec.json.decode(m.data, type=TrueUtterance)
            truth[t.utterance_id] = t
        else:
            a = msgspec.json.decode(m.data, type=AsrUtterance)
            phone[a.utterance_id] = a
    assert phone.keys() == truth.keys()
    for uid, a in phone.items():
        t = truth[uid]
        assert a.text == t.recognised_text
        assert a.tap_start_ns < t.start_ns < t.end_ns < a.tap_end_ns == a.stamp_ns
        assert (t.outcome == "correct") == (a.text == t.true_text)


def test_simulate_command_writes_recording_and_plot(tmp_path):
    out, png = tmp_path / "x.mcap", tmp_path / "x.png"
    proc = subprocess.run([sys.executable, "-m", "netrobot", "simulate", "-n", "2", "--seed", "1",
                           "-o", str(out), "--plot", str(png)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "2 interactions" in proc.stderr and "interaction" in proc.stderr  # progress bar


def test_live_simulator_publishes_like_the_real_shop(zenoh_peers):
    sim_peer, listener = zenoh_peers(2)
    got: Counter[str] = Counter()
    counters = Counters()
    depth_shapes = set()

    def on_sample(key, sample):
        got[type(sample).__name__ if not isinstance(sample, tuple) else "DepthFrame"] += 1
        if isinstance(sample, tuple):
            depth_shapes.add(sample[1].shape)
        elif isinstance(sample, PersonTrack):
            assert "/truth/track/" in key

    subscribe_samples(listener, keys.site_root(SCENARIO.site.name), on_sample,
                      counters=counters)
    simulator = LiveSimulator(sim_peer, SCENARIO, interactions=1, seed=2, depth=True, speed=0,
                              rate_hz=5)
    with simulator:
        wait_until(simulator.finished.is_set, timeout=120, what="simulation end")
        wait_until(lambda: sum(got.values()) >= simulator.counters["published"] - 5, timeout=30,
                   what="delivery")
    assert got["DepthFrame"] > 0 and depth_shapes == {(424, 512)}
    assert got["AsrUtterance"] > 0 and got["TrueUtterance"] == got["AsrUtterance"]
    assert got["PersonTrack"] > 0 and got["FormationState"] > 0
    assert not [k for k in counters.snapshot() if k.startswith("invalid")]
