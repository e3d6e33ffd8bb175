"""Learning from what a shop records: a simulated recording put through the real perception
(tracker, speaker association), every ``truth/*`` channel removed, trains a model that
predicts, and ``train`` / ``evaluate`` say what they found; the ground truth of the same
recording only scores what they found."""

import json
import subprocess
import sys
from collections import Counter

import pytest

from netrobot.demo.perceived import simulate_perceived
from netrobot.learning.model import read_inputs
from netrobot.recording.channels import to_entry
from netrobot.recording.reader import read_messages
from netrobot.recording.writer import RecordingWriter
from netrobot.sim.scenario import load_scenario

SHOP = load_scenario("camera-shop")
INTERACTIONS = 6


def run(*args):
    proc = subprocess.run([sys.executable, "-m", "netrobot", *map(str, args)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """(the perceived recording, the same without any truth/* channel)."""
    tmp = tmp_path_factory.mktemp("no-truth")
    sim, _ = simulate_perceived(SHOP, tmp / "perceived.mcap", interactions=INTERACTIONS,
                                seed=21)
    [full] = sim.paths
    stripped = tmp / "shop.mcap"
    with RecordingWriter(stripped, site=SHOP.site.name) as writer:
        for msg in read_messages([full]):
            if msg.topic.split("/")[2] != "truth":
                wire = msg.wire()
                writer.write(to_entry(msg.topic, wire.payload, wire.encoding, wire.attachment,
                                      msg.log_ns), msg.log_ns)
    return full, stripped


def _kinds(path):
    return Counter("/".join(m.topic.split("/")[2:4]) for m in read_messages([path]))


def test_the_stripped_recording_is_what_a_shop_records(recordings):
    _, stripped = recordings
    kinds = _kinds(stripped)
    assert not [k for k in kinds if k.startswith("truth/")]
    assert {"perception/detections", "perception/track", "speech/utterance",
            "speech/association"} <= set(kinds)


def test_people_roles_and_trials_come_from_the_network(recordings):
    full, stripped = recordings
    data = read_inputs([stripped], SHOP.site)
    truth = read_inputs([full], SHOP.site, tracks="truth")  # scores only
    roles = Counter(p.role for p in data.people)
    assert roles == Counter(p.role for p in truth.people) == Counter(
        {"customer": INTERACTIONS, "shopkeeper": 1})
    assert {p.source for p in data.people} <= {"registration", "behaviour", "default"}
    assert len({r.trial for r in data.rows}) == INTERACTIONS
    assert abs(len(data.rows) - len(truth.rows)) <= 0.1 * len(truth.rows)


def test_train_evaluate_and_predict_on_a_recording_without_truth(recordings, tmp_path):
    _, stripped = recordings
    model = tmp_path / "model"
    proc = run("train", stripped, "-o", model, "--no-progress")
    found = [line for line in proc.stderr.splitlines() if line.startswith("found ")]
    assert len(found) == 1, proc.stderr
    assert found[0].startswith(
        f"found {INTERACTIONS + 1} people ({INTERACTIONS} customer, 1 shopkeeper;"), found
    assert f"{INTERACTIONS} trials" in found[0]
    pairs = int(found[0].split(", ")[-1].split()[0])
    assert pairs > 5 * INTERACTIONS

    out = tmp_path / "preds.jsonl"
    run("predict", "--model", model, "--input", stripped, "-o", out)
    preds = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(preds) == pairs
    assert sum(bool(p["utterance"]) for p in preds) >= 3  # it learned to say something

    report = json.loads(run("evaluate", stripped, "--folds", "2", "--predictor", "improved",
                            "--no-progress").stdout)
    assert report["n_trials"] == INTERACTIONS
    assert report["people"] == {"customer": INTERACTIONS, "shopkeeper": 1}
    assert 0.0 <= report["models"]["improved"]["spatial_accuracy"] <= 1.0
