"""netrobot train / evaluate / predict as a user runs them: simulate -> record -> train ->
predict, and (when the real camera-shop data is there) train on 80% of its trials."""

import csv
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from helpers import REAL_DATA

from netrobot.learning.rows import (
    FORMATIONS,
    NONE,
    read_interactions_csv,
    trials,
    write_interactions_csv,
)

REAL_CSV = REAL_DATA
KEYS = ["row", "trial", "formation", "target", "location", "utterance"]


def run(*args, check=True, timeout=600):
    proc = subprocess.run([sys.executable, "-m", "netrobot", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def read_jsonl(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def csv_rows(path):
    with Path(path).open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from netrobot.demo.perceived import simulate_perceived
    from netrobot.sim.scenario import load_scenario

    tmp = tmp_path_factory.mktemp("sim")
    simulate_perceived(load_scenario("camera-shop"), tmp / "sim.mcap", interactions=12, seed=3)
    return tmp / "sim.mcap"


def test_simulate_record_train_predict(tmp_path, recording):
    from netrobot.learning.episodes import rows_from_recording

    model_dir = tmp_path / "models" / "sim"
    proc = run("train", recording, "-o", model_dir, "--predictor", "improved", "--no-progress")
    assert proc.stdout.strip() == str(model_dir)
    assert {"manifest.json", "config.json", "arrays.npz", "stop_locations.png"} <= {
        p.name for p in model_dir.iterdir()}
    assert (model_dir / "stop_locations.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    manifest = json.loads((model_dir / "manifest.json").read_text())
    assert manifest["name"] == "sim"
    assert [i["path"] for i in manifest["inputs"]] == [str(recording)]
    assert len(manifest["inputs"][0]["sha256"]) == 64
    assert manifest["parameters"]["predictor"] == "improved"
    assert manifest["parameters"]["stop_locations"] is True
    assert manifest["metrics"]["kind"] == "training_set"
    assert 0.0 <= manifest["metrics"]["spatial_accuracy"] <= 1.0
    config = json.loads((model_dir / "config.json").read_text())
    assert config["stops"] is not None and config["model"]["site"] == "camera-shop"

    # the recording's rows as a dataset CSV, then predicted from it
    data = tmp_path / "sim.csv"
    rows = rows_from_recording(recording, "camera-shop")
    assert len({r.trial for r in rows}) >= 10
    write_interactions_csv(rows, data)
    out = tmp_path / "preds.jsonl"
    run("predict", "--model", model_dir, "--input", data, "-o", out)
    preds = read_jsonl(out)
    table = csv_rows(data)
    assert len(preds) == len(table) == len(rows)
    locations = {r.out_shopkeeper_location for r in rows} | {NONE}
    targets = {r.out_formation_target for r in rows} | {NONE}
    for i, (p, r) in enumerate(zip(preds, table, strict=True)):
        assert list(p) == KEYS
        assert p["row"] == i and p["trial"] == r["TRIAL"]
        assert p["formation"] in FORMATIONS
        assert p["target"] in targets and p["location"] in locations
        assert isinstance(p["utterance"], str) and p["utterance"] != NONE
    assert any(p["utterance"] for p in preds) and any(p["formation"] != "WAITING" for p in preds)

    # the MCAP itself works as a prediction input too, with the model's stop locations
    run("predict", "--model", model_dir, "--input", recording, "-o", tmp_path / "m.jsonl")
    assert len(read_jsonl(tmp_path / "m.jsonl")) == len(rows)


def test_evaluate_reports_metrics_and_confusion(tmp_path, recording):
    report = tmp_path / "report"
    proc = run("evaluate", recording, "--folds", "3", "-o", report, "--no-progress")
    result = json.loads(proc.stdout)
    assert result["folds"] == 3 and result["n_trials"] >= 10
    assert {"majority", "faithful", "improved"} <= set(result["models"])
    for metrics in result["models"].values():
        for key in ("spatial_accuracy", "speech_similarity", "action_accuracy"):
            assert 0.0 <= metrics[key] <= 1.0
        assert metrics["formation_confusion"]["labels"][:3] == list(FORMATIONS)
    assert json.loads((report / "metrics.json").read_text()) == result
    for name in result["models"]:
        assert (report / f"confusion_{name}.png").read_bytes()[:4] == b"\x89PNG"


def test_train_with_folds_writes_cv_metrics(tmp_path, recording):
    run("train", recording, "-o", tmp_path / "m", "--predictor", "faithful", "--folds", "3",
        "--no-progress")
    metrics = json.loads((tmp_path / "m" / "manifest.json").read_text())["metrics"]
    assert metrics["kind"] == "cross_validation" and metrics["folds"] == 3
    assert len(metrics["per_fold"]["spatial_accuracy"]) == 3


def test_clear_errors(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    proc = run("train", tmp_path / "notes.txt", "-o", tmp_path / "m", check=False)
    assert proc.returncode == 2 and "unknown input" in proc.stderr
    proc = run("train", tmp_path / "absent.mcap", "-o", tmp_path / "m", check=False)
    assert proc.returncode == 2 and "no such file" in proc.stderr
    (tmp_path / "empty").mkdir()
    proc = run("predict", "--model", tmp_path / "empty", "--input", tmp_path / "notes.txt",
               check=False)
    assert proc.returncode == 2 and "not a netrobot model" in proc.stderr
    proc = run("predict", "--model", tmp_path / "nope", "--input", tmp_path / "notes.txt",
               check=False)
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.skipif(not REAL_CSV.exists(), reason=f"{REAL_CSV} not available")
def test_real_data_train_80_predict_20(tmp_path):
    rows = read_interactions_csv(REAL_CSV)
    groups = list(trials(rows))
    cut = int(len(groups) * 0.8)
    train = [r for g in groups[:cut] for r in g]
    test = [r for g in groups[cut:] for r in g]
    write_interactions_csv(train, tmp_path / "train.csv")
    write_interactions_csv(test, tmp_path / "test.csv")
    run("train", tmp_path / "train.csv", "-o", tmp_path / "real", "--no-progress")
    run("predict", "--model", tmp_path / "real", "--input", tmp_path / "test.csv",
        "-o", tmp_path / "p.jsonl")
    preds = read_jsonl(tmp_path / "p.jsonl")
    assert len(preds) == len(test)
    actual = [(r.out_formation, r.out_formation_target, r.out_shopkeeper_location) for r in test]
    got = [(p["formation"], p["target"], p["location"]) for p in preds]
    accuracy = sum(a == g for a, g in zip(actual, got, strict=True)) / len(test)
    majority = Counter((r.out_formation, r.out_formation_target, r.out_shopkeeper_location)
                       for r in train).most_common(1)[0][0]
    floor = sum(a == majority for a in actual) / len(test)
    assert accuracy > floor + 0.2, (accuracy, floor)
    assert sum(bool(p["utterance"]) for p in preds) > len(preds) / 4
